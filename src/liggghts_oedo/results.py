"""Write a result folder (results/<case>/) atomically, with the command that made it."""
from __future__ import annotations

import json
import os
import shlex
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from . import plots
from .analysis.compression import analyse_compression
from .decks import geometry

CURVE_COLUMNS = ["axial_strain", "axial_stress_MPa", "bottom_stress_MPa", "porosity",
                 "void_ratio", "permeability_m2", "stage", "branch"]


def command_line() -> str:
    argv = list(sys.argv)
    if argv and argv[0].endswith(("liggghts-oedo", "__main__.py", "cli.py")):
        argv[0] = "liggghts-oedo"
    return " ".join(shlex.quote(a) for a in argv)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def write_json(path, obj):
    Path(path).write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")


class ResultFolder:
    """Build the folder beside its target, then swap it in: never half written."""

    def __init__(self, target, command: str | None = None):
        self.target = Path(target)
        self.command = command or command_line()

    def __enter__(self) -> Path:
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", dir=self.target.parent))
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return False
        (self.tmp / "COMMAND.txt").write_text(
            f"# made by liggghts-oedo on {time.strftime('%Y-%m-%d %H:%M:%S')}; regenerate with:\n"
            f"{self.command}\n")
        old = None
        if self.target.exists():
            old = self.target.with_name(f".{self.target.name}.old-{os.getpid()}")
            os.rename(self.target, old)
        os.rename(self.tmp, self.target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return False


def compression_of(result, modulus_range=None):
    """The compression quantities of a simulation Result, over ``modulus_range`` (Pa),
    by default its case's."""
    return analyse_compression(result.curve, modulus_range=modulus_range or
                               result.case["analysis.modulus_stress_range"])


def write_result(result, out_dir, command: str | None = None) -> Path:
    """results/<case>/: curve.csv, summary.json, snapshots.csv, the PNG plots."""
    with ResultFolder(out_dir, command) as d:
        c = result.curve
        cols = CURVE_COLUMNS + [k for k in c.columns if k not in CURVE_COLUMNS]
        c[cols].to_csv(d / "curve.csv", index=False, float_format="%.8g")
        if len(result.snapshots):
            result.snapshots.to_csv(d / "snapshots.csv", index=False, float_format="%.8g")
        s = dict(result.summary)
        if result.run_dir is not None:
            s["run_dir"] = str(result.run_dir)
        write_json(d / "summary.json", s)
        (d / "case.toml").write_text(result.case.to_toml())
        name = result.case.name
        invalid = None if result.valid else "; ".join(result.summary["validity"]["reasons"])
        plots.stress_strain({name: c}, d / "stress_strain.png", title=name, invalid=invalid)
        plots.porosity_permeability(c, d / "porosity_permeability.png", title=name,
                                    invalid=invalid)
        plots.e_log_stress({name: (c, compression_of(result))}, d / "e_log_stress.png",
                           title=name, invalid=invalid)
        if "energy" in result.summary:
            plots.energy(c, result.summary["energy"], geometry(result.case).area,
                         d / "energy.png", title=f"{name}: energy balance")
    return Path(out_dir)
