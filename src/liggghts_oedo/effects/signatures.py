"""Curve features that tell the effects apart: the vocabulary of effect signatures.

Each feature is a number computed from one oedometer curve (a model run or a
lab test) and chosen to be insensitive to the overall particle modulus, so it
survives the calibration of E: what remains in the lab-minus-model residual of
these features after E is fitted is the shape the model lacks.

A curve is a DataFrame with ``axial_strain`` and ``axial_stress_MPa``;
``branch`` ('load' | 'unload' | 'reload') is derived from the stress history
when absent; ``bottom_stress_MPa`` and ``porosity`` are used when present.
A feature the curve cannot give (no unload, no bottom stress) is None.

Features (all dimensionless):

- ``permanent_strain_ratio``: strain left at the end of the first unload over
  the strain at its start (1 = nothing recovered, 0 = all recovered).
- ``unload_stiffness_ratio``: secant modulus of the first unload over the
  secant modulus of virgin loading across the same stress range
  (plastic or crushing packs unload much stiffer than they load).
- ``loop_width``: mean strain gap between the first unload and the following
  reload at equal stress, over the strain recovered in the unload.
- ``stiffness_growth``: d ln M / d ln sigma along the loading envelope (the
  rows where the stress exceeds every earlier stress: virgin loading and
  reloading beyond the previous peak), from the secant constrained moduli over
  [0.1, 0.3] and [0.5, 1.0] x the peak stress of the test (positive for an
  elastic Hertzian pack; lower when something yields or breaks).
- ``bottom_top_ratio``: median bottom/top plate stress on virgin loading
  above 0.2 x its peak stress (below 1 when the ring carries load).
- ``initial_porosity``: porosity at the seating point.
- ``K0``: median lateral over axial (top) stress on the first loading above 0.2 x its
  peak stress (:func:`first_loading_k0`); None for a lab that did not measure the lateral
  stress (most do not), so it counts only where a K0 cell gave it. Rolling resistance
  lowers it and wall friction too; a preload moves it either way with the packing; a
  strain-only effect (bedding, frame compliance) does not move it.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

FEATURES = ("permanent_strain_ratio", "unload_stiffness_ratio", "loop_width",
            "stiffness_growth", "bottom_top_ratio", "initial_porosity", "K0")

# The size of a residual that counts as clear when nothing better (packing
# scatter, lab noise) is known: used by Effect.signature_score and signature_z.
FEATURE_SCALES = {
    "permanent_strain_ratio": 0.05,
    "unload_stiffness_ratio": 0.2,
    "loop_width": 0.03,
    "stiffness_growth": 0.05,
    "bottom_top_ratio": 0.02,
    "initial_porosity": 0.005,
    "K0": 0.02,
}

REVERSAL_FRACTION = 0.05   # a stress reversal counts when it exceeds 5 % of the stress range


def branch_labels(stress) -> np.ndarray:
    """'load' / 'unload' / 'reload' from a stress history alone (lab data)."""
    s = np.asarray(stress, float)
    tol = REVERSAL_FRACTION * (np.nanmax(s) - np.nanmin(s))
    out = np.empty(len(s), dtype=object)
    state = "load"
    peak = trough = s[0] if len(s) else 0.0
    start = 0       # where the current branch began (relabelled once confirmed)
    for i, v in enumerate(s):
        if state in ("load", "reload"):
            if v >= peak:
                peak, start = v, i
            elif peak - v > tol:
                state, trough = "unload", v
                out[start + 1:i + 1] = "unload"
                start = i
                out[i] = state
                continue
        else:
            if v <= trough:
                trough, start = v, i
            elif v - trough > tol:
                state, peak = "reload", v
                out[start + 1:i + 1] = "reload"
                start = i
                out[i] = state
                continue
        out[i] = state
    return out


def _blocks(labels, name):
    """(start, stop) index ranges of the contiguous runs of one branch label."""
    out, i, n = [], 0, len(labels)
    while i < n:
        if labels[i] == name:
            j = i
            while j < n and labels[j] == name:
                j += 1
            out.append((i, j))
            i = j
        else:
            i += 1
    return out


def envelope(strain, stress, labels) -> np.ndarray:
    """Mask of the loading envelope: loading rows whose stress exceeds every
    earlier stress of the test (virgin loading and reloading past the old peak)."""
    stress = np.asarray(stress, float)
    prev_max = np.concatenate([[-np.inf], np.maximum.accumulate(stress)[:-1]])
    loading = np.asarray([b in ("load", "reload") for b in labels])
    return loading & (stress >= prev_max)


def _strain_at_stress(strain, stress, level):
    """Strain where a loading branch first reaches ``level`` (on its running maximum)."""
    env = np.maximum.accumulate(stress)
    if level > env[-1] or level < env[0]:
        return None
    i = int(np.searchsorted(env, level))
    if i == 0:
        return float(strain[0])
    s0, s1 = env[i - 1], env[i]
    f = 0.0 if s1 == s0 else (level - s0) / (s1 - s0)
    return float(strain[i - 1] + f * (strain[i] - strain[i - 1]))


def _stiffness_growth(eps, sig, labels) -> float | None:
    """d ln(secant modulus) / d ln(stress) between a low and a high window of the
    loading envelope (None when either secant cannot be taken)."""
    env = envelope(eps, sig, labels)
    e_env, s_env = eps[env], sig[env]
    speak = float(np.max(s_env))

    def secant(lo, hi):
        e1, e2 = _strain_at_stress(e_env, s_env, lo), _strain_at_stress(e_env, s_env, hi)
        return None if e1 is None or e2 is None or e2 <= e1 else (hi - lo) / (e2 - e1)
    lo_w = (max(0.1 * speak, float(s_env[0])), 0.3 * speak)
    hi_w = (0.5 * speak, 1.0 * speak)
    m1, m2 = (secant(*lo_w) if lo_w[1] > lo_w[0] else None), secant(*hi_w)
    if not (m1 and m2):
        return None
    mid1, mid2 = math.sqrt(lo_w[0] * lo_w[1]), math.sqrt(hi_w[0] * hi_w[1])
    return math.log(m2 / m1) / math.log(mid2 / mid1)


def _loop_width(eps, sig, unload, reload, top_point, end_point) -> float | None:
    """Mean strain gap between the unload and the reload branch over the middle of their
    common stress span, as a fraction of the strain recovered on unloading."""
    (u0, u1), (r0, r1) = unload, reload
    (e_top, s_top), (e_end, s_end) = top_point, end_point
    e_rel, s_rel = eps[r0:r1], sig[r0:r1]
    e_un, s_un = eps[u0:u1], sig[u0:u1]
    span = min(s_top, float(np.max(s_rel))) - s_end
    if not (span > 0 and len(e_un) > 2 and len(e_rel) > 2):
        return None
    levels = s_end + span * np.linspace(0.1, 0.9, 17)
    # unload: stress falls; interpolate on the running minimum reversed
    env_un = np.minimum.accumulate(s_un)
    e_u = np.interp(levels, env_un[::-1], e_un[::-1])
    e_r = np.array([_strain_at_stress(e_rel, s_rel, v) or np.nan for v in levels])
    gap = e_u - e_r
    return float(np.nanmean(gap) / (e_top - e_end)) if np.isfinite(gap).any() else None


def first_loading_k0(curve: pd.DataFrame, labels=None) -> float | None:
    """Median K0 on the first loading above 0.2 x its peak stress, as a K0 cell reads it:
    ``lateral_stress_MPa`` over the axial (top) stress, the curve's ``K0`` column only
    where it has no lateral stress (a run's column is against the mean of the plates',
    which wall friction sets apart from the top's: lab and model are read alike); None
    without either (the feature ``K0``; for a lab without it, the words say whether
    measuring the lateral stress would tell two candidates apart). ``labels``: the
    branches, if known."""
    sig = curve["axial_stress_MPa"].to_numpy(float)
    if "lateral_stress_MPa" in curve:
        with np.errstate(divide="ignore", invalid="ignore"):
            k0 = curve["lateral_stress_MPa"].to_numpy(float) / sig
    elif "K0" in curve:
        k0 = curve["K0"].to_numpy(float)
    else:
        return None
    if labels is None:
        labels = curve["branch"].to_numpy() if "branch" in curve else branch_labels(sig)
    loads = _blocks(labels, "load")
    if not loads:
        return None
    a, b = loads[0]
    keep = (sig[a:b] > 0.2 * np.max(sig[a:b])) & np.isfinite(k0[a:b])
    return float(np.median(k0[a:b][keep])) if keep.any() else None


def curve_features(curve: pd.DataFrame) -> dict:
    """The signature features of one curve (see the module docstring)."""
    eps = curve["axial_strain"].to_numpy(float)
    sig = curve["axial_stress_MPa"].to_numpy(float)
    labels = (curve["branch"].to_numpy() if "branch" in curve else branch_labels(sig))
    out = dict.fromkeys(FEATURES)
    loads = _blocks(labels, "load")
    if not loads:
        return out
    a, b = loads[0]
    e_load, s_load = eps[a:b], sig[a:b]
    smax = float(np.max(s_load))
    if "porosity" in curve and len(curve):
        out["initial_porosity"] = float(curve["porosity"].iloc[0])
    out["stiffness_growth"] = _stiffness_growth(eps, sig, labels)
    out["K0"] = first_loading_k0(curve, labels)
    if "bottom_stress_MPa" in curve:
        bot = curve["bottom_stress_MPa"].to_numpy(float)[a:b]
        keep = (s_load > 0.2 * smax) & np.isfinite(bot)
        if keep.any():
            out["bottom_top_ratio"] = float(np.median(bot[keep] / s_load[keep]))

    unloads = [u for u in _blocks(labels, "unload") if u[0] >= b]
    if not unloads:
        return out
    u0, u1 = unloads[0]
    i_top = a + int(np.argmax(s_load))
    e_top, s_top = float(eps[i_top]), float(sig[i_top])
    e_end, s_end = float(eps[u1 - 1]), float(sig[u1 - 1])
    if e_top > 0:
        out["permanent_strain_ratio"] = e_end / e_top
    e_vl = _strain_at_stress(e_load, s_load, s_end)
    if e_vl is not None and e_top > e_end and s_top > s_end:
        out["unload_stiffness_ratio"] = (e_top - e_vl) / (e_top - e_end)
    reloads = [r for r in _blocks(labels, "reload") if r[0] >= u1]
    if reloads and e_top > e_end:
        out["loop_width"] = _loop_width(eps, sig, (u0, u1), reloads[0],
                                        (e_top, s_top), (e_end, s_end))
    return out


def residual_features(lab: pd.DataFrame | dict, model: pd.DataFrame | dict) -> dict:
    """Lab minus model, feature by feature (None where either lacks it)."""
    fl = lab if isinstance(lab, dict) else curve_features(lab)
    fm = model if isinstance(model, dict) else curve_features(model)
    return {k: (None if fl.get(k) is None or fm.get(k) is None else fl[k] - fm[k])
            for k in FEATURES}
