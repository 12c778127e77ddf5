"""A candidate effect: its fit, the evidence for it, and the verdict on it.

The three parts come from three steps: fitting (:mod:`.fit`) gives the :class:`Fit`,
the comparison of its curve features with the lab's gives the :class:`Evidence`, and
:func:`.verdict.judge` adds the :class:`Judgement`, returning new candidates.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from liggghts_oedo.effects import family_of
from liggghts_oedo.lab.compare import Comparison

PAIR = "+"             # a pair's name: "A+B" (:mod:`.pairs`)


def effects_of(name: str) -> list[str]:
    """The catalogue effects a candidate's name stands for (one, or the two of a pair)."""
    return name.split(PAIR)


@dataclass(frozen=True)
class ViewFit:
    """The strength and modulus fitted in one view, and the curve they give."""
    parameters: dict                    # SI values, the modulus included
    comparison: Comparison | None = None
    error: float = float("nan")         # at the fitted parameters (the profiled error)
    run_error: float | None = None      # the best run's own error at the modulus it ran at
    run_modulus: float | None = None    # the modulus that run was made at


@dataclass(frozen=True)
class Fit:
    """What fitting the effect gave, in the measured view unless ``views``/``fits`` say."""
    error_before: float
    error_after: float
    parameters: dict = field(default_factory=dict)   # SI values, the modulus included
    added_parameters: int = 1
    views: dict = field(default_factory=dict)  # view -> (error before, error after)
    fits: dict = field(default_factory=dict)   # view -> ViewFit
    comparison: Comparison | None = None
    runs: int = 0
    searched: dict = field(default_factory=dict)   # parameter key -> [lo, hi] (SI) searched
    packings: tuple = ()                           # the packings its runs used
    skipped: str = ""                              # why it was not fitted (no runs spent)


@dataclass(frozen=True)
class Evidence:
    """The candidate's curve features against the lab's and the baseline's."""
    signature_score: float = 0.0        # Effect.signature_score of lab - baseline
    signature_z: float = 0.0            # Effect.signature_z of lab - baseline
    feature_evidence: float = 0.0       # largest declared feature moved, in packing scatters
    feature_note: str = ""
    feature_chi2: dict = field(default_factory=dict)    # view -> chi2_features - baseline's
    baseline_views: dict = field(default_factory=dict)  # view -> its own baseline error
    own_floors: dict = field(default_factory=dict)      # view -> the floor its model shows
    own_floors_low: dict = field(default_factory=dict)  # view -> its lower confidence bound


@dataclass(frozen=True)
class Judgement:
    """The verdict on one candidate: its rank, whether it counts and why, and the errors
    and parameters of the view it is judged in."""
    aic: float
    significant: bool
    why: str
    view: str                           # the view it is scored in
    views: dict                         # view -> (error before, error after)
    error_before: float
    error_after: float
    parameters: dict
    comparison: Comparison | None = None
    p: float = float("nan")             # how often noise alone lowers the IC this far
    short_of_floor: bool = False        # the rule's one objection: it leaves too much


@dataclass(frozen=True)
class Candidate:
    """One effect of the catalogue tried against the lab; before it is judged its
    errors and parameters are the fit's, after it those of the view it is judged in."""
    effect: str
    fit: Fit
    evidence: Evidence = field(default_factory=Evidence)
    judgement: Judgement | None = None

    @property
    def error_before(self) -> float:
        return self.fit.error_before if self.judgement is None else self.judgement.error_before

    @property
    def error_after(self) -> float:
        return self.fit.error_after if self.judgement is None else self.judgement.error_after

    @property
    def parameters(self) -> dict:
        return self.fit.parameters if self.judgement is None else self.judgement.parameters

    @property
    def comparison(self) -> Comparison | None:
        return self.fit.comparison if self.judgement is None else self.judgement.comparison

    @property
    def views(self) -> dict:
        return self.fit.views if self.judgement is None else self.judgement.views

    @property
    def view(self) -> str:
        return "measured" if self.judgement is None else self.judgement.view

    @property
    def aic(self) -> float:
        return float("nan") if self.judgement is None else self.judgement.aic

    @property
    def significant(self) -> bool:
        return self.judgement is not None and self.judgement.significant

    @property
    def why(self) -> str:
        return "" if self.judgement is None else self.judgement.why

    def floor_in(self, view: str, baseline_floor: float) -> float:
        """The noise floor its IC is measured in, in a view: the baseline's, or its own
        model's where that was measured and is larger (a model that scatters widely
        falls far by luck, and its fall is counted in its own unit)."""
        return max(baseline_floor, self.evidence.own_floors.get(view, 0.0))

    def gap_floor_in(self, view: str, baseline_floor: float) -> float:
        """The noise floor its fit must come within twice of, in a view: the baseline's,
        or the lower confidence bound of its own model's where that is larger. A scatter
        measured on a few packings relaxes the test only as far as they show beyond
        doubt: a model is not made to fit by being irreproducible."""
        return max(baseline_floor, self.evidence.own_floors_low.get(view, 0.0))

    def error_in(self, view: str) -> float | None:
        """Its error after the fit in one view (error_after for the measured view when it
        carries no views)."""
        return self.views.get(view, (None, self.error_after if view == "measured" else None))[1]

    def to_json(self) -> dict:
        f, ev = self.fit, self.evidence
        return {"effect": self.effect, "family": family_of(self.effect),
                "error_before": self.error_before,
                "error_after": self.error_after, "parameters": self.parameters,
                "parameters_by_view": {k: v.parameters for k, v in f.fits.items()},
                "views": {k: {"error_before": a, "error_after": b}
                          for k, (a, b) in self.views.items()}, "scored_in_view": self.view,
                "added_parameters": f.added_parameters, "aic": self.aic,
                "p_noise": None if self.judgement is None else self.judgement.p,
                "signature_score": ev.signature_score, "signature_z": ev.signature_z,
                "significant": self.significant,
                "feature_evidence": ev.feature_evidence, "feature_note": ev.feature_note,
                "feature_chi2_change": ev.feature_chi2,
                "own_floors": ev.own_floors, "own_floors_low": ev.own_floors_low,
                "run_errors": {k: {"error": v.run_error, "modulus": v.run_modulus}
                               for k, v in f.fits.items()},
                "searched_bounds": f.searched,
                "runs": f.runs, "why": self.why, "skipped": bool(f.skipped)}
