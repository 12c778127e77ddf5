"""LIGGGHTS outputs -> pandas tables. Pure functions: a path in, a table out.

Columns are found by name, malformed or truncated files raise ParseError
naming the file and line, and an ``ERROR:`` line in a log is raised as
LiggghtsError quoting it.
"""
from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import pandas as pd

from liggghts_oedo.core.errors import LiggghtsError, ParseError

PACK_COLUMNS = ("step", "time", "particles", "kinetic_energy_J", "kinetic_ratio",
                "bottom_force_N", "ring_force_N", "zmax_m")
TEST_COLUMNS = ("step", "time", "stage", "particles", "plate_z_m", "top_force_N",
                "bottom_force_N", "ring_force_N", "ring_radial_force_N", "kinetic_energy_J",
                "spin_energy_J")


def read_text(path) -> str:
    """Logs can hold bytes that are not UTF-8: decode with errors replaced."""
    return Path(path).read_bytes().decode("utf-8", errors="replace")


def text_lines(text: str) -> list[str]:
    """The lines LIGGGHTS wrote: split at "\n" only (str.splitlines also splits at a
    vertical tab, form feed or other separator a corrupted byte can be), without the
    empty piece after a final end-of-line."""
    if not text:
        return []
    lines = text.split("\n")
    return lines[:-1] if text.endswith("\n") else lines


@dataclass
class LogInfo:
    markers: list = field(default_factory=list)    # (key, text after the key)
    warnings: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    loop_time_s: float = 0.0
    done: bool = False
    truncated: bool = False    # the last line has no end-of-line (run cut off or still going)

    def marker(self, key: str) -> list[str]:
        return [t for k, t in self.markers if k == key]


_MARKER = re.compile(r"^(OEDO_[A-Z_]+)\s?(.*)$")


def parse_log(path, raise_errors: bool = True) -> LogInfo:
    """Read a LIGGGHTS log: our OEDO_* markers, warnings, errors, loop time."""
    path = Path(path)
    if not path.exists():
        raise ParseError(f"{path}: no such log file")
    info = LogInfo()
    text = read_text(path)
    lines = text.split("\n")
    # the piece after the last end-of-line is cut off: never read a marker or a
    # loop time from it (a cut 'OEDO_STAGE_DONE 3 step 346...' would lie), but an
    # ERROR is an error even when cut
    partial = lines.pop()
    info.truncated = partial != ""
    if partial.strip().startswith("ERROR"):
        info.errors.append(partial.strip())
    for line in lines:
        s = line.strip()
        m = _MARKER.match(s)
        if m:
            info.markers.append((m.group(1), m.group(2)))
            if m.group(1) == "OEDO_DONE":
                info.done = True
        elif s.startswith("ERROR"):
            info.errors.append(s)
        elif s.startswith("WARNING"):
            info.warnings.append(s)
        elif s.startswith("Loop time of"):
            try:
                info.loop_time_s += float(s.split()[3])
            except (IndexError, ValueError):
                raise ParseError(f"{path}: malformed line {s!r}") from None
    if raise_errors and info.errors:
        raise LiggghtsError(f"LIGGGHTS stopped with: {info.errors[0]} (log: {path})")
    return info


def parse_marker_fields(text: str) -> dict:
    """'step 120 stress_Pa 5e4' -> {'step': 120.0, 'stress_Pa': 5e4} (pairs after a label)."""
    toks = text.split()
    out = {}
    for i in range(len(toks) - 1):
        k, v = toks[i], toks[i + 1]
        if re.match(r"^[A-Za-z_][A-Za-z_0-9]*$", k):
            try:
                out[k] = float(v)
            except ValueError:
                pass
    return out


def parse_table(path, required=()) -> pd.DataFrame:
    """A ``fix print`` table: header line of names, then whitespace-separated numbers."""
    path = Path(path)
    if not path.exists():
        raise ParseError(f"{path}: no such table (did the run start?)")
    text = read_text(path)
    lines = text_lines(text)
    if not lines:
        raise ParseError(f"{path}: empty table")
    header = lines[0].split()
    if header and header[0] == "#":
        header = header[1:]
    if len(header) == 0 or any(re.match(r"^[-+0-9.]", h) for h in header):
        raise ParseError(f"{path}: line 1 is not a header of column names: {lines[0][:80]!r}")
    missing = [c for c in required if c not in header]
    if missing:
        raise ParseError(f"{path}: missing columns {missing}; found {header}")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ParseError(f"{path}: header repeats column(s) {dup}: {lines[0][:120]!r}")
    ncol = len(header)
    df = _fast_table(text, header)
    if df is None:
        df = _strict_table(path, text, lines, header, ncol)
    for c in ("step", "stage", "particles"):
        if c in df:
            if not np.all(np.isfinite(df[c])) or not np.all(df[c] == np.round(df[c])):
                raise ParseError(f"{path}: column {c!r} must hold whole numbers")
            df[c] = df[c].astype(np.int64)
    if "step" in df and np.any(np.diff(df["step"].to_numpy()) < 0):
        bad = int(np.argmax(np.diff(df["step"].to_numpy()) < 0)) + 3
        raise ParseError(f"{path}: steps go backwards at line {bad}")
    return df


def _fast_table(text: str, header: list) -> pd.DataFrame | None:
    """pandas' C reader for a well-formed table; None sends it to the strict reader,
    which finds and names the fault (the two agree on every well-formed file)."""
    if not text.endswith("\n") or "\n\n" in text:
        return None
    try:
        df = pd.read_csv(io.BytesIO(text.encode()), sep=r"\s+", header=0, names=header,
                         dtype=float)
    except (ValueError, pd.errors.ParserError):
        return None
    # a row with too few fields reads as NaN, one with too many on the first row as an
    # index: both go to the strict reader, and so does any line pandas did not count
    if (df.empty or df.shape[1] != len(header) or not isinstance(df.index, pd.RangeIndex)
            or len(df) != text.count("\n") - 1 or not np.isfinite(df.to_numpy()).all()):
        return None
    return df


def _strict_table(path, text, lines, header, ncol) -> pd.DataFrame:
    rows = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split()
        last = i == len(lines) and not text.endswith("\n")
        if len(parts) != ncol or last:
            # a last line without its end-of-line may be cut inside a number
            what = "truncated (the run was cut off?)" if last or len(parts) < ncol else "malformed"
            raise ParseError(f"{path}: line {i} is {what}: {len(parts)} fields"
                             + (" and no end-of-line" if last else "")
                             + f", expected {ncol} ({', '.join(header)})")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise ParseError(f"{path}: line {i} has a value that is not a number: "
                             f"{line[:120]!r}") from None
        bad = [h for h, v in zip(header, vals) if not math.isfinite(v)]
        if bad:
            raise ParseError(f"{path}: line {i}: {', '.join(bad)} not finite "
                             f"({line[:120]!r}); the run blew up?")
        rows.append(vals)
    if not rows:
        raise ParseError(f"{path}: header only, no data rows")
    return pd.DataFrame(np.asarray(rows, float), columns=header)


@dataclass
class Snapshot:
    step: int
    id: np.ndarray
    type: np.ndarray
    radius: np.ndarray
    xyz: np.ndarray           # (n, 3)
    extra: dict = field(default_factory=dict)


def iter_dump(path, required=("id", "type", "radius", "x", "y", "z")) -> Iterator[Snapshot]:
    """Stream a LAMMPS custom dump one snapshot at a time (memory: one snapshot)."""
    path = Path(path)
    if not path.exists():
        raise ParseError(f"{path}: no such dump file")
    with open(path, "rb") as fh:
        lines = _Lines(fh, path)
        while True:
            raw = lines.raw()
            if not raw:
                return
            line = raw.decode("utf-8", errors="replace").strip()
            if not line and raw.endswith(b"\n"):
                continue
            if line != "ITEM: TIMESTEP" or not raw.endswith(b"\n"):
                raise ParseError(f"{path}: line {lines.lineno}: expected 'ITEM: TIMESTEP', "
                                 f"got {line[:60]!r}")
            step, n, cols = _snapshot_header(lines, required)
            start = lines.lineno + 1
            block = lines.block(n)
            where = f"{path}: snapshot at step {step}"
            if any(not b.endswith(b"\n") for b in block):   # missing or cut-off lines
                raise ParseError(f"{where} is truncated "
                                 f"(expected {n} atom lines from line {start})")
            arr = _atom_array(block, cols, f"{where} (lines {start}-{lines.lineno})")
            if not np.all(np.isfinite(arr)):
                raise ParseError(f"{where} holds non-finite values")
            c = {name: arr[:, i] for i, name in enumerate(cols)}
            r = c["radius"]
            if np.any(r <= 0):
                raise ParseError(f"{where} has a non-positive radius")
            yield Snapshot(step, c["id"].astype(np.int64), c["type"].astype(np.int64), r,
                           np.c_[c["x"], c["y"], c["z"]],
                           {k: v for k, v in c.items() if k not in required})


class _Lines:
    """The lines of a binary file, counted, so that every error names its line."""

    def __init__(self, fh, path: Path):
        self.fh, self.path, self.lineno = fh, path, 0

    def raw(self) -> bytes:
        self.lineno += 1
        return self.fh.readline()

    def next(self, expect: str | None = None) -> str:
        """The next whole line, decoded; a missing or cut-off one is an error."""
        raw = self.raw()
        if not raw or not raw.endswith(b"\n"):
            raise ParseError(f"{self.path}: ends early at line {self.lineno}"
                             + (f" (expected {expect})" if expect else ""))
        return raw.decode("utf-8", errors="replace").rstrip("\n")

    def block(self, n: int) -> list[bytes]:
        block = [self.fh.readline() for _ in range(n)]
        self.lineno += n
        return block


def _snapshot_header(lines: _Lines, required) -> tuple[int, int, list[str]]:
    """(step, atom count, column names) of the snapshot whose ITEM: TIMESTEP was just read."""
    path = lines.path
    try:
        step = int(lines.next("a timestep").strip())
        if lines.next("ITEM: NUMBER OF ATOMS").strip() != "ITEM: NUMBER OF ATOMS":
            raise ParseError(f"{path}: line {lines.lineno}: expected 'ITEM: NUMBER OF ATOMS'")
        n = int(lines.next("an atom count").strip())
    except ValueError:
        raise ParseError(f"{path}: line {lines.lineno}: not an integer") from None
    if n < 0:
        raise ParseError(f"{path}: line {lines.lineno}: negative atom count")
    if not lines.next("ITEM: BOX BOUNDS").startswith("ITEM: BOX BOUNDS"):
        raise ParseError(f"{path}: line {lines.lineno}: expected 'ITEM: BOX BOUNDS'")
    for _ in range(3):
        lines.next("box bounds")
    head = lines.next("ITEM: ATOMS")
    if not head.startswith("ITEM: ATOMS"):
        raise ParseError(f"{path}: line {lines.lineno}: expected 'ITEM: ATOMS ...'")
    cols = head.split()[2:]
    missing = [c for c in required if c not in cols]
    if missing:
        raise ParseError(f"{path}: line {lines.lineno}: dump lacks columns {missing}")
    return step, n, cols


def _atom_array(block: list[bytes], cols: list[str], where: str) -> np.ndarray:
    """The atom lines as an (n, columns) array: pandas' fast reader, else the strict one."""
    arr = _fast_block(block, cols) if block else np.zeros((0, len(cols)))
    try:
        if arr is None:   # the strict path finds and names the fault
            arr = np.array([b.split() for b in block], dtype=float)
    except ValueError:
        raise ParseError(f"{where} has malformed atom lines") from None
    if arr.ndim != 2 or arr.shape[1] != len(cols):
        raise ParseError(f"{where}: atom lines must have {len(cols)} fields")
    return arr


def _fast_block(block: list, cols: list):
    """Atom lines of one snapshot through pandas' C reader; None if anything is off."""
    try:
        df = pd.read_csv(io.BytesIO(b"".join(block)), sep=r"\s+", header=None, names=cols,
                         dtype=float)
    except (ValueError, pd.errors.ParserError):
        return None
    if len(df) != len(block) or not isinstance(df.index, pd.RangeIndex):
        return None
    arr = df.to_numpy()
    return arr if np.isfinite(arr).all() else None


def read_data_file(path) -> Snapshot:
    """Atoms of a LIGGGHTS ``write_data`` file (atom_style granular)."""
    path = Path(path)
    if not path.exists():
        raise ParseError(f"{path}: no such data file (did the packing finish?)")
    lines = text_lines(read_text(path))
    try:
        i = next(k for k, l in enumerate(lines) if l.strip().startswith("Atoms"))
        n = int(next(l.split()[0] for l in lines if l.strip().endswith("atoms")))
    except (StopIteration, ValueError, IndexError):
        raise ParseError(f"{path}: not a LIGGGHTS data file (no atom count or Atoms section)") from None
    body = [l.split() for l in lines[i + 1:] if l.strip()][:n]
    if len(body) != n:
        raise ParseError(f"{path}: Atoms section has {len(body)} lines, expected {n}")
    if len({len(b) for b in body}) != 1 or len(body[0]) < 7:
        # a cut or damaged line has fewer fields than its neighbours
        raise ParseError(f"{path}: Atoms lines have unequal numbers of fields "
                         f"({sorted({len(b) for b in body})}); the file is damaged")
    try:
        # granular: id type diameter density x y z [ix iy iz]
        arr = np.array([b[:7] for b in body], dtype=float)
    except ValueError:
        raise ParseError(f"{path}: malformed Atoms line") from None
    order = np.argsort(arr[:, 0])
    arr = arr[order]
    return Snapshot(0, arr[:, 0].astype(np.int64), arr[:, 1].astype(np.int64), arr[:, 2] / 2,
                    arr[:, 4:7], {"density": arr[:, 3]})
