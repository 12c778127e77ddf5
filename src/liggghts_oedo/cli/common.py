"""What the commands share: the exit-status epilog, the options of every command that runs
LIGGGHTS, and the run store and profile those options choose.

Commands call ``store_from(args)`` and ``profile_from(args)``; ``add_common`` is handed to
each command module's ``add_commands`` so every such command spells the options the same;
``add_lab_options`` and ``lab_from`` do the same for the commands that read a lab curve.
"""
from __future__ import annotations

import argparse
import sys

from liggghts_oedo.cli import options
from liggghts_oedo.engine.runner import Profile, RunStore
from liggghts_oedo.lab.format import read_lab

EPILOG = """exit status:
  0    success
  1    bad data (case file, lab folder), an output refused or not writable, a failed run
  2    usage error: unknown command or option, bad option value
  130  interrupted (finished runs are kept and reused)

outputs: a result folder holds a marker (.liggghts-oedo) listing the files written into
it; a folder, or file, holding anything else is never replaced or deleted (--force moves
it aside to <name>.old-<date>)."""


def add_common(p: argparse.ArgumentParser):
    """--liggghts, --np, --runs, --no-progress and --accept-invalid."""
    p.add_argument("--liggghts", type=options.executable, metavar="PROGRAM",
                   help="LIGGGHTS binary (default: $LIGGGHTS_OEDO_BINARY or 'liggghts')")
    p.add_argument("--np", type=options.positive_int,
                   help="MPI ranks per LIGGGHTS run, >= 1 (default 1)")
    p.add_argument("--runs", metavar="DIR",
                   help="run store directory (default: $LIGGGHTS_OEDO_RUNS or ./runs)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (nor progress lines when stderr is not a terminal)")
    add_accept_invalid(p)


def add_accept_invalid(p: argparse.ArgumentParser):
    """--accept-invalid: the command uses a run that failed the energy gate, loudly."""
    p.add_argument("--accept-invalid", action="store_true",
                   help="judge and fit with runs that fail the energy gate (loudly): by "
                        "default such a run is refused")


def profile_from(args: argparse.Namespace) -> Profile:
    """The LIGGGHTS program and rank count of --liggghts and --np (the defaults if absent)."""
    p = Profile()
    if getattr(args, "liggghts", None):
        p.binary = args.liggghts
    if getattr(args, "np", None):
        p.np = args.np
    return p


def store_from(args: argparse.Namespace) -> RunStore:
    """The run store of --runs (RunStore's default if absent)."""
    return RunStore(getattr(args, "runs", None))


def add_lab_options(p: argparse.ArgumentParser):
    """The options that say how to read a lab curve (columns, units, stages, seating)."""
    g = p.add_argument_group("lab data (a folder with curve.csv + meta.json, or a plain CSV)")
    g.add_argument("--strain-column", help="name of the strain column (default axial_strain)")
    g.add_argument("--stress-column", help="name of the stress column (default axial_stress_MPa)")
    g.add_argument("--strain-unit", help="unit of the strain column: 1 (default) or %%")
    g.add_argument("--stress-unit", help="unit of the stress column: MPa (default), kPa, Pa, GPa")
    g.add_argument("--lab-stages", help='stage protocol of a plain CSV, e.g. '
                   '"load to 5 MPa, unload to 1 MPa, load to 10 MPa" (default: from meta.json, '
                   "else the stress reversals)")
    g.add_argument("--seating-stress", type=options.seating_stress_kpa, metavar="STRESS",
                   help='seating stress of the lab test, e.g. "50 kPa" (a bare number is kPa; '
                   "default: meta.json, else the first stress of the curve)")


def lab_options_given(args: argparse.Namespace) -> list[str]:
    """The lab options of add_lab_options that ``args`` sets, as written on the command line."""
    return [f"--{k.replace('_', '-')}" for k in ("strain_column", "stress_column", "strain_unit",
                                                 "stress_unit", "lab_stages", "seating_stress")
            if getattr(args, k, None) is not None]


def print_lab_notes(lab) -> None:
    """A lab's notes on stdout, its warnings (what may be right but looks wrong) on stderr."""
    for n in lab.notes:
        print(f"note: {n}")
    for w in lab.warnings:
        print(f"liggghts-oedo: warning: {w}", file=sys.stderr)


def lab_from(args: argparse.Namespace, path=None):
    """The lab test at ``path`` (default ``--lab``), read as the lab options say."""
    stages = None
    if getattr(args, "lab_stages", None):
        stages = [s.strip() for s in args.lab_stages.split(",") if s.strip()]
    return read_lab(path or args.lab, strain_column=args.strain_column,
                    stress_column=args.stress_column, strain_unit=args.strain_unit,
                    stress_unit=args.stress_unit, stages=stages,
                    seating_stress_kPa=args.seating_stress)
