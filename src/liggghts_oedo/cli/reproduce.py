"""liggghts-oedo reproduce paper: the reference study, planned, estimated and run."""
from __future__ import annotations

import sys
from contextlib import nullcontext
from dataclasses import replace

from liggghts_oedo.cli import options
from liggghts_oedo.cli.common import profile_from, store_from
from liggghts_oedo.engine.simulation import accepting_invalid_runs
from liggghts_oedo.studies.psd_proppant.plan import (
    FULL,
    QUICK,
    add_calibration_estimate,
    load_paper_cases,
    plan,
    planned_cost,
)
from liggghts_oedo.studies.psd_proppant.reproduce import reproduce_paper


def cmd_reproduce(args):
    settings = QUICK if args.quick else FULL
    if args.no_calibration:
        settings = replace(settings, calibration=False)
    if args.no_renders:
        settings = replace(settings, renders=False)
    store, profile = store_from(args), profile_from(args)
    if args.estimate:
        cases = load_paper_cases(args.decks)
        specs = plan(settings, cases)
        cost = add_calibration_estimate(planned_cost(specs, store, profile), settings, cases,
                                        store, profile)
        print(cost.describe())
        for _, r in cost.rows.iterrows():
            print(f"  {r['key']:<32} {int(r['particles']):>7} particles  pack {r['pack_s']:6.0f} s"
                  f"  test {r['test_s']:6.0f} s{'  (in the run store)' if r['cached'] else ''}")
        return
    if args.quick:
        # a pipeline check at a fast plate: its runs may fail the energy gate, and are used
        print("liggghts-oedo: warning: --quick accepts runs that fail the energy gate "
              "(tiny cells, fast plate); its numbers are not physics", file=sys.stderr)
    with accepting_invalid_runs() if args.quick else nullcontext():
        reproduce_paper(settings, args.decks, args.output, store, profile, args.jobs, args.lab,
                        budget_hours=None if args.yes else args.budget_hours,
                        progress=False if args.no_progress else None, force=args.force,
                        previous=args.previous)


def add_commands(sub, common):
    """Register ``liggghts-oedo reproduce``; called from cli.main.build_parser."""
    p = sub.add_parser("reproduce", help="reproduce the reference study: results/paper/ from "
                                         "decks/paper_*")
    p.add_argument("study", choices=["paper"], help="what to reproduce")
    p.add_argument("--quick", action="store_true",
                   help="tiny cells and short protocols: the whole pipeline in minutes "
                        "(writes results/paper-quick/)")
    p.add_argument("-o", "--output", help="result folder (default results/paper or results/paper-quick)")
    options.add_force(p)
    p.add_argument("--decks", default="decks", help="folder holding paper_*/case.toml")
    p.add_argument("--jobs", type=options.positive_int, default=1,
                   help="LIGGGHTS runs at a time, >= 1 (default 1)")
    p.add_argument("--lab", help="lab folder to calibrate E against (default: a lab-format curve "
                                 "made by liggghts_oedo.lab.synth from the E = 32 GPa case)")
    p.add_argument("--previous", metavar="DIR",
                   help="an earlier result folder (runs.csv, table3.csv, curves/): the README "
                        "then says what changed, run by run, and whether each earlier run "
                        "passes the energy gate")
    p.add_argument("--estimate", action="store_true", help="print the plan and its cost, run nothing")
    p.add_argument("--no-calibration", action="store_true",
                   help="skip the calibration of E against the lab curve")
    p.add_argument("--no-renders", action="store_true", help="skip the particle renders")
    p.add_argument("--yes", action="store_true", help="run even above --budget-hours")
    p.add_argument("--budget-hours", type=options.positive_float, default=4.0,
                   help="ask for --yes above this many estimated core-hours (default 4)")
    common(p)
    p.set_defaults(func=cmd_reproduce)
