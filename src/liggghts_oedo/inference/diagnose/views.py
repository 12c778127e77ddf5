"""The two views of a curve, and a run's error at its best modulus in each.

``measured`` is the headline error; ``toe`` maps the model's seating toe onto the lab's
(``compare.align_toe``): seating is the least reproducible part of a packing, and a toe
of another length shifts every later strain. Every error the diagnosis judges by is a
run's error at its best modulus at fixed fabric (:class:`Profiles`), so the baseline, the
candidates and the noise floor are all measured in one kind of number.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar

from liggghts_oedo.inference.calibrate import Surrogate, scaled_curve
from liggghts_oedo.lab.compare import Comparison, compare, toe_reference
from liggghts_oedo.lab.format import STRAIN, STRESS, LabTest

E_KEY = "particle.youngs_modulus"
VIEWS = ("measured", "toe")              # the two views of the curve
E_SPAN = 3.0                             # the modulus profile looks within E/3 .. 3E
PROFILE_LOCAL = 1.25                     # a judged run's modulus is profiled within this factor


def view_error(comparison: Comparison | None, view: str) -> float:
    """The error of a comparison in one view (inf when it cannot be had)."""
    if comparison is None:
        return float("inf")
    e = comparison.error if view == "measured" else comparison.toe_corrected_error
    return float(e) if e is not None and math.isfinite(e) else float("inf")


def scaled_comparison(ev, lab, E: float, exponent, toe: bool, postprocess=None,
                      E_run: float | None = None) -> Comparison:
    """Run ``ev`` (made at E_run, default its own modulus) brought to modulus E at fixed
    fabric (and post-processed), compared with ``lab``, its toe mapped where ``toe``."""
    c = scaled_curve(ev.result.curve, E / (E_run or ev.values[E_KEY]), exponent)
    return compare(postprocess(c) if postprocess else c, lab, toe_corrected=toe)


def profile_run(ev, lab, exponent, E_ref, postprocess=None, toe: bool = True,
                span: tuple | None = None) -> tuple[float, float]:
    """Best modulus and error of one run, the modulus varied at fixed fabric within
    ``span`` (default E_ref / E_SPAN .. E_ref x E_SPAN); toe: with the run's toe mapped
    onto the lab's, the ``toe`` view."""
    lo, hi = span or (E_ref / E_SPAN, E_ref * E_SPAN)
    if postprocess is None:
        sur = Surrogate([ev], E_KEY, exponent, lab, toe=toe)
        return sur.minimum(lo, hi, points=25)
    res = minimize_scalar(_error_at_log_modulus, bounds=(math.log(lo), math.log(hi)),
                          args=(ev, lab, exponent, toe, postprocess, ev.values.get(E_KEY, E_ref)),
                          method="bounded", options={"xatol": 1e-3})
    return float(math.exp(res.x)), float(res.fun)


def _error_at_log_modulus(logE, ev, lab, exponent, toe, postprocess, E_run) -> float:
    """The objective of :func:`profile_run` with a post-processing: the error at ln E."""
    return view_error(scaled_comparison(ev, lab, math.exp(logE), exponent, toe, postprocess,
                                        E_run), "toe" if toe else "measured")


class Profiles:
    """A run's error at its best modulus at fixed fabric, in a view (cached).

    The error the diagnosis judges by, for the baseline and every candidate alike, and
    the one its noise floor is measured in: a run at another modulus is another
    realisation of the packing's rearrangements, so a run's own error is a draw from a
    lottery whose spread the floor does not hold; its profiled error is what that
    realisation can do at its best modulus."""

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
                self._cache[k] = profile_run(ev, self.lab, self.exponent, ev.values[E_KEY],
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
