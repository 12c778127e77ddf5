#!/usr/bin/env python
"""Diagnosis benchmark: the issue's speed target, one specimen, one hidden effect.

    .venv/bin/python bench/bench_diagnose.py [--particles 2000] [--effect wall_friction]
        [--set friction=0.3] [--jobs 2] [--work DIR] [--baseline-only]

1. A lab set is made with `synth` from tests/data/diagnosis_case.toml with
   ``--particles`` spheres (the ring as it is, the specimen taller), on another packing
   (seed 20011) at E = 30 GPa with the effect hidden and 0.4 % noise.
2. `diagnose` runs over the whole catalogue's five candidates for a 0.7 mm
   single-size pack (size_dependent_stiffness needs several sizes) from the case's 25 GPa,
   in a fresh run store, ``--jobs`` compressions at once.

Printed: the verdict, compressions and packings, the wall time against the target
(10 min for 2,000 spheres and 5 candidates on 2 cores) as a ratio, and the LIGGGHTS
share: the summed wall time of the store's runs over jobs x the diagnosis wall time
(what is not LIGGGHTS is Python: analysis, profiles, fits). The lab's own run is not
counted. The machine is shared and noisy; the ratio is the result.

``--baseline-only``: the baseline phase alone (packing friction, modulus search, the
other seeds), timed, with its runs and compressions: the serial part of a diagnosis.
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
from liggghts_oedo.engine.executors import make_executor  # noqa: E402
from liggghts_oedo.engine.runner import Profile, RunStore  # noqa: E402
from liggghts_oedo.inference.diagnose import diagnose, timed_log  # noqa: E402
from liggghts_oedo.inference.diagnose.fit import Runner  # noqa: E402
from liggghts_oedo.inference.diagnose.run import (  # noqa: E402
    calibrate_baseline,
    checked_effects,
)
from liggghts_oedo.lab.format import read_lab  # noqa: E402
from liggghts_oedo.lab.synth import synth  # noqa: E402

TARGET_MIN = 10.0   # issue 21: 2,000 spheres, 5 candidates, 2 cores in at most 10 minutes
CANDIDATES = ["wall_friction", "apparatus_compliance", "contact_plasticity", "particle_crushing",
              "rolling_resistance"]


def store_seconds(root: Path) -> tuple[float, int, int]:
    """(summed wall time, compressions, packings) of the finished runs in a store."""
    total, tests, packs = 0.0, 0, 0
    for d in root.iterdir():
        done = d / "done.json"
        if d.name.startswith(("test-", "pack-")) and done.exists():
            total += float(json.loads(done.read_text()).get("wall_time_s", 0.0))
            tests += d.name.startswith("test-")
            packs += d.name.startswith("pack-")
    return total, tests, packs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "tests" / "data" / "diagnosis_case.toml"))
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--effect", default="wall_friction")
    ap.add_argument("--set", action="append", default=None,
                    help="effect parameter, e.g. friction=0.3 (default friction=0.3)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", help="folder to keep the lab, the stores and diagnosis.json")
    ap.add_argument("--baseline-only", action="store_true",
                    help="time the baseline phase alone (module doc)")
    args = ap.parse_args(argv)
    params = {}
    for kv in args.set or (["friction=0.3"] if args.effect == "wall_friction" else []):
        k, v = kv.split("=", 1)
        params[k] = float(v)
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_diagnose_"))
    work.mkdir(parents=True, exist_ok=True)
    base = Case.load(args.case).with_values({"specimen.particle_count": args.particles})
    truth = base.with_values({"packing.seed": 20011, "youngs_modulus": "30 GPa"}) \
        .with_effect(args.effect, params)
    lab_dir = work / "lab"
    if not (lab_dir / "meta.json").exists():
        synth(truth, lab_dir, noise=0.004, seed=3, store=RunStore(work / "lab_runs"),
              progress=False)
    lab = read_lab(lab_dir)
    store_root = work / "runs"
    executor = make_executor(args.jobs)
    if args.baseline_only:
        return baseline_only(lab, base, RunStore(store_root), executor, work, args.jobs)
    t0 = time.time()
    # the diagnosis's own log, each line with its time since the start: where it waited
    with open(work / "diagnosis.log", "w") as fh:
        try:
            diag = diagnose(lab, base, CANDIDATES, store=RunStore(store_root),
                            profile=Profile(), executor=executor, seeds=2,
                            log=timed_log(fh, t0))
        finally:
            executor.close()
    wall = time.time() - t0
    (work / "diagnosis.json").write_text(json.dumps(diag.to_json(), indent=1, default=float))
    (work / "diagnosis.txt").write_text(diag.describe() + "\n")
    liggghts_s, tests, packs = store_seconds(store_root)
    print("command: .venv/bin/python bench/bench_diagnose.py "
          + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:])))
    print(f"specimen: {args.particles} spheres, hidden {args.effect} {params}, "
          f"{len(CANDIDATES)} candidates, {args.jobs} jobs")
    print(f"verdict: {diag.verdict}")
    if diag.ranking:
        b = diag.ranking[0]
        print(f"best: {b.effect} {b.error_before:.2%} -> {b.error_after:.2%} ({b.view} view)")
    print(f"compressions {diag.runs} (store: {tests} finished, {packs} packings)")
    print(f"diagnosis wall time {wall / 60:.1f} min; target {TARGET_MIN:g} min; "
          f"ratio wall/target = {wall / 60 / TARGET_MIN:.2f}")
    print(f"LIGGGHTS share: {liggghts_s:.0f} s of runs / ({args.jobs} x {wall:.0f} s) = "
          f"{liggghts_s / (args.jobs * wall):.2f}")
    print(f"kept in {work}")


def baseline_only(lab, case, store, executor, work: Path, jobs: int):
    """The diagnosis's baseline phase alone, timed (``--baseline-only``)."""
    t0 = time.time()
    bare = Case(values=dict(case.values), source=case.source, effects={})
    with open(work / "baseline.log", "w") as fh:
        log = timed_log(fh, t0)
        try:
            base = calibrate_baseline(bare, lab, checked_effects(CANDIDATES),
                                      Runner(store, Profile(), executor, None), 2, True, 5, log)
        finally:
            executor.close()
        E = [e.values["particle.youngs_modulus"] / 1e9 for e in base.runs]
        log(f"baseline done: {len(base.runs)} runs at {', '.join(f'{x:.4g}' for x in E)} GPa, "
            f"{len(base.seed_runs)} seeds, {base.objective.compressions} compressions "
            f"(probes too), best {base.best.values['particle.youngs_modulus'] / 1e9:.4g} GPa "
            f"at {base.best.error:.2%}")
    wall = time.time() - t0
    print(f"baseline phase: {wall:.0f} s, {base.objective.compressions} compressions "
          f"(probes too), {jobs} jobs; its log in {work / 'baseline.log'}")


if __name__ == "__main__":
    main()
