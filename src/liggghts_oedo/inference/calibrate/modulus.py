"""The modulus search: the particle Young's modulus (or the linear model's E*) against a lab.

At a fixed fabric a Hertz packing's strain at a given stress scales as E^(-2/3) (linear
contacts: E*^(-1)), so every finished run predicts the curve at any other modulus and with
it the error (:class:`Surrogate`; bracket on a log grid, then Brent). Far from the answer
the toe (seating and rearrangement, which do not scale with E) is mapped onto the lab's and
only the strain beyond it is scaled; the runs' predictions are combined by a median
weighted by how well each run fits once rescaled. Near the answer, a secant on the plain
(all-strain) predictions: each run says how far to step, the secant corrects for strain
that does not scale (sliding). :func:`search_modulus` gives the stopping rule.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize_scalar

from liggghts_oedo.core.errors import InvalidRunError
from liggghts_oedo.inference.calibrate.objective import Evaluation, LabObjective
from liggghts_oedo.inference.calibrate.parameters import (
    CalibrationError,
    Parameter,
    make_parameter,
    modulus_exponent,
    tidy,
)
from liggghts_oedo.lab.compare import Toe, align_toe, compare, toe_reference

LOCAL_RANGE = 0.05       # within 5 % of the global estimate the search turns local
SLOPE_RANGE = (-1.5, -0.5)   # d ln(E^/E) / d ln E in the local secant; -1: fixed fabric
MAX_LOCAL_STEP = 0.10     # a local step moves the modulus by at most 10 %
LOCAL_FIT = 1.5   # local steps only from runs that, rescaled, fit about as well as the best
DITHER = 0.02     # another realisation is sampled 2 % from the estimate
PROMISE_FACTOR, PROMISE_SLACK = 2.0, 0.005   # a run "misses" its local prediction beyond this
STABLE = 0.01     # chaotic regime: stop when a run moves the estimate by less than 1 %


def scaled_curve(curve, factor: float, exponent: float, toe: Toe | None = None):
    """The curve at modulus x factor, fabric fixed.

    Without ``toe``: every strain x factor**exponent. With ``toe``: the toe
    (first loading up to toe.stress_MPa) is rearrangement and seating, which do
    not scale with the modulus: it is stretched to end at the lab's toe strain,
    and the strain gained after it is scaled by factor**exponent
    (compare.align_toe).
    """
    if toe is None:
        out = curve.copy()
        out["axial_strain"] = out["axial_strain"].to_numpy(float) * factor ** exponent
        return out
    return align_toe(curve, toe, factor ** exponent)


@dataclass
class Surrogate:
    """Fixed-fabric prediction of the error at any modulus from finished runs.

    toe=True (default): the toe is mapped onto the lab's (see scaled_curve) and
    only the strain beyond it scales with the modulus; False: all strain scales.
    """
    runs: list            # Evaluations
    key: str
    exponent: float
    lab: object
    modulus_range: tuple | None = None
    width: float = 0.10   # closeness scale in log modulus of the run weights
    toe: bool = True

    def __post_init__(self):
        self._toe = toe_reference(self.lab) if self.toe else None

    def run_error(self, ev: Evaluation, value: float) -> float:
        f = value / ev.values[self.key]
        c = compare(scaled_curve(ev.result.curve, f, self.exponent, self._toe), self.lab,
                    modulus_range=self.modulus_range, toe_corrected=False)
        return c.error

    def __call__(self, value: float) -> float:
        num = den = 0.0
        for ev in self.runs:
            w = 1.0 / (1.0 + (math.log(value / ev.values[self.key]) / self.width) ** 2)
            num += w * self.run_error(ev, value) ** 2
            den += w
        return math.sqrt(num / den)

    def minimum(self, lo: float, hi: float, points: int = 41) -> tuple[float, float]:
        """Bracket on a log grid, then Brent inside the best bracket."""
        xs = np.exp(np.linspace(math.log(lo), math.log(hi), points))
        fs = np.array([self(x) for x in xs])
        i = int(np.argmin(fs))
        a, b = xs[max(0, i - 1)], xs[min(points - 1, i + 1)]
        if b <= a:
            return float(xs[i]), float(fs[i])
        res = minimize_scalar(lambda t: self(math.exp(t)), bounds=(math.log(a), math.log(b)),
                              method="bounded", options={"xatol": 1e-4})
        if res.fun <= fs[i]:
            return float(math.exp(res.x)), float(res.fun)
        return float(xs[i]), float(fs[i])

    def single_estimates(self, lo, hi) -> list[float]:
        """Each run's own best modulus (the scatter is the realisation uncertainty)."""
        out = []
        for ev in self.runs:
            s = Surrogate([ev], self.key, self.exponent, self.lab, self.modulus_range,
                          self.width, self.toe)
            out.append(s.minimum(lo, hi, points=25)[0])
        return out


@dataclass(frozen=True)
class Prediction:
    """What one run predicts at fixed fabric: the best modulus and the error there, with
    the toe mapped onto the lab's (global) and with all strain scaled (local)."""
    global_value: float
    global_error: float
    local_value: float
    local_error: float


class Step(NamedTuple):
    """A value the search proposed (or stopped at) and why."""
    value: float
    why: str


@dataclass(frozen=True)
class Proposal:
    """The search's next move: the estimate, the value to run, why, and the error a local
    step promises there (None for a global step)."""
    final: float
    value: float
    why: str
    promise: float | None


@dataclass
class SearchResult:
    key: str
    value: float                  # the modulus of the answer run
    error: float                  # its (headline) error
    evaluations: list
    surrogate_value: float | None = None     # the combined estimate
    surrogate_error: float | None = None     # best toe-corrected fixed-fabric error
    estimates: list = field(default_factory=list)         # per run: its best modulus
    estimate_errors: list = field(default_factory=list)   # per run: the error there
    steps: list[Step] = field(default_factory=list)       # proposed values and why
    converged: bool = False
    invalid: list = field(default_factory=list)   # moduli whose run failed the energy gate
    settled: bool = False     # stopped by ``settle``: the remaining runs are realisations

    @property
    def estimate(self) -> float:
        """The search's final estimate (the combined one), else its answer run's modulus."""
        return self.surrogate_value or self.value


def search_modulus(objective: LabObjective, key: str = "particle.youngs_modulus",
                   start: float | None = None, bounds: tuple | None = None,
                   max_runs: int = 5, rel_tol: float = 0.003, first: Evaluation | None = None,
                   settle: float | None = None, log=print) -> SearchResult:
    """Find the modulus that brings the model closest to the lab (see the module doc).

    Every run k gives two fixed-fabric predictions, each a bracket on a log
    grid refined by Brent's method on the predicted error:

    - global: the toe-corrected prediction (the toe mapped onto the lab's, only
      the strain beyond it scaled): its best modulus E_k^ and error r_k. The
      global estimate is the median of the E_k^ weighted by w_k = 1/r_k^2, so a
      run whose rearrangement events the lab does not share (it fits badly
      even rescaled) counts little;
    - local: all strain scaled (exact for a small step): its best modulus L_k.

    Far from the global estimate (more than LOCAL_RANGE from every run), or
    when no run near it fits the lab, plainly rescaled, about as well as the
    best toe-corrected fit of any run (local error <= LOCAL_FIT x that), the
    next run is at the global estimate. Otherwise the search is a secant on
    the local predictions, g(ln E) = ln(L/E) = 0, over the runs near the best:
    with one such run the full predicted step (slope -1, the fixed-fabric law);
    with more, a fitted slope kept in SLOPE_RANGE (strain that does not scale
    with E, e.g. sliding, shortens the predicted steps), the step capped at
    MAX_LOCAL_STEP. It stops when the estimate is within ``rel_tol`` of a run
    whose own local prediction says to stay (converged), or after ``max_runs``
    compressions. When the estimate sits on a run that points elsewhere (runs
    near each other disagree: their rearrangement events differ), the next
    run samples another realisation DITHER away.

    Chaotic models: a local step promises an error (its surrogate's); if the
    run misses it by far (more than PROMISE_FACTOR x promise + PROMISE_SLACK),
    runs differ by more than their modulus explains (different rearrangement
    events) and from then on only the weighted median is used, stopping when
    a run moves it by less than STABLE. The answer is the run nearest the
    final estimate.

    first: an evaluation already made at the start value (it is reused).

    settle: stop (``settled``) once the estimate is within this factor (in log modulus)
    of a run whose own local prediction is too: for a caller that judges every run at
    its own best modulus at fixed fabric, further steps only draw realisations, which it
    can run side by side (:func:`realisations`).
    """
    case = objective.case
    key = case.resolve_key(key)
    exponent = modulus_exponent(case, key)
    if exponent is None:
        raise CalibrationError(f"[{key}] is not the modulus of the {case['contact.model']!r} "
                               "contact model; use the general search (nelder_mead)")
    par = make_parameter(case, key, *(bounds or (None, None)))
    start = tidy(start if start is not None else case.get(key))
    search = _ModulusSearch(objective, par, exponent, rel_tol, max_runs, log, settle)
    if first is not None and math.isclose(first.values.get(key, case.get(key)), start,
                                          rel_tol=1e-9):
        search.add(first.with_value(key, start), Step(start, "start"))
    else:
        search.add(objective.evaluate({key: start}), Step(start, "start"))
    return search.run()


class _ModulusSearch:
    """The state of one modulus search: its runs, their predictions, its steps."""

    def __init__(self, objective: LabObjective, par: Parameter, exponent: float,
                 rel_tol: float, max_runs: int, log, settle: float | None = None):
        self.objective, self.par, self.key = objective, par, par.key
        self.rel_tol, self.max_runs, self.log = rel_tol, max_runs, log
        self.settle = settle
        self.stopped_settled = False
        self.toe_sur = Surrogate([], self.key, exponent, objective.lab, objective.modulus_range,
                                 toe=True)
        self.loc_sur = Surrogate([], self.key, exponent, objective.lab, objective.modulus_range,
                                 toe=False)
        self.evs: list[Evaluation] = []
        self.preds: list[Prediction] = []
        self.steps: list[Step] = []
        self.estimates: list[float] = []
        self.converged = False
        self.chaotic = False      # set when a run misses the error its local step promised
        self.dithers = 0
        self.invalid: list[float] = []   # moduli whose run failed the energy gate

    def add(self, ev: Evaluation, step: Step):
        self.evs.append(ev)
        self.steps.append(step)
        self.preds.append(self.predict(ev))

    def predict(self, ev: Evaluation) -> Prediction:
        E = ev.values[self.key]
        lo, hi = self.par.lo, self.par.hi
        self.toe_sur.runs = [ev]
        g_hat, r = self.toe_sur.minimum(lo, hi, points=25)
        self.loc_sur.runs = [ev]
        l_hat, lr = self.loc_sur.minimum(max(lo, E / 1.5), min(hi, E * 1.5), points=17)
        self.log(f"  {self.key} = {E:.4g}: error {ev.error:.2%}; fixed fabric: toe-corrected "
                 f"best {g_hat:.4g} ({r:.2%}), local best {l_hat:.4g} ({lr:.2%})")
        return Prediction(g_hat, r, l_hat, lr)

    def clamp(self, x: float) -> float:
        return min(max(x, self.par.lo), self.par.hi)

    def nearest(self, x: float) -> tuple[int, float]:
        """The run nearest ``x`` and its distance in log modulus."""
        d = [abs(math.log(x / e.values[self.key])) for e in self.evs]
        i = min(range(len(d)), key=d.__getitem__)
        return i, d[i]

    def settled(self, i: int) -> bool:
        """Run i's own local prediction says: stay."""
        return abs(math.log(self.preds[i].local_value / self.evs[i].values[self.key])) \
            <= 3 * self.rel_tol

    def propose(self) -> Proposal:
        """The global estimate, or a local secant step when runs near it fit well."""
        est = _weighted_median([p.global_value for p in self.preds],
                               [1.0 / max(p.global_error, 1e-6) ** 2 for p in self.preds])
        self.estimates.append(est)
        r_best = min(p.global_error for p in self.preds)
        local = [] if self.chaotic else [
            i for i, e in enumerate(self.evs)
            if abs(math.log(est / e.values[self.key])) <= LOCAL_RANGE
            and self.preds[i].local_error <= LOCAL_FIT * r_best]
        if not local:
            return Proposal(self.clamp(est), est,
                            "global: weighted median of the toe-corrected estimates", None)
        final, x, why, b = _local_step(self.evs, self.preds, self.key, local)
        self.loc_sur.runs = [self.evs[b]]
        return Proposal(self.clamp(final), x, why, self.loc_sur(self.clamp(x)))

    def stop(self, final: float) -> str | None:
        """Why the search stops at the estimate ``final`` (None: it goes on)."""
        i, d = self.nearest(tidy(final))
        if not self.chaotic and d <= self.rel_tol and self.settled(i):
            self.converged = True
            return (f"converged: within {self.rel_tol:.1%} of a run that predicts no "
                    "further step")
        if self.chaotic and len(self.estimates) >= 2 and \
                abs(math.log(self.estimates[-1] / self.estimates[-2])) <= STABLE:
            self.converged = True
            return f"converged: the estimate moved less than {STABLE:.0%} with the last run"
        if self.settle is not None and d <= self.settle and abs(math.log(
                self.preds[i].local_value / self.evs[i].values[self.key])) <= self.settle:
            self.stopped_settled = True
            return (f"settled: within {self.settle:.0%} of a run whose own prediction is "
                    "too; further runs are realisations")
        if len(self.evs) + len(self.invalid) >= self.max_runs:
            return "run budget spent"
        return None

    def next_run(self, p: Proposal) -> Proposal:
        """The proposal moved off a run it sits on: the runs there disagree (their
        rearrangement events differ), so another realisation nearby is sampled; so too
        off a run that failed the energy gate."""
        x = tidy(self.clamp(p.value))
        if self.nearest(x)[1] > self.rel_tol and \
                all(abs(math.log(x / f)) > self.rel_tol for f in self.invalid):
            return Proposal(p.final, x, p.why, p.promise)
        self.dithers += 1
        x = tidy(p.final * (1 + DITHER * (1 if self.dithers % 2 else -1)))
        return Proposal(p.final, x, "another realisation near the estimate (the runs there "
                        "disagree)", None)

    def check_promise(self, p: Proposal):
        """A run far worse than its local step promised makes the search chaotic."""
        err = self.evs[-1].error
        if p.promise is None or not err > PROMISE_FACTOR * p.promise + PROMISE_SLACK:
            return
        self.chaotic = True
        self.log(f"  the run missed its predicted error ({err:.2%} against {p.promise:.2%}): "
                 "runs differ by more than the modulus (rearrangement events); only the "
                 "combined estimate is used from now on")
        self.steps.append(Step(p.value, f"prediction missed ({err:.2%} vs {p.promise:.2%}): "
                               "chaotic, global estimate only"))

    def run(self) -> SearchResult:
        while True:
            p = self.propose()
            why = self.stop(p.final)
            if why is not None:
                self.steps.append(Step(tidy(p.final), why))
                break
            p = self.next_run(p)
            try:
                ev = self.objective.evaluate({self.key: p.value})
            except InvalidRunError as exc:
                # a dynamic event (a rearrangement burst), not a quasi-static test: the
                # search is not fitted to it, says so, and spends a run of its budget
                self.invalid.append(p.value)
                self.log(f"  {self.key} = {p.value:.4g}: left out, "
                         f"{str(exc).splitlines()[0]}")
                self.steps.append(Step(p.value, "its run failed the energy gate: left out"))
                continue
            self.add(ev, Step(p.value, p.why))
            self.check_promise(p)
        final = p.final
        answer = min(self.evs, key=lambda e: abs(math.log(final / e.values[self.key])))
        return SearchResult(self.key, answer.values[self.key], answer.error, self.evs,
                            float(final), float(min(q.global_error for q in self.preds)),
                            [float(q.global_value) for q in self.preds],
                            [float(q.global_error) for q in self.preds], self.steps,
                            self.converged, list(self.invalid), self.stopped_settled)


def realisations(result: SearchResult, n: int, rel_tol: float = 0.003) -> list[float]:
    """n moduli near a search's estimate, DITHER apart (the estimate, then alternately
    above and below it), each further than ``rel_tol`` from the search's runs: the
    realisations a settled search leaves to run side by side."""
    est = result.estimate
    taken = [e.values[result.key] for e in result.evaluations] + list(result.invalid)
    out, k = [], 0
    while len(out) < n:
        x = tidy(est * (1 + DITHER * ((k + 1) // 2) * (1 if k % 2 else -1)))
        k += 1
        if all(abs(math.log(x / t)) > rel_tol for t in taken + out):
            out.append(x)
    return out


def _weighted_median(values, weights) -> float:
    """Weighted median in log space (robust to a run with rearrangement events)."""
    lv = np.log(np.asarray(values, float))
    w = np.asarray(weights, float)
    order = np.argsort(lv)
    lv, w = lv[order], w[order]
    c = np.cumsum(w) / w.sum()
    i = int(np.searchsorted(c, 0.5))
    if i > 0 and math.isclose(c[i - 1], 0.5):
        return float(np.exp(0.5 * (lv[i - 1] + lv[i])))
    return float(np.exp(lv[min(i, len(lv) - 1)]))


def _local_step(evs, preds: list[Prediction], key, candidates) -> tuple[float, float, str, int]:
    """Secant on g = ln(L_k/E_k) over the runs near the best of the candidates:
    (root, the root capped to MAX_LOCAL_STEP from that run, why, that run's index)."""
    best = min(candidates, key=lambda i: evs[i].error)
    xb = math.log(evs[best].values[key])
    idx = [i for i in candidates if abs(math.log(evs[i].values[key]) - xb) <= 2 * LOCAL_RANGE]
    x = np.array([math.log(evs[i].values[key]) for i in idx])
    g = np.array([math.log(preds[i].local_value / evs[i].values[key]) for i in idx])
    slope = -1.0
    if len(idx) >= 2 and np.ptp(x) > 1e-3:
        w = np.array([1.0 / max(preds[i].local_error, 1e-6) ** 2 for i in idx])
        xm, gm = np.average(x, weights=w), np.average(g, weights=w)
        var = np.average((x - xm) ** 2, weights=w)
        if var > 0:
            slope = float(np.average((x - xm) * (g - gm), weights=w) / var)
        slope = min(max(slope, SLOPE_RANGE[0]), SLOPE_RANGE[1])
        root = xm - gm / slope
    else:
        root = xb + g[idx.index(best)] / -slope
    capped = min(max(root, xb - MAX_LOCAL_STEP), xb + MAX_LOCAL_STEP)
    return math.exp(root), math.exp(capped), f"local secant (slope {slope:.2f})", best
