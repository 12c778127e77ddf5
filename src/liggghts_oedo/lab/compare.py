"""Model against lab: branch by branch on the same stress path, error by region.

Both curves are split into their branches (virgin loading, unloading,
reloading: the stages of the protocol, in order) and branch k of the model is
compared with branch k of the lab, at the lab's points:

- stress misfit at matched strain: r_sigma = (sigma_model(eps_lab) - sigma_lab) / R_sigma,
  with R_sigma = max - min of the lab stress (the lab stress range);
- strain misfit at matched stress: r_eps = (eps_model(sigma_lab) - eps_lab) / R_eps,
  with R_eps = max - min of the lab strain.

The model branch is interpolated; beyond its ends it is extended along its end
tangent (least squares over its last points), so a model that is too stiff
to reach the lab's strains is still measured smoothly.

**Headline error** = sqrt( integral r_sigma^2 |d eps| / integral |d eps| ), the
integral running along the lab's strain path over all branches: per branch the
RMS of the stress misfit at matched strain (trapezoid weights in strain, so the
lab's sampling density does not matter), the branches weighted by their strain
span. It is a fraction of the lab stress range: 0.01 = 1 %.

**Regions** (same measure, over the lab points in each):

- ``seating``: virgin loading below 5 % of the lab's largest stress (the toe);
- ``low``, ``mid``, ``high``: virgin loading at 5-30 %, 30-65 %, 65-100 % of it
  (a reload that passes the previous largest stress is virgin loading again);
- ``unloading``: unload branches;
- ``reloading``: reload branches below the largest stress reached before.

A region the lab curve does not visit has no error (None; null in JSON).

**Lateral error**: where model and lab both have ``lateral_stress_MPa``, the headline's
measure on it (RMS lateral stress misfit at matched strain over the lab's lateral stress
range); None otherwise. K0 itself is compared in the compression section.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from liggghts_oedo.analysis.compression import (
    CompressionComparison,
    analyse_compression,
    with_void_ratio,
)
from liggghts_oedo.analysis.curve import constrained_modulus
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.core.format import number
from liggghts_oedo.lab.format import (
    LATERAL,
    STRAIN,
    STRESS,
    LabTest,
    branch_ranges,
    lab_psd,
)
from liggghts_oedo.report.plots import (  # plt: pyplot on the headless backend plots chose
    _branches,
    e_log_stress,
    plt,
)

REGIONS = ("seating", "low", "mid", "high", "unloading", "reloading")
LEVELS = {"seating": (0.0, 0.05), "low": (0.05, 0.30), "mid": (0.30, 0.65), "high": (0.65, np.inf)}
END_FIT_POINTS = 12
STAGE_MISMATCH = 0.05   # stage targets of model and lab within 5 %: the same path


class ComparisonError(OedoError, ValueError):
    """Model and lab curves cannot be compared (different protocols...)."""


@dataclass
class Comparison:
    error: float                       # headline, fraction of the lab stress range
    regions: dict                      # region -> error (or None)
    strain_error: float                # same for the strain misfit at matched stress
    strain_regions: dict
    bias: dict                         # region -> weighted mean of r_sigma (+: model stiffer)
    initial_porosity: dict             # {"model", "lab"}
    constrained_modulus_MPa: dict      # {"model", "lab"}
    modulus_range_MPa: tuple
    normalisation: dict                # stress_range_MPa, strain_range
    points: pd.DataFrame               # per lab point: residuals, region, branch, weight
    branches: list = field(default_factory=list)     # per-branch summary dicts
    warnings: list = field(default_factory=list)
    model_curve: pd.DataFrame | None = None
    lab: LabTest | None = None
    label: str = "model"
    toe_corrected_error: float | None = None   # the error with the model's toe on the lab's
    toe: dict | None = None                    # stress_MPa, lab_strain, model_strain
    lateral_error: float | None = None         # the headline's measure on the lateral stress

    def to_json(self) -> dict:
        """The --json document: exactly error, regions, initial_porosity,
        constrained_modulus_MPa, compression and lateral_error."""
        return {"error": _num(self.error),
                "regions": {k: _num(v) for k, v in self.regions.items()},
                "initial_porosity": {k: _num(v) for k, v in self.initial_porosity.items()},
                "constrained_modulus_MPa": {k: _num(v) for k, v in
                                            self.constrained_modulus_MPa.items()},
                "compression": self.compression().to_json(),
                "lateral_error": _num(self.lateral_error)}

    def compression(self) -> CompressionComparison:
        """Cc, Cs, yield stresses, tangent modulus and K0 of model and lab, over the
        comparison's modulus range (computed when asked: calibrations compare often)."""
        lo, hi = self.modulus_range_MPa
        n_m, n_l = self.initial_porosity["model"], self.initial_porosity["lab"]
        model = self.model_curve
        if LATERAL in self.lab.curve and "K0" not in self.lab.curve and "K0" in model:
            # the lab's K0 is its lateral over its axial stress: the model's read alike,
            # not against the mean of its plates (they part with wall friction)
            model = model.drop(columns="K0")
        return CompressionComparison(
            analyse_compression(model, modulus_range=(lo * 1e6, hi * 1e6),
                                initial_void_ratio=None if n_m is None else n_m / (1 - n_m)),
            analyse_compression(self.lab.curve, modulus_range=(lo * 1e6, hi * 1e6),
                                initial_void_ratio=None if n_l is None else n_l / (1 - n_l)))

    def worst(self) -> dict:
        """The lab point with the largest stress misfit at matched strain."""
        p = self.points
        i = int(np.nanargmax(np.abs(p["stress_residual"].to_numpy())))
        row = p.iloc[i]
        return {"row": int(row["row"]), "branch": row["branch"], "region": row["region"],
                "strain": float(row[STRAIN]), "stress_lab_MPa": float(row[STRESS]),
                "stress_model_MPa": float(row["stress_model_MPa"]),
                "difference_MPa": float(row["stress_model_MPa"] - row[STRESS]),
                "residual": float(row["stress_residual"])}

    def describe(self) -> str:
        """A plain-text table: headline, regions, porosity and modulus side by side."""
        R = self.normalisation
        lines = [f"error {self.error:.2%} of the lab stress range ({R['stress_range_MPa']:.4g} MPa): "
                 "RMS stress misfit at matched strain along the strain path",
                 f"  (strain misfit at matched stress: {self.strain_error:.2%} of the lab strain "
                 f"range {R['strain_range']:.4g})"]
        if self.toe_corrected_error is not None and self.toe and self.toe["model_strain"] is not None:
            t = self.toe
            lines.append(f"  toe-corrected error {self.toe_corrected_error:.2%}: the model reaches "
                         f"{t['stress_MPa']:.3g} MPa at strain {t['model_strain']:.3%}, the lab at "
                         f"{t['lab_strain']:.3%} (a seating toe {t['model_strain'] - t['lab_strain']:+.3%}"
                         " longer in the model)")
        lines += [f"  {'region':<10} {'stress misfit':>13} {'strain misfit':>13}  model vs lab"]
        for name in REGIONS:
            e = self.regions[name]
            if e is None:
                lines.append(f"  {name:<10} {'-':>13} {'-':>13}  (not in the lab curve)")
                continue
            b = self.bias[name]
            word = "stiffer" if b > 0 else "softer"
            lines.append(f"  {name:<10} {e:>12.2%} {self.strain_regions[name]:>13.2%}  "
                         f"{word} by {abs(b):.2%} on average")
        n, M = self.initial_porosity, self.constrained_modulus_MPa
        lines.append(f"  initial porosity: model {number(n['model'], '.4f')}, lab {number(n['lab'], '.4f')}")
        lo, hi = self.modulus_range_MPa
        lines.append(f"  constrained modulus ({lo:g}-{hi:.4g} MPa secant, first loading): "
                     f"model {number(M['model'], '.1f')} MPa, lab {number(M['lab'], '.1f')} MPa")
        if self.lateral_error is not None:
            lines.append(f"  lateral stress misfit at matched strain: {self.lateral_error:.2%} of "
                         "the lab's lateral stress range")
        lines.append(self.compression().describe())
        w = self.worst()
        lines.append(f"  largest misfit: {w['branch']} branch ({w['region']}) at strain "
                     f"{w['strain']:.3%}: model {w['stress_model_MPa']:.4g} MPa, lab "
                     f"{w['stress_lab_MPa']:.4g} MPa ({w['difference_MPa']:+.3g} MPa, "
                     f"{w['residual']:+.1%} of the range)")
        lines += [f"  warning: {x}" for x in self.warnings]
        return "\n".join(lines)


def _num(v):
    return None if v is None or (isinstance(v, float) and not np.isfinite(v)) else float(v)


# ---------------------------------------------------------------------------
# one branch of the model as functions

def _end_slope(x: np.ndarray, y: np.ndarray) -> float:
    if len(x) < 2 or np.ptp(x) <= 0:
        return 0.0
    return float(np.polyfit(x, y, 1)[0])


class _Branch:
    """sigma(eps) and eps(sigma) of one model branch, extended along its end tangents."""

    def __init__(self, strain: np.ndarray, stress: np.ndarray, label: str):
        order = np.argsort(strain, kind="stable")
        self.e, self.s = strain[order], stress[order]
        m = int(min(max(3, len(self.e) // 5), END_FIT_POINTS))
        self.lo = (self.e[0], self.s[0], _end_slope(self.e[:m], self.s[:m]))
        self.hi = (self.e[-1], self.s[-1], _end_slope(self.e[-m:], self.s[-m:]))
        # eps(sigma) from the monotone envelope in test order (first crossing of a level)
        up = label != "unload"
        s_t = np.maximum.accumulate(stress) if up else np.minimum.accumulate(stress)
        e_t = strain
        if not up:
            s_t, e_t = s_t[::-1], e_t[::-1]
        self.env_s, self.env_e = s_t, e_t

    def stress_at(self, eps: np.ndarray) -> np.ndarray:
        out = np.interp(eps, self.e, self.s)
        for (e0, s0, k), mask in ((self.lo, eps < self.e[0]), (self.hi, eps > self.e[-1])):
            out[mask] = s0 + k * (eps[mask] - e0)
        return out

    def strain_at(self, sig: np.ndarray) -> np.ndarray:
        out = np.interp(sig, self.env_s, self.env_e)
        lo_s, hi_s = self.env_s[0], self.env_s[-1]
        for (e0, s0, k), mask in ((self.lo, sig < min(lo_s, hi_s)), (self.hi, sig > max(lo_s, hi_s))):
            if k > 0:
                out[mask] = e0 + (sig[mask] - s0) / k
        return out


def _trapezoid_weights(x: np.ndarray) -> np.ndarray:
    """Weights w_i with sum w_i f_i = trapezoid integral of f over sorted x."""
    n = len(x)
    if n < 2:
        return np.ones(n) * 1e-12
    order = np.argsort(x, kind="stable")
    xs = x[order]
    w = np.zeros(n)
    d = np.diff(xs)
    w[:-1] += d / 2
    w[1:] += d / 2
    out = np.empty(n)
    out[order] = w
    return np.maximum(out, 0.0)


def _wrms(r: np.ndarray, w: np.ndarray) -> float | None:
    ok = np.isfinite(r) & (w > 0)
    if not ok.any() or w[ok].sum() <= 0:
        return None
    return float(np.sqrt(np.sum(w[ok] * r[ok] ** 2) / np.sum(w[ok])))


def _wmean(r, w):
    ok = np.isfinite(r) & (w > 0)
    return float(np.sum(w[ok] * r[ok]) / np.sum(w[ok])) if ok.any() and w[ok].sum() > 0 else 0.0


# ---------------------------------------------------------------------------
# the toe

TOE_FRACTION = 0.2        # toe reference: 20 % of the lab's peak stress ...
TOE_FIRST_FRACTION = 0.5  # ... and at most half the first loading's peak


@dataclass(frozen=True)
class Toe:
    """Where the toe ends: the reference stress (MPa) and the lab's strain there."""
    stress_MPa: float
    lab_strain: float


def toe_reference(lab: LabTest) -> Toe:
    """The toe reference of a lab curve: stress 20 % of the peak (at most half the
    first loading's peak), and the lab's strain there from a straight-line fit of
    strain against stress over the first-loading points within 0.6-1.5 x that
    stress (measurement noise averaged out)."""
    a, b, _ = lab.branches()[0]
    s = lab.curve[STRESS].to_numpy()[a:b]
    e = lab.curve[STRAIN].to_numpy()[a:b]
    ref = min(TOE_FRACTION * float(lab.curve[STRESS].max()), TOE_FIRST_FRACTION * float(s.max()))
    m = (s > 0.6 * ref) & (s < 1.5 * ref)
    if m.sum() >= 3:
        eps = float(np.polyval(np.polyfit(s[m], e[m], 1), ref))
    else:
        eps = float(np.interp(ref, np.maximum.accumulate(s), e))
    return Toe(ref, eps)


def model_toe_strain(curve: pd.DataFrame, stress_MPa: float) -> tuple[float, int] | None:
    """(strain, row) where the model's first loading first reaches ``stress_MPa``."""
    first = curve["stage"].to_numpy() <= 1
    s = np.maximum.accumulate(curve[STRESS].to_numpy(float)[first])
    e = curve[STRAIN].to_numpy(float)[first]
    above = np.nonzero(s >= stress_MPa)[0]
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(e[0]), 0
    return float(np.interp(stress_MPa, s[i - 1:i + 1], e[i - 1:i + 1])), i


def align_toe(curve: pd.DataFrame, toe: Toe, scale: float = 1.0) -> pd.DataFrame:
    """The model curve with its toe mapped onto the lab's: the first loading up to
    the toe stress stretched to end at the lab's toe strain, every later strain
    shifted with it (and the strain gained beyond the toe multiplied by ``scale``).
    A model that never leaves the toe is returned with its strains x scale."""
    out = curve.copy()
    e = out[STRAIN].to_numpy(float)
    at = model_toe_strain(curve, toe.stress_MPa)
    if at is None:
        out[STRAIN] = e * scale
        return out
    em, i = at
    new = np.empty_like(e)
    new[:i] = e[:i] * (toe.lab_strain / em if em > 0 else 1.0)
    new[i:] = toe.lab_strain + (e[i:] - em) * scale
    out[STRAIN] = new
    return out


# ---------------------------------------------------------------------------

def _model_parts(model):
    """(curve, initial porosity, case or None) from a Result or a curve DataFrame."""
    if isinstance(model, pd.DataFrame):
        curve = model
        return curve, (float(curve["porosity"].iloc[0]) if "porosity" in curve else None), None
    if hasattr(model, "require_valid"):
        model.require_valid()   # an invalid run is not judged unless the command accepts it
    curve = model.curve
    n0 = model.summary.get("initial_porosity") if getattr(model, "summary", None) else None
    return curve, n0, getattr(model, "case", None)


def compare(model, lab: LabTest, *, modulus_range=None, label: str | None = None,
            toe_corrected: bool = True) -> Comparison:
    """Compare a model (simulation Result, or a curve DataFrame with axial_strain,
    axial_stress_MPa, stage, branch) with a lab test.

    modulus_range: (lo, hi) Pa of the secant constrained modulus (default: the
    case's analysis.modulus_stress_range, else 2-10 MPa), capped at the lower
    of the two first-loading peaks so both moduli cover the same range.
    toe_corrected: also measure the error with the model's toe mapped onto the
    lab's (``align_toe``), reported beside the headline as ``toe_corrected_error``.
    """
    curve, n_model, case = _model_parts(model)
    cell = cell_mismatch(case, lab)
    warnings = _path_warnings(case, lab) + ([cell] if cell else [])
    m_br = branch_ranges(curve["stage"].to_numpy(), curve["branch"].to_numpy())
    l_br = lab.branches()
    warnings += _branch_warnings(m_br, l_br, lab)
    matched = _match(curve, lab, m_br, l_br)
    points, used = _points(lab.curve, matched)
    rs_u, re_u, w_u = (points["stress_residual"].to_numpy(),
                       points["strain_residual"].to_numpy(), points["weight"].to_numpy())
    regions, strain_regions, bias = _by_region(points)
    lo, hi = _modulus_range(modulus_range, case, lab.curve, curve, l_br, m_br)
    M = {"model": None, "lab": None}
    if hi > lo:
        M["model"] = constrained_modulus(curve, lo, hi)["secant_MPa"]
        M["lab"] = constrained_modulus(lab.curve, lo, hi)["secant_MPa"]
    err = _wrms(rs_u, w_u)
    toe_info, toe_err = _toe_error(curve, lab, (lo, hi)) if toe_corrected else (None, None)
    return Comparison(
        error=err if err is not None else float("nan"), regions=regions,
        strain_error=_wrms(re_u, w_u) or float("nan"), strain_regions=strain_regions, bias=bias,
        initial_porosity={"model": n_model, "lab": lab.initial_porosity},
        constrained_modulus_MPa=M, modulus_range_MPa=(lo / 1e6, hi / 1e6),
        normalisation={"stress_range_MPa": matched.stress_range, "strain_range":
                       matched.strain_range},
        points=points, branches=matched.branches, warnings=warnings, model_curve=curve, lab=lab,
        label=label or (case.name if case is not None else "model"),
        toe_corrected_error=toe_err, toe=toe_info,
        lateral_error=_lateral_error(matched, lab.curve, used))


def _branch_warnings(m_br: list, l_br: list, lab: LabTest) -> list[str]:
    """Refuse a model with fewer branches than the lab; say so when it has more."""
    if len(m_br) < len(l_br):
        raise ComparisonError(
            f"the model curve has {len(m_br)} branch(es) and the lab curve {len(l_br)} "
            f"(lab stages: {', '.join(lab.stage_labels())}): run the case with the lab's "
            "stages (case-from-lab, or --set test.stages=...)")
    if len(m_br) > len(l_br):
        return [(f"the model has {len(m_br)} branches, the lab {len(l_br)}: "
                 f"only the first {len(l_br)} are compared")]
    return []


@dataclass
class _Matched:
    """The model at the lab's points, branch k of the model at branch k of the lab;
    NaN (and no branch) at lab points beyond the model's branches."""
    stress: np.ndarray           # model stress at the lab strain
    strain: np.ndarray           # model strain at the lab stress
    lateral: np.ndarray | None   # model lateral stress at the lab strain
    weight: np.ndarray           # trapezoid weight in strain
    region: np.ndarray
    branch: np.ndarray
    branches: list               # per-branch summary dicts
    stress_range: float          # of the lab, MPa
    strain_range: float          # of the lab


def _match(curve: pd.DataFrame, lab: LabTest, m_br: list, l_br: list) -> _Matched:
    """Each model branch interpolated at its lab branch's points, the points' regions."""
    lab_c = lab.curve
    e_lab, s_lab = lab_c[STRAIN].to_numpy(float), lab_c[STRESS].to_numpy(float)
    e_mod, s_mod = curve[STRAIN].to_numpy(float), curve[STRESS].to_numpy(float)
    lateral = LATERAL in curve and LATERAL in lab_c
    h_mod = curve[LATERAL].to_numpy(float) if lateral else None
    n = len(lab_c)
    out = _Matched(np.full(n, np.nan), np.full(n, np.nan),
                   np.full(n, np.nan) if lateral else None, np.zeros(n),
                   np.empty(n, dtype=object), np.empty(n, dtype=object), [],
                   float(s_lab.max() - s_lab.min()), float(e_lab.max() - e_lab.min()))
    s_top = float(s_lab.max())
    prior_max = 0.0
    for k, ((la, lb, lname), (ma, mb, mname)) in enumerate(zip(l_br, m_br), start=1):
        if lname != mname:
            raise ComparisonError(f"branch {k} is {lname!r} in the lab and {mname!r} in the "
                                  "model: the protocols differ")
        fn = _Branch(e_mod[ma:mb], s_mod[ma:mb], mname)
        el, sl = e_lab[la:lb], s_lab[la:lb]
        out.stress[la:lb] = fn.stress_at(el)
        out.strain[la:lb] = fn.strain_at(sl)
        if lateral:
            out.lateral[la:lb] = _Branch(e_mod[ma:mb], h_mod[ma:mb], mname).stress_at(el)
        out.weight[la:lb] = _trapezoid_weights(el)
        out.branch[la:lb] = lname
        out.region[la:lb] = _regions(lname, sl, prior_max, s_top)
        rs = (out.stress[la:lb] - sl) / out.stress_range
        re = (out.strain[la:lb] - el) / out.strain_range
        out.branches.append({"branch": k, "label": lname, "lab_rows": [la, lb],
                             "strain_span": float(np.ptp(el)),
                             "stress_error": _wrms(rs, out.weight[la:lb]),
                             "strain_error": _wrms(re, out.weight[la:lb]),
                             "model_strain_range": [float(fn.e[0]), float(fn.e[-1])]})
        prior_max = max(prior_max, float(sl.max()))
    return out


def _regions(name: str, stress: np.ndarray, prior_max: float, top: float) -> list[str]:
    """The region of each lab point of one branch (see the module doc)."""
    if name == "unload":
        return ["unloading"] * len(stress)
    out = []
    for s in stress:
        if name == "reload" and s < prior_max:
            out.append("reloading")
        else:
            x = max(s / top, 0.0)
            out.append(next(r for r, (a, b) in LEVELS.items() if a <= x < b))
    return out


def _points(lab_c: pd.DataFrame, m: _Matched) -> tuple[pd.DataFrame, np.ndarray]:
    """Per lab point on a compared branch: residuals, weight, branch, region; and the
    mask of those points among all the lab's."""
    e_lab, s_lab = lab_c[STRAIN].to_numpy(float), lab_c[STRESS].to_numpy(float)
    points = pd.DataFrame({"row": np.arange(len(lab_c)), STRAIN: e_lab, STRESS: s_lab,
                           "stress_model_MPa": m.stress, "strain_model": m.strain,
                           "stress_residual": (m.stress - s_lab) / m.stress_range,
                           "strain_residual": (m.strain - e_lab) / m.strain_range,
                           "weight": m.weight, "branch": m.branch, "region": m.region})
    used = np.array([b is not None for b in m.branch])
    return points[used].reset_index(drop=True), used


def _by_region(points: pd.DataFrame) -> tuple[dict, dict, dict]:
    """Stress error, strain error and stress bias of each region (None where absent)."""
    rs, re = points["stress_residual"].to_numpy(), points["strain_residual"].to_numpy()
    w, reg = points["weight"].to_numpy(), points["region"].to_numpy()
    regions, strain_regions, bias = {}, {}, {}
    for name in REGIONS:
        m = reg == name
        regions[name] = _wrms(rs[m], w[m]) if m.any() else None
        strain_regions[name] = _wrms(re[m], w[m]) if m.any() else None
        bias[name] = _wmean(rs[m], w[m]) if m.any() else None
    return regions, strain_regions, bias


def _modulus_range(given, case, lab_c: pd.DataFrame, curve: pd.DataFrame, l_br: list,
                   m_br: list) -> tuple[float, float]:
    """(lo, hi) Pa of the secant modulus, hi capped at both first-loading peaks."""
    lo, hi = given or (case["analysis.modulus_stress_range"] if case is not None
                       else (2e6, 10e6))
    lab_first = float(lab_c[STRESS].to_numpy(float)[l_br[0][0]:l_br[0][1]].max()) * 1e6
    mod_first = float(curve[STRESS].to_numpy(float)[m_br[0][0]:m_br[0][1]].max()) * 1e6
    return lo, min(hi, lab_first, mod_first)


def _lateral_error(m: _Matched, lab_c: pd.DataFrame, used: np.ndarray) -> float | None:
    """The headline's measure on the lateral stress, when model and lab both have it."""
    if m.lateral is None:
        return None
    h_lab = lab_c[LATERAL].to_numpy(float)
    R_h = float(h_lab.max() - h_lab.min())
    if not R_h > 0:
        return None
    return _wrms(((m.lateral - h_lab) / R_h)[used], m.weight[used])


def _toe_error(curve: pd.DataFrame, lab: LabTest, modulus_range) -> tuple[dict, float]:
    """Where the toes end, and the error with the model's toe mapped onto the lab's."""
    toe = toe_reference(lab)
    at = model_toe_strain(curve, toe.stress_MPa)
    info = {"stress_MPa": toe.stress_MPa, "lab_strain": toe.lab_strain,
            "model_strain": at[0] if at else None}
    return info, compare(align_toe(curve, toe), lab, modulus_range=modulus_range,
                         toe_corrected=False).error


def _path_warnings(case, lab: LabTest) -> list[str]:
    if case is None:
        return []
    ms, ls = case.stages, lab.stages
    same = len(ms) >= len(ls) and all(
        a.direction == b.direction and a.kind == "stress" and
        abs(a.target - b.target) <= STAGE_MISMATCH * max(b.target, 1e5)
        for a, b in zip(ms, ls))
    if same:
        return []
    return [f"the case's stages ({', '.join(s.label() for s in ms)}) are not the lab's "
            f"({', '.join(lab.stage_labels())}): not the same stress path"]


CELL_MISMATCH = 0.05    # relative difference in cell width (in d50) worth a word


def cell_mismatch(case, lab: LabTest) -> str | None:
    """Plain words when the lab states a cell that is wider or narrower, in particle
    diameters, than the model's: the loose layer at the wall is a larger share of a
    narrower cell, so porosity and stiffness differ for a reason no contact parameter or
    effect holds, and a fitted one may stand in for the cell."""
    D_lab = lab.specimen.get("diameter_m")
    if case is None or D_lab is None:
        return None
    d_model = case.psd.percentile_diameter(50)
    d_lab = lab_psd(lab.particles, case).percentile_diameter(50)
    w_lab, w_model = D_lab / d_lab, case["specimen.cell_diameter"] / d_model
    if abs(w_model / w_lab - 1) <= CELL_MISMATCH:
        return None
    return (f"the lab's cell is {D_lab * 1e3:.4g} mm across ({w_lab:.1f} d50), the model's "
            f"{case['specimen.cell_diameter'] * 1e3:.4g} mm ({w_model:.1f} d50): the wall's "
            f"loose layer weighs {'more' if w_model < w_lab else 'less'} in the model, so "
            "porosity and stiffness differ for a reason no fitted parameter or effect holds "
            "(case-from-lab gives the model the lab's cell up to --max-particles, and a "
            "narrower one, with this difference, beyond)")


def same_stress_path(case, lab: LabTest) -> bool:
    return not _path_warnings(case, lab)


# ---------------------------------------------------------------------------
# the picture

REGION_COLOURS = {"seating": "#d9d9d9", "low": "#c6dbef", "mid": "#9ecae1", "high": "#6baed6",
                  "unloading": "#fdd0a2", "reloading": "#c7e9c0"}


def plot_comparison(cmps, path, title: str = ""):
    """Lab and model curves overlaid (top); the stress misfit at matched strain
    along the test (bottom), the regions shaded. ``cmps``: one Comparison or a
    list (e.g. before and after calibration), all against the same lab test."""
    cmps = cmps if isinstance(cmps, (list, tuple)) else [cmps]
    lab = cmps[0].lab
    fig, (ax, axr) = plt.subplots(2, 1, figsize=(7.2, 7.6), height_ratios=[3, 2])
    lc = lab.curve
    ax.plot(lc[STRAIN] * 100, lc[STRESS], "k.", ms=2.5, label=f"lab ({lab.name})", zorder=3)
    for i, c in enumerate(cmps):
        mc = c.model_curve.assign(axial_strain_pct=c.model_curve[STRAIN] * 100)
        _branches(ax, mc, "axial_strain_pct", STRESS, f"{c.label}: error {c.error:.2%}",
                  color=f"C{i}", lw=1.4)
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("axial stress (MPa)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    c0 = cmps[-1]
    txt = (f"initial porosity: model {number(c0.initial_porosity['model'], '.4f')}, lab "
           f"{number(c0.initial_porosity['lab'], '.4f')}\nconstrained modulus "
           f"({c0.modulus_range_MPa[0]:g}-{c0.modulus_range_MPa[1]:.3g} MPa): model "
           f"{number(c0.constrained_modulus_MPa['model'], '.0f')}, lab "
           f"{number(c0.constrained_modulus_MPa['lab'], '.0f')} MPa")
    ax.text(0.98, 0.03, txt, transform=ax.transAxes, ha="right", va="bottom", fontsize=7.5,
            bbox=dict(fc="white", ec="0.7", alpha=0.9))
    # bottom: residual against the lab row order, expressed as strain path travelled
    p = c0.points
    path_x = np.r_[0, np.cumsum(np.abs(np.diff(p[STRAIN].to_numpy())))] * 100
    regs = p["region"].to_numpy()
    cuts = np.r_[0, np.nonzero(regs[1:] != regs[:-1])[0] + 1, len(regs)]
    labelled = set()
    for a, b in zip(cuts[:-1], cuts[1:]):
        r = regs[a]
        x0 = path_x[a]
        x1 = path_x[min(b, len(path_x) - 1)]
        axr.axvspan(x0, x1, color=REGION_COLOURS[r], alpha=0.6, lw=0,
                    label=None if r in labelled else f"{r} {number(c0.regions[r], '.1%')}")
        labelled.add(r)
    for i, c in enumerate(cmps):
        axr.plot(path_x[:len(c.points)], c.points["stress_residual"] * 100, "-", color=f"C{i}",
                 lw=1.0)
    axr.axhline(0, color="k", lw=0.8)
    axr.set_xlabel("strain path travelled by the lab test (%): loading, unloading, reloading in order")
    axr.set_ylabel("model - lab stress\n(% of lab stress range)")
    axr.grid(alpha=0.3)
    axr.legend(fontsize=7, ncol=3, loc="best", title="region: error", title_fontsize=7)
    fig.suptitle(title or f"{c0.label} against lab {lab.name}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_compression(cmp: Comparison, path, title: str = ""):
    """Model and lab on one e-log sigma' figure, with their tangent moduli."""
    both = cmp.compression()
    n_m, n_l = cmp.initial_porosity["model"], cmp.initial_porosity["lab"]
    return e_log_stress(
        {cmp.label: (with_void_ratio(cmp.model_curve, None if n_m is None else n_m / (1 - n_m)),
                     both.model),
         "lab": (with_void_ratio(cmp.lab.curve, None if n_l is None else n_l / (1 - n_l)),
                 both.lab)},
        path, title=title or f"{cmp.label} against lab {cmp.lab.name}")
