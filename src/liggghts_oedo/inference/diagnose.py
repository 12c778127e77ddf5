"""Diagnose the missing physics: which effect of the catalogue the model lacks.

1. **Baseline.** The case (or the one built from the lab folder) is calibrated
   without effects: packing friction to the lab's initial porosity, then the
   particle modulus (``calibrate.search_modulus``). Where it still fails is put
   in plain words from the comparison's regions and the curve features.
2. **Noise.** Two sources, both in the units of the headline error (RMS stress
   misfit at matched strain over the lab stress range):
   - lab measurement noise ``sigma_lab``: the lab curve against its own smoothed
     self (Savitzky-Golay per branch), the error a perfect model would leave;
   - packing scatter ``sigma_pack``: the calibrated baseline on other packings
     (other seeds, as the study's Fig. 8), each given its own best modulus at
     fixed fabric (the calibration absorbs a stiffer or softer packing), pooled
     with the baseline's own reruns at moduli within 25 % of each other (a
     rerun at another modulus rearranges otherwise: another realisation, at no
     extra cost); the misfit left between two realisations' curves is
     sqrt(2) sigma_pack.
   The noise floor is ``sqrt(sigma_lab^2 + sigma_pack^2)``.
   Every error the diagnosis judges by, the baseline's as much as a
   candidate's, is of the kind the floor is measured in: a run's error at its
   best modulus at fixed fabric (:class:`Profiles`), the best such run of its
   pool. A run's own error at the modulus it was run at is a draw from the
   rearrangement lottery (1,200 spheres, one packing: 2.9 % at 15.0 GPa,
   8.4 % at 16.2 GPa against one lab), which a floor of profiled misfits does
   not hold; it is reported beside (``run_error``).
   Both are measured in two *views* of the curve: ``measured`` (the headline
   error) and ``toe`` (the model's seating toe mapped onto the lab's,
   ``compare.align_toe``: seating is the least reproducible part of a packing,
   and a toe of another length shifts every later strain). Each view has its
   own packing scatter, measured the same way as its errors: on 1,200 spheres
   the toe view's packing scatter was a third of the measured view's (0.98 %
   against 2.56 %), so effects that change the curve's shape beyond the toe
   (contact plasticity) stand out there, while apparatus compliance, whose
   extra strain the toe mapping and the modulus partly absorb, stands out in
   the measured view.
3. **Candidates.** For each effect, its strength parameter (the first of its
   parameters) is calibrated together with the modulus: a few strengths spread
   over the parameter's bounds (log-spaced for log-scale parameters) are run
   at the baseline modulus (and at the case's own as well where the baseline
   bent its modulus beyond PROFILE_LOCAL of it), each run's error is minimised
   over the modulus at fixed fabric (strain ~ E^(-2/3), no extra run). A DEM
   candidate's strength is chosen by the curve error together with the features the effect declares
   (each miss in packing scatters costing the noise floor per unit); that
   objective is predicted between the runs from its parts, each where it is
   smooth (:func:`next_strength`), and its predicted minimum is run at the
   modulus of the nearest strength's best run, in each view (one run for both
   views when they nearly agree), twice (FIT_ROUNDS), and once more at a judged
   run's best modulus where that lies on the edge of the PROFILE_LOCAL span
   around its own: the modulus moves by profiles, the strength by runs. Three
   strengths, then up to one or two runs a round: 4-7
   compressions a candidate (there were 8-10 with a 4-point grid and a
   refinement either side of the best). The candidate's
   error in each view is that of its best run there, at that run's best
   modulus; its ``error_before``/``error_after`` are those of the view it is
   judged in. Effects that need no DEM run (apparatus compliance) are fitted on
   the baseline runs alone, and one run at the fitted modulus joins them. A
   candidate whose signature contradicts the lab (score below
   ``SIGNATURE_VETO``) is not fitted: the verdict rule would refuse it anyway;
   nor is one that needs more size classes than the specimen has
   (``Effect.min_sizes``: a size-dependent modulus on a one-size pack is another
   modulus; across specimens of several sizes it is judged by ``across.py``).
4. **Ranking.** By AIC = n_eff ln(error^2) + 2 k + chi2_features, k the
   parameters the effect adds, n_eff the number of lab points reduced for the
   correlation of the lab noise (AR(1): n (1 - rho)/(1 + rho)), chi2_features
   the sum over every curve feature the lab shows of ((lab - model) / packing
   scatter)^2 (the same features for every candidate: a lab whose bottom plate
   carries 2/3 of the top's load is a 30-scatter miss no fit of the curve
   alone makes up), relative to the baseline's AIC in the same view; a
   candidate is scored in the view most favourable to it. Each candidate is checked against its
   signature (the lab-minus-baseline curve features must go the way the
   effect moves them: ``Effect.signature_score``).
5. **Verdict.** The best-ranked candidate counts when, in one view, the
   baseline error is above twice that view's noise floor, the candidate's error
   is at most 3/4 of the baseline's and the improvement exceeds twice the noise
   floor, or a signature feature moved by the fit lies beyond FEATURE_Z packing
   scatters and the curve error falls to 3/4 of the baseline's (where the baseline
   is within twice the floor: does not rise by more than the floor, as a looser
   pack matched by rolling resistance on a curve already at its noise), and its
   signature does not contradict the lab. Otherwise: "none".
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.case.effect_table import format_param
from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import LiggghtsError, OedoError
from liggghts_oedo.core.units import fmt
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.effects.signatures import FEATURE_SCALES, curve_features
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.inference.calibrate import (
    LabObjective,
    Surrogate,
    make_parameter,
    modulus_exponent,
    scaled_curve,
    search_modulus,
    search_packing_friction,
    tidy,
)
from liggghts_oedo.lab.compare import (
    LEVELS,
    Comparison,
    compare,
    plot_comparison,
    toe_reference,
)
from liggghts_oedo.lab.format import STRAIN, STRESS, LabTest, case_from_lab

E_KEY = "particle.youngs_modulus"
GRID = (1 / 6, 1 / 2, 5 / 6)             # strengths tried, in [0, 1] scaled coordinates
FIT_ROUNDS = 2                           # rounds of runs at the predicted best after them
E_SPAN = 3.0                             # the modulus profile looks within E/3 .. 3E
FEATURE_Z = 4.0                          # a feature residual this many packing scatters is clear
VIEWS = ("measured", "toe")              # the two views of the curve (module doc, step 2)
SIGNATURE_VETO = -0.2                    # a signature score below this contradicts the lab
PROFILE_LOCAL = 1.25                     # a judged run's modulus is profiled within this factor
STRAIN_LIMIT = 2.0                       # a candidate run stops at this x the lab's largest
MIN_STRAIN_LIMIT = 0.05                  # strain (but not below this): it missed the lab anyway


def timed_log(fh, t0: float | None = None):
    """A ``log`` for :func:`diagnose` that writes each line to ``fh`` with the seconds
    since ``t0`` (default: now), flushed: where a diagnosis spends its time."""
    t0 = time.time() if t0 is None else t0

    def log(*a, **k):
        fh.write(f"{time.time() - t0:7.1f} s  " + " ".join(map(str, a)) + "\n")
        fh.flush()
    return log


def view_error(comparison: Comparison | None, view: str) -> float:
    """The error of a comparison in one view (inf when it cannot be had)."""
    if comparison is None:
        return float("inf")
    e = comparison.error if view == "measured" else comparison.toe_corrected_error
    return float(e) if e is not None and math.isfinite(e) else float("inf")


class DiagnosisError(OedoError, ValueError):
    pass


@dataclass
class Candidate:
    effect: str
    error_before: float
    error_after: float
    parameters: dict                    # SI values, the modulus included
    added_parameters: int
    aic: float = float("nan")
    signature_score: float = 0.0
    significant: bool = False
    runs: int = 0
    why: str = ""
    feature_evidence: float = 0.0
    feature_note: str = ""
    comparison: Comparison | None = None
    views: dict = field(default_factory=dict)   # view -> (error before, error after)
    view: str = "measured"                      # the view it is scored in
    fits: dict = field(default_factory=dict)    # view -> {parameters, comparison} fitted in it
    feature_chi2: dict = field(default_factory=dict)  # view -> chi2_features after - baseline's
    skipped: str = ""                           # why it was not fitted (no runs spent)
    searched: dict = field(default_factory=dict)  # parameter key -> [lo, hi] (SI) searched
    packings: tuple = ()                        # the packings its runs used
    baseline_views: dict = field(default_factory=dict)  # view -> its own baseline error

    def error_in(self, view: str) -> float | None:
        """Its error after the fit in one view (error_after for the measured view when it
        carries no views)."""
        return self.views.get(view, (None, self.error_after if view == "measured" else None))[1]

    def to_json(self) -> dict:
        return {"effect": self.effect, "error_before": self.error_before,
                "error_after": self.error_after, "parameters": self.parameters,
                "parameters_by_view": {k: f["parameters"] for k, f in self.fits.items()},
                "views": {k: {"error_before": a, "error_after": b}
                          for k, (a, b) in self.views.items()}, "scored_in_view": self.view,
                "added_parameters": self.added_parameters, "aic": self.aic,
                "signature_score": self.signature_score, "significant": self.significant,
                "feature_evidence": self.feature_evidence, "feature_note": self.feature_note,
                "feature_chi2_change": self.feature_chi2,
                "run_errors": {k: {"error": f.get("run_error"), "modulus": f.get("run_modulus")}
                               for k, f in self.fits.items()},
                "searched_bounds": self.searched,
                "runs": self.runs, "why": self.why, "skipped": bool(self.skipped)}


@dataclass
class Diagnosis:
    verdict: str                       # effect name or "none"
    baseline: dict                     # error, parameters
    ranking: list                      # Candidates, best first
    noise: dict
    failures: list                     # plain-words statements about the baseline
    runs: int
    packings: int
    wall_s: float
    baseline_comparison: Comparison | None = None
    notes: list = field(default_factory=list)
    # for a diagnosis across specimens (across.py): the baseline's runs, their Profiles,
    # the baseline case (its PSD), not written to JSON
    baseline_runs: list = field(default_factory=list, repr=False)
    seed_runs: list = field(default_factory=list, repr=False)   # the other packings' runs
    profiles: object = field(default=None, repr=False)
    case: Case | None = field(default=None, repr=False)

    def to_json(self) -> dict:
        return {"verdict": self.verdict, "baseline": self.baseline,
                "ranking": [c.to_json() for c in self.ranking], "noise": self.noise,
                "failures": self.failures, "runs": self.runs, "packings": self.packings,
                "minutes": self.wall_s / 60, "notes": self.notes}

    def describe(self) -> str:
        b = self.baseline
        lines = [f"baseline (no effect): error {b['error']:.2%} at its best modulus on its "
                 f"packing (the run itself {b.get('run_error', b['error']):.2%}) with "
                 + ", ".join(f"{k} = {_show(k, v)}" for k, v in b["parameters"].items())]
        lines += [f"  - {f}" for f in self.failures]
        n = self.noise
        lines.append(f"noise floor {n['floor']:.2%} (lab noise {n['lab']:.2%}, packing scatter "
                     f"{n['packing']:.2%} from {n['seeds']} other packings and "
                     f"{n.get('rerun_pairs', 0)} pairs of reruns)")
        t = n.get("views", {}).get("toe")
        if t:
            lines.append(f"toe view (the model's seating toe mapped onto the lab's): baseline "
                         f"error {t['baseline_error']:.2%}, noise floor {t['floor']:.2%} "
                         f"(packing scatter {t['packing']:.2%})")
        lines.append(f"{'effect':<26}{'measured':>9}{'toe view':>10}{'AIC':>10}{'signature':>11}"
                     f"  parameters")

        def cell(c, v, w):
            e = c.error_in(v)
            return f"{e:>{w}.2%}" if e is not None and math.isfinite(e) else f"{'-':>{w}}"
        for c in self.ranking:
            mark = "*" if c.significant else " "
            lines.append(f"{mark}{c.effect:<25}{cell(c, 'measured', 9)}{cell(c, 'toe', 10)}"
                         f"{c.aic:>10.1f}"
                         f"{c.signature_score:>+11.2f}  "
                         + ", ".join(f"{k.split('.')[-1]} = {_show(k, v)}"
                                     for k, v in c.parameters.items()))
        if self.verdict == "none":
            lines.append("verdict: none - no candidate explains the residual beyond the noise"
                         + (f" ({self.notes[-1]})" if self.notes else ""))
        else:
            best = self.ranking[0]
            lines.append(f"verdict: {self.verdict} - the error falls from {best.error_before:.2%}"
                         f" to {best.error_after:.2%} "
                         f"({best.error_before / best.error_after:.1f}-fold, {best.view} view)")
            m = best.views.get("measured")
            if best.view != "measured" and m:
                lines.append(f"  as measured (toe not mapped): {m[0]:.2%} -> {m[1]:.2%}")
            E = best.parameters.get(E_KEY)
            lines.append(f"  add it: {add_effect_command(best.effect, best.parameters)}"
                         + (f" (and particle.youngs_modulus = {_show(E_KEY, E)})" if E else ""))
        lines.append(f"{self.runs} compressions, {self.packings} packings, "
                     f"{self.wall_s / 60:.1f} min")
        return "\n".join(lines)


def add_effect_command(effect: str, parameters: dict) -> str:
    """The command that writes the verdict, with its fitted parameters, into a case."""
    spec = CATALOGUE[effect].parameters
    sets = []
    for k, v in parameters.items():
        p = k.rsplit(".", 1)[1]
        if k.startswith(f"effects.{effect}.") and p in spec:
            sets.append(f"--set {p}={format_param(spec[p], v)}")   # "26.68 MPa": shell-quoted
    return " ".join(["liggghts-oedo add-effect CASE", effect] + sets)


def _show(key: str, v: float) -> str:
    if key.endswith(("youngs_modulus", "modulus", "strength")) and abs(v) >= 1e5:
        return fmt(v, "GPa" if abs(v) >= 1e9 else "MPa", 4)
    if key.endswith(("_size", "diameter")) and 0 < abs(v) < 1:
        return fmt(v, "mm", 4)
    return f"{v:.4g}"


# ---------------------------------------------------------------------------
# noise

def lab_as_model(lab: LabTest, smooth: bool = True) -> pd.DataFrame:
    """The lab curve in the model's columns, smoothed per branch (Savitzky-Golay)."""
    from scipy.signal import savgol_filter
    c = lab.curve.copy()
    if smooth:
        for a, b, _ in lab.branches():
            n = b - a
            w = min(n - (1 - n % 2), max(7, (n // 8) | 1))
            if w >= 5:
                for col in (STRAIN, STRESS):
                    c.loc[c.index[a:b], col] = savgol_filter(c[col].to_numpy()[a:b], w, 2)
    return c


def lab_noise(lab: LabTest) -> tuple[float, float]:
    """(error of the smoothed lab against the lab, lag-1 autocorrelation of its residual)."""
    smooth = lab_as_model(lab)
    cmp = compare(smooth, lab)
    r = (lab.curve[STRESS] - smooth[STRESS]).to_numpy()
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if len(r) > 3 and np.std(r) > 0 else 0.0
    return float(cmp.error), (0.0 if not math.isfinite(rho) else rho)


def curve_as_lab(curve: pd.DataFrame, like: LabTest, name: str) -> LabTest:
    """A model curve posing as a lab test (to measure one packing against another)."""
    cols = [c for c in (STRAIN, STRESS, "bottom_stress_MPa", "porosity", "stage", "branch")
            if c in curve]
    c = curve[cols].reset_index(drop=True)
    # the lab's stage numbering: one number per branch, in order
    b = c["branch"].to_numpy()
    starts = np.r_[0, np.nonzero(b[1:] != b[:-1])[0] + 1]
    stage = np.zeros(len(c), int)
    for k, s in enumerate(starts):
        stage[s:] = k + 1
    c["stage"] = stage
    return LabTest(name=name, curve=c, stages=list(like.stages), specimen=dict(like.specimen),
                   particles=dict(like.particles), test=dict(like.test))


# ---------------------------------------------------------------------------
# the fits

def _evaluate(obj: LabObjective, batch: list[dict], log=print,
              failed: list | None = None) -> list:
    """Evaluate a batch in parallel; a run that fails (a pack that collapses past
    test.max_strain, say) is left out with a note instead of ending the diagnosis (its
    values appended to ``failed``)."""
    try:
        return obj.evaluate_many(batch)
    except LiggghtsError:
        out = []
        for vals in batch:            # the finished ones are found again by hash
            try:
                out.append(obj.evaluate(vals))
            except LiggghtsError as exc:
                log(f"    run at {vals} failed, left out: {str(exc).splitlines()[0]}")
                if failed is not None:
                    failed.append(vals)
        return out


def scaled_comparison(ev, lab, E: float, exponent, toe: bool, postprocess=None,
                      E_run: float | None = None) -> Comparison:
    """Run ``ev`` (made at E_run, default its own modulus) brought to modulus E at fixed
    fabric (and post-processed), compared with ``lab``, its toe mapped where ``toe``."""
    c = scaled_curve(ev.result.curve, E / (E_run or ev.values[E_KEY]), exponent)
    return compare(postprocess(c) if postprocess else c, lab, toe_corrected=toe)


def _profile(ev, lab, exponent, E_ref, postprocess=None, toe: bool = True,
             span: tuple | None = None) -> tuple[float, float]:
    """Best modulus and error of one run, the modulus varied at fixed fabric within
    ``span`` (default E_ref / E_SPAN .. E_ref x E_SPAN); toe: with the run's toe mapped
    onto the lab's, the ``toe`` view."""
    lo, hi = span or (E_ref / E_SPAN, E_ref * E_SPAN)
    if postprocess is None:
        sur = Surrogate([ev], E_KEY, exponent, lab, toe=toe)
        return sur.minimum(lo, hi, points=25)
    from scipy.optimize import minimize_scalar
    E_run = ev.values.get(E_KEY, E_ref)

    def err(logE):
        return view_error(scaled_comparison(ev, lab, math.exp(logE), exponent, toe,
                                            postprocess, E_run), "toe" if toe else "measured")
    res = minimize_scalar(err, bounds=(math.log(lo), math.log(hi)),
                          method="bounded", options={"xatol": 1e-3})
    return float(math.exp(res.x)), float(res.fun)


class Profiles:
    """A run's error at its best modulus at fixed fabric, in a view (cached).

    This is the error the diagnosis judges by, for the baseline and every
    candidate alike, and the one its noise floor is measured in: a run at
    another modulus is another realisation of the packing's rearrangements (on
    1,200 spheres the same packing run at 15.0 and 16.2 GPa missed one lab by
    2.9 % and 8.4 %), so a run's own error is a draw from a lottery whose spread
    the floor does not hold; its profiled error is what that realisation can do
    at its best modulus, the quantity the packing scatter is measured in."""

    def __init__(self, lab, exponent, span, local: float | None = None):
        self.lab, self.exponent, self.span, self.local = lab, exponent, span, local
        self._cache = {}

    def at_edge(self, ev, E: float) -> bool:
        """Whether modulus E is on the edge of run ev's local span."""
        return bool(self.local) and \
            abs(math.log(E / ev.values[E_KEY])) >= 0.98 * math.log(self.local)

    def span_of(self, E_run: float) -> tuple[float, float]:
        """The moduli a run at E_run is profiled over: ``span``, and with ``local``
        within that factor of its own (fixed fabric holds near the run only)."""
        if not self.local:
            return self.span
        return max(self.span[0], E_run / self.local), min(self.span[1], E_run * self.local)

    def __call__(self, ev, view: str) -> tuple[float, float]:
        """(modulus, error) of run ``ev`` in ``view``."""
        k = (str(ev.run_dir), view)
        if k not in self._cache:
            if ev.result is None or self.exponent is None:
                self._cache[k] = (ev.values.get(E_KEY), view_error(ev.comparison, view))
            else:
                self._cache[k] = _profile(ev, self.lab, self.exponent, ev.values[E_KEY],
                                          toe=(view == "toe"),
                                          span=self.span_of(ev.values[E_KEY]))
        return self._cache[k]

    def comparison(self, ev, view: str) -> Comparison | None:
        """The comparison of run ``ev`` at its best modulus in ``view`` (the curve the
        error belongs to, for the report and the picture)."""
        if ev.result is None or self.exponent is None:
            return ev.comparison
        E, _ = self(ev, view)
        toe = toe_reference(self.lab) if view == "toe" else None
        return compare(scaled_curve(ev.result.curve, E / ev.values[E_KEY], self.exponent, toe),
                       self.lab)


def realisation_scatter(evs, lab, exponent, pairs_within: float = 1.25) -> dict:
    """Profiled misfits between reruns of one packing at nearby moduli (within a
    factor ``pairs_within``), each run posing as the lab for the other: view ->
    list of misfits. A rerun at another modulus rearranges otherwise, and this is
    scatter a calibration meets even on the lab's own packing."""
    out = {v: [] for v in VIEWS}
    if exponent is None:
        return out
    for i, a in enumerate(evs):
        for b in evs[i + 1:]:
            Ea, Eb = a.values.get(E_KEY), b.values.get(E_KEY)
            if not Ea or not Eb or Ea == Eb or max(Ea, Eb) / min(Ea, Eb) > pairs_within \
                    or str(a.pack_dir) != str(b.pack_dir):
                continue
            for x, y in ((a, b), (b, a)):
                ref = curve_as_lab(x.result.curve, lab, "rerun")
                Ey = y.values[E_KEY]
                for v in VIEWS:
                    out[v].append(_profile(y, ref, exponent, Ey, toe=(v == "toe"),
                                           span=(Ey / PROFILE_LOCAL, Ey * PROFILE_LOCAL))[1])
    return out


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


def feature_misfit(eff, lab_feats: dict, scales: dict, model_curve) -> float:
    """Mean square of the misses over the features the effect is declared to move and
    the lab shows (0 when none can be measured)."""
    return mean_square(feature_z(eff, lab_feats, scales, model_curve))


def feature_chi2(lab_feats: dict, scales: dict, model_curve) -> float:
    """Sum of the squared misses over every feature the lab and the model both show."""
    return float(np.sum(np.square(feature_misses(lab_feats, scales, model_curve))))


def _extrapolated(x, xs, ys):
    """Piecewise-linear interpolation through (xs, ys), continued beyond the ends along
    the end segments (constant with one point)."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    y = np.interp(x, xs, ys)
    if len(xs) >= 2:
        lo, hi = x < xs[0], x > xs[-1]
        y = np.where(lo, ys[0] + (x - xs[0]) * (ys[1] - ys[0]) / (xs[1] - xs[0]), y)
        y = np.where(hi, ys[-1] + (x - xs[-1]) * (ys[-1] - ys[-2]) / (xs[-1] - xs[-2]), y)
    return y


def next_strength(rows, weight: float, spacing: float, min_move: float = 0.05,
                  points: int = 401, failed=()) -> list:
    """Where a candidate's next run goes, from its runs in one view: rows of (unit
    strength, error at the profiled modulus, the modulus the run was made at, {feature:
    miss in packing scatters}) -> [(unit strength, modulus)], or [] when the best lies on
    a run.

    The objective a candidate is chosen by, error^2 + weight x the mean squared feature
    miss, is predicted between and up to ``spacing`` beyond the runs from its parts, each
    where it is smooth: every feature miss interpolated linearly in strength (a feature
    an effect moves changes steadily with its strength: measured, on 1,200 spheres, the
    permanent strain ratio 0.68, 0.75, 0.81, 0.87, 0.92 at plasticity ratios 0.16-0.79,
    while the curve error of reruns at one strength differed by 1 %) and the squared
    error by a least-squares parabola (linear interpolation when it opens downward), at
    least a quarter of the smallest measured. The predicted minimum is run, at the
    modulus the best run of the nearest strength was made at, unless it lies within
    ``min_move`` x ``spacing`` of a run: that run is the fit. The modulus moves no
    further here: each run's error is its profile's, within PROFILE_LOCAL of it, and a
    profile's best modulus is no place to rerun where the effect's strain is not elastic
    (crushing hidden at 30 MPa, E 30 GPa: the 32.17 MPa run at 25 GPa profiled to
    21.7 GPa at 10.0 %, and reruns at 20 and 18.3 GPa missed by 14.6 and 22.9 %; the runs
    placed at profiled moduli pulled the fit down to the baseline's 9.4 GPa).

    ``failed``: the unit strengths of runs that failed (a collapse short of the lab's
    stresses). A failure has no error to fit, and none is made up for it: it owns the
    strengths nearer to it than to any run that finished, and no run is asked there.
    (Counted as twice the worst error, as before, the collapse at the crushing set's
    lowest strength tilted the parabola and sent both rounds above the best run, to 35
    and 41 MPa, where the truth is 30 MPa.)"""
    rows = [r for r in rows if math.isfinite(r[1])]
    if not rows:
        return []
    best = {}                      # one error and modulus per strength: its best run's
    for u, err, E, _ in rows:
        if u not in best or err < best[u][0]:
            best[u] = (err, E)
    us = np.array(sorted(best))
    e2 = np.array([best[u][0] ** 2 for u in us])
    grid = np.linspace(max(0.0, us[0] - spacing), min(1.0, us[-1] + spacing), points)
    e2_hat = np.interp(grid, us, e2)
    if len(us) >= 3:
        a, b, c = np.polyfit(us, e2, 2)
        if a > 0:
            e2_hat = a * grid ** 2 + b * grid + c
    y = np.maximum(e2_hat, 0.25 * e2.min())
    for uf in failed:
        y = np.where(np.abs(grid - uf) < np.min(np.abs(grid[:, None] - us[None, :]), axis=1),
                     np.inf, y)
    feats = sorted({k for r in rows for k in r[3]})
    if feats:
        z2 = np.zeros_like(grid)
        for k in feats:
            at = {}
            for u, _, _, z in rows:
                if k in z and math.isfinite(z[k]):
                    at.setdefault(u, []).append(z[k])
            uk = sorted(at)
            z2 += _extrapolated(grid, uk, [np.mean(at[u]) for u in uk]) ** 2
        y = y + weight * z2 / len(feats)
    # a flat stretch (one run, or beyond the ends with no feature to extrapolate) says
    # nothing: of equal predictions, the one nearest the best run
    u_best = min(best, key=lambda v: best[v][0])
    top = float(np.max(y[np.isfinite(y)]))
    u = float(grid[int(np.argmin(y + 1e-12 * top * np.abs(grid - u_best)))])
    nearest = float(us[int(np.argmin(np.abs(us - u)))])
    if abs(nearest - u) <= min_move * spacing:
        return []
    return [(u, float(best[nearest][1]))]


def merged(pairs, within: float = 0.05, local: float = PROFILE_LOCAL) -> list:
    """[(unit strength, modulus)] with runs closer than ``within`` in unit strength and
    ``local`` in modulus merged into one (mean strength, geometric-mean modulus, within
    a profile's reach of both): the two views often ask for nearly the same run, and one
    realisation there serves both. Runs asked at moduli further apart stay two (at the
    crushing set's 9.2 and 25 GPa, one run at 15 GPa would serve neither)."""
    out = []
    for u, E in sorted(pairs):
        if out and u - out[-1][0][-1] < within and \
                max(E, *out[-1][1]) / min(E, *out[-1][1]) <= local:
            out[-1][0].append(u)
            out[-1][1].append(E)
        else:
            out.append(([u], [E]))
    return [(tidy(float(np.mean(us))), tidy(float(np.exp(np.mean(np.log(Es))))))
            for us, Es in out]


def with_strain_limit(case: Case, lab: LabTest) -> Case:
    """The case whose runs stop at STRAIN_LIMIT x the lab's largest strain (at least
    MIN_STRAIN_LIMIT), if that is below its own limit: a run that needs more strain to
    reach the lab's stresses misses it beyond any judging (a crushing collapse ran on to
    0.3, 8 x a plain run's cost) and is left out as a failure."""
    limit = tidy(max(MIN_STRAIN_LIMIT, STRAIN_LIMIT * float(lab.curve[STRAIN].max())))
    return case.with_values({"test.max_strain": limit}) if limit < case["test.max_strain"] \
        else case


def strength_parameter(name: str, base_case: Case, lab: LabTest):
    """(the case with the effect on, the key of its strength, the strength searched): a
    strength that scales with the load is searched where the lab's stresses can reveal
    it (Param.lab_bounds), not where the specimen collapses or nothing happens."""
    eff = CATALOGUE[name]
    pname = next(iter(eff.parameters))
    key = f"effects.{name}.{pname}"
    case = base_case.with_effect(name)
    peak = 1e6 * float(lab.curve[STRESS].max())
    return case, key, make_parameter(case, key, *eff.parameters[pname].bounds_for(peak))


def grid_values(par, key) -> list[dict]:
    """The strengths a candidate's grid runs (GRID, in the parameter's unit scale)."""
    return [{key: tidy(par.from_unit(u))} for u in GRID]


def fit_effect(name: str, base_case: Case, lab: LabTest, baseline_evs: list, *,
               store, profile, executor, pack_dir: Path, E_start: float | None = None,
               features: dict | None = None, profiles: Profiles | None = None,
               log=print) -> Candidate:
    """Calibrate the effect's strength together with the modulus (module doc, step 3).

    The modulus is looked for within E_SPAN of both the baseline's and ``E_start`` (the
    case's modulus before calibration): a baseline without the effect may have bent its
    modulus far to mimic it (a compliant frame makes the particles look soft), and the
    modulus that goes with the effect can lie beyond E_SPAN of it.

    ``features`` ({"lab": features of the lab curve, "scales": their packing scatter,
    "floors": view -> noise floor}): a DEM candidate's strength is then chosen by the
    curve error together with the features the effect is declared to move, each
    feature's miss in units of its packing scatter costing as much as the noise floor
    per unit (a wall friction is pinned by the bottom/top stress ratio, which one
    packing's rearrangements hardly move, where the curve alone is chaotic).

    Every error here is a run's error at its best modulus at fixed fabric
    (:class:`Profiles`), in each view; the modulus reported is that best modulus."""
    eff = CATALOGUE[name]
    case, key, par = strength_parameter(name, base_case, lab)
    pname = key.rsplit(".", 1)[1]
    spec = eff.parameters[pname]
    if (par.lo, par.hi) != (spec.lo, spec.hi):
        log(f"  {name}: {pname} searched {_show(key, par.lo)} - {_show(key, par.hi)} "
            f"(the lab is loaded to {float(lab.curve[STRESS].max()):.4g} MPa)")
    E0 = base_case[E_KEY]
    E1 = E_start or E0
    span = (min(E0, E1) / E_SPAN, max(E0, E1) * E_SPAN)
    exponent = modulus_exponent(base_case, E_KEY)
    # judged: each run at its best modulus near its own; choose: over the whole span, to
    # place the next run (a grid run at the baseline's modulus may belong far from it)
    profiles = profiles or Profiles(lab, exponent, span, local=PROFILE_LOCAL)
    choose = Profiles(lab, exponent, span)
    baseline_error = min(profiles(e, "measured")[1] for e in baseline_evs)
    if not eff.needs_dem:
        return _fit_postprocessed(name, eff, case, key, par, lab, baseline_evs, span, exponent,
                                  baseline_error, local=profiles.local, store=store,
                                  profile=profile,
                                  executor=executor, pack_dir=pack_dir, log=log)
    obj = LabObjective(with_strain_limit(case, lab), lab, store, profile, executor,
                       pack_dir=None if eff.affects_packing else pack_dir)
    # the pool runs the longest chain first: a candidate that packs anew for every run
    # (rolling resistance) goes ahead of the others' runs of the same stage (at 2,000
    # spheres its last round ran alone for 194 s at the end of the diagnosis)
    lead = 1 if eff.affects_packing else 0
    obj.priority = lead
    # the grid's modulus: the baseline's; and the case's own as well where the baseline
    # bent its modulus beyond a local profile's reach (a missing softening made the
    # particles look soft: crushing hidden at 30 MPa with E 30 GPa bent 25 to 9.4 GPa;
    # a fixed-fabric profile, elastic scaling, does not bring a crushing run back from
    # there: at 15 GPa half-way, the rounds' profiles went down to 8.5-11 GPa and the
    # fit ended at 13.9 %, where the truth on this packing is 9.7 %)
    E_grid = [E0] if abs(math.log(E1 / E0)) <= math.log(PROFILE_LOCAL) else [E0, tidy(E1)]
    if len(E_grid) > 1:
        log(f"  {name}: grid run at the baseline's E {E0 / 1e9:.4g} GPa and at the case's "
            f"{E1 / 1e9:.4g} GPa (the baseline bent its modulus beyond a profile's reach)")
    failed = []          # the values of runs that failed (a collapse before the lab's stress)
    evs = _evaluate(obj, [{E_KEY: E, **g} for E in E_grid for g in grid_values(par, key)],
                    log, failed)
    if not evs:
        return Candidate(name, baseline_error, float("inf"), {}, 1, runs=0,
                         why="every run failed")

    # each view gets its own fit, so the error a candidate is judged by belongs to the
    # strength and modulus fitted in that view (a strength fitted with the toe mapped
    # can move the seating and spoil the curve as measured); the runs are shared
    zs = {}              # run directory -> its feature misses (the same in both views)

    def misses(ev) -> dict:
        if not features or ev.result is None:
            return {}
        if ev.run_dir not in zs:
            zs[ev.run_dir] = feature_z(eff, features["lab"], features["scales"],
                                       ev.result.curve)
        return zs[ev.run_dir]

    def objective(view, ev, prof=choose):
        err = prof(ev, view)[1]
        if not features:
            return err
        return math.sqrt(err ** 2 + features["floors"][view] ** 2 * mean_square(misses(ev)))

    def placed(view, pool):
        """[(unit strength, modulus)] to run next in a view (:func:`next_strength`)."""
        rows = [(par.to_unit(ev.values[key]), choose(ev, view)[1], ev.values[E_KEY],
                 misses(ev)) for ev in pool]
        w = features["floors"][view] ** 2 if features else 0.0
        return next_strength(rows, w, GRID[1] - GRID[0],
                             failed=[par.to_unit(f[key]) for f in failed])

    # two rounds of one run at each view's predicted best strength (one for both when
    # they nearly agree), at a modulus a run was made at; the second parabola, through
    # the first round's run, is the tighter one
    pool = list(evs)
    for k in range(FIT_ROUNDS):
        pairs = merged([p for v in VIEWS for p in placed(v, pool)])
        if not pairs:
            log(f"    {name}: round {k + 1}: the predicted best lies on a run in both views")
            break
        obj.priority = 2 * (k + 1) + lead   # a later round waits for no other's grid
        log(f"    {name}: round {k + 1}: " + ", ".join(
            f"{pname} {_show(key, tidy(par.from_unit(u)))} at E {E / 1e9:.4g} GPa"
            for u, E in pairs))
        pool += _evaluate(obj, [{E_KEY: E, key: tidy(par.from_unit(u))} for u, E in pairs],
                          log, failed)
    # a view's best run whose best modulus sits on the edge of its local span wants one
    # run at that modulus: its fixed-fabric profile reaches no further
    again = sorted({(r.values[key], tidy(E)) for v in VIEWS
                    for r in [min(pool, key=lambda e: objective(v, e, profiles))]
                    for E in [profiles(r, v)[0]] if profiles.at_edge(r, E)})
    if again:
        obj.priority = 2 * (FIT_ROUNDS + 1) + lead
        pool += _evaluate(obj, [{E_KEY: E, key: th} for th, E in again], log, failed)
    fits = {}
    for v in VIEWS:
        run = min(pool, key=lambda e: objective(v, e, profiles))
        E_v, err_v = profiles(run, v)
        fits[v] = {"parameters": {E_KEY: tidy(E_v), key: run.values[key]},
                   "comparison": profiles.comparison(run, v), "error": err_v,
                   "run_error": view_error(run.comparison, v), "run_modulus": run.values[E_KEY]}
    m = fits["measured"]
    log(f"  {name}: {pname} = {m['parameters'][key]:.4g}, E = {m['parameters'][E_KEY]:.4g}: "
        f"error {m['error']:.2%} (the run at {m['run_modulus']:.4g}: {m['run_error']:.2%}); "
        f"toe view: {pname} = {fits['toe']['parameters'][key]:.4g}, error "
        f"{fits['toe']['error']:.2%} ({obj.compressions} runs)")
    return Candidate(name, baseline_error, m["error"], dict(m["parameters"]), 1,
                     runs=obj.compressions, comparison=m["comparison"],
                     views={v: (float("nan"), fits[v]["error"]) for v in VIEWS}, fits=fits,
                     searched={key: [par.lo, par.hi]}, packings=tuple(obj.packings))


def _fit_postprocessed(name, eff, case, key, par, lab, baseline_evs, span, exponent,
                       baseline_error, *, local=None, store, profile, executor, pack_dir,
                       log) -> Candidate:
    """A post-processing effect (apparatus compliance): its strength and the modulus
    are fitted on the finished runs alone, in each view; one run at the fitted
    modulus (another realisation) joins the pool."""
    from scipy.optimize import minimize_scalar
    pname = key.split(".")[-1]

    def pp_for(theta):
        return lambda c: eff.postprocess(c, case, {**case.effects[name], pname: theta})

    near = Profiles(lab, exponent, span, local=local)   # its spans and edges, no cache

    def span_of(ev, judged):
        return near.span_of(ev.values[E_KEY]) if judged else span

    def fit(view, pool, judged=False):
        """(error, strength, modulus, run): the best over the pool's runs and a grid
        of strengths, refined around the best; judged: each run's modulus kept within
        ``local`` of its own (the error it is judged by), else over the whole span (to
        place the run)."""
        toe = view == "toe"
        best = (float("inf"), None, None, None)
        for ev in pool:
            for u in np.linspace(0.02, 0.98, 25):
                theta = tidy(par.from_unit(float(u)))
                E, err = _profile(ev, lab, exponent, ev.values[E_KEY], pp_for(theta),
                                  toe=toe, span=span_of(ev, judged))
                if err < best[0]:
                    best = (err, theta, E, ev)
        err, theta, E, ev = best
        u0 = par.to_unit(theta)

        def f(u):
            th = par.from_unit(float(np.clip(u, 0, 1)))
            return _profile(ev, lab, exponent, ev.values[E_KEY], pp_for(th), toe=toe,
                            span=span_of(ev, judged))[1]
        res = minimize_scalar(f, bounds=(max(0.0, u0 - 0.04), min(1.0, u0 + 0.04)),
                              method="bounded", options={"xatol": 1e-3})
        if res.fun < err:
            theta = tidy(par.from_unit(float(res.x)))
            E, err = _profile(ev, lab, exponent, ev.values[E_KEY], pp_for(theta), toe=toe,
                              span=span_of(ev, judged))
        return err, theta, tidy(E), ev

    _, theta, E, _ = fit("measured", baseline_evs)
    # the run is of the bare model (the effect acts on its curve only, and every curve
    # in the pool must be bare for the fit to apply it once)
    bare = Case(values=dict(case.values), source=case.source,
                effects={k: v for k, v in case.effects.items() if k != name})
    obj = LabObjective(bare, lab, store, profile, executor, pack_dir=pack_dir)
    got = _evaluate(obj, [{E_KEY: E}], log)
    pool = list(baseline_evs) + got
    if got and local:
        # its best modulus on the edge of the run's local span: one run there
        E_j = fit("measured", got, judged=True)[2]
        if near.at_edge(got[0], E_j):
            got += _evaluate(obj, [{E_KEY: E_j}], log)
            pool = list(baseline_evs) + got
    run_cmp = compare(pp_for(theta)(got[0].result.curve), lab) if got else None
    fits = {}
    for v in VIEWS:
        err, th, E_v, ev = fit(v, pool, judged=True)
        c = compare(pp_for(th)(scaled_curve(ev.result.curve, E_v / ev.values[E_KEY], exponent)),
                    lab)
        fits[v] = {"parameters": {E_KEY: E_v, key: th}, "comparison": c, "error": err,
                   "run_error": view_error(run_cmp, v), "run_modulus": E}
    m = fits["measured"]
    log(f"  {name}: {pname} = {m['parameters'][key]:.4g}, E = {m['parameters'][E_KEY]:.4g}: "
        f"error {m['error']:.2%}; toe view: {pname} = {fits['toe']['parameters'][key]:.4g}, "
        f"error {fits['toe']['error']:.2%} ({len(got)} run)")
    return Candidate(name, baseline_error, m["error"], dict(m["parameters"]), 1,
                     runs=len(got), comparison=m["comparison"],
                     views={v: (float("nan"), fits[v]["error"]) for v in VIEWS}, fits=fits,
                     packings=tuple(obj.packings))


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


def fitted_off(c) -> str | None:
    """Words when the candidate's fitted strength is the value at which its effect does
    nothing: it is then the baseline at another modulus, and whatever it gains is
    another realisation of the same model (a chaotic packing), not the effect."""
    eff = CATALOGUE.get(c.effect)
    if eff is None or not eff.parameters:
        return None
    pname, spec = next(iter(eff.parameters.items()))
    value = c.parameters.get(f"effects.{c.effect}.{pname}")
    if spec.off is None or value is None:
        return None
    if spec.log_scale:
        near = abs(math.log(value / spec.off)) <= 0.01 * math.log(spec.hi / spec.lo)
    else:
        near = abs(value - spec.off) <= 0.01 * (spec.hi - spec.lo)
    if not near:
        return None
    return (f"fitted to its off value ({pname} = {_show(pname, value)}): it is the baseline "
            "at another modulus, and what it gains is another realisation of the same model")


def judge(cands: list, e0, floor, n_eff: float) -> tuple[str, list]:
    """Rank the candidates and give the verdict (module doc, steps 4 and 5).

    e0 and floor are the baseline error and noise floor, each a number (one view)
    or a dict view -> number; a candidate's error in a view is ``c.views[view][1]``
    (``c.error_after`` for the measured view when it has no views)."""
    e0s = e0 if isinstance(e0, dict) else {"measured": e0}
    floors = floor if isinstance(floor, dict) else {"measured": floor}
    for c in cands:
        if c.skipped:
            c.aic, c.significant, c.why = float("inf"), False, c.skipped
            continue
        per_view = {}
        for v, b in e0s.items():
            b = c.baseline_views.get(v, b)
            a = c.error_in(v)
            if a is None or not math.isfinite(a) or not math.isfinite(b):
                continue
            f = floors[v]
            aic = n_eff * math.log(max(a, 1e-12) ** 2) + 2 * c.added_parameters \
                - n_eff * math.log(max(b, 1e-12) ** 2) + c.feature_chi2.get(v, 0.0)
            per_view[v] = {"before": b, "after": a, "floor": f, "aic": aic,
                           "clear": b > 2 * f and b - a > 2 * f and a <= 0.75 * b}
            c.views[v] = (b, a)
        if not per_view:
            c.aic, c.significant, c.why = float("inf"), False, "no error could be measured"
            continue
        clear = [v for v, d in per_view.items() if d["clear"]]
        # the view it is scored in: a clear one if any, else the most favourable
        c.view = min(clear or per_view, key=lambda v: per_view[v]["aic"])
        d = per_view[c.view]
        c.aic = d["aic"]
        # the candidate's errors are those of the view it is judged in (both views are
        # kept in c.views): a fit judged with the toe mapped may leave another toe
        c.error_before, c.error_after = d["before"], d["after"]
        if c.view in c.fits:     # and so are its parameters and its curve
            c.parameters = dict(c.fits[c.view]["parameters"])
            c.comparison = c.fits[c.view]["comparison"] or c.comparison
        # a feature the baseline cannot reach, matched by the fit without spoiling the
        # curve beyond its noise floor: where the baseline's curve is already within the
        # noise (a rolling resistance that loosens the pack), a fall of the curve error
        # asked besides would ask for a lucky realisation
        curve_kept = d["after"] <= (0.75 * d["before"] if d["before"] > 2 * d["floor"]
                                    else d["before"] + d["floor"])
        by_features = c.feature_evidence >= FEATURE_Z and curve_kept
        reasons = []
        if not (clear or by_features):
            for v, d in per_view.items():
                if d["before"] <= 2 * d["floor"]:
                    reasons.append(f"{v} view: baseline already within twice the noise floor "
                                   f"({d['before']:.2%} <= 2 x {d['floor']:.2%})")
                elif d["after"] > 0.75 * d["before"]:
                    reasons.append(f"{v} view: error falls only to {d['after'] / d['before']:.0%}"
                                   f" of the baseline's")
                else:
                    reasons.append(f"{v} view: improvement {d['before'] - d['after']:.2%} not "
                                   f"beyond twice the noise floor ({2 * d['floor']:.2%})")
            if c.feature_evidence >= FEATURE_Z:
                reasons.append(f"its signature feature moved ({c.feature_note}), but the curve "
                               f"error went {d['before']:.2%} -> {d['after']:.2%} "
                               f"({c.view} view)")
            else:
                reasons.append(f"no signature feature beyond {FEATURE_Z:g} x its packing "
                               "scatter" + (f" ({c.feature_note})" if c.feature_note else ""))
        if c.signature_score < SIGNATURE_VETO:
            reasons.append(f"its signature contradicts the lab (score {c.signature_score:+.2f})")
        off = fitted_off(c)
        if off:
            reasons.append(off)
        c.significant = not reasons
        c.why = "; ".join(reasons) if reasons else f"significant in the {c.view} view"
    cands = sorted(cands, key=lambda c: (not c.significant, c.aic))
    verdict = cands[0].effect if cands and cands[0].significant else "none"
    return verdict, cands


# ---------------------------------------------------------------------------
# plain words

def modulus_at_bound(E: float, par, E_start: float, rel: float = 0.03) -> str | None:
    """A plain-words note when the calibrated modulus sits on its search bound: no
    particle stiffness then gives the lab's curve, which is itself a finding (a frame
    or bedding that gives, or contacts that yield, make the particles look soft)."""
    if E <= par.lo * (1 + rel):
        side, as_, why = ("lower", "soft", ", so the missing compliance lies elsewhere (frame and "
                          "bedding, yielding or breaking contacts)")
    elif E >= par.hi / (1 + rel):
        side, as_, why = ("upper", "stiff", " (interlocking, rolling resistance or wall friction "
                          "would add stiffness)")
    else:
        return None
    return (f"the calibrated modulus sits on its {side} search bound ({_show(par.key, E)}, "
            f"{E / E_start:.2g} x the starting {_show(par.key, E_start)}): no stiffness of the "
            f"particles alone makes the model as {as_} as the lab{why}")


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


def failures_in_words(cmp: Comparison, lab: LabTest, model_curve: pd.DataFrame,
                      floor: float) -> list[str]:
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
    fl, fm = curve_features(lab.curve), curve_features(model_curve)
    ps_l, ps_m = fl.get("permanent_strain_ratio"), fm.get("permanent_strain_ratio")
    if ps_l is not None and ps_m is not None:
        out.append(f"unloading keeps {ps_m:.0%} of the strain reached, lab {ps_l:.0%}")
    bt_l, bt_m = fl.get("bottom_top_ratio"), fm.get("bottom_top_ratio")
    if bt_l is not None and bt_m is not None and abs(bt_l - bt_m) > 0.02:
        out.append(f"bottom/top stress ratio {bt_m:.3f}, lab {bt_l:.3f}")
    M = cmp.constrained_modulus_MPa
    if M.get("model") and M.get("lab"):
        out.append(f"constrained modulus {M['model']:.0f} MPa, lab {M['lab']:.0f} MPa")
    return out


# ---------------------------------------------------------------------------

def diagnose(lab: LabTest, case: Case | None = None, effects=None, *, store=None, profile=None,
             executor=None, seeds: int = 2, packing_friction: bool = True,
             max_runs: int = 5, log=print) -> Diagnosis:
    t0 = time.time()
    store = store or RunStore()
    case = case or case_from_lab(lab)
    names = list(effects) if effects else list(CATALOGUE)
    unknown = [n for n in names if n not in CATALOGUE]
    if unknown:
        import difflib
        hints = {n: difflib.get_close_matches(n, list(CATALOGUE), 1) for n in unknown}
        raise DiagnosisError("unknown effect(s) " + ", ".join(
            f"{n!r}" + (f" (did you mean {h[0]!r}?)" if h else "") for n, h in hints.items())
            + f"; the catalogue has: {', '.join(CATALOGUE)}")
    case = Case(values=dict(case.values), source=case.source, effects={})   # baseline: none
    E_start = case[E_KEY]
    notes: list[str] = []
    runs = 0
    packs: set = set()

    # 1. baseline
    log("baseline: packing friction and modulus")
    obj = LabObjective(case, lab, store, profile, executor)
    first = obj.evaluate({})
    ps = None
    if packing_friction and lab.initial_porosity is not None:
        ps = search_packing_friction(obj, lab.initial_porosity, first_porosity=float(
            first.result.summary["initial_porosity"]), log=log)
        if ps.value != case["packing.friction"]:
            obj.rebase(ps.case, ps.pack_dir)
            first = None
    # the modulus search runs one compression at a time: the packings that later steps
    # need and the modulus does not define are packed meanwhile by idle workers: the
    # other seeds' (the noise), then the grids of the candidates that change the packing
    # (rolling resistance: at 2,000 spheres its packings were the diagnosis's last work)
    seed0 = obj.case["packing.seed"]
    seed_vals = [{"packing.seed": seed0 + 1000 * (k + 1)} for k in range(seeds)]
    prefetch = obj.pack_ahead(seed_vals)
    for name in names:
        if CATALOGUE[name].affects_packing:
            c, key, par = strength_parameter(name, obj.case, lab)
            obj.pack_ahead(grid_values(par, key), case=c)
    mod = search_modulus(obj, E_KEY, max_runs=max_runs, first=first, log=log)
    base_case = obj.case.with_values({E_KEY: mod.value})
    base_evs = [e for e in mod.evaluations]
    best_base = min(base_evs, key=lambda e: e.error)
    base_case = obj.case.with_values({E_KEY: best_base.values[E_KEY]})
    pack_dir = best_base.pack_dir
    runs += obj.compressions
    packs |= {str(e.pack_dir) for e in obj.history}
    exponent = modulus_exponent(base_case, E_KEY)
    E0 = base_case[E_KEY]
    profiles = Profiles(lab, exponent, (min(E0, E_start) / E_SPAN, max(E0, E_start) * E_SPAN),
                        local=PROFILE_LOCAL)
    # the baseline's error in each view: its best run at its best modulus (Profiles)
    e0s = {v: min(profiles(e, v)[1] for e in base_evs) for v in VIEWS}
    e0 = e0s["measured"]

    # 2. noise: lab, and packing scatter from other seeds at the baseline parameters
    sigma_lab, rho = lab_noise(lab)
    for f in prefetch:
        f.exception()       # waits; a failed packing fails again, with its message, below
    seed_evs = obj.evaluate_many([{E_KEY: base_case[E_KEY], **s} for s in seed_vals]) if seeds else []
    runs += len(seed_evs)
    packs |= {str(e.pack_dir) for e in seed_evs}
    ref_lab = curve_as_lab(best_base.result.curve, lab, "baseline packing")
    # each other packing gets its own modulus (at fixed fabric, no extra run), as the
    # calibration would give it: the scatter that calibration cannot absorb is the noise;
    # the baseline's own reruns at nearby moduli (other realisations of one packing)
    # are pooled with them, at no cost
    reruns = realisation_scatter([e for e in base_evs if e.result is not None], lab, exponent)
    sigma_packs, floors, sigma_seeds, sigma_reruns, sigma_lnE = {}, {}, {}, {}, {}
    for v in VIEWS:
        fits = [_profile(e, ref_lab, exponent, base_case[E_KEY], toe=(v == "toe"),
                         span=(E0 / PROFILE_LOCAL, E0 * PROFILE_LOCAL)) for e in seed_evs]
        d = [err for _, err in fits]
        rms = lambda x: float(np.sqrt(np.mean(np.square(x))) / math.sqrt(2)) if x else 0.0  # noqa: E731
        sigma_seeds[v], sigma_reruns[v] = rms(d), rms(reruns[v])
        # the modulus another packing calibrates to, against the baseline packing's: the
        # scatter of a calibrated modulus (what specimens of one material are compared by)
        sigma_lnE[v] = rms([math.log(E / E0) for E, _ in fits]) if exponent else 0.0
        sigma_packs[v] = rms(d + reruns[v])
        floors[v] = math.hypot(sigma_lab, sigma_packs[v])
    sigma_pack, floor = sigma_packs["measured"], floors["measured"]
    # feature scatter between packings: the scale of a clear signature residual
    feats = [curve_features(e.result.curve) for e in [best_base] + list(seed_evs)]
    scales = {}
    for f, default in FEATURE_SCALES.items():
        vals = [x.get(f) for x in feats if x.get(f) is not None]
        spread = float(np.std(vals, ddof=1)) if len(vals) >= 2 else default
        scales[f] = max(spread, 0.5 * default)
    n = len(lab.curve)
    n_eff = max(10.0, n * (1 - max(rho, 0.0)) / (1 + max(rho, 0.0)))
    noise = {"lab": sigma_lab, "packing": sigma_pack, "floor": floor, "seeds": len(seed_evs),
             "views": {v: {"baseline_error": e0s[v], "packing": sigma_packs[v],
                           "floor": floors[v], "other_packings": sigma_seeds[v],
                           "reruns": sigma_reruns[v], "modulus_scatter": sigma_lnE[v]}
                       for v in VIEWS},
             "rerun_pairs": len(reruns["measured"]) // 2,
             "baseline_run_error": float(best_base.error),
             "seed_errors": [float(e.error) for e in seed_evs], "n_eff": n_eff,
             "lab_noise_autocorrelation": rho}
    # the words and the picture: the baseline's best run at its best modulus
    best_m = min(base_evs, key=lambda e: profiles(e, "measured")[1])
    base_cmp = profiles.comparison(best_m, "measured")
    failures = failures_in_words(base_cmp, lab, base_cmp.model_curve, floor)
    at_bound = modulus_at_bound(base_case[E_KEY], make_parameter(case, E_KEY), E_start)
    if at_bound:
        failures.insert(0, at_bound)
    loose = porosity_unmatched(ps)
    if loose:
        failures.insert(0, loose)
    log(f"baseline error {e0:.2%}; noise floor {floor:.2%} (lab {sigma_lab:.2%}, packing "
        f"{sigma_pack:.2%}); toe view: error {e0s['toe']:.2%}, floor {floors['toe']:.2%} "
        f"(packing {sigma_packs['toe']:.2%})")
    for f in failures:
        log(f"  - {f}")

    # 3. candidates
    lab_feats = curve_features(lab.curve)
    base_feats = curve_features(best_base.result.curve)
    residual = {k: (None if lab_feats.get(k) is None or base_feats.get(k) is None
                    else lab_feats[k] - base_feats[k]) for k in lab_feats}
    chi2_base = feature_chi2(lab_feats, scales, best_base.result.curve)
    def fit_one(name) -> Candidate:
        if len(base_case.psd.d) < CATALOGUE[name].min_sizes:
            why = (f"not fitted: it acts between size classes and this specimen has "
                   f"{len(base_case.psd.d)}; across specimens of several sizes it shows in "
                   "their calibrated moduli (diagnose several labs at once)")
            log(f"candidate {name}: {why}")
            return Candidate(name, e0, float("inf"), {}, 1, skipped=why)
        score = float(CATALOGUE[name].signature_score(residual, scales))
        if score < SIGNATURE_VETO:
            # the verdict rule would refuse it whatever its fit: no runs spent on it
            log(f"candidate {name}: not fitted, its signature contradicts the lab "
                f"(score {score:+.2f})")
            return Candidate(name, e0, float("inf"), {}, 1, signature_score=score,
                             skipped=f"not fitted: its signature contradicts the lab "
                                     f"(score {score:+.2f})")
        log(f"candidate {name}")
        c = fit_effect(name, base_case, lab, base_evs if not CATALOGUE[name].needs_dem
                       else [best_base], store=store, profile=profile, executor=executor,
                       pack_dir=pack_dir, E_start=E_start, log=log, profiles=profiles,
                       features={"lab": lab_feats, "scales": scales, "floors": floors})
        c.error_before = e0
        c.signature_score = score
        c.feature_evidence, c.feature_note = feature_evidence(
            CATALOGUE[name], residual, scales, base_feats,
            curve_features(c.comparison.model_curve) if c.comparison is not None
            and c.comparison.model_curve is not None else {})
        for v in VIEWS:
            cmp_v = (c.fits.get(v) or {}).get("comparison") or c.comparison
            if cmp_v is not None and cmp_v.model_curve is not None:
                c.feature_chi2[v] = feature_chi2(lab_feats, scales, cmp_v.model_curve) - chi2_base
        return c

    # with a pool of K > 1 workers the candidates are fitted side by side: each one's
    # batches (3 grid runs, twice 1-2 fitted runs, 0-2 at a profile's edge) queue in the
    # one pool, which no longer idles between a candidate's phases; every run is the same
    # as one after the other (the run store keys them), only the order they finish in
    # changes
    jobs = getattr(executor, "jobs", 1) if executor is not None else 1
    if jobs > 1 and len(names) > 1:
        from concurrent.futures import ThreadPoolExecutor
        pool = ThreadPoolExecutor(max_workers=len(names), thread_name_prefix="candidate")
        try:
            cands = list(pool.map(fit_one, names))
        finally:
            pool.shutdown(wait=False, cancel_futures=True)
    else:
        cands = [fit_one(n) for n in names]
    runs += sum(c.runs for c in cands)
    packs |= {str(p) for c in cands for p in c.packings}   # rolling resistance packs its own
    # a candidate that packs anew for each run draws as many packings as it has runs: its
    # baseline is the best of the baseline's packings (its own and the other seeds', at
    # its modulus, profiled), or it wins by the packing lottery (a 1,200-sphere 2 mm
    # control: the baseline packing 6.24 %, a seed 1.43 %, and a rolling resistance of
    # 0.02 named at 1.64 %)
    seed_done = [e for e in seed_evs if e.result is not None]
    e0_packings = {v: min([e0s[v]] + [profiles(e, v)[1] for e in seed_done]) for v in VIEWS}
    for c in cands:
        if CATALOGUE[c.effect].affects_packing:
            c.baseline_views = dict(e0_packings)

    # 4. ranking and 5. verdict
    verdict, cands = judge(cands, e0s, floors, n_eff)
    if verdict == "none" and cands:
        notes.append(cands[0].why)
    return Diagnosis(verdict, {"error": e0, "error_toe_view": e0s["toe"],
                               "run_error": float(best_base.error), "parameters": {
        **({"packing.friction": base_case["packing.friction"]} if packing_friction else {}),
        E_KEY: tidy(profiles(best_m, "measured")[0])}, "runs_at_modulus": base_case[E_KEY]},
        cands, noise, failures, runs,
        len(packs), time.time() - t0, base_cmp, notes,
        baseline_runs=[e for e in base_evs if e.result is not None], profiles=profiles,
        case=base_case, seed_runs=seed_done)


def plot_diagnosis(diag: Diagnosis, path, title: str = ""):
    """Baseline and best candidate against the lab, residuals before and after."""
    cmps = [diag.baseline_comparison]
    if diag.ranking and diag.ranking[0].comparison is not None:
        best = diag.ranking[0]
        best.comparison.label = f"with {best.effect}"
        cmps.append(best.comparison)
    cmps[0].label = "baseline"
    plot_comparison(cmps, path, title or f"diagnosis: {diag.verdict}")


# ---------------------------------------------------------------------------
# command line
