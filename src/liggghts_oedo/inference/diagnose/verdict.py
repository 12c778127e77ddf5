"""Ranking and verdict: which candidate, if any, explains the residual.

**The rule, in one sentence.** An effect is named when, in one view, its fit lowers the
information criterion IC = nu (error / noise floor)^2 + chi2_features + 2 k below the
baseline's by more than noise alone lowers it in 95 % of diagnoses like this one (LEVEL)
and comes within twice its model's noise floor (WITHIN), its signature does not
contradict the lab beyond noise (SIGNATURE_VETO) and it is not fitted to the value at which
it does nothing; otherwise the answer is "none" when the baseline is within twice its noise
floor in some view and "unexplained" when it is not.

- nu is the independent evidence a curve error holds (:func:`.floor.misfit_dof`,
  measured from the scatter between the diagnosis' own packings): a realisation of the
  packing is one correlated curve of a few shapes, not n independent points;
- chi2_features is the sum over every curve feature the lab shows of
  ((lab - model) / packing scatter)^2, the same features for every candidate; k the
  parameters the effect adds; a candidate is scored in the view most favourable to it:
  of the views where it passes both the threshold and the floor, the lowest IC, else its
  lowest IC (the threshold is the null's lowest fall over both views, so choosing the
  view after the fact counts against the rule, and the floor test can only refuse);
- "diagnoses like this one" are controls drawn from the floor's
  :class:`.floor.NullModel`: the baseline and each fitted candidate independent
  realisations of the effect-free model, scored by the same rule over the same
  candidates and views;
- a fit that halves a large miss and leaves several floors is not the missing physics,
  however far its IC falls: the fall and what is left are judged in the same view. The
  floor it is judged in is that of its own model (``Evidence.own_floors``): an effect
  whose realisations scatter more than the baseline's (crushing: each packing breaks
  its own grains) has its fit run on the other packings, and the larger scatter is the
  unit of how far it falls (a model that scatters widely can fall far by luck) and, at
  its lower confidence bound on those few packings (``own_floors_low``, LEVEL), of what
  it may leave (a model is not made to fit by being irreproducible);
- "none" asks the baseline to fit in one view only: seating is the least reproducible
  part of a packing, and a control's own packing can miss by several floors as measured
  and fit with its toe mapped (the words then say so);
- the signature contradicts the lab when the lab-minus-baseline residual of the features
  the effect declares lies against their directions by more than noise alone puts them
  in LEVEL of labs (``Effect.signature_z``, standard normal without the effect): a true
  effect is refused for its signature in at most that share of labs, and a one-feature
  signature a fraction of a packing scatter off is no evidence against it;
- a named effect is not told apart from another the rule also names when their ICs lie
  closer than two fits of one model lie in LEVEL of labs (:func:`rivals`, from the same
  null model): both are reported, the first named, the other beside it;
- a pair of effects (:mod:`.pairs`) must besides lower the IC below its first effect's
  alone by the same margin. The rule's false-positive rate on them is LEVEL by construction,
  and each candidate's p says how often noise alone falls as far as it did.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from statistics import NormalDist

import numpy as np

from liggghts_oedo.core.format import quantity
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.inference.diagnose.candidate import (
    PAIR,
    Candidate,
    Judgement,
    effects_of,
)
from liggghts_oedo.inference.diagnose.floor import NullModel

LEVEL = 0.05            # the false-positive rate the rule allows on controls
FEATURE_Z = 4.0         # a feature trend this many standard errors is clear (across specimens)
SIGNATURE_VETO = NormalDist().inv_cdf(LEVEL)   # a signature z below this contradicts the lab
WITHIN = 2.0            # a model within this many noise floors fits the lab
NO_EFFECT = ("none", "unexplained")     # verdicts that name no effect


def contradicts(z: float) -> bool:
    """Whether a signature z (``Effect.signature_z``) contradicts the lab beyond noise."""
    return z < SIGNATURE_VETO


def contradiction(z: float) -> str:
    """The words for a contradicting signature."""
    return (f"its signature contradicts the lab ({-z:.1f} standard errors against it; noise "
            f"alone goes {-SIGNATURE_VETO:.2f} against a true effect in {LEVEL:.0%} of labs)")


def within_floor(error: float, floor: float) -> bool:
    """Whether a model's error is within WITHIN times its view's noise floor: the one
    test of "fits the lab" for the baseline, a named candidate and the call for pairs."""
    return math.isfinite(error) and error <= WITHIN * floor


def fitted_off(c: Candidate) -> str | None:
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
    return (f"fitted to its off value ({pname} = {quantity(pname, value)}): it is the baseline "
            "at another modulus, and what it gains is another realisation of the same model")


def as_views(x, views) -> dict:
    """A number for every view, or the dict given."""
    return x if isinstance(x, dict) else {v: x for v in views}


def per_view(c: Candidate, e0s: dict, floors: dict, dofs: dict) -> dict:
    """view -> {before, after, floor, dof, curve, features, aic}: the IC change against
    the baseline and its parts, for each view with finite errors, in units of the
    candidate's floor (its own model's where larger, :meth:`.Candidate.floor_in`)."""
    out = {}
    for v, b in e0s.items():
        b = c.evidence.baseline_views.get(v, b)
        a = c.error_in(v)
        if a is None or not math.isfinite(a) or not math.isfinite(b):
            continue
        f, nu = c.floor_in(v, floors[v]), dofs[v]
        curve = nu * ((a / f) ** 2 - (b / f) ** 2)
        feats = c.evidence.feature_chi2.get(v, 0.0)
        out[v] = {"before": b, "after": a, "floor": f, "dof": nu, "curve": curve,
                  "gap_floor": c.gap_floor_in(v, floors[v]),
                  "features": feats, "aic": curve + feats + 2 * c.fit.added_parameters}
    return out


def view_reason(v: str, d: dict, threshold: float) -> str:
    """Why one view does not name the candidate: its IC change and parts."""
    return (f"{v} view: IC {d['aic']:+.1f}, not below {threshold:+.1f} (curve {d['curve']:+.1f} "
            f"at nu = {d['dof']:.3g}: {d['before']:.2%} -> {d['after']:.2%} against a floor "
            f"of {d['floor']:.2%}; features {d['features']:+.1f})")


def judged(c: Candidate, e0s: dict, floors: dict, dofs: dict, falls: np.ndarray,
           threshold: float) -> Candidate:
    """The candidate with its :class:`Judgement` (a new object; ``c`` is left as it is);
    ``falls`` the null's lowest IC changes, ``threshold`` the IC change that names."""
    unjudged = Judgement(float("inf"), False, "", "measured", dict(c.fit.views),
                         c.fit.error_before, c.fit.error_after, c.fit.parameters,
                         c.fit.comparison)
    if c.fit.skipped:
        return replace(c, judgement=replace(unjudged, why=c.fit.skipped))
    views = per_view(c, e0s, floors, dofs)
    if not views:
        return replace(c, judgement=replace(unjudged, why="no error could be measured"))
    # the view it is scored in: the most favourable, one where it both falls below the
    # threshold and leaves less than twice its floor if there is one (the lowest IC among
    # them), else its lowest IC; its errors, parameters and curve are that view's (both
    # are kept in ``views``): a fit judged with the toe mapped may leave another toe
    closes = {v: within_floor(x["after"], x["gap_floor"]) for v, x in views.items()}
    view = min(views, key=lambda v: (not (views[v]["aic"] < threshold and closes[v]),
                                     views[v]["aic"]))
    d = views[view]
    p = float(np.mean(falls <= d["aic"]))
    fit_v = c.fit.fits.get(view)
    c = replace(c, judgement=Judgement(
        d["aic"], False, "", view, {**c.fit.views, **{v: (x["before"], x["after"])
                                                    for v, x in views.items()}},
        d["before"], d["after"],
        dict(fit_v.parameters) if fit_v else c.fit.parameters,
        (fit_v.comparison or c.fit.comparison) if fit_v else c.fit.comparison, p))
    reasons = [] if d["aic"] < threshold else [view_reason(v, x, threshold)
                                               for v, x in views.items()]
    if reasons:
        reasons.append(f"noise alone falls this far in {p:.0%} of controls like this")
    short = not closes[view]
    if short:
        bound = (f" (its own model's {d['floor']:.2%} at least, on the packings it was "
                 "measured on)" if d["gap_floor"] < d["floor"] else "")
        reasons.append(f"it leaves {d['after']:.2%} in the {view} view, "
                       f"{d['after'] / d['gap_floor']:.1f} x its floor of "
                       f"{d['gap_floor']:.2%}{bound}: it does not close the gap")
    if contradicts(c.evidence.signature_z):
        reasons.append(contradiction(c.evidence.signature_z))
    off = fitted_off(c)
    if off:
        reasons.append(off)
    why = "; ".join(reasons) if reasons else (
        f"IC {d['aic']:+.1f} in the {view} view (curve {d['curve']:+.1f}, features "
        f"{d['features']:+.1f}, {c.fit.added_parameters} parameter(s)), below "
        f"{threshold:+.1f}: noise alone falls this far in {p:.1%} of controls like this")
    return replace(c, judgement=replace(c.judgement, significant=not reasons, why=why,
                                        short_of_floor=short and len(reasons) == 1))


def verdict_of(ranked: list, e0s: dict, floors: dict) -> str:
    """The best candidate's effect when it counts; else "none" if the baseline is within
    its floor in some view, "unexplained" if it misses by more in every one."""
    if ranked and ranked[0].significant:
        return ranked[0].effect
    within = any(within_floor(b, floors[v]) for v, b in e0s.items() if v in floors)
    return "none" if within or not e0s else "unexplained"


@dataclass(frozen=True)
class Rival:
    """A candidate the rule names too whose IC lies within noise of the named one's."""
    effect: str
    aic: float          # its IC change against the baseline
    p: float            # how often two fits of one model lie at least this far apart
    apart: str = ""     # words on a measurement that would tell the two apart

    def to_json(self) -> dict:
        return {"effect": self.effect, "aic": self.aic, "p_noise": self.p,
                "tell_apart": self.apart}


def rivals(ranked: list, null: NullModel) -> list[Rival]:
    """The candidates the lab does not tell from the named one (``ranked[0]``): each other
    candidate the rule names whose IC lies closer to the named one's than noise alone puts
    two fits of one model (scored in the named one's view) in LEVEL of labs, so that two
    equally good candidates are told apart in at most LEVEL of labs."""
    if not ranked or not ranked[0].significant:
        return []
    best, out = ranked[0], []
    for c in ranked[1:]:
        if not c.significant or not math.isfinite(c.aic):
            continue
        d = null.separations(best.view, (best.fit.added_parameters, c.fit.added_parameters))
        p = float(np.mean(np.abs(d) >= c.aic - best.aic))
        if p >= LEVEL:
            out.append(Rival(c.effect, c.aic, p))
    return out


def fitted_parameters(cands: list) -> list[int]:
    """The parameters each fitted (not skipped) candidate adds."""
    return [c.fit.added_parameters for c in cands if not c.fit.skipped]


def rule_threshold(cands: list, null: NullModel,
                   competing: list | None = None) -> tuple[float, np.ndarray]:
    """(the IC change below which a candidate is named, the null's lowest IC changes):
    the LEVEL quantile of the lowest change noise alone gives over these fitted
    candidates (or over candidates adding ``competing`` parameters each), and never
    above 0 (an effect must lower the IC)."""
    falls = null.falls(fitted_parameters(cands) if competing is None else list(competing))
    finite = falls[np.isfinite(falls)]
    q = float(np.quantile(finite, LEVEL)) if len(finite) else 0.0
    return min(q, 0.0), falls


def false_positive_rate(cands: list, null: NullModel) -> float:
    """How often the rule names an effect on controls like this one (module doc)."""
    threshold, falls = rule_threshold(cands, null)
    return float(np.mean(falls < threshold))


def curve_null(dofs: dict) -> NullModel:
    """The null model of a floor known only by its evidence: in each view the whole floor
    one realisation of nu shapes, no features (what :func:`judge` assumes without one)."""
    return NullModel(dict(dofs), {v: 1.0 for v in dofs}, 0)


def judge(cands: list, e0, floor, dof, null: NullModel | None = None,
          competing: list | None = None) -> tuple[str, list]:
    """Rank the candidates and give the verdict (module doc): (the verdict, new judged
    candidates, best first).

    e0, floor and dof (nu) are the baseline error, noise floor and evidence, each a number
    (one view) or a dict view -> number; ``null`` the floor's null model (default: the
    whole floor one realisation of nu shapes, no features). A candidate's error in a view
    is ``c.views[view][1]`` (``c.error_after`` for the measured view when it has none).
    ``competing``: the parameters each candidate of the whole diagnosis adds, where
    ``cands`` are judged a few at a time (default: ``cands`` are all of them): the
    threshold is the lowest fall over all of them, whichever is judged."""
    e0s = e0 if isinstance(e0, dict) else {"measured": e0}
    floors, dofs = as_views(floor, e0s), as_views(dof, e0s)
    null = null or curve_null(dofs)
    threshold, falls = rule_threshold(cands, null, competing)
    out = [judged(c, e0s, floors, dofs, falls, threshold) for c in cands]
    out = sorted((beyond_its_single(c, out, threshold) for c in out),
                 key=lambda c: (not c.significant, c.aic))
    return verdict_of(out, e0s, floors), out


def beyond_its_single(c: Candidate, judged_all: list, threshold: float) -> Candidate:
    """A pair A+B counts only where it lowers the IC below A's alone by the rule's
    margin as well: B must earn its parameter as a single effect must."""
    if PAIR not in c.effect or not c.significant:
        return c
    first = effects_of(c.effect)[0]
    single = next((s for s in judged_all if s.effect == first), None)
    if single is None or not math.isfinite(single.aic) or c.aic - single.aic < threshold:
        return c
    why = (f"IC {c.aic:+.1f}, only {single.aic - c.aic:.1f} below {first} alone "
           f"({single.aic:+.1f}; the rule asks {-threshold:.1f})")
    return replace(c, judgement=replace(c.judgement, significant=False, why=why))
