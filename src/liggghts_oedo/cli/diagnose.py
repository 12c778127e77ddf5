"""liggghts-oedo diagnose: which physical effect the calibrated model lacks, for one lab or
several specimens of one material."""
from __future__ import annotations

import sys

import pandas as pd

from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli import options
from liggghts_oedo.cli.common import profile_from, store_from
from liggghts_oedo.engine.executors import make_executor
from liggghts_oedo.engine.results import ResultFolder, output_file, write_json
from liggghts_oedo.inference.across import diagnose_specimens, plot_specimens
from liggghts_oedo.inference.diagnose import diagnose, plot_diagnosis
from liggghts_oedo.lab.format import read_lab


def add_commands(sub, common):
    p = sub.add_parser("diagnose", help="which physical effect the calibrated model lacks")
    p.add_argument("--lab", required=True, action="append",
                   help="lab folder (curve.csv + meta.json); give it again for more specimens "
                        "of one material, diagnosed together (across.py)")
    p.add_argument("--case", help="case file (default: built from the lab folder; with several "
                                  "labs the material's template, each lab giving its specimen)")
    p.add_argument("--effects", help="comma-separated candidates (default: the whole catalogue)")
    p.add_argument("--seeds", type=options.non_negative_int, default=2,
                   help="other packings for the packing scatter, >= 0 (default 2)")
    p.add_argument("--no-packing-friction", action="store_true",
                   help="do not fit the packing friction to the lab's initial porosity")
    p.add_argument("--jobs", type=options.positive_int, default=2,
                   help="compressions at once, >= 1 (default 2)")
    p.add_argument("--scheduler", help="Dask scheduler address (distributed runs)")
    p.add_argument("--json", help="write the diagnosis as JSON to this file")
    p.add_argument("-o", "--output", help="folder for diagnosis.json, ranking.csv, diagnosis.png")
    options.add_force(p)
    common(p)
    p.set_defaults(func=cmd_diagnose)


def cmd_diagnose(args):
    labs = [read_lab(p) for p in args.lab]
    for lab in labs:
        for w in lab.warnings:
            print(f"liggghts-oedo: warning: {w}", file=sys.stderr)
    case = Case.load(args.case) if args.case else None
    folder = ResultFolder(args.output, force=args.force) if args.output else None
    json_out = output_file(args.json, args.force, "--json")
    effects = [e.strip() for e in args.effects.split(",")] if args.effects else None
    executor = make_executor(args.jobs, args.scheduler)
    kw = dict(store=store_from(args), profile=profile_from(args), executor=executor,
              seeds=args.seeds, packing_friction=not args.no_packing_friction)
    try:
        if len(labs) > 1:
            diag = diagnose_specimens(labs, case, effects, **kw)
        else:
            diag = diagnose(labs[0], case, effects, **kw)
    finally:
        executor.close()
    print(diag.describe())
    doc = diag.to_json()
    if json_out:
        json_out.write_json(doc)
    if folder is not None:
        with folder as d:
            write_json(d / "diagnosis.json", doc)
            pd.DataFrame([c.to_json() for c in diag.ranking]).to_csv(d / "ranking.csv",
                                                                      index=False)
            if len(labs) > 1:
                plot_specimens(diag, d)
            else:
                plot_diagnosis(diag, d / "diagnosis.png")
            (d / "diagnosis.txt").write_text(diag.describe() + "\n")
