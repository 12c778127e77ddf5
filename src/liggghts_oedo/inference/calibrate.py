"""Calibration against a lab curve: searches apart from the solver call.

The *objective* (:class:`LabObjective`) is the only part that runs LIGGGHTS:
given parameter values it compresses ``case.with_values(values)`` on one fixed
packing (through an executor, so several at once), compares the curve with
the lab test and returns an :class:`Evaluation` (the error, the comparison,
the run). The *searches* only propose values and read errors:

- :func:`search_modulus`: the particle Young's modulus (or the linear model's
  effective modulus E*) with the contact physics. At a fixed fabric a Hertz
  packing's strain at a given stress scales as E^(-2/3) (linear contacts:
  E*^(-1)), so every finished run predicts the curve at any other modulus and
  with it the error (:class:`Surrogate`; bracket on a log grid, then Brent).
  Far from the answer the toe (seating and rearrangement, which do not scale
  with E) is mapped onto the lab's and only the strain beyond it is scaled;
  the runs' predictions are combined by a median weighted by how well each
  run fits once rescaled. Near the answer, a secant on the plain (all-strain)
  predictions: each run says how far to step, the secant corrects for strain
  that does not scale (sliding). See the function for the stopping rule.
- :func:`search_packing_friction`: the packing friction (the study's mu_CA) to
  the lab's initial porosity, by secant steps on porosity(mu), bracketed once
  the target is bracketed (measured on the small specimen: the porosity rises
  monotonically with the packing friction, 0.441 at 0, 0.453 at 0.2, 0.465 at
  0.5). Each trial is one packing plus a short probe compression to just
  past seating, where the initial porosity is taken.
- :func:`nelder_mead`: any numeric case keys and effect parameters
  ("effects.<name>.<param>") together, in coordinates scaled to [0, 1]
  between bounds (log-scaled for moduli and log-scale effect parameters).

:func:`calibrate` combines them: the error before, the packing friction first
(if asked), then the modulus, then the other parameters; it reports the error
before and after, the values, the sensitivity of the error around the optimum
and the numbers of compressions and packings. :func:`sweep` runs explicit grids.

Measured on tests/data/small_case.toml (500 spheres, 8.6 diameters across):
the curve is chaotic in E on one packing. Moduli 0.03 % apart gave curves
6 % of the stress range apart, 1 % apart up to 26 %, through different
rearrangement events; a slower plate (50 mm/s), a stiffer packing modulus
(2 GPa), 1,000 spheres in 8 mm or 600 in a flat 9 mm cell did not change
that. The per-run estimates of the modulus then scatter by 10-20 %, and the
calibrated value with them; the report states that scatter. With 2,000
spheres (decks/uniform_0p7mm_hertz, 14 diameters across) the per-run estimates
of a synthetic 32 GPa specimen fell within 30.3-33.7 GPa on eight moduli from
25 to 36 GPa, and calibrate from 25 GPa returned 31.98 GPa in 5 compressions.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from liggghts_oedo.case.schema import PACKING_KEYS, Case, flat_defaults
from liggghts_oedo.core.errors import OedoError, UsageError
from liggghts_oedo.core.units import fmt
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.engine.executors import (
    BACKGROUND as PACK_AHEAD_PRIORITY,  # packings made for later
)
from liggghts_oedo.engine.executors import CompressJob, PackJob, SerialExecutor, _call
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.engine.simulation import analyse, pack_definition
from liggghts_oedo.lab.compare import (
    Comparison,
    Toe,
    align_toe,
    compare,
    same_stress_path,
    toe_reference,
)

MODULUS_EXPONENTS = {   # strain at a given stress ~ modulus ** exponent (fixed fabric)
    ("particle.youngs_modulus", "hertz"): -2.0 / 3.0,
    ("contact.effective_modulus", "linear"): -1.0,
}
LOG_KEYS = ("particle.youngs_modulus", "wall.youngs_modulus", "contact.effective_modulus",
            "packing.youngs_modulus", "test.plate_speed")
DEFAULT_SPAN = {"particle.youngs_modulus": (0.2, 5.0), "contact.effective_modulus": (0.2, 5.0)}
SIGNIFICANT = 4          # proposed values are rounded to 4 significant digits


class CalibrationError(OedoError, ValueError):
    pass


def tidy(value: float) -> float:
    """Round to SIGNIFICANT digits: repeatable proposals hit the run store."""
    if value == 0 or not math.isfinite(value):
        return value
    return float(f"{value:.{SIGNIFICANT}g}")


# ---------------------------------------------------------------------------
# parameters

@dataclass(frozen=True)
class Parameter:
    """A parameter to calibrate: a resolved case key with SI bounds."""
    key: str
    lo: float
    hi: float
    log: bool = False

    def to_unit(self, x: float) -> float:
        if self.log:
            return (math.log(x) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (x - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        u = min(1.0, max(0.0, u))
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)


def make_parameter(case: Case, name: str, lo: float | None = None,
                   hi: float | None = None) -> Parameter:
    """Resolve ``name`` (alias, dotted key or effects.<name>.<param>) with bounds.

    Default bounds: an effect parameter's own; a modulus 0.2-5 x its value;
    any other key 0.25-4 x its value (0-1 for a value of 0), inside the
    schema's bounds.
    """
    key = case.resolve_key(name)
    value = case.get(key)
    log = key in LOG_KEYS
    if key.startswith("effects."):
        _, eff, par = key.split(".")
        spec = CATALOGUE[eff].parameters[par]
        d_lo, d_hi, log = spec.lo, spec.hi, spec.log_scale
        if value is None:
            value = spec.default
    else:
        f = flat_defaults()[key]
        if f.kind in ("str", "choice", "stages", "length_list", "float_list", "pressure_pair"):
            raise CalibrationError(f"{case.source}: [{key}] is not a number and cannot be "
                                   "calibrated")
        if value is None:
            raise CalibrationError(f"{case.source}: [{key}] has no value in the case; set a "
                                   "starting value first")
        a, b = DEFAULT_SPAN.get(key, (0.25, 4.0))
        d_lo, d_hi = (value * a, value * b) if value > 0 else (0.0, 1.0)
        s_lo, s_hi = f.bounds
        if s_lo is not None:
            d_lo = max(d_lo, s_lo)
        if s_hi is not None:
            d_hi = min(d_hi, s_hi)
    lo = d_lo if lo is None else lo
    hi = d_hi if hi is None else hi
    if not lo < hi:
        raise CalibrationError(f"[{key}] bounds {lo:g}..{hi:g} are empty")
    if log and lo <= 0:
        log = False
    return Parameter(key, float(lo), float(hi), log)


def is_packing_key(case: Case, key: str) -> bool:
    if key.startswith("effects."):
        return CATALOGUE[key.split(".")[1]].affects_packing
    return key.startswith(PACKING_KEYS)


# ---------------------------------------------------------------------------
# the objective: the only part that runs LIGGGHTS

@dataclass
class Evaluation:
    values: dict                  # key -> SI value (as run)
    error: float
    comparison: Comparison
    result: object                # simulation Result
    run_dir: Path
    pack_dir: Path
    executed: bool                # LIGGGHTS ran (False: found in the run store)
    liggghts_wall_s: float
    kind: str = "compression"     # or "probe" (short run to the seating point)


class LabObjective:
    """Runs compressions of ``case.with_values(values)`` and measures them against ``lab``.

    One packing serves every evaluation (``pack_dir``; packed on first use)
    unless a value changes the packing, in which case that evaluation packs
    its own (found again by hash next time). ``evaluate_many`` runs its
    batch through the executor, in parallel, at ``priority`` (of the jobs
    waiting for a worker the highest goes first; packings ahead go at
    PACK_AHEAD_PRIORITY, below everything that waits for its result).
    """
    priority = 0

    def __init__(self, case: Case, lab, store=None, profile=None, executor=None,
                 pack_dir: Path | None = None, modulus_range=None):
        self.case, self.lab = case, lab
        self.store = store or RunStore()
        self.profile = profile
        self.executor = executor or SerialExecutor()
        self.pack_dir = Path(pack_dir) if pack_dir else None
        self.modulus_range = modulus_range
        self.history: list[Evaluation] = []
        self.packings: dict[str, bool] = {}      # pack dir -> LIGGGHTS ran it here
        self.liggghts_wall_s = 0.0
        self._memo: dict = {}

    # packing -------------------------------------------------------------
    def ensure_packing(self, case: Case | None = None) -> Path:
        res = self.executor.run([PackJob(case or self.case, str(self.store.root),
                                         self.profile)], priority=self.priority)[0]
        self.packings.setdefault(res.pack_dir, res.pack_executed)
        self.liggghts_wall_s += res.liggghts_wall_s
        if case is None:
            self.pack_dir = Path(res.pack_dir)
        return Path(res.pack_dir)

    def pack_ahead(self, batch: list[dict], case: Case | None = None) -> list:
        """Start the packings of ``batch`` (values that change the packing, on ``case``,
        by default this objective's) on idle workers and return at once (futures; none
        with one worker, where it would only serialise the same work): a later
        evaluation finds them in the run store."""
        if getattr(self.executor, "jobs", 1) <= 1:
            return []
        base = case or self.case
        return [self.executor.submit(_call, PackJob(base.with_values(v) if v else base,
                                                    str(self.store.root), self.profile),
                                     priority=PACK_AHEAD_PRIORITY) for v in batch]

    def rebase(self, case: Case, pack_dir: Path | None = None):
        """Use another base case (e.g. the calibrated packing friction) from now on."""
        self.case = case
        self.pack_dir = Path(pack_dir) if pack_dir else None
        self._memo = {}

    # evaluations ---------------------------------------------------------
    def case_for(self, values: dict) -> Case:
        return self.case.with_values({k: v for k, v in values.items()}) if values else self.case

    def evaluate(self, values: dict | None = None) -> Evaluation:
        return self.evaluate_many([values or {}])[0]

    def evaluate_many(self, batch: list[dict], kind: str = "compression") -> list[Evaluation]:
        if self.pack_dir is None:
            self.ensure_packing()
        batch = [{k: (v if isinstance(v, int) else tidy(float(v)))   # seeds stay whole
                  for k, v in (vals or {}).items()} for vals in batch]
        todo, jobs, cases = [], [], []
        for vals in batch:
            memo_key = (kind, tuple(sorted(vals.items())))
            if memo_key in self._memo:
                continue
            case = self.case_for(vals)
            if kind == "probe":
                case = probe_case(case)
            own_pack = any(is_packing_key(self.case, k) for k in vals)
            jobs.append(CompressJob(case, str(self.store.root), self.profile,
                                    None if own_pack else str(self.pack_dir)))
            todo.append(memo_key)
            cases.append((vals, case))
        results = self.executor.run(jobs, priority=self.priority) if jobs else []
        for memo_key, (vals, case), res in zip(todo, cases, results):
            self.packings.setdefault(res.pack_dir, res.pack_executed)
            self.liggghts_wall_s += res.liggghts_wall_s
            result = analyse(case, Path(res.run_dir), Path(res.pack_dir)).require_valid()
            cmp = (compare(result, self.lab, modulus_range=self.modulus_range)
                   if kind == "compression" else None)
            ev = Evaluation(vals, cmp.error if cmp else float("nan"), cmp, result,
                            Path(res.run_dir), Path(res.pack_dir), res.executed,
                            res.liggghts_wall_s, kind)
            self._memo[memo_key] = ev
            self.history.append(ev)
        return [self._memo[(kind, tuple(sorted(v.items())))] for v in batch]

    # counts --------------------------------------------------------------
    @property
    def compressions(self) -> int:
        return len(self.history)

    @property
    def executed(self) -> int:
        return sum(1 for e in self.history if e.executed)

    def __call__(self, values: dict) -> float:
        """f(values) -> error: the plain callback a generic optimiser wants."""
        return self.evaluate(values).error


def probe_case(case: Case) -> Case:
    """The same test stopped shortly after seating: its initial porosity equals
    the full test's (the trajectory up to seating does not depend on later stages)."""
    seat = case["test.seating_stress"]
    first = case.stages[0]
    target = max(4 * seat, 0.2e6)
    if first.kind == "stress":
        target = min(target, 0.5 * (seat + first.target))
    return case.with_values({"test.stages": [f"load to {target / 1e6:.6g} MPa"]})


# ---------------------------------------------------------------------------
# the modulus: physics surrogate, bracket, Brent

def modulus_exponent(case: Case, key: str) -> float | None:
    return MODULUS_EXPONENTS.get((key, case["contact.model"]))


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
        from scipy.optimize import minimize_scalar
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
    steps: list = field(default_factory=list)      # (proposed value, why)
    converged: bool = False


LOCAL_RANGE = 0.05       # within 5 % of the global estimate the search turns local
SLOPE_RANGE = (-1.5, -0.5)   # d ln(E^/E) / d ln E in the local secant; -1: fixed fabric
MAX_LOCAL_STEP = 0.10     # a local step moves the modulus by at most 10 %


def search_modulus(objective: LabObjective, key: str = "particle.youngs_modulus",
                   start: float | None = None, bounds: tuple | None = None,
                   max_runs: int = 5, rel_tol: float = 0.003, first: Evaluation | None = None,
                   log=print) -> SearchResult:
    """Find the modulus that brings the model closest to the lab (see module doc).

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
    """
    case = objective.case
    key = case.resolve_key(key)
    exponent = modulus_exponent(case, key)
    if exponent is None:
        raise CalibrationError(f"[{key}] is not the modulus of the {case['contact.model']!r} "
                               "contact model; use the general search (nelder_mead)")
    par = make_parameter(case, key, *(bounds or (None, None)))
    start = tidy(start if start is not None else case.get(key))
    if first is not None and math.isclose(first.values.get(key, case.get(key)), start,
                                          rel_tol=1e-9):
        evs = [_with_value(first, key, start)]
    else:
        evs = [objective.evaluate({key: start})]
    steps = [(start, "start")]
    toe_sur = Surrogate([], key, exponent, objective.lab, objective.modulus_range, toe=True)
    loc_sur = Surrogate([], key, exponent, objective.lab, objective.modulus_range, toe=False)

    def predict(ev):
        E = ev.values[key]
        toe_sur.runs = [ev]
        g_hat, r = toe_sur.minimum(par.lo, par.hi, points=25)
        loc_sur.runs = [ev]
        lo, hi = max(par.lo, E / 1.5), min(par.hi, E * 1.5)
        l_hat, lr = loc_sur.minimum(lo, hi, points=17)
        log(f"  {key} = {E:.4g}: error {ev.error:.2%}; fixed fabric: toe-corrected best "
            f"{g_hat:.4g} ({r:.2%}), local best {l_hat:.4g} ({lr:.2%})")
        return g_hat, r, l_hat, lr

    preds = [predict(evs[0])]
    converged = False

    def nearest(x):
        i = min(range(len(evs)), key=lambda j: abs(math.log(x / evs[j].values[key])))
        return i, abs(math.log(x / evs[i].values[key]))

    def settled(i):       # the run's own local prediction says: stay
        return abs(math.log(preds[i][2] / evs[i].values[key])) <= 3 * rel_tol

    dithers = 0
    chaotic = False       # set when a run misses the error its local prediction promised
    estimates = []
    while True:
        est = _weighted_median([p[0] for p in preds], [1.0 / max(p[1], 1e-6) ** 2 for p in preds])
        estimates.append(est)
        r_best = min(p[1] for p in preds)
        local = [] if chaotic else [
            i for i, e in enumerate(evs) if abs(math.log(est / e.values[key])) <= LOCAL_RANGE
            and preds[i][3] <= LOCAL_FIT * r_best]
        final, x, why, promise = est, est, "global: weighted median of the toe-corrected " \
            "estimates", None
        if local:
            final, x, why, b = _local_step(evs, preds, key, local)
            loc_sur.runs = [evs[b]]
            promise = loc_sur(min(max(x, par.lo), par.hi))
        final = min(max(final, par.lo), par.hi)
        i, d = nearest(tidy(final))
        if not chaotic and d <= rel_tol and settled(i):
            converged = True
            steps.append((tidy(final), f"converged: within {rel_tol:.1%} of a run that "
                          "predicts no further step"))
            break
        if chaotic and len(estimates) >= 2 and abs(math.log(estimates[-1] / estimates[-2])) \
                <= STABLE:
            converged = True
            steps.append((tidy(final), f"converged: the estimate moved less than {STABLE:.0%} "
                          "with the last run"))
            break
        if len(evs) >= max_runs:
            steps.append((tidy(final), "run budget spent"))
            break
        x = tidy(min(max(x, par.lo), par.hi))
        if nearest(x)[1] <= rel_tol:
            # the estimate sits on a run that would move elsewhere: the runs here disagree
            # (rearrangement events differ between realisations); sample another one nearby
            dithers += 1
            x = tidy(final * (1 + DITHER * (1 if dithers % 2 else -1)))
            why, promise = "another realisation near the estimate (the runs there disagree)", None
        evs.append(objective.evaluate({key: x}))
        steps.append((x, why))
        preds.append(predict(evs[-1]))
        if promise is not None and evs[-1].error > PROMISE_FACTOR * promise + PROMISE_SLACK:
            chaotic = True
            log(f"  the run missed its predicted error ({evs[-1].error:.2%} against "
                f"{promise:.2%}): runs differ by more than the modulus (rearrangement "
                "events); only the combined estimate is used from now on")
            steps.append((x, f"prediction missed ({evs[-1].error:.2%} vs {promise:.2%}): "
                          "chaotic, global estimate only"))
    answer = min(evs, key=lambda e: abs(math.log(final / e.values[key])))
    return SearchResult(key, answer.values[key], answer.error, evs, float(final),
                        float(min(p[1] for p in preds)), [float(p[0]) for p in preds],
                        [float(p[1]) for p in preds], steps, converged)


LOCAL_FIT = 1.5   # local steps only from runs that, rescaled, fit about as well as the best
DITHER = 0.02     # another realisation is sampled 2 % from the estimate
PROMISE_FACTOR, PROMISE_SLACK = 2.0, 0.005   # a run "misses" its local prediction beyond this
STABLE = 0.01     # chaotic regime: stop when a run moves the estimate by less than 1 %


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


def _local_step(evs, preds, key, candidates) -> tuple[float, float, str, int]:
    """Secant on g = ln(L_k/E_k) over the runs near the best of the candidates:
    (root, the root capped to MAX_LOCAL_STEP from that run, why, that run's index)."""
    best = min(candidates, key=lambda i: evs[i].error)
    xb = math.log(evs[best].values[key])
    idx = [i for i in candidates if abs(math.log(evs[i].values[key]) - xb) <= 2 * LOCAL_RANGE]
    x = np.array([math.log(evs[i].values[key]) for i in idx])
    g = np.array([math.log(preds[i][2] / evs[i].values[key]) for i in idx])
    slope = -1.0
    if len(idx) >= 2 and np.ptp(x) > 1e-3:
        w = np.array([1.0 / max(preds[i][3], 1e-6) ** 2 for i in idx])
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


def _with_value(ev: Evaluation, key, value) -> Evaluation:
    vals = dict(ev.values)
    vals[key] = value
    return Evaluation(vals, ev.error, ev.comparison, ev.result, ev.run_dir, ev.pack_dir,
                      ev.executed, ev.liggghts_wall_s, ev.kind)


# ---------------------------------------------------------------------------
# packing friction to the initial porosity

@dataclass
class PackingSearch:
    value: float
    porosity: float
    target: float
    trials: list          # (packing friction, initial porosity, pack_dir)
    case: Case
    pack_dir: Path


POROSITY_SLOPE = 0.05          # d porosity / d packing friction, first guess (measured 0.045)
POROSITY_SLOPE_RANGE = (0.02, 0.2)
MAX_FRICTION_STEP = 0.3


def search_packing_friction(objective: LabObjective, target: float, tol: float = 0.003,
                            max_packings: int = 4, first_porosity: float | None = None,
                            bounds=(0.0, 1.5), log=print) -> PackingSearch:
    """Packing friction whose specimen has the lab's initial porosity ``target``.

    Porosity at seating rises with packing friction (measured on the small
    specimen: 0.441 at 0, 0.450 at 0.1, 0.453 at 0.2, 0.456 at 0.35, 0.465 at
    0.5), but a 500-sphere packing scatters by ~0.003 from seed to seed and
    friction to friction. So: once the target is bracketed, linear
    interpolation between the two bracketing trials nearest it; before that, a
    step from the trial nearest the target with the slope fitted over the
    trials (first guess POROSITY_SLOPE), kept in POROSITY_SLOPE_RANGE, and
    the step kept below MAX_FRICTION_STEP. Each trial is a packing plus a
    probe compression to just past seating. Returns the trial nearest the
    target.
    """
    key = "packing.friction"
    base = objective.case
    mu0 = base[key]
    trials = []            # (mu, porosity, case, pack_dir)

    def trial(mu):
        mu = tidy(min(max(mu, bounds[0]), bounds[1]))
        ev = objective.evaluate_many([{key: mu}], kind="probe")[0]
        n = float(ev.result.summary["initial_porosity"])
        trials.append((mu, n, base.with_values({key: mu}), ev.pack_dir))
        log(f"  packing friction {mu:.4g}: initial porosity {n:.4f} (lab {target:.4f})")

    if first_porosity is not None:
        trials.append((mu0, first_porosity, base, objective.pack_dir))
        log(f"  packing friction {mu0:.4g}: initial porosity {first_porosity:.4f} "
            f"(lab {target:.4f})")
    else:
        trial(mu0)
    while min(abs(t[1] - target) for t in trials) > tol and len(trials) < max_packings:
        below = [t for t in trials if t[1] < target]
        above = [t for t in trials if t[1] >= target]
        if below and above:
            (m1, n1), (m2, n2) = ((max(below, key=lambda t: t[1])[:2]),
                                  (min(above, key=lambda t: t[1])[:2]))
            nxt = m1 + (target - n1) * (m2 - m1) / (n2 - n1) if n2 != n1 else 0.5 * (m1 + m2)
        else:
            slope = POROSITY_SLOPE
            mus = np.array([t[0] for t in trials])
            if len(trials) >= 2 and np.ptp(mus) > 0.05:
                slope = float(np.polyfit(mus, [t[1] for t in trials], 1)[0])
            slope = min(max(slope, POROSITY_SLOPE_RANGE[0]), POROSITY_SLOPE_RANGE[1])
            mu_n, n_n = min(trials, key=lambda t: abs(t[1] - target))[:2]
            step = (target - n_n) / slope
            nxt = mu_n + max(-MAX_FRICTION_STEP, min(MAX_FRICTION_STEP, step))
        nxt = tidy(min(max(nxt, bounds[0]), bounds[1]))
        if any(math.isclose(nxt, t[0], abs_tol=1e-3) for t in trials):
            break
        trial(nxt)
    mu_b, n_b, case_b, pack_b = min(trials, key=lambda t: abs(t[1] - target))
    return PackingSearch(mu_b, n_b, target, [(t[0], t[1], t[3]) for t in trials], case_b,
                         Path(pack_b))


# ---------------------------------------------------------------------------
# general: Nelder-Mead in scaled coordinates

@dataclass
class NMResult:
    values: dict
    error: float
    evaluations: list
    iterations: int


def nelder_mead(objective: LabObjective, params: list[Parameter], start: dict,
                max_runs: int = 30, xtol: float = 0.01, ftol: float = 0.002,
                step: float = 0.1, log=print) -> NMResult:
    """Nelder-Mead on u in [0, 1]^n (u = scaled log or linear coordinate).

    The first simplex (n + 1 points) is evaluated as one parallel batch; after
    that each iteration proposes one or two points. Stops when the simplex is
    smaller than xtol in u, the errors differ by less than ftol (absolute), or
    after max_runs compressions.
    """
    n = len(params)
    u0 = np.array([p.to_unit(start[p.key]) for p in params])

    def vals(u):
        return {p.key: tidy(p.from_unit(float(x))) for p, x in zip(params, u)}

    simplex = [u0]
    for i in range(n):
        u = u0.copy()
        u[i] = u[i] + step if u[i] + step <= 1 else u[i] - step
        simplex.append(u)
    evs = objective.evaluate_many([vals(u) for u in simplex])
    runs = len({tuple(sorted(e.values.items())) for e in evs})
    f = [e.error for e in evs]
    seen = {tuple(sorted(e.values.items())): e for e in evs}

    def F(u):
        nonlocal runs
        v = vals(np.clip(u, 0, 1))
        k = tuple(sorted(v.items()))
        if k not in seen:
            seen[k] = objective.evaluate(v)
            runs += 1
            log("  " + ", ".join(f"{a} = {b:.4g}" for a, b in v.items()) +
                f": error {seen[k].error:.2%}")
        return seen[k].error

    it = 0
    while runs < max_runs:
        it += 1
        order = np.argsort(f)
        simplex = [simplex[i] for i in order]
        f = [f[i] for i in order]
        size = max(np.max(np.abs(s - simplex[0])) for s in simplex[1:])
        if size < xtol or f[-1] - f[0] < ftol:
            break
        centroid = np.mean(simplex[:-1], axis=0)
        xr = np.clip(centroid + (centroid - simplex[-1]), 0, 1)
        fr = F(xr)
        if fr < f[0]:
            xe = np.clip(centroid + 2 * (centroid - simplex[-1]), 0, 1)
            fe = F(xe) if runs < max_runs else np.inf
            simplex[-1], f[-1] = (xe, fe) if fe < fr else (xr, fr)
        elif fr < f[-2]:
            simplex[-1], f[-1] = xr, fr
        else:
            xc = np.clip(centroid + 0.5 * (simplex[-1] - centroid), 0, 1)
            fc = F(xc) if runs < max_runs else np.inf
            if fc < f[-1]:
                simplex[-1], f[-1] = xc, fc
            else:   # shrink towards the best
                for i in range(1, len(simplex)):
                    if runs >= max_runs:
                        break
                    simplex[i] = simplex[0] + 0.5 * (simplex[i] - simplex[0])
                    f[i] = F(simplex[i])
    i = int(np.argmin(f))
    best = seen[tuple(sorted(vals(np.clip(simplex[i], 0, 1)).items()))]
    return NMResult(dict(best.values), best.error, list(seen.values()), it)


# ---------------------------------------------------------------------------
# the whole calibration

@dataclass
class Calibration:
    case: Case                       # calibrated case
    parameters: dict                 # key -> SI value (calibrated)
    error_before: float
    error_after: float
    before: Evaluation
    after: Evaluation
    runs: int                        # compressions (probes included)
    packings: int
    executed: int                    # of which LIGGGHTS actually ran (rest: run store)
    liggghts_wall_s: float
    wall_s: float
    sensitivity: dict = field(default_factory=dict)   # key -> {"-5%": err, "+5%": err, how}
    modulus: SearchResult | None = None
    packing: PackingSearch | None = None
    general: NMResult | None = None
    notes: list = field(default_factory=list)

    def to_json(self) -> dict:
        """The --json document: parameters (SI), error_before, error_after, runs, packings."""
        return {"parameters": {k: float(v) for k, v in self.parameters.items()},
                "error_before": float(self.error_before), "error_after": float(self.error_after),
                "runs": int(self.runs), "packings": int(self.packings)}

    def report(self) -> dict:
        d = self.to_json()
        d.update({
            "compressions_executed": self.executed, "liggghts_wall_s": self.liggghts_wall_s,
            "wall_s": self.wall_s, "sensitivity": self.sensitivity, "notes": self.notes,
            "before": {"values": self.before.values, "run_dir": str(self.before.run_dir),
                       "comparison": self.before.comparison.to_json(),
                       "toe_corrected_error": self.before.comparison.toe_corrected_error},
            "after": {"values": self.after.values, "run_dir": str(self.after.run_dir),
                      "comparison": self.after.comparison.to_json(),
                      "toe_corrected_error": self.after.comparison.toe_corrected_error},
        })
        if self.modulus:
            m = self.modulus
            d["modulus_search"] = {
                "key": m.key, "value": m.value, "converged": m.converged,
                "surrogate_minimum": m.surrogate_value, "surrogate_error": m.surrogate_error,
                "per_run_estimates": m.estimates,
                "per_run_estimate_errors": m.estimate_errors,
                "per_run_estimate_scatter": (float(np.std(m.estimates, ddof=1) / np.mean(m.estimates))
                                             if len(m.estimates) > 1 else None),
                "runs": [{"value": e.values[m.key], "error": e.error, "executed": e.executed}
                         for e in m.evaluations],
                "steps": [{"value": v, "why": w} for v, w in m.steps]}
        if self.packing:
            p = self.packing
            d["packing_friction_search"] = {"value": p.value, "porosity": p.porosity,
                                            "target": p.target,
                                            "trials": [{"packing_friction": a, "porosity": b}
                                                       for a, b, _ in p.trials]}
        return d

    def describe(self) -> str:
        lines = [f"error before {self.error_before:.2%}, after {self.error_after:.2%} "
                 f"(fraction of the lab stress range; see compare)"]
        tb, ta = self.before.comparison.toe_corrected_error, self.after.comparison.toe_corrected_error
        if tb is not None and ta is not None:
            lines.append(f"  toe-corrected (the model's seating toe mapped onto the lab's): "
                         f"before {tb:.2%}, after {ta:.2%}")
        for k, v in self.parameters.items():
            s = self.sensitivity.get(k, {})
            sens = ""
            if s:
                sens = (f"; error at -5 %: {s['-5%']:.2%}, at +5 %: {s['+5%']:.2%}" +
                        (f" (at the value {s['0%']:.2%})" if "0%" in s else "") +
                        f" ({s['how']})")
            lines.append(f"  {k} = {_display(k, v)}" + sens)
        if self.modulus and len(self.modulus.estimates) > 1:
            est = np.array(self.modulus.estimates)
            lines.append(f"  per-run estimates of {self.modulus.key}: "
                         + ", ".join(_display(self.modulus.key, x) for x in est) +
                         f" (scatter {np.std(est, ddof=1) / est.mean():.1%}: the model's "
                         "run-to-run uncertainty)")
        if self.packing:
            p = self.packing
            lines.append(f"  initial porosity {p.porosity:.4f} (lab {p.target:.4f}) with packing "
                         f"friction {p.value:.4g} after {len(p.trials)} trial(s)")
        lines.append(f"  {self.runs} compressions ({self.executed} run by LIGGGHTS, the rest found "
                     f"in the run store), {self.packings} packing(s); LIGGGHTS wall time "
                     f"{self.liggghts_wall_s:.0f} s, total {self.wall_s:.0f} s")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _display(key: str, v: float) -> str:
    if key.endswith(("youngs_modulus", "effective_modulus")):
        return fmt(v, "GPa" if v >= 1e9 else "MPa", 5)
    return f"{v:.5g}"


def calibrate(case: Case, lab, params=("youngs_modulus",), *, store=None, profile=None,
              executor=None, packing_friction: bool = False, porosity_tol: float = 0.003,
              max_runs: int = 5, max_packings: int = 4, bounds: dict | None = None,
              rel_tol: float = 0.003, sensitivity_runs: bool = False, log=print) -> Calibration:
    """Calibrate ``params`` of ``case`` against ``lab`` (see the module docstring).

    params: names (aliases, dotted keys, effects.<name>.<param>). A single
    modulus uses the physics search; anything else Nelder-Mead (after the
    modulus search when a modulus is among them). packing_friction: first
    match the lab's initial porosity within porosity_tol by the packing
    friction. max_runs: compression budget of the modulus search (the general
    search gets 10 per parameter more). sensitivity_runs: measure the error at
    +-5 % of each value with real runs (otherwise the modulus's comes from the
    fixed-fabric surrogate and the others are not given).
    """
    t0 = time.time()
    if not same_stress_path(case, lab):
        raise CalibrationError(
            f"{case.source}: the case's stages ({', '.join(s.label() for s in case.stages)}) "
            f"are not the lab's ({', '.join(lab.stage_labels())}); set test.stages to the lab's")
    bounds = bounds or {}
    keys = [case.resolve_key(p) for p in params]
    if "packing.friction" in keys:
        keys.remove("packing.friction")
        packing_friction = True
    objective = LabObjective(case, lab, store, profile, executor)
    notes = []
    before = objective.evaluate({})
    log(f"before: error {before.error:.2%}")
    packing = None
    first = before
    if packing_friction:
        target = lab.initial_porosity
        if target is None:
            notes.append("the lab gives no initial porosity: packing friction not calibrated")
        else:
            packing = search_packing_friction(
                objective, target, tol=porosity_tol, max_packings=max_packings,
                first_porosity=float(before.result.summary["initial_porosity"]), log=log)
            if packing.value != case["packing.friction"]:
                objective.rebase(packing.case, packing.pack_dir)
                first = None
            if abs(packing.porosity - target) > porosity_tol:
                notes.append(f"initial porosity {packing.porosity:.4f} still misses the lab's "
                             f"{target:.4f} by more than {porosity_tol:g} after "
                             f"{len(packing.trials)} packings")
    current = objective.case
    values: dict = {}
    modulus = general = None
    after = first or before
    mod_keys = [k for k in keys if modulus_exponent(current, k) is not None]
    if mod_keys:
        k = mod_keys[0]
        modulus = search_modulus(objective, k, bounds=bounds.get(k), max_runs=max_runs,
                                 rel_tol=rel_tol, first=first, log=log)
        values[k] = modulus.value
        after = next(e for e in modulus.evaluations if e.values[k] == modulus.value)
        if not modulus.converged:
            notes.append(f"the {k} search spent its {max_runs} runs before converging; the "
                         "run nearest the final estimate is reported")
    rest = [k for k in keys if k not in values]
    if rest:
        objective.rebase(current.with_values(values) if values else current, objective.pack_dir)
        ps = [make_parameter(objective.case, k, *(bounds.get(k) or (None, None)))
              for k in keys]
        start = {p.key: objective.case.get(p.key) for p in ps}
        general = nelder_mead(objective, ps, start, max_runs=max_runs + 10 * len(ps), log=log)
        values.update(general.values)
        if general.error < after.error:
            after = next(e for e in general.evaluations if e.values == general.values)
    if packing is not None:
        values = {"packing.friction": packing.value, **values}
    calibrated = case.with_values(values) if values else case
    rose = rise_note(before, after)
    if rose:
        notes.append(rose)
    sensitivity = _sensitivity(objective, after, values, modulus, sensitivity_runs)
    packings = len({str(e.pack_dir) for e in objective.history})
    return Calibration(
        case=calibrated, parameters=values, error_before=before.error, error_after=after.error,
        before=before, after=after, runs=objective.compressions, packings=packings,
        executed=objective.executed, liggghts_wall_s=objective.liggghts_wall_s,
        wall_s=time.time() - t0, sensitivity=sensitivity, modulus=modulus, packing=packing,
        general=general, notes=notes)


def rise_note(before: Evaluation, after: Evaluation) -> str | None:
    """Words for a calibration whose error as measured rose: the modulus search fits
    the curve with the model's seating toe mapped onto the lab's, so a toe the modulus
    cannot set (the seating of the particles, the lab's bedding) may grow."""
    if not after.error > before.error:
        return None
    tb = before.comparison.toe_corrected_error
    ta = after.comparison.toe_corrected_error
    toe = (f"; with the seating toe mapped onto the lab's it fell {tb:.2%} -> {ta:.2%}"
           if tb is not None and ta is not None and ta < tb else "")
    return (f"the error as measured rose, {before.error:.2%} -> {after.error:.2%}{toe}: the "
            "modulus fits the curve beyond the seating toe, and the toe (how the particles "
            "seat, the lab's bedding) is what differs; `compare` shows it by region, "
            "`diagnose` asks which effect is missing")


def _sensitivity(objective, after, values, modulus, real_runs) -> dict:
    out = {}
    for k, v in values.items():
        if k == "packing.friction":
            continue
        if real_runs:
            base = {kk: vv for kk, vv in after.values.items()}
            evs = objective.evaluate_many([{**base, k: v * 0.95}, {**base, k: v * 1.05}])
            out[k] = {"-5%": evs[0].error, "+5%": evs[1].error, "how": "measured by two runs"}
        elif modulus is not None and k == modulus.key:
            sur = Surrogate([after], k, modulus_exponent(objective.case, k), objective.lab,
                            objective.modulus_range)
            out[k] = {"-5%": sur(v * 0.95), "0%": sur(v), "+5%": sur(v * 1.05),
                      "how": "toe-corrected error predicted at fixed fabric from the "
                             "calibrated run"}
    return out


# ---------------------------------------------------------------------------
# sweeps

def parse_grid(case: Case, text: str) -> tuple[str, list[float]]:
    """"youngs_modulus=10GPa:40GPa:7[:log]", "friction=0.3,0.5,0.7" or "key=value"
    -> (resolved key, SI values)."""
    if "=" not in text:
        raise UsageError(f"--set {text!r}: write key=value, key=lo:hi:n or key=a,b,c")
    name, spec = text.split("=", 1)
    key = case.resolve_key(name.strip())

    def si(v: str) -> float:
        v = v.strip()
        try:
            value = float(v) if _plain_kind(key) else v
            return float(case.with_values({key: value}).get(key))
        except (OedoError, ValueError) as exc:
            raise CalibrationError(f"--set {text!r}: {exc}") from None

    parts = spec.split(":")
    if len(parts) in (3, 4):
        lo, hi = si(parts[0]), si(parts[1])
        try:
            n = int(parts[2])
        except ValueError:
            raise UsageError(f"--set {text!r}: the point count {parts[2]!r} must be "
                             "a whole number") from None
        if n < 1:
            raise UsageError(f"--set {text!r}: at least one point")
        if len(parts) == 4 and parts[3] != "log":
            raise UsageError(f"--set {text!r}: the 4th field can only be 'log'")
        if n == 1:
            vals = [lo]
        elif len(parts) == 4:
            vals = list(np.exp(np.linspace(math.log(lo), math.log(hi), n)))
        else:
            vals = list(np.linspace(lo, hi, n))
        return key, [tidy(float(v)) for v in vals]
    return key, [si(v) for v in spec.split(",")]


def _plain_kind(key: str) -> bool:
    """True when the key takes a plain number (no unit)."""
    if key.startswith("effects."):
        _, eff, par = key.split(".")
        return CATALOGUE[eff].parameters[par].kind == "float"
    return flat_defaults()[key].kind in ("float", "fraction", "int")


def sweep(case: Case, grid: dict, lab=None, *, store=None, profile=None, executor=None,
          log=print):
    """Every combination of the grid values (key -> list of SI values): one
    compression each, packings shared where the packing keys agree, in
    parallel through the executor. Returns a DataFrame (one row per point)."""
    import itertools

    import pandas as pd

    store = store or RunStore()
    executor = executor or SerialExecutor()
    if lab is not None and not same_stress_path(case, lab):
        raise CalibrationError(
            f"{case.source}: the case's stages are not the lab's "
            f"({', '.join(lab.stage_labels())}); set test.stages to the lab's")
    keys = list(grid)
    points = [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]
    cases = [case.with_values(p) for p in points]
    # one packing per distinct packing definition, made first (in parallel)
    by_pack: dict = {}
    for c in cases:
        by_pack.setdefault(store.path("pack", pack_definition(c)).name, c)
    t0 = time.time()
    packs = executor.run([PackJob(c, str(store.root), profile) for c in by_pack.values()])
    pack_of = {store.path("pack", pack_definition(c)).name: r for c, r in
               zip(by_pack.values(), packs)}
    jobs = [CompressJob(c, str(store.root), profile,
                        pack_of[store.path("pack", pack_definition(c)).name].pack_dir)
            for c in cases]
    log(f"sweep: {len(jobs)} compressions on {len(packs)} packing(s), {executor.describe()}")
    results = executor.run(jobs)
    rows = []
    for p, c, r in zip(points, cases, results):
        res = analyse(c, Path(r.run_dir), Path(r.pack_dir)).require_valid()
        s = res.summary
        row = {**p, "initial_porosity": s["initial_porosity"],
               "constrained_modulus_MPa": s["constrained_modulus_MPa"],
               "max_axial_strain": s["max_axial_strain"]}
        if lab is not None:
            cm = compare(res, lab)
            row.update({"error": cm.error, "strain_error": cm.strain_error,
                        **{f"error_{k}": v for k, v in cm.regions.items()}})
        row.update({"executed": r.executed, "liggghts_wall_s": r.liggghts_wall_s,
                    "run_dir": r.run_dir})
        rows.append(row)
    table = pd.DataFrame(rows)
    table.attrs["packings"] = len(packs)
    table.attrs["packings_executed"] = sum(1 for r in packs if r.pack_executed)
    table.attrs["wall_s"] = time.time() - t0
    return table


def plot_sweep(table, keys: list[str], path, lab_name: str | None = None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    y = "error" if "error" in table else "constrained_modulus_MPa"
    x = keys[0]
    scale, unit = _axis_unit(x, table[x].to_numpy())
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    groups = [((), table)] if len(keys) == 1 else list(table.groupby(keys[1:]))
    for g, sub in groups:
        sub = sub.sort_values(x)
        label = None if not g else ", ".join(f"{k}={_display(k, v)}" for k, v in
                                             zip(keys[1:], np.atleast_1d(g)))
        yy = sub[y] * (100 if y == "error" else 1)
        ax.plot(sub[x] / scale, yy, "o-", label=label)
        if y == "error" and len(keys) == 1:
            i = int(np.argmin(sub[y].to_numpy()))
            ax.annotate(f"min {sub[y].iloc[i]:.2%}", (sub[x].iloc[i] / scale, yy.iloc[i]),
                        textcoords="offset points", xytext=(5, 8), fontsize=8)
    ax.set_xlabel(f"{x} ({unit})" if unit else x)
    ax.set_ylabel("error against the lab (% of lab stress range)" if y == "error"
                  else "constrained modulus (MPa)")
    if lab_name:
        ax.set_title(f"sweep against lab {lab_name}", fontsize=10)
    ax.grid(alpha=0.3)
    if len(keys) > 1:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _axis_unit(key, values):
    if key.endswith(("youngs_modulus", "effective_modulus")):
        return (1e9, "GPa") if np.nanmax(values) >= 1e9 else (1e6, "MPa")
    if key.endswith(("plate_speed",)):
        return 1e-3, "mm/s"
    return 1.0, ""

