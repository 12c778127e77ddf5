#!/usr/bin/env python
"""How far a run scaled to another modulus at fixed fabric lies from the run made there.

    .venv/bin/python bench/bench_scaling.py [--case tests/data/small_case.toml]
        [--packings 3] [--factors 0.5,0.8,1,1.1,1.25,2] [--work DIR] [--store DIR]

calibrate and diagnose judge a run at other moduli than its own by fixed-fabric scaling,
and trust it within PROFILE_LOCAL of the run's modulus only. This measures that trust. For
every pair of finished plain runs (no effect) of one packing that differ only in Young's
modulus, E1 and E2 = f E1, the E2 run poses as the lab and the E1 run is brought to E2:

- the package's law (calibrate.scaled_curve): every strain x f^(-2/3) at a given stress
  (a Hertz pack whose strain is all contact deformation), and with the toe mapped onto the
  lab's, only the strain beyond the toe (the diagnosis's toe view);
- exact similarity: every force x f at the same plate position, the curve made anew from
  that table (its seating point found again): what a quasi-static Hertz pack with
  dimensionless friction does if gravity and inertia play no part.

Printed, by bins of ln f: the median misfit (compare's error, and the toe view's) of each.
At f near 1 both give the realisation scatter (a rerun at another modulus rearranges
otherwise); where a law's misfit grows with |ln f| beyond it, the law fails there. Without
``--store`` the runs are made: ``--packings`` packings of the case (other seeds), each
compressed at the case's modulus x each of ``--factors``; with it, every such pair already
in that run store is read, nothing run. ``--similar-rate`` runs each modulus at the strain
rate x sqrt(f): time then scales with the modulus too (the timestep does, as the Rayleigh
time), the whole motion is similar, inertia included, and exact similarity should hold up
to the pack's own weight and the realisation scatter; where it holds there and not at one
rate, the difference is inertia.
"""
from __future__ import annotations

import argparse
import itertools
import json
import shlex
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from liggghts_oedo.analysis.parse import TEST_COLUMNS, parse_table, read_data_file  # noqa: E402
from liggghts_oedo.case.schema import DEFAULT_STRAIN_RATE, Case  # noqa: E402
from liggghts_oedo.engine.executors import CompressJob, make_executor  # noqa: E402
from liggghts_oedo.engine.runner import Profile, RunStore  # noqa: E402
from liggghts_oedo.engine.simulation import curve_of_table  # noqa: E402
from liggghts_oedo.inference.calibrate import modulus_exponent, scaled_curve  # noqa: E402
from liggghts_oedo.inference.diagnose import PROFILE_LOCAL, curve_as_lab  # noqa: E402
from liggghts_oedo.lab.compare import compare  # noqa: E402
from liggghts_oedo.lab.format import LabTest  # noqa: E402

E_KEY = "particle.youngs_modulus"
CASE_KEYS = (E_KEY, "packing.friction", "packing.seed", "packing.insertion_volume_fraction")
BINS = (0.0, 0.05, 0.15, 0.3, 0.6, 2.0)     # |ln f|


def curve_at(case: Case, run_dir: Path, factor: float = 1.0):
    """The run's curve with every force x factor (exact similarity), its seating point
    found again in the scaled table."""
    table = parse_table(run_dir / "test_table.txt", TEST_COLUMNS)
    for col in [c for c in table.columns if c.endswith("_force_N")]:
        table[col] = table[col] * factor
    return curve_of_table(case, table, read_data_file(run_dir / "packed.data"))[0]


def stored_ladders(store: Path, template: Case) -> list[list[tuple[Case, Path]]]:
    """Each packing's finished plain runs that differ only in the modulus, by modulus."""
    groups = {}
    for d in sorted(store.glob("test-*")):
        if not (d / "done.json").exists() or not (d / "definition.json").exists():
            continue
        defn = json.loads((d / "definition.json").read_text())
        c = defn["case"]
        if c.get("effects") or c.get("contact.model") != template["contact.model"]:
            continue
        key = json.dumps({k: v for k, v in c.items() if k != E_KEY}, sort_keys=True,
                         default=str) + defn.get("packing", "")
        case = template.with_values({k: c[k] for k in CASE_KEYS if k in c})
        groups.setdefault(key, []).append((case, d))
    return [sorted(g, key=lambda x: x[0][E_KEY]) for g in groups.values() if len(g) >= 2]


def made_ladders(case: Case, packings: int, factors, work: Path, jobs: int,
                 similar_rate: bool = False):
    """Run ``packings`` packings (other seeds) each at the case's modulus x each factor;
    with ``similar_rate`` at the strain rate x sqrt(factor) as well (time scaled with the
    modulus: the whole motion similar, inertia included)."""
    store = RunStore(work / "store")
    speed_key = "test.plate_speed" if case["test.plate_speed"] is not None else "test.strain_rate"
    speed = case[speed_key] if case[speed_key] is not None else DEFAULT_STRAIN_RATE
    cases = [case.with_values({"packing.seed": case["packing.seed"] + 1000 * k,
                               E_KEY: case[E_KEY] * f,
                               **({speed_key: speed * f ** 0.5} if similar_rate else {})})
             for k in range(packings) for f in factors]
    ex = make_executor(jobs)
    try:
        dirs = [Path(r.run_dir) for r in ex.run([CompressJob(c, str(store.root), Profile())
                                                 for c in cases])]
    finally:
        ex.close()
    n = len(factors)
    return [list(zip(cases[i * n:(i + 1) * n], dirs[i * n:(i + 1) * n]))
            for i in range(packings)]


def misfits(ladder, like: LabTest, exponent: float) -> list[tuple]:
    """(f, exact, law, exact toe view, law toe view) for each ordered pair of the ladder."""
    out = []
    for (ca, da), (cb, db) in itertools.permutations(ladder, 2):
        f = cb[E_KEY] / ca[E_KEY]
        lab = curve_as_lab(curve_at(cb, db), like, "the run at E2")
        exact, law = curve_at(ca, da, f), scaled_curve(curve_at(ca, da), f, exponent)
        out.append((f, compare(exact, lab).error, compare(law, lab).error,
                    compare(exact, lab, toe_corrected=True).toe_corrected_error,
                    compare(law, lab, toe_corrected=True).toe_corrected_error))
    return out


def report(rows: list) -> None:
    o = np.array(rows, dtype=float)
    lf = np.abs(np.log(o[:, 0]))
    print(f"{len(o)} ordered pairs; PROFILE_LOCAL = {PROFILE_LOCAL} (|ln f| "
          f"{np.log(PROFILE_LOCAL):.3f})")
    print("| abs ln f | pairs | exact similarity | strain x f^(-2/3) | exact, toe mapped | "
          "f^(-2/3), toe mapped (the toe view) |")
    print("|---|---|---|---|---|---|")
    for lo, hi in zip(BINS, BINS[1:]):
        m = (lf >= lo) & (lf < hi)
        if m.any():
            med = np.median(o[m, 1:], axis=0)
            print(f"| {lo:g}-{hi:g} | {int(m.sum())} | " + " | ".join(f"{x:.2%}" for x in med)
                  + " |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "tests/data/small_case.toml"))
    ap.add_argument("--packings", type=int, default=3)
    ap.add_argument("--factors", default="0.5,0.8,1,1.1,1.25,2")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", help="work directory for the runs made (default: a fresh one)")
    ap.add_argument("--store", help="read the pairs of this run store instead; run nothing")
    ap.add_argument("--similar-rate", action="store_true",
                    help="run each modulus at the strain rate x sqrt(factor) (module doc)")
    args = ap.parse_args(argv)
    print(f"$ {' '.join(shlex.quote(a) for a in sys.argv)}")
    case = Case.load(args.case)
    if args.store:
        ladders = stored_ladders(Path(args.store), case)
    else:
        try:
            factors = [float(x) for x in args.factors.split(",")]
        except ValueError:
            ap.error(f"--factors: {args.factors!r} is not a comma-separated list of numbers")
        work = Path(args.work or tempfile.mkdtemp(prefix="bench_scaling_"))
        ladders = made_ladders(case, args.packings, factors, work, args.jobs,
                               args.similar_rate)
    print(f"{len(ladders)} packings with plain runs at two moduli or more")
    # the protocol a run posing as the lab is read with: the case's stages
    like = LabTest(name="model", curve=pd.DataFrame(), stages=list(case.stages))
    rows = []
    for ladder in ladders:
        rows += misfits(ladder, like, modulus_exponent(case, E_KEY))
    if not rows:
        print("no pair of runs to compare")
        return 1
    report(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
