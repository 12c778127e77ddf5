"""What the commands share: the exit-status epilog, the options of every command that runs
LIGGGHTS, and the run store and profile those options choose.

Commands call ``store_from(args)`` and ``profile_from(args)``; ``add_common`` is handed to
each command module's ``add_commands`` so every such command spells the options the same.
"""
from __future__ import annotations

import argparse

from liggghts_oedo.cli import options
from liggghts_oedo.engine.runner import Profile, RunStore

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
