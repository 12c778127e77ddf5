"""Option values checked where argparse reads them: a bad value is a usage error (exit
status 2) that names the option and says what would be valid, before any work starts."""
from __future__ import annotations

import argparse
import os
import shutil

from liggghts_oedo.core.units import UnitError, to_si

FORCE_HELP = ("write even where an output (-o, --json, --truth, --write-case) exists or holds "
              "files liggghts-oedo did not write: that folder or file is moved aside to "
              "<name>.old-<date>, never deleted")


def _number(text: str, kind, what: str):
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None


def positive_int(text: str) -> int:
    v = _number(text, int, "a whole number")
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number >= 1")
    return v


def non_negative_int(text: str) -> int:
    v = _number(text, int, "a whole number")
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number >= 0")
    return v


def positive_float(text: str) -> float:
    v = _number(text, float, "a number")
    if not 0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a number > 0")
    return v


def speed(text: str) -> float:
    """A plate speed in m/s: "200 mm/s", "0.2 m/s", or a bare number in mm/s."""
    t = text.strip()
    try:
        v = to_si(t if any(c.isalpha() for c in t) else f"{float(t)} mm/s", "velocity")
    except (UnitError, ValueError):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a plate speed; write e.g. 200 (mm/s) or \"0.2 m/s\"") from None
    if not 0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: a plate speed must be > 0")
    return v


def speeds(text: str) -> list[float]:
    """Comma-separated plate speeds (see ``speed``), in m/s."""
    items = [s for s in text.split(",") if s.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"{text!r}: give speeds like 1000,400,200 (mm/s)")
    return [speed(s) for s in items]


def seating_stress_kpa(text: str) -> float:
    """A stress with its unit ("50 kPa"), or a bare number in kPa; returned in kPa."""
    t = text.strip()
    try:
        pa = to_si(t, "pressure") if any(c.isalpha() for c in t) else float(t) * 1e3
    except (UnitError, ValueError):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a stress; write e.g. \"50 kPa\" (a bare number is kPa)") from None
    if not 0 <= pa < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: a seating stress must be >= 0")
    return pa / 1e3


def noise(text: str) -> float:
    """Measurement noise as a fraction of full scale, written 0.4% or 0.004, below 20 %."""
    t = text.strip()
    try:
        v = float(t[:-1]) / 100 if t.endswith("%") else float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: write 0.4% or 0.004") from None
    if not 0 <= v < 0.2:
        raise argparse.ArgumentTypeError(
            f"{text!r} means {v:.4g} x full scale ({v * 100:g} %): the noise must be a "
            "fraction in [0, 0.2), e.g. 0.4% or 0.004 (a bare number is a fraction)")
    return v


def executable(text: str) -> str:
    """A program: a path to an executable file, or a name found on the PATH."""
    if os.sep in text:
        if os.path.isdir(text):
            raise argparse.ArgumentTypeError(f"{text!r} is a folder, not the LIGGGHTS program")
        if not (os.path.isfile(text) and os.access(text, os.X_OK)):
            raise argparse.ArgumentTypeError(f"{text!r} is not an executable file")
    elif shutil.which(text) is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not found on the PATH")
    return text


def add_force(p: argparse.ArgumentParser):
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
