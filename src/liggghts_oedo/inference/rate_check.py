"""Quasi-static rate check: the fastest plate speed whose curve matches a slow one.

All speeds share one packing. The reference is a much slower run (default: the
slowest speed asked for); each faster curve is compared with it on the first
loading branch by the RMS difference of stress at matched strain, normalised by
the reference's maximum stress. A speed passes when that misfit is below the
tolerance and its run passes the energy gate; the recommendation is the fastest
passing speed. The reference itself must pass the gate (an invalid reference is
refused: a slow run that spins up is no reference). The inertial
number I = (v/H) d sqrt(rho/sigma) at 10 % and 100 % of the peak stress is
reported beside it: I < 1e-3 is the usual quasi-static regime.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from liggghts_oedo.analysis.curve import first_loading
from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.runner import Profile, RunStore
from liggghts_oedo.engine.simulation import analyse, compress, pack


def loading_misfit(ref: pd.DataFrame, other: pd.DataFrame, n: int = 200) -> float:
    """RMS stress difference on the first loading branch at matched strain / max stress."""
    a, b = first_loading(ref), first_loading(other)
    emax = min(a["axial_strain"].max(), b["axial_strain"].max())
    e = np.linspace(0, emax, n)
    sa = np.interp(e, np.maximum.accumulate(a["axial_strain"]), a["axial_stress_MPa"])
    sb = np.interp(e, np.maximum.accumulate(b["axial_strain"]), b["axial_stress_MPa"])
    return float(np.sqrt(np.mean((sa - sb) ** 2)) / max(a["axial_stress_MPa"].max(), 1e-12))


@dataclass
class RateCheck:
    table: pd.DataFrame
    recommended_speed: float | None
    reference_speed: float
    tolerance: float

    def describe(self) -> str:
        lines = [f"reference: {self.reference_speed*1e3:g} mm/s; tolerance {self.tolerance:.2%} "
                 "(RMS stress misfit on first loading / peak stress)"]
        for _, r in self.table.iterrows():
            lines.append(f"  {r.plate_speed_mm_s:8.3g} mm/s  misfit {r.misfit:7.3%}  "
                         f"I(10% peak) {r.inertial_number_10pct:.2e}  I(peak) "
                         f"{r.inertial_number_peak:.2e}  KE/W {r.kinetic_to_work_max:.2g}  "
                         f"{'ok' if r.passes else ('too fast' if r.valid else 'INVALID run')}")
        rec = (f"{self.recommended_speed*1e3:g} mm/s" if self.recommended_speed
               else "none of the speeds asked for")
        lines.append(f"recommended plate speed: {rec}")
        return "\n".join(lines)


def rate_check(case: Case, speeds: list[float], tolerance: float = 0.01,
               reference_speed: float | None = None, store: RunStore | None = None,
               profile: Profile | None = None, executor=None) -> RateCheck:
    """Compress ``case`` at each of ``speeds`` (m/s) on one packing and measure each
    curve against the reference speed's (see the module doc)."""
    store = store or RunStore()
    pdir = pack(case, store, profile, progress=False)
    reference_speed = reference_speed or min(speeds)
    all_speeds = sorted(set(speeds) | {reference_speed})
    cases = {v: case.with_values({"test.plate_speed": v}) for v in all_speeds}
    if executor is not None:
        dirs = dict(zip(all_speeds, executor.map(
            lambda c: compress(c, store, profile, progress=False, pack_dir=pdir),
            [cases[v] for v in all_speeds])))
    else:
        dirs = {v: compress(cases[v], store, profile, progress=False, pack_dir=pdir)
                for v in all_speeds}
    results = {v: analyse(cases[v], dirs[v]) for v in all_speeds}
    ref = results[reference_speed].require_valid().curve
    psd = case.psd
    d = float(np.sum(psd.w * psd.d))
    rho = case["particle.density"]
    rows = []
    for v in all_speeds:
        c = results[v].curve
        H = float(c["plate_z_m"].iloc[0])
        peak = float(c["axial_stress_MPa"].max()) * 1e6
        inertial = lambda s: v / H * d * np.sqrt(rho / s)  # noqa: E731
        m = loading_misfit(ref, c)
        energy = results[v].summary["energy"]
        rows.append({"plate_speed_mm_s": v * 1e3, "misfit": m,
                     "inertial_number_10pct": inertial(0.1 * peak),
                     "inertial_number_peak": inertial(peak),
                     "kinetic_to_work_max": energy["kinetic_to_work_sustained_max"],
                     "valid": results[v].valid,
                     "steps": int(c["step"].iloc[-1]),
                     "passes": bool(m <= tolerance and results[v].valid)})
    table = pd.DataFrame(rows)
    ok = table[table["passes"]]
    rec = float(ok["plate_speed_mm_s"].max()) / 1e3 if len(ok) else None
    return RateCheck(table, rec, reference_speed, tolerance)
