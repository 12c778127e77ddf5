"""Two effects at once: a fitted candidate with an effect of the test on top.

When the best single candidate leaves the residual clearly above the noise floor (its
error above twice the floor in the view it is judged in), each fitted candidate A is
paired with each effect B that acts on the parsed curve alone (apparatus compliance,
bedding): A stays at its own fit, and B's strength and the modulus are fitted on A's
best runs, which the run store holds, so a pair costs no compression. The pair adds the
parameters of both, shares the modulus, and is ranked with the singles by the same rule,
A alone its baseline besides (:func:`.verdict.judge`): B must earn its parameter.
Two effects that both need DEM runs would need runs of their own and are not paired.
"""
from __future__ import annotations

import math
from dataclasses import replace

from liggghts_oedo.effects import CATALOGUE, signature_z
from liggghts_oedo.inference.calibrate import (
    modulus_exponent,
)
from liggghts_oedo.inference.diagnose.candidate import (
    PAIR,
    Candidate,
    Evidence,
    Fit,
    ViewFit,
)
from liggghts_oedo.inference.diagnose.features import feature_chi2
from liggghts_oedo.inference.diagnose.fit import (
    PostprocessedFit,
    Runner,
    fitted_run,
)
from liggghts_oedo.inference.diagnose.strength import (
    strength_parameter,
)
from liggghts_oedo.inference.diagnose.verdict import within_floor
from liggghts_oedo.inference.diagnose.views import (
    E_KEY,
    E_SPAN,
    PROFILE_LOCAL,
    VIEWS,
    view_error,
)
from liggghts_oedo.lab.format import LabTest


def needs_pairs(ranked: list, floors: dict) -> bool:
    """Whether the best judged single leaves the residual above twice its view's floor."""
    best = next((c for c in ranked if not c.fit.skipped and math.isfinite(c.error_after)), None)
    return best is not None and not within_floor(
        best.error_after, best.gap_floor_in(best.view, floors.get(best.view, 0.0)))


class PairFit(PostprocessedFit):
    """B's strength and the modulus fitted on curves that already carry A: A's effect is
    in its runs (a DEM effect) or applied first at its own strength (one that acts on
    the curve); B acts after it."""

    def __init__(self, first, first_params: dict, *args):
        super().__init__(*args)
        self.first, self.first_params = first, first_params

    def apply(self, theta: float, curve):
        if self.first is not None:
            curve = self.first.postprocess(curve, self.case, self.first_params)
        return super().apply(theta, curve)


def first_runs(a: Candidate, base_case, lab: LabTest, runner: Runner, baseline_runs: list,
               view: str) -> list:
    """A's runs to fit B on in one view: its best run there (found again in the run store)
    for a DEM effect; the baseline's runs for one that acts on the curve."""
    eff = CATALOGUE[a.effect]
    if not eff.needs_dem:
        return list(baseline_runs)
    vf = a.fit.fits.get(view)
    if vf is None or vf.run_modulus is None:
        return []
    obj, vals = fitted_run(a.effect, vf, base_case, lab, runner)
    ev = obj.evaluate(vals)
    return [ev] if ev.result is not None else []


def fit_pair(a: Candidate, b_name: str, base_case, lab: LabTest, runner: Runner,
             baseline_runs: list, e0: float, E_start: float) -> Fit:
    """The pair A+B fitted (module doc), in each view."""
    first = CATALOGUE[a.effect]
    exponent = modulus_exponent(base_case, E_KEY)
    E0 = base_case[E_KEY]
    span = (min(E0, E_start) / E_SPAN, max(E0, E_start) * E_SPAN)
    case_b, key_b, par_b = strength_parameter(b_name, base_case, lab)
    fits = {}
    for v in VIEWS:
        a_params = {k: x for k, x in a.fit.fits[v].parameters.items() if k != E_KEY} \
            if v in a.fit.fits else {}
        pool = first_runs(a, base_case, lab, runner, baseline_runs, v)
        if not pool:
            continue
        # A at its own fit: in its runs (DEM), or applied first (its defaults, its strength)
        first_params = {**{p: spec.default for p, spec in first.parameters.items()},
                        **{k.rsplit(".", 1)[1]: x for k, x in a_params.items()}}
        fitter = PairFit(None if first.needs_dem else first, first_params, b_name, case_b,
                         key_b, par_b, lab, span, exponent, PROFILE_LOCAL)
        err, th, E_v, ev, c = fitter.judged_fit(v, pool)
        fits[v] = ViewFit({E_KEY: E_v, **a_params, key_b: th}, c, err,
                          view_error(ev.comparison, v), ev.values[E_KEY])
    if "measured" not in fits:
        return Fit(e0, float("inf"), skipped=f"{a.effect}'s runs could not be found again")
    m = fits["measured"]
    return Fit(e0, m.error, dict(m.parameters), a.fit.added_parameters + 1,
               views={v: (float("nan"), f.error) for v, f in fits.items()}, fits=fits,
               comparison=m.comparison, runs=0)


def pair_candidates(singles: list, names: list, fitter, runner: Runner, log) -> list:
    """Every pair of a fitted single (DEM or not) with an effect of ``names`` that acts on
    the curve alone, fitted and given its evidence (not yet judged)."""
    seconds = [n for n in names if not CATALOGUE[n].needs_dem]
    base, lab = fitter.base, fitter.lab
    out = []
    for a in singles:
        if a.fit.skipped or not a.fit.fits or PAIR in a.effect:
            continue
        for b in seconds:
            if b == a.effect:
                continue
            name = f"{a.effect}{PAIR}{b}"
            fit = fit_pair(a, b, base.case, lab, runner, base.runs, fitter.e0, fitter.E_start)
            log(f"  pair {name}: error {fit.error_after:.2%}"
                + "".join(f"; {v} view {e:.2%}" for v, (_, e) in fit.views.items()
                          if v != "measured"))
            out.append(Candidate(name, fit, pair_evidence(a, b, fit, fitter)))
    return out


def pair_evidence(a: Candidate, b: str, fit: Fit, fitter) -> Evidence:
    """A pair's features against the lab's: its feature chi2 in each view; its signature
    score the mean of its two effects', its signature z over the features either
    declares; A's baseline (the best of the baseline's packings where A packs anew)."""
    scales = fitter.floor.scales
    chi2 = {v: feature_chi2(fitter.lab_feats, scales, f.comparison.model_curve)
            - fitter.chi2_base[v] for v, f in fit.fits.items()
            if f.comparison is not None and f.comparison.model_curve is not None}
    score = 0.5 * (a.evidence.signature_score
                   + float(CATALOGUE[b].signature_score(fitter.residual, scales)))
    # the features either declares, A's direction where both do
    both = {**CATALOGUE[b].signature_features, **CATALOGUE[a.effect].signature_features}
    return replace(a.evidence, signature_score=score,
                   signature_z=float(signature_z(both, fitter.residual, scales)),
                   feature_chi2=chi2, feature_evidence=0.0, feature_note="")
