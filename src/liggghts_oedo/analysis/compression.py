"""Compression-curve quantities of an oedometer curve, as a soil or proppant lab reports them.

Pure functions of a curve DataFrame (``axial_strain``, ``axial_stress_MPa``, ``stage``,
``branch``, and ``void_ratio`` or ``porosity``, or an initial void ratio), a model run's or a
lab's alike. Branches are the contiguous stages of the protocol (``core.columns.branch_ranges``); the
virgin branch is the first loading. x = log10 of the vertical stress in MPa throughout.

- **Cc**: -de/dx, least squares over the first-loading points in the last half log cycle it
  reaches, [peak / 10**0.5, peak] (the virgin compression line, VCL).
- **Cs**: -de/dx (positive: e rises as the stress falls), least squares over every point of
  each unload branch, its stress range reported.
- **Yield stress**, on the first loading, both constructions on the same VCL:
  Casagrande (the point of largest curvature of the e-x curve smoothed over
  +-CURVATURE_HALF_WIDTH decades, searched at least that far inside the branch, and above
  the stress where the record's own noise moves x by a quarter of that, and placed
  between grid points by a parabola through the largest three; the bisector of the
  horizontal and the tangent there, both from the standard smoothing, meets the VCL, in
  units of e and decades) and Pacheco Silva (the VCL meets the horizontal through the
  initial void ratio; down to the curve; across to the VCL).
- **Tangent constrained modulus** M(sigma) = d sigma/d eps = sigma ln10 / (d eps/dx), with
  d eps/dx from the smoother, on a grid every GRID_STEP decades of each branch.
- **K0** = sigma_h / sigma_v along each branch (smoothed the same way) and on the first
  loading over the modulus range: the mean ratio and the incremental d sigma_h/d sigma_v.
  From a ``K0`` column or ``lateral_stress_MPa``; absent (None) when the curve has neither.

The smoother: a local quadratic least-squares fit in x with tricube weights over a window
of +-SMOOTH_HALF_WIDTH decades (LOESS of degree 2), trusted where the window holds at least
MIN_WINDOW_POINTS points spanning at least one half-width. A branch's grid (multiples of
GRID_STEP decades) runs from the median of its MIN_WINDOW_POINTS lowest stresses to the
median of its highest ones, so a few noisy points near zero stress do not stretch it over
decades the test never resolved.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from liggghts_oedo.analysis.curve import constrained_modulus
from liggghts_oedo.core.columns import LATERAL, STRAIN, STRESS, branch_ranges
from liggghts_oedo.core.format import MISSING, number

SMOOTH_HALF_WIDTH = 0.1     # decades of stress
CURVATURE_HALF_WIDTH = 0.25  # decades: a second derivative needs a wider window
MIN_WINDOW_POINTS = 5
GRID_STEP = 0.05            # decades between the reported points of a curve
CC_SPAN = 0.5               # decades: Cc over the last half log cycle of the first loading
MIN_CC = 1e-6               # a flatter VCL (round-off on a flat curve) gives no yield stress
MIN_CURVATURE = 1e-6        # per decade^2: below it a first loading is straight (round-off)
RESOLVED_FRACTION = 0.25    # Casagrande searches where noise moves log stress by at most
                            # this share of its curvature window
SMOOTHING = (f"local quadratic least squares in log10(stress), tricube weights over "
             f"+-{SMOOTH_HALF_WIDTH:g} decade, reported every {GRID_STEP:g} decade; "
             f"Casagrande's curvature over +-{CURVATURE_HALF_WIDTH:g} decade")


# ---------------------------------------------------------------------------
# building blocks

def local_fit(x, y, at, half_width: float = SMOOTH_HALF_WIDTH):
    """Smoothed value, slope and second derivative of y(x) at the points ``at``.

    A quadratic fitted by weighted least squares (tricube weights) to the points within
    ``half_width`` of each point; NaN where the window holds fewer than MIN_WINDOW_POINTS
    points or they span less than one half-width.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    at = np.atleast_1d(np.asarray(at, float))
    out = np.full((3, len(at)), np.nan)
    for k, x0 in enumerate(at):
        u = (x - x0) / half_width
        m = np.abs(u) < 1
        if m.sum() < MIN_WINDOW_POINTS or np.ptp(x[m]) < half_width:
            continue
        w = (1 - np.abs(u[m]) ** 3) ** 3
        d = x[m] - x0
        A = np.stack([np.ones_like(d), d, d * d], axis=1) * np.sqrt(w)[:, None]
        c, *_ = np.linalg.lstsq(A, y[m] * np.sqrt(w), rcond=None)
        out[:, k] = c[0], c[1], 2 * c[2]
    return out[0], out[1], out[2]


NO_VOID_RATIO = "no void_ratio or porosity column and no initial porosity"


def void_ratio(curve: pd.DataFrame, initial_void_ratio: float | None = None):
    """(void ratio per row, where it came from), or (None, reason).

    From the ``void_ratio`` column, else ``porosity``, else the initial void ratio and
    the strain: in uniaxial strain the solid volume is fixed, so e = e0 - (1 + e0) eps.
    """
    if "void_ratio" in curve:
        return curve["void_ratio"].to_numpy(float), "void_ratio column"
    if "porosity" in curve:
        n = curve["porosity"].to_numpy(float)
        return n / (1 - n), "porosity column"
    if initial_void_ratio is not None:
        e0 = float(initial_void_ratio)
        return e0 - (1 + e0) * curve[STRAIN].to_numpy(float), "initial void ratio and strain"
    return None, NO_VOID_RATIO


def with_void_ratio(curve: pd.DataFrame, initial_void_ratio: float | None = None) -> pd.DataFrame:
    """The curve with a void_ratio column wherever ``void_ratio`` can find one."""
    e, _ = void_ratio(curve, initial_void_ratio)
    return curve if e is None or "void_ratio" in curve else curve.assign(void_ratio=e)


@dataclass(frozen=True)
class Line:
    """e = e_mean + slope (x - x_mean), fitted over [lo, hi] MPa."""
    slope: float
    x_mean: float
    e_mean: float
    range_MPa: tuple
    points: int

    def x_at(self, e: float) -> float:
        return self.x_mean + (e - self.e_mean) / self.slope


def fit_line(x, e, lo_MPa: float, hi_MPa: float) -> Line | None:
    """Least-squares line of e against x over the points with stress in [lo, hi] MPa."""
    x, e = np.asarray(x, float), np.asarray(e, float)
    m = (x >= math.log10(lo_MPa) - 1e-12) & (x <= math.log10(hi_MPa) + 1e-12)
    if m.sum() < 3 or np.ptp(x[m]) <= 0:
        return None
    slope = float(np.polyfit(x[m], e[m], 1)[0])
    return Line(slope, float(x[m].mean()), float(e[m].mean()), (lo_MPa, hi_MPa), int(m.sum()))


def casagrande_point(x_p: float, e_p: float, tangent: float, vcl: Line) -> float | None:
    """x where the bisector of the horizontal through (x_p, e_p) and the tangent of slope
    ``tangent`` there meets the VCL; None when the bisector is not flatter than the VCL
    (the two never meet, or meet on the wrong side)."""
    bisector = math.tan(math.atan(tangent) / 2)
    if not bisector > vcl.slope:
        return None
    return (vcl.e_mean - e_p - vcl.slope * vcl.x_mean + bisector * x_p) / (bisector - vcl.slope)


def _grid(x) -> np.ndarray:
    xs = np.sort(x)
    k = min(MIN_WINDOW_POINTS, len(xs))
    lo, hi = float(np.median(xs[:k])), float(np.median(xs[-k:]))
    a, b = math.ceil(lo / GRID_STEP - 1e-9), math.floor(hi / GRID_STEP + 1e-9)
    return GRID_STEP * np.arange(a, max(b, a + 1) + 1)


def _positive(curve: pd.DataFrame, a: int, b: int) -> np.ndarray:
    """Row indices in [a, b) with a positive stress (log10 needs one)."""
    s = curve[STRESS].to_numpy(float)[a:b]
    return a + np.nonzero(s > 0)[0]


def _clean(values) -> list:
    return [None if not np.isfinite(v) else float(v) for v in values]


# ---------------------------------------------------------------------------
# the result

@dataclass
class Swelling:
    """Cs of one unload branch (branch number in test order, from 1)."""
    branch: int
    Cs: float | None
    range_MPa: tuple
    points: int


@dataclass
class BranchCurve:
    """A quantity along one branch on the stress grid (None where not resolved)."""
    branch: int
    label: str
    stress_MPa: list
    values: list


@dataclass
class K0Result:
    source: str                         # "K0 column" or "lateral_stress_MPa / axial_stress_MPa"
    virgin_mean: float | None           # mean sigma_h/sigma_v on the first loading, modulus range
    virgin_incremental: float | None    # d sigma_h / d sigma_v there (least squares)
    range_MPa: tuple
    branches: list                      # BranchCurve of K0


@dataclass
class CompressionCurve:
    """The compression quantities of one curve (stresses in MPa)."""
    void_ratio_source: str
    Cc: float | None = None
    Cc_range_MPa: tuple | None = None
    swelling: list = field(default_factory=list)          # Swelling per unload branch
    yield_casagrande_MPa: float | None = None
    yield_pacheco_silva_MPa: float | None = None
    max_curvature_MPa: float | None = None                # Casagrande's construction point
    modulus_range_MPa: tuple = (2.0, 10.0)
    secant_modulus_MPa: float | None = None
    tangent_modulus_at_MPa: float | None = None           # mid-range stress
    tangent_modulus_MPa: float | None = None              # M there
    modulus_curves: list = field(default_factory=list)    # BranchCurve of M (MPa)
    K0: K0Result | None = None
    notes: list = field(default_factory=list)

    def scalars(self) -> dict:
        """The headline numbers, one value each (Cs: one per unload branch), the ones a
        comparison sets side by side."""
        return {"Cc": self.Cc, "Cs": [s.Cs for s in self.swelling],
                "yield_casagrande_MPa": self.yield_casagrande_MPa,
                "yield_pacheco_silva_MPa": self.yield_pacheco_silva_MPa,
                "secant_modulus_MPa": self.secant_modulus_MPa,
                "tangent_modulus_MPa": self.tangent_modulus_MPa,
                "K0_virgin": self.K0.virgin_mean if self.K0 else None}

    def ranges(self) -> dict:
        """The stress ranges (MPa) the scalars were taken over."""
        return {"Cc_range_MPa": self.Cc_range_MPa,
                "Cs_range_MPa": [s.range_MPa for s in self.swelling],
                "modulus_range_MPa": self.modulus_range_MPa,
                "tangent_modulus_at_MPa": self.tangent_modulus_at_MPa}

    def to_json(self) -> dict:
        d = asdict(self)
        d["smoothing"] = SMOOTHING
        for c in d["modulus_curves"]:
            c["M_MPa"] = c.pop("values")
        if d["K0"]:
            for c in d["K0"]["branches"]:
                c["K0"] = c.pop("values")
        return _jsonable(d)

    def describe(self) -> str:
        """A few lines for the printed result."""
        f = number
        lines = [f"  compression (no void ratio: {NO_VOID_RATIO}):"
                 if self.void_ratio_source == NO_VOID_RATIO else
                 f"  compression (void ratio from the {self.void_ratio_source}):"]
        if self.Cc is not None:
            lo, hi = self.Cc_range_MPa
            lines.append(f"    Cc {f(self.Cc, '.4f')} (first loading, {lo:.3g}-{hi:.3g} MPa)")
        for s in self.swelling:
            lines.append(f"    Cs {f(s.Cs, '.4f')} (branch {s.branch}, unload "
                         f"{s.range_MPa[1]:.3g} -> {s.range_MPa[0]:.3g} MPa)")
        if self.Cc is not None:
            lines.append(f"    yield stress: Casagrande {f(self.yield_casagrande_MPa, '.3g')} MPa, "
                         f"Pacheco Silva {f(self.yield_pacheco_silva_MPa, '.3g')} MPa")
        lo, hi = self.modulus_range_MPa
        lines.append(f"    constrained modulus {lo:g}-{hi:.3g} MPa: secant "
                     f"{f(self.secant_modulus_MPa, '.1f')} MPa, tangent "
                     f"{f(self.tangent_modulus_MPa, '.1f')} MPa at "
                     f"{f(self.tangent_modulus_at_MPa, '.3g')} MPa")
        if self.K0 is None:
            lines.append("    K0: absent (no lateral stress in the curve)")
        else:
            lines.append(f"    K0 {f(self.K0.virgin_mean, '.3f')} (first loading {lo:g}-{hi:.3g} "
                         f"MPa; incremental {f(self.K0.virgin_incremental, '.3f')})")
        lines += [f"    note: {n}" for n in self.notes]
        return "\n".join(lines)


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    return o


# ---------------------------------------------------------------------------
# the analysis

def compression_index(x, e) -> Line | None:
    """The VCL of a first loading (x, e): the last CC_SPAN decades it reaches."""
    if len(x) < 3:
        return None
    hi = 10 ** float(np.max(x))
    return fit_line(x, e, hi / 10 ** CC_SPAN, hi)


def _vertex(y, i) -> float:
    """Offset (in grid steps, within +-1/2) of the vertex of the parabola through
    y[i-1], y[i], y[i+1]: the maximum between grid points."""
    if i == 0 or i + 1 >= len(y) or not np.all(np.isfinite(y[i - 1:i + 2])):
        return 0.0
    a, b, c = y[i - 1], y[i], y[i + 1]
    den = a - 2 * b + c
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den < 0 else 0.0


def stress_noise(stress) -> float:
    """The standard deviation of a stress record's additive noise (MPa), from the second
    differences of log stress in row order (a robust median): they vanish on a record
    sampled evenly in time or in log stress, and noise of standard deviation sd gives them
    one of sqrt(6) sd / (sigma ln 10) at stress sigma. Positive stresses only."""
    s = np.asarray(stress, float)
    s = s[s > 0]
    if s.size < MIN_WINDOW_POINTS:
        return 0.0
    x = np.log10(s)
    d2 = np.abs(x[2:] - 2 * x[1:-1] + x[:-2]) * s[1:-1] * math.log(10)
    return float(1.4826 * np.median(d2) / math.sqrt(6))


def resolved_from(noise_MPa: float) -> float:
    """The lowest stress (MPa) whose log10 the noise moves by at most RESOLVED_FRACTION of
    Casagrande's curvature window: below it the e-log stress curve's bend is noise's."""
    return noise_MPa / (math.log(10) * RESOLVED_FRACTION * CURVATURE_HALF_WIDTH)


def yield_stresses(x, e, vcl: Line, noise_MPa: float = 0.0
                   ) -> tuple[float | None, float | None, float | None, list]:
    """(Casagrande, Pacheco Silva, max-curvature stress, notes) of a first loading, MPa;
    ``noise_MPa`` the stress's noise (:func:`stress_noise`), which bounds Casagrande's
    search from below (:func:`resolved_from`)."""
    if not vcl.slope < -MIN_CC:
        return None, None, None, ["the void ratio does not fall on the first loading's last "
                                  "half log cycle: no yield stress"]
    notes = []
    grid = _grid(x)
    h = CURVATURE_HALF_WIDTH
    val, slope, curv = local_fit(x, e, grid, h)
    kappa = -curv / (1 + slope ** 2) ** 1.5
    start = grid[0] + h
    lowest = math.log10(resolved_from(noise_MPa)) if noise_MPa > 0 else -math.inf
    if lowest > start:
        start = lowest
        notes.append(f"Casagrande's point is searched from {10 ** start:.3g} MPa, where the "
                     f"stress's noise ({noise_MPa:.2g} MPa) moves log stress by at most "
                     f"{RESOLVED_FRACTION:g} of the curvature window")
    inside = (grid >= start - 1e-9) & (grid <= grid[-1] - h + 1e-9) & np.isfinite(kappa)
    casa = xp = None
    if inside.any() and not np.nanmax(np.where(inside, kappa, -np.inf)) > MIN_CURVATURE:
        notes.append("the first loading is straight in e-log stress: no bend for Casagrande's "
                     "construction")
    elif inside.any():
        i = int(np.nanargmax(np.where(inside, kappa, -np.inf)))
        xp = float(grid[i]) + _vertex(kappa, i) * GRID_STEP
        # the construction on the narrower smoothing: closer to the curve at a sharp bend
        v, t, _ = local_fit(x, e, [xp])
        if not np.isfinite(v[0]):
            v, t = val[i:i + 1], slope[i:i + 1]
        casa = casagrande_point(xp, float(v[0]), float(t[0]), vcl)
        if xp > grid[-1] - h - GRID_STEP / 2:
            notes.append("the curvature of e-log stress grows to the end of the first loading: "
                         "no yield within it; Casagrande's point is at its end")
    else:
        notes.append("the first loading is too short or too sparse for Casagrande's construction")
    e0 = float(e[0])
    xa = vcl.x_at(e0)
    pacheco = None
    if xa <= float(np.max(x)):
        if xa <= float(np.min(x)):
            e_b = e0
        else:
            e_b = float(local_fit(x, e, [xa])[0][0])
            if not np.isfinite(e_b):
                e_b = float(np.interp(xa, np.sort(x), e[np.argsort(x)]))
        pacheco = 10 ** vcl.x_at(e_b)
    return (None if casa is None else 10 ** casa, pacheco,
            None if xp is None else 10 ** xp, notes)


def analyse_compression(curve: pd.DataFrame, *, initial_void_ratio: float | None = None,
                        modulus_range=(2e6, 10e6)) -> CompressionCurve:
    """All compression quantities of one curve.

    modulus_range: (lo, hi) Pa of the constrained modulus, capped at the first loading's
    peak: the secant over it (analysis.curve.constrained_modulus), the tangent at its mid
    stress beside it, and K0 over it.
    """
    e, source = void_ratio(curve, initial_void_ratio)
    out = CompressionCurve(void_ratio_source=source)
    s = curve[STRESS].to_numpy(float)
    eps = curve[STRAIN].to_numpy(float)
    branches = branch_ranges(curve["stage"].to_numpy(), curve["branch"].to_numpy())
    if e is None:
        out.notes.append(f"no void ratio ({source}): Cc, Cs and yield stresses not computed")
    for k, (a, b, label) in enumerate(branches, start=1):
        rows = _positive(curve, a, b)
        x = np.log10(s[rows]) if rows.size else np.array([])
        if rows.size >= MIN_WINDOW_POINTS:
            grid = _grid(x)
            _, deps, _ = local_fit(x, eps[rows], grid)
            M = np.where(deps > 0, 10 ** grid * math.log(10) / np.where(deps > 0, deps, 1), np.nan)
            out.modulus_curves.append(BranchCurve(k, label, _clean(10 ** grid), _clean(M)))
        if e is None or rows.size < 3:
            continue
        if k == 1 and label == "load":
            vcl = compression_index(x, e[rows])
            if vcl is None:
                out.notes.append("the first loading has too few points for Cc")
                continue
            out.Cc, out.Cc_range_MPa = -vcl.slope, vcl.range_MPa
            (out.yield_casagrande_MPa, out.yield_pacheco_silva_MPa, out.max_curvature_MPa,
             notes) = yield_stresses(x, e[rows], vcl, stress_noise(s[rows]))
            out.notes += notes
        elif label == "unload":
            lo, hi = 10 ** float(x.min()), 10 ** float(x.max())
            line = fit_line(x, e[rows], lo, hi)
            out.swelling.append(Swelling(k, None if line is None else -line.slope, (lo, hi),
                                         0 if line is None else line.points))

    lo, hi = modulus_range[0] / 1e6, modulus_range[1] / 1e6
    if branches and branches[0][2] == "load":
        a, b, _ = branches[0]
        hi = min(hi, float(np.max(s[a:b])))
    out.modulus_range_MPa = (lo, hi)
    if hi > lo:
        out.secant_modulus_MPa = constrained_modulus(curve, lo * 1e6, hi * 1e6)["secant_MPa"]
    if hi > lo and out.modulus_curves and out.modulus_curves[0].label == "load":
        a, b, _ = branches[0]
        rows = _positive(curve, a, b)
        mid = (lo + hi) / 2
        _, deps, _ = local_fit(np.log10(s[rows]), eps[rows], [math.log10(mid)])
        out.tangent_modulus_at_MPa = mid
        if deps[0] > 0:
            out.tangent_modulus_MPa = float(mid * math.log(10) / deps[0])
    out.K0 = lateral_ratio(curve, branches, (lo, hi))
    return out


def lateral_ratio(curve: pd.DataFrame, branches, range_MPa) -> K0Result | None:
    """K0 along the branches and on the first loading over ``range_MPa`` (of the axial
    stress); None without a ``K0`` or ``lateral_stress_MPa`` column.

    A K0 column is the curve's own ratio, whatever vertical stress it was taken against
    (a run's is against the mean of the plates'); the incremental K0 is then the slope of
    the lateral stress against that same vertical stress, lateral / K0. With one of the
    two columns only, the vertical stress is the axial stress.
    """
    s = curve[STRESS].to_numpy(float)
    has_k0, has_lateral = "K0" in curve, LATERAL in curve
    if not (has_k0 or has_lateral):
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        if has_k0:
            k0 = curve["K0"].to_numpy(float)
            lateral = curve[LATERAL].to_numpy(float) if has_lateral else k0 * s
            vertical = np.where(k0 > 0, lateral / k0, np.nan) if has_lateral else s
            source = "K0 column"
        else:
            lateral = curve[LATERAL].to_numpy(float)
            k0 = np.where(s > 0, lateral / s, np.nan)
            vertical, source = s, f"{LATERAL} / {STRESS}"
    out = K0Result(source, None, None, tuple(range_MPa), [])
    for k, (a, b, label) in enumerate(branches, start=1):
        rows = _positive(curve, a, b)
        rows = rows[np.isfinite(k0[rows])]
        if rows.size < MIN_WINDOW_POINTS:
            continue
        x = np.log10(s[rows])
        grid = _grid(x)
        val, _, _ = local_fit(x, k0[rows], grid)
        out.branches.append(BranchCurve(k, label, _clean(10 ** grid), _clean(val)))
    lo, hi = range_MPa
    if branches and branches[0][2] == "load" and hi > lo:
        a, b, _ = branches[0]
        idx = np.arange(a, b)
        m = ((s[idx] >= lo) & (s[idx] <= hi) & np.isfinite(k0[idx]) & np.isfinite(lateral[idx])
             & np.isfinite(vertical[idx]))
        if m.sum() >= 1:
            out.virgin_mean = float(np.mean(k0[idx][m]))
        if m.sum() >= 3 and np.ptp(vertical[idx][m]) > 0:
            out.virgin_incremental = float(np.polyfit(vertical[idx][m], lateral[idx][m], 1)[0])
    return out


def difference(model: dict, lab: dict) -> dict:
    """model - lab of each scalar (element-wise for Cs; None where either is missing)."""
    def diff(a, b):
        if isinstance(a, list) or isinstance(b, list):
            a, b = a or [], b or []
            return [diff(x, y) for x, y in zip(a, b)]
        return None if a is None or b is None else float(a - b)
    return {k: diff(model[k], lab[k]) for k in model}


@dataclass
class CompressionComparison:
    """The compression quantities of a model curve beside a lab curve's."""
    model: CompressionCurve
    lab: CompressionCurve

    def to_json(self) -> dict:
        m, l = self.model.scalars(), self.lab.scalars()
        return _jsonable({"model": {**m, **self.model.ranges()},
                          "lab": {**l, **self.lab.ranges()},
                          "difference": difference(m, l)})

    def describe(self) -> str:
        m, l = self.model.scalars(), self.lab.scalars()
        d = difference(m, l)
        unloads = max(len(m["Cs"]), len(l["Cs"]))
        rows = [("Cc", "Cc", ".4f")] + [
            (f"Cs (unload {i + 1})", ("Cs", i), ".4f") for i in range(unloads)] + [
            ("yield, Casagrande (MPa)", "yield_casagrande_MPa", ".3g"),
            ("yield, Pacheco Silva (MPa)", "yield_pacheco_silva_MPa", ".3g"),
            ("tangent modulus (MPa)", "tangent_modulus_MPa", ".1f"),
            ("K0, first loading", "K0_virgin", ".3f")]

        def get(doc, key):
            if isinstance(key, tuple):
                v = doc[key[0]]
                return v[key[1]] if key[1] < len(v) else None
            return doc[key]
        lines = [f"  {'compression':<27} {'model':>9} {'lab':>9} {'model-lab':>10}"]
        for name, key, spec in rows:
            lines.append(f"  {name:<27} {number(get(m, key), spec):>9} "
                         f"{number(get(l, key), spec):>9} {number(get(d, key), '+' + spec):>10}")
        lines.append(f"  (Cc over model {_range(self.model.Cc_range_MPa)}, lab "
                     f"{_range(self.lab.Cc_range_MPa)} MPa; tangent modulus at "
                     f"{number(self.model.tangent_modulus_at_MPa, '.3g')} MPa)")
        return "\n".join(lines)


def _range(r):
    return MISSING if r is None else f"{r[0]:.3g}-{r[1]:.3g}"
