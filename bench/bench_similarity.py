#!/usr/bin/env python
"""Similarity benchmark: is a run at twice the modulus the same run in other units?

    .venv/bin/python bench/bench_similarity.py [--case tests/data/small_case.toml] [--work DIR]

One packing of the case, compressed
- A: as the case says;
- B: at twice the particle modulus with every stress target doubled and the strain rate
  sqrt(2) times higher: the same computation in other units (tests/unit/test_similarity.py
  checks the decks say so), apart from gravity;
- C: as B at A's strain rate (the inertial number 1/sqrt(2) of A's): quasi-static if it
  differs from A no more than the reruns do;
- D1-D3: A again at a timestep 0.1, 0.2 and 0.3 % smaller: the same physics, another
  realisation of the pack's rearrangements; their spread is the yardstick;
- S: the packing twice as large in every length (positions, diameters, box; spins / 2),
  the ring twice as wide, at half the strain rate: the same computation with lengths and
  time x 2 (tests/unit/test_similarity.py), apart from gravity.

Printed, with every stress divided by the run's modulus factor: the strain at 1 MPa (the
toe, set by rearrangement), and the strain gained beyond it on each branch (first loading
1 to the first target, unloading, reloading 2 MPa to the peak), each against A's. The
ratio is B's (and C's, S's) difference from A over the reruns' RMS difference from A.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from liggghts_oedo.case.schema import Case  # noqa: E402
from liggghts_oedo.case.similarity import similar_case  # noqa: E402
from liggghts_oedo.decks.context import critical_time  # noqa: E402
from liggghts_oedo.engine.runner import Profile, RunStore  # noqa: E402
from liggghts_oedo.engine.simulation import analyse, compress, pack  # noqa: E402


def scaled_packing(pack_dir: Path, s: float) -> Path:
    """A copy of a finished packing beside it, s times larger in every length: positions,
    diameters and the box x s, velocities kept, spins / s (time scales as the length)."""
    out = pack_dir.with_name(f"{pack_dir.name}-x{s:g}")
    if (out / "done.json").exists():
        return out
    out.mkdir(exist_ok=True)
    lines, section = [], None
    for line in (pack_dir / "packed.data").read_text().splitlines():
        w = line.split()
        if len(w) == 1 and w[0] in ("Atoms", "Velocities"):
            section = w[0]
        elif len(w) == 4 and w[2].endswith("lo") and w[3].endswith("hi"):
            line = f"{float(w[0]) * s!r} {float(w[1]) * s!r} {w[2]} {w[3]}"
        elif section == "Atoms" and len(w) >= 7:      # id type diameter density x y z ...
            w[2], w[4], w[5], w[6] = (repr(float(v) * s) for v in (w[2], w[4], w[5], w[6]))
            line = " ".join(w)
        elif section == "Velocities" and len(w) == 7:  # id vx vy vz wx wy wz
            w[4:7] = (repr(float(v) / s) for v in w[4:7])
            line = " ".join(w)
        lines.append(line)
    (out / "packed.data").write_text("\n".join(lines) + "\n")
    done = json.loads((pack_dir / "done.json").read_text())
    done["zmax_m"] *= s
    shutil.copyfile(pack_dir / "definition.json", out / "definition.json")
    (out / "done.json").write_text(json.dumps(done, indent=1))
    return out


def strain_at(curve, stage: int, stress: float) -> float:
    """The strain where a branch passes ``stress`` (MPa, the curve's already scaled)."""
    c = curve[curve["stage"] == stage]
    sig, eps = c["axial_stress_MPa"].to_numpy(float), c["axial_strain"].to_numpy(float)
    order = np.argsort(sig)
    if not sig.min() <= stress <= sig.max():
        raise ValueError(f"stage {stage} does not pass {stress} MPa")
    return float(np.interp(stress, sig[order], eps[order]))


def measures(curve, targets: list[float]) -> dict[str, float]:
    """The toe strain and the strain gained on each branch beyond it (module doc)."""
    first, low, peak = targets[0], targets[1], targets[2]
    lo_unload = 1.2 * low
    return {"toe strain at 1 MPa": strain_at(curve, 1, 1.0),
            f"first loading 1-{first:g} MPa": strain_at(curve, 1, 0.98 * first) - strain_at(curve, 1, 1.0),
            f"unloading {0.8 * first:g}-{lo_unload:g} MPa": strain_at(curve, 2, 0.8 * first) - strain_at(curve, 2, lo_unload),
            f"reloading 2-{0.98 * peak:g} MPa": strain_at(curve, 3, 0.98 * peak) - strain_at(curve, 3, 2.0)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "tests" / "data" / "small_case.toml"))
    ap.add_argument("--work", help="folder for the run store")
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_similarity_"))
    store = RunStore(work / "runs")
    base = Case.load(args.case)
    stages = base["test.stages"]
    if [s["kind"] for s in stages] != ["stress"] * 3 or [s["direction"] for s in stages] != [
            "load", "unload", "load"]:
        raise SystemExit(f"{args.case}: [test] stages: the bench reads a load / unload / load "
                         f"protocol to stress targets; the case has {stages}")
    targets = [s["target"] / 1e6 for s in stages]
    dt = base["timestep.safety_factor"] * critical_time(base, "test")
    similar = similar_case(base, modulus=2.0)
    runs = {"A (as the case)": (1, base),
            "B (2 E, targets x 2, rate x sqrt 2)": (2, similar),
            "C (2 E, targets x 2, A's rate)": (2, similar.with_values(
                {"test.strain_rate": f"{base['test.strain_rate']:.12g} 1/s"}))}
    runs.update({f"D{k} (A, timestep -{k / 10:g} %)": (1, base.with_values(
        {"timestep.value": f"{dt * (1 - k / 1000):.12g} s"})) for k in (1, 2, 3)})
    runs["S (every length x 2, rate / 2)"] = (1, similar_case(base, length=2.0))
    got = {}
    for name, (f, case) in runs.items():
        t0 = time.time()
        p = pack(base, store, Profile(), progress=False)
        if name.startswith("S"):
            p = scaled_packing(p, 2.0)
        t = compress(case, store, Profile(), progress=False, pack_dir=p)
        r = analyse(case, t, p)
        curve = r.curve.copy()
        curve["axial_stress_MPa"] = curve["axial_stress_MPa"] / f
        got[name] = measures(curve, targets)
        print(f"{name}: {t.name}, {time.time() - t0:.0f} s, energy gate "
              f"{'VALID' if r.valid else 'INVALID'}", flush=True)
    names = list(got)
    a, reruns = got[names[0]], [n for n in names if n.startswith("D")]
    print(f"\n{args.case}, {base['specimen.particle_count']} spheres; strains x 1e3, stress "
          "over the run's modulus factor; in brackets the difference from A")
    for key in a:
        spread = math.sqrt(np.mean([(got[n][key] - a[key]) ** 2 for n in reruns]))
        row = "  ".join(f"{n.split()[0]} {got[n][key] * 1e3:.3f}"
                        + ("" if n == names[0] else f" ({(got[n][key] - a[key]) / a[key]:+.1%})")
                        for n in names)
        print(f"{key}: {row}")
        print(f"  reruns' RMS difference from A {spread / a[key]:.1%}; |B - A| / that "
              f"{abs(got[names[1]][key] - a[key]) / spread:.2f}; |C - A| / that "
              f"{abs(got[names[2]][key] - a[key]) / spread:.2f}; |S - A| / that "
              f"{abs(got[names[-1]][key] - a[key]) / spread:.2f}")
    print(f"kept in {work}")


if __name__ == "__main__":
    main()
