"""Test table -> oedometer curve: seating, axial strain, stresses, porosity, K.

The strain origin is the seating point: the first time the top-plate stress
reaches the seating stress (interpolated between output rows). The initial
height H0 is the plate height there (the bottom plate is at z = 0), and the
initial porosity is taken there too.

Lateral stress is the outward radial force on the ring over its wetted area
2 pi R H, and K0 its ratio to the vertical stress, taken as the mean of the top and
bottom plate stresses (the ring sees the vertical stress of the whole height).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from liggghts_oedo.analysis.permeability import kozeny_carman, void_ratio
from liggghts_oedo.core.columns import branch_labels  # noqa: F401  (re-exported)


def seating_index(stress, seating_stress, first_loading_rows: int | None = None) -> float:
    """Fractional row index where the stress reaches seating_stress for good.

    That is the last upward crossing within the first loading (the first
    ``first_loading_rows`` rows): a plate that hits the loose top of a pack
    can spike above the seating stress and fall back, and such a transient
    must not become the strain origin.
    """
    stress = np.asarray(stress, float)
    n = len(stress) if first_loading_rows is None else max(1, min(len(stress), first_loading_rows))
    below = np.nonzero(stress[:n] < seating_stress)[0]
    if not np.any(stress[:n] >= seating_stress):
        raise ValueError(f"the stress never reaches the seating stress ({seating_stress:g} Pa)")
    if below.size == 0:
        return 0.0
    i = int(below[-1]) + 1
    if i >= n:
        raise ValueError(f"the stress does not stay above the seating stress ({seating_stress:g} Pa)")
    if i == 0:
        return 0.0
    s0, s1 = stress[i - 1], stress[i]
    return i - 1 + (seating_stress - s0) / (s1 - s0)


def _interp_at(values, frac_index: float) -> float:
    values = np.asarray(values, float)
    i = int(np.floor(frac_index))
    if i >= len(values) - 1:
        return float(values[-1])
    f = frac_index - i
    return float(values[i] * (1 - f) + values[i + 1] * f)




OPTIONAL_COLUMNS = ("ring_radial_force_N", "spin_energy_J")


def oedometer_curve(table: pd.DataFrame, *, area: float, solid_volume: float,
                    specific_surface: float, seating_stress: float,
                    stage_directions: dict, kc_constant: float = 5.0,
                    ring_radius: float | None = None) -> tuple[pd.DataFrame, dict]:
    """The curve from the seating point on, and the seating facts. With the ring's
    radial force in the table and ``ring_radius``, also lateral stress and K0."""
    t = table
    stress = t["top_force_N"].to_numpy() / area
    unloads = [s for s, d in stage_directions.items() if d == "unload"]
    stage = t["stage"].to_numpy()
    first_unload = np.nonzero(np.isin(stage, unloads))[0] if unloads else np.array([], int)
    fi = seating_index(stress, seating_stress,
                       int(first_unload[0]) if first_unload.size else None)
    H0 = _interp_at(t["plate_z_m"], fi)
    i0 = int(np.ceil(fi))
    rows = t.iloc[i0:].copy()
    z = rows["plate_z_m"].to_numpy()
    out = pd.DataFrame({
        "step": rows["step"].to_numpy(),
        "time_s": rows["time"].to_numpy(),
        "stage": rows["stage"].to_numpy(),
        "plate_z_m": z,
        "axial_strain": (H0 - z) / H0,
        "axial_stress_MPa": rows["top_force_N"].to_numpy() / area / 1e6,
        "bottom_stress_MPa": rows["bottom_force_N"].to_numpy() / area / 1e6,
        "ring_force_N": rows["ring_force_N"].to_numpy(),
        "kinetic_energy_J": rows["kinetic_energy_J"].to_numpy(),
        "particles": rows["particles"].to_numpy(),
    })
    extra = [c for c in OPTIONAL_COLUMNS if c in t]
    for c in extra:
        out[c] = rows[c].to_numpy()
    # prepend the interpolated seating point itself, so strain starts at 0
    seat = {c: _interp_at(t[c], fi) for c in ("step", "time", "top_force_N",
                                              "bottom_force_N", "ring_force_N",
                                              "kinetic_energy_J", *extra)}
    first = pd.DataFrame([{
        "step": int(round(seat["step"])), "time_s": seat["time"],
        "stage": int(t["stage"].iloc[min(i0, len(t) - 1)]) if i0 < len(t) else 0,
        "plate_z_m": H0, "axial_strain": 0.0, "axial_stress_MPa": seating_stress / 1e6,
        "bottom_stress_MPa": seat["bottom_force_N"] / area / 1e6,
        "ring_force_N": seat["ring_force_N"], "kinetic_energy_J": seat["kinetic_energy_J"],
        "particles": int(t["particles"].iloc[0]),
        **{c: seat[c] for c in extra},
    }])
    if i0 > fi:
        out = pd.concat([first, out], ignore_index=True)
    porosity = 1.0 - solid_volume / (area * out["plate_z_m"].to_numpy())
    out["porosity"] = porosity
    out["void_ratio"] = void_ratio(porosity)
    out["permeability_m2"] = kozeny_carman(out["void_ratio"].to_numpy(), specific_surface,
                                           kc_constant)
    out["branch"] = branch_labels(stage_directions, out["stage"].to_numpy())
    if "ring_radial_force_N" in out and ring_radius is not None:
        _add_lateral(out, ring_radius)
    for c in ("dt_rayleigh_fraction", "dt_hertz_fraction"):
        if c in t:
            out[c] = t[c].iloc[max(0, i0 - 1):].to_numpy()[-len(out):]
    seating = {"seating_stress_MPa": seating_stress / 1e6, "initial_height_m": H0,
               "seating_step": seat["step"], "plate_travel_before_seating_m":
               float(t["plate_z_m"].iloc[0] - H0)}
    return out, seating


def _add_lateral(out: pd.DataFrame, ring_radius: float):
    """lateral_stress_MPa from the ring's radial force, and K0 against the mean of the two
    plates' stresses (NaN where that is not positive)."""
    out["lateral_stress_MPa"] = lateral_stress(out["ring_radial_force_N"].to_numpy(),
                                               ring_radius, out["plate_z_m"].to_numpy()) / 1e6
    vertical = 0.5 * (out["axial_stress_MPa"] + out["bottom_stress_MPa"]).to_numpy()
    with np.errstate(divide="ignore", invalid="ignore"):
        out["K0"] = np.where(vertical > 0, out["lateral_stress_MPa"] / vertical, np.nan)


def lateral_stress(radial_force, ring_radius: float, height):
    """Mean normal stress on the ring (Pa): outward radial force over 2 pi R H."""
    return np.asarray(radial_force, float) / (2 * np.pi * ring_radius * np.asarray(height, float))


def first_loading(curve: pd.DataFrame) -> pd.DataFrame:
    """The virgin loading branch up to the first unload (or the whole curve)."""
    b = curve["branch"].to_numpy()
    stop = np.nonzero(b != "load")[0]
    return curve.iloc[: stop[0] if stop.size else len(curve)]


def constrained_modulus(curve: pd.DataFrame, lo: float, hi: float) -> dict:
    """Secant and tangent constrained modulus (Pa) on the first loading branch.

    Secant: (sigma_hi - sigma_lo)/(eps_hi - eps_lo) between the first crossings
    of lo and hi; tangent: least-squares slope of the points in [lo, hi].
    """
    load = first_loading(curve)
    s = load["axial_stress_MPa"].to_numpy() * 1e6
    e = load["axial_strain"].to_numpy()
    smax = np.maximum.accumulate(s)
    out = {"range_MPa": [lo / 1e6, hi / 1e6], "secant_MPa": None, "tangent_MPa": None}
    if smax[-1] < hi:
        hi = float(smax[-1])
        out["range_MPa"][1] = hi / 1e6
        if hi <= lo:
            return out
    def eps_at(level):
        i = int(np.nonzero(smax >= level)[0][0])
        if i == 0:
            return float(e[0])
        return float(np.interp(level, [smax[i - 1], smax[i]], [e[i - 1], e[i]]))
    e_lo, e_hi = eps_at(lo), eps_at(hi)
    if e_hi > e_lo:
        out["secant_MPa"] = (hi - lo) / (e_hi - e_lo) / 1e6
    m = (s >= lo) & (s <= hi)
    if m.sum() >= 3:
        out["tangent_MPa"] = float(np.polyfit(e[m], s[m], 1)[0] / 1e6)
    return out


def tangent_modulus(strain, stress_MPa, window: int = 9) -> np.ndarray:
    """Local slope d sigma / d eps (MPa) by a centred least-squares window."""
    e = np.asarray(strain, float)
    s = np.asarray(stress_MPa, float)
    n = len(e)
    out = np.full(n, np.nan)
    h = window // 2
    for i in range(n):
        a, b = max(0, i - h), min(n, i + h + 1)
        if b - a >= 3 and np.ptp(e[a:b]) > 0:
            out[i] = np.polyfit(e[a:b], s[a:b], 1)[0]
    return out
