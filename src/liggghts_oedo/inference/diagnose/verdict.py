"""Ranking and verdict: which candidate, if any, explains the residual.

**Ranking.** By AIC = n_eff ln(error^2) + 2 k + chi2_features, k the parameters the
effect adds, n_eff the number of lab points reduced for the correlation of the lab noise
(AR(1): n (1 - rho)/(1 + rho)), chi2_features the sum over every curve feature the lab
shows of ((lab - model) / packing scatter)^2 (the same features for every candidate),
relative to the baseline's AIC in the same view; a candidate is scored in the view most
favourable to it.

**Verdict.** The best-ranked candidate counts when, in one view, the baseline error is
above twice that view's noise floor, the candidate's error is at most 3/4 of the
baseline's and the improvement exceeds twice the noise floor, or a signature feature
moved by the fit lies beyond FEATURE_Z packing scatters and the curve error falls to 3/4
of the baseline's (where the baseline is within twice the floor: does not rise by more
than the floor), and its signature does not contradict the lab. Otherwise the answer
is "none" when the baseline is within twice the noise floor in some view (nothing to
explain), and "unexplained" when it misses by more in every view: the model lacks
something no candidate supplies.
"""
from __future__ import annotations

import math
from dataclasses import replace

from liggghts_oedo.core.format import quantity
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.inference.diagnose.candidate import Candidate, Judgement

FEATURE_Z = 4.0                          # a feature residual this many packing scatters is clear
SIGNATURE_VETO = -0.2                    # a signature score below this contradicts the lab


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


def per_view(c: Candidate, e0s: dict, floors: dict, n_eff: float) -> dict:
    """view -> {before, after, floor, aic, clear} for each view with finite errors."""
    out = {}
    for v, b in e0s.items():
        b = c.evidence.baseline_views.get(v, b)
        a = c.error_in(v)
        if a is None or not math.isfinite(a) or not math.isfinite(b):
            continue
        f = floors[v]
        aic = n_eff * math.log(max(a, 1e-12) ** 2) + 2 * c.fit.added_parameters \
            - n_eff * math.log(max(b, 1e-12) ** 2) + c.evidence.feature_chi2.get(v, 0.0)
        out[v] = {"before": b, "after": a, "floor": f, "aic": aic,
                  "clear": b > 2 * f and b - a > 2 * f and a <= 0.75 * b}
    return out


def reasons_against(c: Candidate, views: dict, view: str) -> list[str]:
    """Why the candidate does not count (none when it does), ``views`` from
    :func:`per_view`, ``view`` the one it is scored in."""
    d = views[view]
    # a feature the baseline cannot reach, matched by the fit without spoiling the curve
    # beyond its noise floor: where the baseline's curve is already within the noise, a
    # fall of the curve error asked besides would ask for a lucky realisation
    curve_kept = d["after"] <= (0.75 * d["before"] if d["before"] > 2 * d["floor"]
                                else d["before"] + d["floor"])
    ev = c.evidence
    by_features = ev.feature_evidence >= FEATURE_Z and curve_kept
    reasons = []
    if not (any(x["clear"] for x in views.values()) or by_features):
        reasons += [view_reason(v, x) for v, x in views.items()]
        if ev.feature_evidence >= FEATURE_Z:
            reasons.append(f"its signature feature moved ({ev.feature_note}), but the curve "
                           f"error went {d['before']:.2%} -> {d['after']:.2%} "
                           f"({view} view)")
        else:
            reasons.append(f"no signature feature beyond {FEATURE_Z:g} x its packing "
                           "scatter" + (f" ({ev.feature_note})" if ev.feature_note else ""))
    if ev.signature_score < SIGNATURE_VETO:
        reasons.append(f"its signature contradicts the lab (score {ev.signature_score:+.2f})")
    return reasons


def view_reason(v: str, d: dict) -> str:
    """Why one view is not clear."""
    if d["before"] <= 2 * d["floor"]:
        return (f"{v} view: baseline already within twice the noise floor "
                f"({d['before']:.2%} <= 2 x {d['floor']:.2%})")
    if d["after"] > 0.75 * d["before"]:
        return f"{v} view: error falls only to {d['after'] / d['before']:.0%} of the baseline's"
    return (f"{v} view: improvement {d['before'] - d['after']:.2%} not "
            f"beyond twice the noise floor ({2 * d['floor']:.2%})")


def judged(c: Candidate, e0s: dict, floors: dict, n_eff: float) -> Candidate:
    """The candidate with its :class:`Judgement` (a new object; ``c`` is left as it is)."""
    unjudged = Judgement(float("inf"), False, "", "measured", dict(c.fit.views),
                         c.fit.error_before, c.fit.error_after, c.fit.parameters,
                         c.fit.comparison)
    if c.fit.skipped:
        return replace(c, judgement=replace(unjudged, why=c.fit.skipped))
    views = per_view(c, e0s, floors, n_eff)
    if not views:
        return replace(c, judgement=replace(unjudged, why="no error could be measured"))
    clear = [v for v, d in views.items() if d["clear"]]
    # the view it is scored in: a clear one if any, else the most favourable; its errors,
    # parameters and curve are those of that view (both views are kept in ``views``): a
    # fit judged with the toe mapped may leave another toe
    view = min(clear or views, key=lambda v: views[v]["aic"])
    d = views[view]
    fit_v = c.fit.fits.get(view)
    c = replace(c, judgement=Judgement(
        d["aic"], False, "", view, {**c.fit.views, **{v: (x["before"], x["after"])
                                                    for v, x in views.items()}},
        d["before"], d["after"],
        dict(fit_v.parameters) if fit_v else c.fit.parameters,
        (fit_v.comparison or c.fit.comparison) if fit_v else c.fit.comparison))
    reasons = reasons_against(c, views, view)
    off = fitted_off(c)
    if off:
        reasons.append(off)
    why = "; ".join(reasons) if reasons else f"significant in the {view} view"
    return replace(c, judgement=replace(c.judgement, significant=not reasons, why=why))


NO_EFFECT = ("none", "unexplained")     # verdicts that name no effect


def verdict_of(ranked: list, e0s: dict, floors: dict) -> str:
    """The best candidate's effect when it counts; else "none" if the baseline is within
    twice the floor in some view, "unexplained" if it misses by more in every one."""
    if ranked and ranked[0].significant:
        return ranked[0].effect
    within = any(b <= 2 * floors[v] for v, b in e0s.items()
                 if v in floors and math.isfinite(b))
    return "none" if within or not e0s else "unexplained"


def judge(cands: list, e0, floor, n_eff: float) -> tuple[str, list]:
    """Rank the candidates and give the verdict (module doc): (the verdict, new judged
    candidates, best first).

    e0 and floor are the baseline error and noise floor, each a number (one view)
    or a dict view -> number; a candidate's error in a view is ``c.views[view][1]``
    (``c.error_after`` for the measured view when it has no views)."""
    e0s = e0 if isinstance(e0, dict) else {"measured": e0}
    floors = floor if isinstance(floor, dict) else {"measured": floor}
    out = sorted((judged(c, e0s, floors, n_eff) for c in cands),
                 key=lambda c: (not c.significant, c.aic))
    return verdict_of(out, e0s, floors), out

