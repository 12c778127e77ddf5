#!/usr/bin/env python
"""`calibrate` side by side with GrainLearning's iterative Bayesian filter, on the same labs.

    python3 -m venv .glvenv && .glvenv/bin/pip install grainlearning "pandas<3" \
        matplotlib jinja2 pint meshio tqdm
    .glvenv/bin/python bench/bench_grainlearning.py [--labs 2] [--only K] [--samples 12]
        [--iterations 4] [--jobs 2] [--work DIR]

GrainLearning (PyPI `grainlearning`) pins numpy<2, so it runs in its own venv, with this
package imported from src/ beside it (it needs only numpy>=1.24 and pandas>=2).

Each lab is made by `synth` from the small case at a true Young's modulus (log-uniform
15-45 GPa) and particle friction (uniform 0.2-0.8) on a packing neither arm uses
(lab.synth.unseen_case: another seed, another insertion, a wider cell), 0.4 % noise. Both
arms start from nothing but the lab and the case, each in its own run store, so neither
reuses the other's runs:

- ours: `calibrate(youngs_modulus, friction)` from 25 GPa and 0.5 with the lab's initial
  porosity matched by the packing friction and three packings for the interval;
- GrainLearning: `BayesianCalibration` over the same two parameters in [10, 60] GPa x
  [0.1, 1.0], a Halton first ensemble of --samples, then resampled from a Gaussian mixture
  of the posterior, at most --iterations, stopping by its own sigma tolerance. It gets the
  packing friction our porosity match found (so the calibrators are compared, not the
  packings). Observations: the lab's axial stress at each of its rows, with one noise
  level for all (scaled by the largest stress); a sample's data: the model's stress at the
  lab's strain on the same branch. Its estimate is the most probable
  sample (its run gives the error); its 90 % interval the 5-95 % weighted quantiles of the
  last ensemble's posterior.

Printed per lab and arm: DEM runs (compressions and packings), the error reached (the
package's `compare` error, the same measure for both), each parameter's estimate and
whether the truth lies inside the arm's interval (ours: the modulus's packing interval;
friction: the range within the noise floor from the identifiability analysis).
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

from grainlearning import BayesianCalibration  # noqa: E402

from liggghts_oedo.case.schema import Case  # noqa: E402
from liggghts_oedo.cli.options import noise as noise_option  # noqa: E402
from liggghts_oedo.core.columns import STRAIN, STRESS, branch_ranges  # noqa: E402
from liggghts_oedo.engine.executors import make_executor  # noqa: E402
from liggghts_oedo.engine.runner import RunStore  # noqa: E402
from liggghts_oedo.inference.calibrate import (  # noqa: E402
    LabObjective,
    calibrate,
    matches_porosity,
)
from liggghts_oedo.lab.format import read_lab  # noqa: E402
from liggghts_oedo.lab.synth import synth, unseen_case  # noqa: E402

E_KEY, MU_KEY = "particle.youngs_modulus", "particle.friction"
GL_BOUNDS = {E_KEY: (10e9, 60e9), MU_KEY: (0.1, 1.0)}


def lab_truth(base: Case, k: int, rng) -> tuple[Case, str, dict]:
    """The truth of lab k: modulus and friction drawn, on an unseen packing."""
    truth = {E_KEY: float(math.exp(rng.uniform(math.log(15e9), math.log(45e9)))),
             MU_KEY: float(rng.uniform(0.2, 0.8))}
    case, variant = unseen_case(base, k)
    return case.with_values(truth), variant, truth


def model_at_lab(curve, lab) -> np.ndarray:
    """The model's axial stress at each lab row's strain, branch k on branch k (clamped at
    a branch's ends: GrainLearning takes no missing values)."""
    m_br = branch_ranges(curve["stage"].to_numpy(), curve["branch"].to_numpy())
    e_m, s_m = curve[STRAIN].to_numpy(float), curve[STRESS].to_numpy(float)
    e_l = lab.curve[STRAIN].to_numpy(float)
    out = np.full(len(e_l), np.nan)
    for (la, lb, _), (ma, mb, _) in zip(lab.branches(), m_br):
        order = np.argsort(e_m[ma:mb], kind="stable")
        out[la:lb] = np.interp(e_l[la:lb], e_m[ma:mb][order], s_m[ma:mb][order])
    return out


def weighted_quantile(x, w, q) -> float:
    order = np.argsort(x)
    cw = np.cumsum(np.asarray(w, float)[order])
    return float(np.interp(q * cw[-1], cw, np.asarray(x, float)[order]))


def run_ours(base: Case, lab, store, jobs: int) -> dict:
    t0 = time.time()
    with make_executor(jobs) as ex:
        cal = calibrate(base.with_values({E_KEY: 25e9, MU_KEY: 0.5}), lab,
                        ["youngs_modulus", "friction"], store=store, executor=ex, packings=3,
                        packing_friction=matches_porosity(lab, None), log=lambda *a: None)
    iv = cal.intervals.get(E_KEY)
    ranges = cal.identifiability.ranges if cal.identifiability else {}
    intervals = {E_KEY: (iv.low, iv.high) if iv else None, MU_KEY: ranges.get(MU_KEY)}
    if intervals[E_KEY] is None and E_KEY in ranges:
        intervals[E_KEY] = ranges[E_KEY]
    return {"estimate": {k: cal.parameters.get(k) for k in (E_KEY, MU_KEY)},
            "intervals": intervals, "error": cal.error_after, "runs": cal.runs,
            "packings": cal.packings, "minutes": (time.time() - t0) / 60,
            "packing_friction": cal.parameters.get("packing.friction"),
            "notes": cal.notes}


def run_grainlearning(base: Case, lab, store, jobs: int, samples: int,
                      iterations: int) -> dict:
    t0 = time.time()
    y_obs = lab.curve[STRESS].to_numpy(float)
    keys = [E_KEY, MU_KEY]
    errors = {}   # param tuple -> compare error
    with make_executor(jobs) as ex:
        objective = LabObjective(base, lab, store, None, ex)

        def callback(calib):
            batch = [{k: float(v) for k, v in zip(keys, row)} for row in calib.system.param_data]
            evs = objective.evaluate_many(batch)
            data = []
            for vals, ev in zip(batch, evs):
                errors[tuple(vals.values())] = float(ev.error)
                data.append(model_at_lab(ev.result.curve, lab)[None, :])
            calib.system.set_sim_data(np.array(data))

        gl = BayesianCalibration.from_dict({
            "num_iter": iterations, "callback": callback, "save_fig": -1,
            "system": {"param_names": ["E", "mu"],
                       "param_min": [GL_BOUNDS[k][0] for k in keys],
                       "param_max": [GL_BOUNDS[k][1] for k in keys],
                       "num_samples": samples, "obs_data": [y_obs],
                       "ctrl_data": np.arange(len(y_obs), dtype=float),
                       "obs_names": ["axial_stress_MPa"], "ctrl_name": "lab_row",
                       "sim_name": "liggghts-oedo",
                       "sigma_tol": 0.01},
            # one noise level for every row (scaled by the largest stress), as the lab's
            # noise is a fraction of full scale: the default, relative to each row's own
            # stress, would let the seating rows near zero stress decide
            "inference": {"Bayes_filter": {"ess_target": 0.3, "scale_cov_with_max": True},
                          "sampling": {"max_num_components": 2, "random_state": 0,
                                       "slice_sampling": True}},
        })
        gl.run()
        runs = objective.compressions
    best = gl.get_most_prob_params()
    post = gl.inference.posterior
    params = gl.system.param_data
    intervals = {k: (weighted_quantile(params[:, i], post, 0.05),
                     weighted_quantile(params[:, i], post, 0.95)) for i, k in enumerate(keys)}
    return {"estimate": dict(zip(keys, map(float, best))), "intervals": intervals,
            "error": errors.get(tuple(map(float, best)), float("nan")), "runs": runs,
            "packings": 1, "minutes": (time.time() - t0) / 60,
            "iterations": gl.curr_iter + 1}


def inside(truth: dict, intervals: dict) -> dict:
    return {k: (None if iv is None else bool(iv[0] <= truth[k] <= iv[1]))
            for k, iv in intervals.items()}


def show(arm: str, r: dict, truth: dict) -> str:
    ins = inside(truth, r["intervals"])
    parts = []
    for k, unit, scale in ((E_KEY, "GPa", 1e9), (MU_KEY, "", 1.0)):
        v, iv = r["estimate"].get(k), r["intervals"].get(k)
        span = f"[{iv[0] / scale:.3g}-{iv[1] / scale:.3g}]" if iv else "[no interval]"
        flag = {True: "in", False: "OUT", None: "-"}[ins[k]]
        parts.append(f"{k.split('.')[-1]} {v / scale if v is not None else float('nan'):.3g}"
                     f"{unit} {span} {flag}")
    return (f"  {arm:13s} {r['runs']:3d} compressions {r['packings']} packing(s)  error "
            f"{r['error']:.2%}  " + "  ".join(parts) + f"  {r['minutes']:.1f} min")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default=str(ROOT / "tests/data/small_case.toml"))
    ap.add_argument("--labs", type=int, default=2)
    ap.add_argument("--samples", type=int, default=12, help="GrainLearning's ensemble size")
    ap.add_argument("--iterations", type=int, default=4, help="GrainLearning's at most")
    ap.add_argument("--noise", type=noise_option, default="0.4%")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2027)
    ap.add_argument("--work", help="work directory (default: a fresh temporary one)")
    ap.add_argument("--only", type=int, action="append", metavar="K",
                    help="run lab K only (repeatable); the draws stay those of --labs")
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_gl_"))
    base = Case.load(args.case)
    noise = args.noise
    rng = np.random.default_rng(args.seed)
    print(f"specimen {base.name} ({base.source}); {args.labs} labs, noise {noise:.2%}; "
          f"GrainLearning {args.samples} samples x at most {args.iterations} iterations; "
          f"work in {work}", flush=True)
    rows = []
    for k in range(args.labs):
        truth_case, variant, truth = lab_truth(base, k, rng)
        if args.only and k not in args.only:
            continue
        lab_dir = work / f"lab_{k:02d}"
        if not (lab_dir / "curve.csv").exists():
            synth(truth_case, lab_dir, noise=noise, seed=k + 1, store=RunStore(work / "truth"),
                  progress=False)
        lab = read_lab(lab_dir)
        ours = run_ours(base, lab, RunStore(work / f"ours_{k:02d}"), args.jobs)
        gl_base = base.with_values({"packing.friction": ours["packing_friction"]}
                                   if ours["packing_friction"] is not None else {})
        gl = run_grainlearning(gl_base, lab, RunStore(work / f"gl_{k:02d}"), args.jobs,
                               args.samples, args.iterations)
        rows.append({"truth": truth, "ours": ours, "gl": gl})
        print(f"lab {k} ({variant}): truth E {truth[E_KEY] / 1e9:.2f} GPa, friction "
              f"{truth[MU_KEY]:.3f}", flush=True)
        print(show("calibrate", ours, truth), flush=True)
        print(show("GrainLearning", gl, truth), flush=True)
        for note in ours["notes"]:
            print(f"    calibrate says: {note}")
    print()
    for arm in ("ours", "gl"):
        rs = [r[arm] for r in rows]
        cover = [v for r in rows for v in inside(r["truth"], r[arm]["intervals"]).values()
                 if v is not None]
        print(f"{arm:5s}: median {np.median([r['runs'] for r in rs]):.0f} compressions, "
              f"median error {np.median([r['error'] for r in rs]):.2%}, truth inside "
              f"{sum(cover)}/{len(cover)} stated intervals")
    ratio = np.median([r["gl"]["runs"] / max(r["ours"]["runs"], 1) for r in rows])
    print(f"GrainLearning / calibrate, compressions (median over labs): {ratio:.2f}")
    cmd = " ".join(shlex.quote(a) for a in [".glvenv/bin/python",
                                              "bench/bench_grainlearning.py",
                                              *(argv if argv is not None else sys.argv[1:])])
    print(f"rerun: {cmd}")


if __name__ == "__main__":
    main()
