"""Curve features against the lab in packing scatters, and the baseline's failures in
plain words.

A feature miss is (lab - model) / the feature's packing scatter: a lab whose bottom
plate carries much less of the top's load than the model's is a miss no fit of the
curve alone makes up, and an effect declared to move that feature is pinned by it.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from liggghts_oedo.effects.signatures import (
    FEATURE_SCALES,
    curve_features,
    first_loading_k0,
)
from liggghts_oedo.lab.compare import LEVELS, Comparison
from liggghts_oedo.lab.format import STRESS, LabTest


def _feature_z(lab_feats: dict, scales: dict, model_curve, names) -> dict:
    """{feature: (lab - model) / packing scatter} for each feature in ``names`` that the
    lab and the model both show."""
    if model_curve is None:
        return {}
    mf = curve_features(model_curve)
    return {f: (lab_feats[f] - mf[f]) / scales[f] for f in names
            if lab_feats.get(f) is not None and mf.get(f) is not None and f in scales
            and math.isfinite(lab_feats[f]) and math.isfinite(mf[f])}


def feature_misses(lab_feats: dict, scales: dict, model_curve, names=None) -> list:
    """(lab - model) / packing scatter for each feature in ``names`` (default: every
    feature with a scatter) that the lab and the model both show."""
    return list(_feature_z(lab_feats, scales, model_curve,
                           scales if names is None else names).values())


def feature_z(eff, lab_feats: dict, scales: dict, model_curve) -> dict:
    """{feature: (lab - model) / packing scatter} over the features the effect is
    declared to move that the lab and the model both show."""
    return _feature_z(lab_feats, scales, model_curve, eff.signature_features)


def mean_square(z: dict) -> float:
    """Mean square of feature misses ({feature: z}; 0 when none can be measured)."""
    return float(np.mean(np.square(list(z.values())))) if z else 0.0


def k0_contrast(named: str, named_curve, rival: str, rival_curve, packing_curves) -> str:
    """Words on whether measuring the lateral stress would tell two candidates apart:
    their first-loading K0 against the scatter of K0 between the baseline's packings (two
    realisations differ by sqrt 2 of it); empty when a curve lacks the lateral stress."""
    ka, kb = (first_loading_k0(c) if c is not None else None for c in (named_curve, rival_curve))
    ks = [k for k in (first_loading_k0(c) for c in packing_curves) if k is not None]
    if ka is None or kb is None or len(ks) < 2:
        return ""
    scatter = max(float(np.std(ks, ddof=1)), 1e-3)
    z = abs(ka - kb) / (math.sqrt(2) * scatter)
    return (f"K0 on first loading {ka:.3f} with {named}, {kb:.3f} with {rival} (packings "
            f"scatter {scatter:.3f}): a lateral-stress measurement "
            + ("would tell them apart" if z > 2 else "would not tell them apart either")
            + f" ({z:.1f} standard errors)")


def feature_misfit(eff, lab_feats: dict, scales: dict, model_curve) -> float:
    """Mean square of the misses over the features the effect is declared to move and
    the lab shows (0 when none can be measured)."""
    return mean_square(feature_z(eff, lab_feats, scales, model_curve))


def feature_chi2(lab_feats: dict, scales: dict, model_curve) -> float:
    """Sum of the squared misses over every feature the lab and the model both show."""
    return float(np.sum(np.square(feature_misses(lab_feats, scales, model_curve))))


def feature_evidence(eff, residual: dict, scales: dict, base: dict, fitted: dict):
    """Largest z = direction x (lab - baseline) / packing scatter over the effect's
    declared features, counted only where the fitted candidate moved the feature at
    least half-way to the lab. (z, a note saying which feature)."""
    best, note = 0.0, ""
    for f, direction in eff.signature_features.items():
        r = residual.get(f)
        if r is None or not math.isfinite(r) or f not in scales:
            continue
        z = direction * r / scales[f]
        moved = (fitted.get(f) is not None and base.get(f) is not None
                 and (fitted[f] - base[f]) * r >= 0.5 * r * r)
        if z > best and moved:
            best, note = z, f"{f}: lab - baseline = {r:+.3g}, {z:.1f} x the packing scatter"
    return float(best), note


def feature_residual(lab: dict, base: dict, matched=()) -> dict:
    """feature -> lab minus baseline, None where either lacks it or where the baseline
    was calibrated to match it (``matched``: its leftover miss is the calibration's
    tolerance, no evidence for or against an effect)."""
    return {k: (None if lab.get(k) is None or base.get(k) is None or k in matched
                else lab[k] - base[k]) for k in lab}


def porosity_unmatched(ps, tol: float = FEATURE_SCALES["initial_porosity"]) -> str | None:
    """Plain words when no packing friction tried gave the lab's initial porosity."""
    if ps is None or abs(ps.porosity - ps.target) <= tol:
        return None
    looser = ps.porosity < ps.target
    return (f"initial porosity {ps.porosity:.4f} at packing friction {ps.value:.3g}, the closest "
            f"of {len(ps.trials)} packings, lab {ps.target:.4f}: no packing friction tried "
            + ("makes the pack as loose as the lab (angular grains, rolling resistance or "
               "cohesion keep a real pack looser)" if looser else
               "makes the pack as dense as the lab (it was placed denser: vibration, "
               "pluviation)"))


def region_failures(cmp: Comparison, lab: LabTest, floor: float) -> list[str]:
    """Plain words for each region of the curve the model misses by a clear bias."""
    out = []
    top = float(lab.curve[STRESS].max())
    for region in ("seating", "low", "mid", "high", "unloading", "reloading"):
        e, b = cmp.regions.get(region), cmp.bias.get(region)
        if e is None or b is None or abs(b) < max(2 * floor, 0.01):
            continue
        word = "too stiff" if b > 0 else "too soft"
        if region in LEVELS:
            lo, hi = LEVELS[region]
            span = f"{lo * top:.3g}-{min(hi, 1.0) * top:.3g} MPa"
            out.append(f"{word} on loading at {span} by {abs(b):.1%} of the stress range "
                       f"(RMS {e:.1%})")
        else:
            out.append(f"{word} on {region} by {abs(b):.1%} of the stress range (RMS {e:.1%})")
    return out


def failures_in_words(cmp: Comparison, lab: LabTest, model_curve: pd.DataFrame,
                      floor: float) -> list[str]:
    """Where the baseline fails, in plain words: the regions it misses, then the features
    (permanent strain, bottom/top stress ratio, K0, constrained modulus) against the
    lab's."""
    out = region_failures(cmp, lab, floor)
    fl, fm = curve_features(lab.curve), curve_features(model_curve)
    ps_l, ps_m = fl.get("permanent_strain_ratio"), fm.get("permanent_strain_ratio")
    if ps_l is not None and ps_m is not None:
        out.append(f"unloading keeps {ps_m:.0%} of the strain reached, lab {ps_l:.0%}")
    bt_l, bt_m = fl.get("bottom_top_ratio"), fm.get("bottom_top_ratio")
    if bt_l is not None and bt_m is not None and abs(bt_l - bt_m) > 0.02:
        out.append(f"bottom/top stress ratio {bt_m:.3f}, lab {bt_l:.3f}")
    k_l, k_m = fl.get("K0"), fm.get("K0")
    if k_l is not None and k_m is not None and abs(k_l - k_m) > FEATURE_SCALES["K0"]:
        out.append(f"K0 on first loading {k_m:.3f}, lab {k_l:.3f}")
    M = cmp.constrained_modulus_MPa
    if M.get("model") and M.get("lab"):
        out.append(f"constrained modulus {M['model']:.0f} MPa, lab {M['lab']:.0f} MPa")
    return out
