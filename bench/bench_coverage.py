#!/usr/bin/env python
"""Coverage benchmark: does calibrate's 90 % interval hold the truth on labs it never saw?

    .venv/bin/python bench/bench_coverage.py [--case tests/data/small_case.toml] [--labs 12]
        [--jobs 2] [--noise 0.4%] [--work DIR] [--only 1,3]

Each lab is made by `synth` from the case at a true modulus drawn log-uniformly in
15-45 GPa, on a packing the calibration never uses: another seed (50021 + 7919 k), and in
turn the case's own procedure, another insertion (a sparse cloud, insertion volume
fraction 0.10 instead of the case's), or another specimen (the cell 1.25 times wider).
`calibrate` starts from the case at 25 GPa with the lab's stated porosity matched first
and three packings for the interval, and one packing made another way
(interval.other_procedure). Printed: one line per lab, then the coverage with its
binomial sampling error, the median interval width (high/low), the median error after,
and compressions and minutes per calibration (a calibration refused because a run
failed the energy gate counts as outside); beside it the same figures of the
interval over the seeds alone, computed from the same runs (what the procedure adds). The run store of the work folder
is reused on a rerun.
"""
from __future__ import annotations

import argparse
import math
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from liggghts_oedo.case.schema import Case  # noqa: E402
from liggghts_oedo.cli.options import noise as noise_option  # noqa: E402
from liggghts_oedo.core.errors import InvalidRunError  # noqa: E402
from liggghts_oedo.engine.executors import make_executor  # noqa: E402
from liggghts_oedo.engine.runner import RunStore  # noqa: E402
from liggghts_oedo.inference.calibrate import calibrate, matches_porosity  # noqa: E402
from liggghts_oedo.inference.calibrate.interval import make_interval  # noqa: E402
from liggghts_oedo.lab.format import read_lab  # noqa: E402
from liggghts_oedo.lab.synth import UNSEEN_VARIANTS, synth, unseen_case  # noqa: E402

KEY = "particle.youngs_modulus"
def lab_case(base: Case, k: int, rng) -> tuple[Case, str, float]:
    """The truth of lab ``k``: a modulus drawn log-uniformly, on an unseen packing."""
    E = float(math.exp(rng.uniform(math.log(15e9), math.log(45e9))))
    case, variant = unseen_case(base, k)
    return case.with_values({KEY: E}), variant, E


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default=str(ROOT / "tests/data/small_case.toml"))
    ap.add_argument("--labs", type=int, default=12)
    ap.add_argument("--noise", type=noise_option, default="0.4%")
    ap.add_argument("--start", default="25GPa")
    ap.add_argument("--packings", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--work", help="work directory (default: a fresh temporary one)")
    ap.add_argument("--only", help="comma-separated lab indices to run (the others' truths "
                    "are still drawn, so lab k is the same lab with or without it)")
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_coverage_"))
    base = Case.load(args.case)
    noise = args.noise
    rng = np.random.default_rng(args.seed)
    store = RunStore(work / "runs")
    print(f"specimen {base.name} ({base.source}); {args.labs} labs, noise {noise:.2%}, "
          f"{args.packings} packings per interval; work in {work}", flush=True)
    only = {int(k) for k in args.only.split(",")} if args.only else None
    rows = []
    for k in range(args.labs):
        truth, variant, E = lab_case(base, k, rng)
        if only is not None and k not in only:
            continue
        lab_dir = work / f"lab_{k:02d}"
        if not (lab_dir / "curve.csv").exists():
            synth(truth, lab_dir, noise=noise, seed=k + 1, store=store, progress=False)
        lab = read_lab(lab_dir)
        t0 = time.time()
        try:
            with make_executor(args.jobs) as ex:
                cal = calibrate(base.with_values({KEY: args.start}), lab, ["youngs_modulus"],
                                store=store, executor=ex, packings=args.packings,
                                packing_friction=matches_porosity(lab, None),
                                log=lambda *a: None)
        except InvalidRunError as err:
            # calibrate refuses to fit with a run that fails the energy gate: the lab
            # gets no interval, and counts as one the interval did not hold
            rows.append(dict(E=E, inside=False, seeds_inside=False, refused=str(err),
                             variant=variant, lo=float("nan"), hi=float("nan"),
                             seeds_lo=float("nan"), seeds_hi=float("nan"),
                             minutes=(time.time() - t0) / 60))
            print(f"lab {k:2d} ({variant:15s}) truth {E / 1e9:6.2f} GPa  REFUSED: "
                  f"{str(err).splitlines()[0]}", flush=True)
            continue
        minutes = (time.time() - t0) / 60
        iv = cal.intervals.get(KEY)
        lo, hi = (iv.low, iv.high) if iv else (float("nan"), float("nan"))
        bound = cal.at_bound.get(KEY)
        inside = bool(iv) and lo <= E <= hi
        seeds = [p for p in iv.packings if p.procedure == "the case's"] if iv else []
        sv = make_interval(KEY, seeds) if len(seeds) >= 2 else None
        rows.append(dict(E=E, value=cal.parameters.get(KEY, float("nan")), lo=lo, hi=hi,
                         inside=inside, bound=bound, error=cal.error_after, runs=cal.runs,
                         minutes=minutes, variant=variant,
                         seeds_lo=sv.low if sv else float("nan"),
                         seeds_hi=sv.high if sv else float("nan"),
                         seeds_inside=bool(sv) and sv.low <= E <= sv.high))
        print(f"lab {k:2d} ({variant:15s}) truth {E / 1e9:6.2f} GPa  calibrated "
              f"{rows[-1]['value'] / 1e9:6.2f}  90 % interval "
              + (f"{lo / 1e9:6.2f}-{hi / 1e9:6.2f}" if iv else f"none ({bound or 'one packing'})")
              + f"  {'inside' if inside else 'OUTSIDE'}"
              + (f" (seeds alone {sv.low / 1e9:.2f}-{sv.high / 1e9:.2f}: "
                 f"{'inside' if rows[-1]['seeds_inside'] else 'OUTSIDE'})" if sv else "")
              + f"  error {cal.error_after:.2%}  "
              f"{cal.runs} compressions  {minutes:.1f} min", flush=True)
    n = len(rows)
    hits = sum(r["inside"] for r in rows)
    p = hits / n
    widths = [r["hi"] / r["lo"] for r in rows if math.isfinite(r["lo"])]
    print()
    print(f"coverage {hits}/{n} = {p:.0%} (stated 90 %; binomial sampling error at n = {n}: "
          f"+-{math.sqrt(0.9 * 0.1 / n):.0%})")
    for v in UNSEEN_VARIANTS:
        sub = [r for r in rows if r["variant"] == v]
        if sub:
            print(f"  {v:15s} {sum(r['inside'] for r in sub)}/{len(sub)}")
    s_hits = sum(r["seeds_inside"] for r in rows)
    s_widths = [r["seeds_hi"] / r["seeds_lo"] for r in rows if math.isfinite(r["seeds_lo"])]
    if s_widths:
        print(f"the seeds alone (the same runs, without the other procedure): coverage "
              f"{s_hits}/{n} = {s_hits / n:.0%}, median width {np.median(s_widths):.2f}")
    done = [r for r in rows if "refused" not in r]
    if len(done) < n:
        print(f"refused (a run failed the energy gate): {n - len(done)} of {n}, counted outside")
    print(f"median interval width (high/low) {np.median(widths):.2f}; median error after "
          f"{np.median([r['error'] for r in done]):.2%}; per calibration "
          f"{np.median([r['runs'] for r in done]):.0f} compressions, "
          f"{np.median([r['minutes'] for r in done]):.1f} min (median)")
    cmd = " ".join(shlex.quote(a) for a in [".venv/bin/python", "bench/bench_coverage.py",
                                              *(argv if argv is not None else sys.argv[1:])])
    print(f"rerun: {cmd}")


if __name__ == "__main__":
    main()
