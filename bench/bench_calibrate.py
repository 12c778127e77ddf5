#!/usr/bin/env python
"""Calibration benchmark: `calibrate` against a naive 10-point grid, one run, one specimen.

    .venv/bin/python bench/bench_calibrate.py [--case tests/data/small_case.toml]
        [--truth 32GPa] [--start 25GPa] [--grid 20GPa:44GPa:10] [--noise 0.4%] [--jobs 1]

1. A lab set is made with `synth` from the case at the truth modulus (noise as given).
2. `calibrate` starts from the case at the start modulus in a fresh run store: it packs once
   and searches the modulus (compressions and LIGGGHTS wall time counted, packing included).
3. The naive grid runs each modulus of the grid in its own fresh run store, so every point
   packs again, as a script without a run store would (10 packings + 10 compressions).

Printed: compressions and LIGGGHTS wall time of both, the grid's optimum against the
calibrated value and error, and the headline ratio (grid LIGGGHTS time / calibrate's).
The machine is shared and noisy; the ratio of the LIGGGHTS wall times is the result.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from liggghts_oedo.case.schema import Case  # noqa: E402
from liggghts_oedo.cli.options import noise as noise_option  # noqa: E402
from liggghts_oedo.engine.executors import make_executor  # noqa: E402
from liggghts_oedo.engine.runner import RunStore  # noqa: E402
from liggghts_oedo.engine.simulation import run_case  # noqa: E402
from liggghts_oedo.inference.calibrate import calibrate, parse_grid  # noqa: E402
from liggghts_oedo.lab.compare import compare  # noqa: E402
from liggghts_oedo.lab.format import read_lab  # noqa: E402
from liggghts_oedo.lab.synth import synth  # noqa: E402

KEY = "particle.youngs_modulus"


def liggghts_wall(run_dirs) -> float:
    total = 0.0
    for d in run_dirs:
        f = Path(d) / "done.json"
        if f.exists():
            total += float(json.loads(f.read_text()).get("wall_time_s") or 0.0)
    return total


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default=str(ROOT / "tests/data/small_case.toml"))
    ap.add_argument("--truth", default="32GPa")
    ap.add_argument("--start", default="25GPa")
    ap.add_argument("--grid", default="20GPa:44GPa:10")
    ap.add_argument("--noise", type=noise_option, default="0.4%")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--work", help="work directory (default: a fresh temporary one)")
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_calibrate_"))
    base = Case.load(args.case)
    noise = args.noise
    truth_case = base.with_values({KEY: args.truth})
    start_case = base.with_values({KEY: args.start})
    _, grid = parse_grid(base, f"youngs_modulus={args.grid}")
    print(f"specimen {base.name} ({base.source}); truth {truth_case[KEY] / 1e9:g} GPa, "
          f"start {start_case[KEY] / 1e9:g} GPa, noise {noise:.2%}; work in {work}")

    lab_dir = synth(truth_case, work / "lab", noise=noise, seed=args.seed,
                    store=RunStore(work / "runs_truth"), progress=False)
    lab = read_lab(lab_dir)

    t0 = time.time()
    store = RunStore(work / "runs_calibrate")
    with make_executor(args.jobs) as ex:
        cal = calibrate(start_case, lab, ["youngs_modulus"], store=store, executor=ex,
                        log=lambda *a: print(*a, flush=True))
    cal_wall = time.time() - t0
    cal_dirs = [p for p in store.root.iterdir() if p.name.startswith(("pack-", "test-"))]
    cal_lig = liggghts_wall(cal_dirs)
    cal_comp = sum(1 for p in cal_dirs if p.name.startswith("test-"))
    cal_pack = sum(1 for p in cal_dirs if p.name.startswith("pack-"))

    t0 = time.time()
    rows = []
    for i, E in enumerate(grid):
        st = RunStore(work / f"runs_grid_{i}")
        c = base.with_values({KEY: E})
        res = run_case(c, st, progress=False)
        err = compare(res, lab).error
        dirs = [p for p in st.root.iterdir() if p.name.startswith(("pack-", "test-"))]
        rows.append((E, err, liggghts_wall(dirs)))
        print(f"  grid {E / 1e9:7.4g} GPa: error {err:.2%}", flush=True)
    grid_wall = time.time() - t0
    grid_lig = sum(r[2] for r in rows)
    E_best, err_best, _ = min(rows, key=lambda r: r[1])

    E_cal = cal.parameters[KEY]
    within = cal.error_after <= 1.01 * err_best
    print()
    print(f"{'':34s}{'calibrate':>14s}{'naive grid':>14s}")
    print(f"{'compressions':34s}{cal_comp:>14d}{len(grid):>14d}")
    print(f"{'packings':34s}{cal_pack:>14d}{len(grid):>14d}")
    print(f"{'LIGGGHTS wall time (s)':34s}{cal_lig:>14.1f}{grid_lig:>14.1f}")
    print(f"{'total wall time (s)':34s}{cal_wall:>14.1f}{grid_wall:>14.1f}")
    print(f"{'Young modulus found (GPa)':34s}{E_cal / 1e9:>14.4g}{E_best / 1e9:>14.4g}"
          f"   (truth {truth_case[KEY] / 1e9:g})")
    print(f"{'error at it':34s}{cal.error_after:>14.2%}{err_best:>14.2%}")
    m = cal.modulus
    if m is not None:
        print(f"{'calibrate: final estimate (GPa)':34s}{m.surrogate_value / 1e9:>14.4g}")
        print(f"{'calibrate: per-run estimates (GPa)':34s}  " +
              ", ".join(f"{x / 1e9:.4g}" for x in m.estimates))
    print(f"calibrate error within 1 % of the grid minimum: {'yes' if within else 'no'} "
          f"({cal.error_after:.4%} vs {err_best:.4%})")
    print(f"HEADLINE: naive grid / calibrate LIGGGHTS wall time = {grid_lig / cal_lig:.2f}x "
          f"({len(grid)} compressions + {len(grid)} packings vs {cal_comp} + {cal_pack})")
    cmd = " ".join(shlex.quote(a) for a in [".venv/bin/python", "bench/bench_calibrate.py",
                                              *(argv if argv is not None else sys.argv[1:])])
    print(f"rerun: {cmd}")


if __name__ == "__main__":
    main()
