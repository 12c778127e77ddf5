"""Fitting one effect: its strength calibrated together with the modulus.

A few strengths spread over the parameter's bounds (GRID, log-spaced for log-scale
parameters) are run at the baseline modulus (and at the case's own as well where the
baseline bent its modulus beyond PROFILE_LOCAL of it: always where it softened the particles,
and where it stiffened them only where the first grid's best run, profiled over the whole
span, wants a modulus that far back); each run's error is minimised
over the modulus at fixed fabric (no extra run). A DEM candidate's strength is chosen by
the curve error together with the features the effect declares (each miss in packing
scatters costing the noise floor per unit); that objective is predicted between the runs
(:func:`.strength.next_strength`) and its predicted minimum run, in each view (one run
for both when they nearly agree; none where it promises less than one run's packing
scatter), up to FIT_ROUNDS times, and once more at a judged run's best
modulus where that lies on the edge of its local span: the modulus moves by profiles,
the strength by runs. The candidate's error in each view is that of its best run there,
at that run's best modulus. A candidate that moves the initial porosity (rolling
resistance loosens the pour, a preload densifies the specimen before its record) packs
each strength at the packing friction that gives the lab's initial porosity with the
effect on, where the baseline matched it: the friction the baseline chose without the
effect would leave the pack looser or denser than the lab, and push the fit to the
strength at which the two together happen to give the lab's porosity. Effects that need no DEM run
(apparatus compliance) are fitted on the baseline runs alone, and one run at the fitted
modulus joins them.
"""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.format import quantity
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.inference.calibrate import (
    LabObjective,
    modulus_exponent,
    scaled_curve,
    search_packing_friction,
    tidy,
)
from liggghts_oedo.inference.diagnose.candidate import Fit, ViewFit
from liggghts_oedo.inference.diagnose.features import feature_z, mean_square
from liggghts_oedo.inference.diagnose.strength import (
    GRID,
    friction_guess,
    grid_values,
    merged,
    next_strength,
    strength_parameter,
    with_strain_limit,
)
from liggghts_oedo.inference.diagnose.views import (
    E_KEY,
    E_SPAN,
    PROFILE_LOCAL,
    VIEWS,
    Profiles,
    profile_run,
    view_error,
)
from liggghts_oedo.lab.compare import compare
from liggghts_oedo.lab.format import STRESS, LabTest

FIT_ROUNDS = 2                           # rounds of runs at the predicted best after the grid
PACK_KEY = "packing.friction"
PACKINGS_PER_STRENGTH = 3                # packing-friction trials per strength, at most


@dataclass(frozen=True)
class FeatureTarget:
    """What a DEM candidate's strength is chosen by besides the curve: the lab's curve
    features, their packing scatter, each view's noise floor (a feature miss of one
    scatter costs as much as the floor), and each view's packing scatter of one run (a
    round that promises less than it is not run: :func:`.strength.next_strength`)."""
    lab: dict
    scales: dict
    floors: dict
    scatter: dict


@dataclass(frozen=True)
class Runner:
    """Where a candidate's compressions run (passed through to LabObjective)."""
    store: object
    profile: object
    executor: object
    pack_dir: Path


def evaluate_batch(obj: LabObjective, batch: list[dict], log=print,
                   failed: list | None = None) -> list:
    """Evaluate a batch in parallel; a run that fails (a pack that collapses past
    test.max_strain, say, or one that fails the energy gate) is left out with a note
    instead of ending the diagnosis (its values appended to ``failed``)."""
    def left_out(vals, exc):
        log(f"    run at {vals} failed, left out: {str(exc).splitlines()[0]}")
        if failed is not None:
            failed.append(vals)
    return [e for e in obj.evaluate_each(batch, on_failure=left_out) if e is not None]


def packs_anew(name: str, porosity: float | None) -> bool:
    """Whether a candidate's runs are on packings of their own: it acts on the packing,
    or it moves the initial porosity and matches the lab's (``porosity``) at each strength."""
    eff = CATALOGUE[name]
    return eff.affects_packing or (porosity is not None and eff.moves_porosity)


def candidate_objective(name: str, case: Case, lab: LabTest, runner: Runner) -> LabObjective:
    """The objective a DEM candidate's runs go through: its case stopped at the lab's
    strain limit, on the baseline's packing unless the effect packs anew."""
    return LabObjective(with_strain_limit(case, lab), lab, runner.store, runner.profile,
                        runner.executor,
                        pack_dir=None if CATALOGUE[name].affects_packing else runner.pack_dir)


def fitted_run(name: str, vf: ViewFit, base_case: Case, lab: LabTest, runner: Runner):
    """(the objective, the values) of a DEM candidate's best run in one view: its strength
    at the modulus that run was made at (found again in the run store)."""
    case, key, _ = strength_parameter(name, base_case, lab)
    packing = {PACK_KEY: vf.parameters[PACK_KEY]} if PACK_KEY in vf.parameters else {}
    return (candidate_objective(name, case, lab, runner),
            {E_KEY: vf.run_modulus, key: vf.parameters[key], **packing})


def fit_effect(name: str, base_case: Case, lab: LabTest, baseline_evs: list, runner: Runner,
               *, E_start: float | None = None, features: FeatureTarget | None = None,
               profiles: Profiles | None = None, porosity: float | None = None,
               log=print) -> Fit:
    """Calibrate the effect's strength together with the modulus (module doc).

    The modulus is looked for within E_SPAN of both the baseline's and ``E_start`` (the
    case's modulus before calibration): a baseline without the effect may have bent its
    modulus far to mimic it (a compliant frame makes the particles look soft), and the
    modulus that goes with the effect can lie beyond E_SPAN of it.

    Every error here is a run's error at its best modulus at fixed fabric
    (:class:`Profiles`), in each view; the modulus reported is that best modulus.
    ``porosity``: the lab's initial porosity where the baseline matched it (module doc)."""
    eff = CATALOGUE[name]
    case, key, par = strength_parameter(name, base_case, lab)
    pname = key.rsplit(".", 1)[1]
    spec = eff.parameters[pname]
    if (par.lo, par.hi) != (spec.lo, spec.hi):
        log(f"  {name}: {pname} searched {quantity(key, par.lo)} - {quantity(key, par.hi)} "
            f"(the lab is loaded to {float(lab.curve[STRESS].max()):.4g} MPa)")
    E0 = base_case[E_KEY]
    E1 = E_start or E0
    span = (min(E0, E1) / E_SPAN, max(E0, E1) * E_SPAN)
    exponent = modulus_exponent(base_case, E_KEY)
    # judged: each run at its best modulus near its own; choose: over the whole span, to
    # place the next run (a grid run at the baseline's modulus may belong far from it)
    profiles = profiles or Profiles(lab, exponent, span, local=PROFILE_LOCAL)
    baseline_error = min(profiles(e, "measured")[1] for e in baseline_evs)
    if not eff.needs_dem:
        pp = PostprocessedFit(name, case, key, par, lab, span, exponent, profiles.local)
        return pp.run(baseline_evs, baseline_error, runner, log)
    search = StrengthSearch(name, key, par, features, Profiles(lab, exponent, span), profiles,
                            porosity=porosity if eff.moves_porosity else None)
    return search.run(case, lab, E0, E1, baseline_error, runner, log)


class StrengthSearch:
    """A DEM candidate's runs: the grid, FIT_ROUNDS rounds at each view's predicted best,
    one more at a judged run's edge modulus; each view then gets its own best run (a
    strength fitted with the toe mapped can move the seating and spoil the curve as
    measured), the runs shared between the views."""

    def __init__(self, name: str, key: str, par, features: FeatureTarget | None,
                 choose: Profiles, profiles: Profiles, porosity: float | None = None):
        self.name, self.key, self.par, self.features = name, key, par, features
        self.porosity = porosity   # the lab's, matched at each strength (module doc)
        self._friction = {}        # strength -> the packing friction that matches it
        self._trials = {}          # strength -> its packing-friction search's trials
        self.eff = CATALOGUE[name]
        self.pname = key.rsplit(".", 1)[1]
        self.choose, self.profiles = choose, profiles
        self.failed = []       # the values of runs that failed (a collapse before the lab's stress)
        self._misses = {}      # run directory -> its feature misses (the same in both views)

    def misses(self, ev) -> dict:
        """The run's misses over the features the effect declares, in packing scatters."""
        if not self.features or ev.result is None:
            return {}
        if ev.run_dir not in self._misses:
            self._misses[ev.run_dir] = feature_z(self.eff, self.features.lab,
                                                 self.features.scales, ev.result.curve)
        return self._misses[ev.run_dir]

    def objective(self, view: str, ev, prof: Profiles | None = None) -> float:
        """The curve error and feature misses of a run, as one error."""
        err = (prof or self.choose)(ev, view)[1]
        if not self.features:
            return err
        return math.sqrt(err ** 2 + self.features.floors[view] ** 2 * mean_square(self.misses(ev)))

    def placed(self, view: str, pool: list) -> list:
        """[(unit strength, modulus)] to run next in a view (:func:`next_strength`)."""
        par, key = self.par, self.key
        rows = [(par.to_unit(ev.values[key]), self.choose(ev, view)[1], ev.values[E_KEY],
                 self.misses(ev)) for ev in pool]
        w = self.features.floors[view] ** 2 if self.features else 0.0
        return next_strength(rows, w, GRID[1] - GRID[0],
                             failed=[par.to_unit(f[key]) for f in self.failed],
                             min_gain=self.features.scatter[view] if self.features else 0.0)

    def packed(self, obj: LabObjective, batch: list[dict], log) -> list[dict]:
        """The batch's values, each with the packing friction that gives the lab's initial
        porosity at its strength (found once a strength, the strengths side by side);
        unchanged without a porosity to match."""
        if self.porosity is None:
            return batch
        todo = {v[self.key]: v for v in batch if v[self.key] not in self._friction}
        unit = self.par.to_unit
        # each strength starts where the strengths matched before predict (friction_guess)
        matched = {unit(th): trials for th, trials in self._trials.items()}
        guesses = {th: friction_guess(unit(th), matched, self.porosity) for th in todo}

        def match(th):
            start, slope = guesses[th]
            try:
                ps = search_packing_friction(obj, self.porosity,
                                             values={self.key: th, E_KEY: todo[th][E_KEY]},
                                             max_packings=PACKINGS_PER_STRENGTH, start=start,
                                             slope=slope, log=log)
                self._trials[th] = ps.trials
                return ps.value
            except Exception as exc:    # a packing that fails: the baseline's friction
                log(f"    {self.name}: no packing friction matched at {self.pname} "
                    f"{quantity(self.key, th)}: {str(exc).splitlines()[0]}")
                return None
        if todo:
            log(f"    {self.name}: the packing friction matched to the lab's initial porosity "
                f"{self.porosity:.4f} at " + ", ".join(
                    f"{self.pname} {quantity(self.key, th)}"
                    + (f" (from {guesses[th][0]:.4g})" if guesses[th][0] is not None else "")
                    for th in todo))
            with ThreadPoolExecutor(max_workers=len(todo)) as pool:
                self._friction.update(zip(todo, pool.map(match, list(todo))))
        return [{**v, PACK_KEY: self._friction[v[self.key]]}
                if self._friction.get(v[self.key]) is not None else v for v in batch]

    def grid(self, obj: LabObjective, E0: float, E1: float, log) -> list:
        """The grid runs at the baseline's modulus; and at the case's own as well where
        the baseline bent its modulus beyond a local profile's reach of it and
        :meth:`wants_case_modulus` (for a softened baseline it needs no run to decide, and
        the two grids run side by side)."""
        if abs(math.log(E1 / E0)) <= math.log(PROFILE_LOCAL):
            return self.grid_at(obj, [E0], log)
        evs = [] if E0 < E1 else self.grid_at(obj, [E0], log)
        if not self.wants_case_modulus(evs, E0, E1):
            log(f"  {self.name}: no grid at the case's E {E1 / 1e9:.4g} GPa: the baseline "
                f"stiffened its particles to {E0 / 1e9:.4g} GPa and the grid's best runs want "
                "no modulus that far back")
            return evs
        log(f"  {self.name}: grid run at the case's E {E1 / 1e9:.4g} GPa as well (the baseline "
            f"bent its modulus to {E0 / 1e9:.4g} GPa, beyond a profile's reach)")
        return evs + self.grid_at(obj, [E0, tidy(E1)] if E0 < E1 else [tidy(E1)], log)

    def grid_at(self, obj: LabObjective, moduli: list, log) -> list:
        """The grid's strengths run at each of ``moduli``, as one batch (the failures left
        out)."""
        return evaluate_batch(obj, self.packed(obj, [{E_KEY: E, **g} for E in moduli
                                                     for g in grid_values(self.par, self.key)],
                                               log), log, self.failed)

    def wants_case_modulus(self, evs: list, E0: float, E1: float) -> bool:
        """Whether the grid at the baseline's E0 needs one at the case's E1.

        Always where the baseline softened its particles (E0 < E1): a missing softening
        (crushing, yield) makes them look soft, and a fixed-fabric profile, which scales
        the whole strain as elastic, does not bring a softening run back from there. Where
        it stiffened them (a missing wall friction, say), an effect that stiffens is
        elastic enough for the profile: the grid at E1 is asked only where, in some view,
        the first grid's best run, profiled over the whole span, has its best modulus beyond
        a profile's reach of E0 toward E1; or where no grid run finished."""
        if not evs or E0 < E1:
            return True
        for v in VIEWS:
            best = min(evs, key=lambda e: self.objective(v, e))
            if math.log(E0 / self.choose(best, v)[0]) > math.log(PROFILE_LOCAL):
                return True
        return False

    def rounds(self, obj: LabObjective, pool: list, lead: int, log) -> list:
        """Up to FIT_ROUNDS rounds of one run at each view's predicted best strength (one
        for both when they nearly agree, none where it lies on a run or promises less than
        one run's packing scatter), at a modulus a run was made at; then one run at a
        view's best run's best modulus where that sits on the edge of its local span."""
        name, key, par = self.name, self.key, self.par
        pool = list(pool)
        for k in range(FIT_ROUNDS):
            pairs = merged([p for v in VIEWS for p in self.placed(v, pool)])
            if not pairs:
                log(f"    {name}: round {k + 1}: none, in each view the predicted best lies "
                    "on a run or promises less than one run's packing scatter")
                break
            obj.priority = 2 * (k + 1) + lead   # a later round waits for no other's grid
            log(f"    {name}: round {k + 1}: " + ", ".join(
                f"{self.pname} {quantity(key, tidy(par.from_unit(u)))} at E {E / 1e9:.4g} GPa"
                for u, E in pairs))
            pool += evaluate_batch(obj, self.packed(obj, [{E_KEY: E, key: tidy(par.from_unit(u))}
                                                          for u, E in pairs], log),
                                   log, self.failed)
        prof = self.profiles
        again = sorted({(r.values[key], tidy(E)) for v in VIEWS
                        for r in [min(pool, key=lambda e: self.objective(v, e, prof))]
                        for E in [prof(r, v)[0]] if prof.at_edge(r, E)})
        if again:
            obj.priority = 2 * (FIT_ROUNDS + 1) + lead
            pool += evaluate_batch(obj, self.packed(obj, [{E_KEY: E, key: th}
                                                          for th, E in again], log),
                                   log, self.failed)
        return pool

    def view_fit(self, pool: list, view: str) -> ViewFit:
        """The best run of the pool in a view, at its best modulus."""
        prof = self.profiles
        run = min(pool, key=lambda e: self.objective(view, e, prof))
        E_v, err_v = prof(run, view)
        packing = {PACK_KEY: run.values[PACK_KEY]} if PACK_KEY in run.values else {}
        return ViewFit({E_KEY: tidy(E_v), self.key: run.values[self.key], **packing},
                       prof.comparison(run, view), err_v, view_error(run.comparison, view),
                       run.values[E_KEY])

    def run(self, case: Case, lab: LabTest, E0: float, E1: float, baseline_error: float,
            runner: Runner, log) -> Fit:
        """Run the search (class doc) and give the fit."""
        name, key, pname = self.name, self.key, self.pname
        obj = candidate_objective(name, case, lab, runner)
        # the pool runs the longest chain first: a candidate that packs anew for every run
        # (rolling resistance, a porosity matched) goes ahead of the others' runs of the stage
        lead = 1 if packs_anew(name, self.porosity) else 0
        obj.priority = lead
        evs = self.grid(obj, E0, E1, log)
        if not evs:
            return Fit(baseline_error, float("inf"))
        pool = self.rounds(obj, evs, lead, log)
        fits = {v: self.view_fit(pool, v) for v in VIEWS}
        m, t = fits["measured"], fits["toe"]
        log(f"  {name}: {pname} = {quantity(key, m.parameters[key])}, "
            f"E = {quantity(E_KEY, m.parameters[E_KEY])}: error {m.error:.2%} (the run at "
            f"{quantity(E_KEY, m.run_modulus)}: {m.run_error:.2%}); "
            f"toe view: {pname} = {quantity(key, t.parameters[key])}, error "
            f"{t.error:.2%} ({obj.compressions} runs)")
        return Fit(baseline_error, m.error, dict(m.parameters), 1,
                   views={v: (float("nan"), fits[v].error) for v in VIEWS}, fits=fits,
                   comparison=m.comparison, runs=obj.compressions,
                   searched={key: [self.par.lo, self.par.hi]}, packings=tuple(obj.packings))


class PostprocessedFit:
    """A post-processing effect (apparatus compliance): its strength and the modulus
    are fitted on the finished runs alone, in each view; one run at the fitted
    modulus (another realisation) joins the pool."""

    def __init__(self, name: str, case: Case, key: str, par, lab: LabTest, span, exponent,
                 local: float | None):
        self.name, self.case, self.key, self.par, self.lab = name, case, key, par, lab
        self.eff = CATALOGUE[name]
        self.pname = key.split(".")[-1]
        self.span, self.exponent, self.local = span, exponent, local
        self.near = Profiles(lab, exponent, span, local=local)   # its spans and edges, no cache

    def postprocess(self, theta: float):
        """The effect at strength theta, as a function of a curve."""
        return partial(self.apply, theta)

    def apply(self, theta: float, curve):
        """The curve with the effect at strength theta applied."""
        case = self.case
        return self.eff.postprocess(curve, case, {**case.effects[self.name], self.pname: theta})

    def span_of(self, ev, judged: bool) -> tuple:
        return self.near.span_of(ev.values[E_KEY]) if judged else self.span

    def error_at(self, ev, theta: float, view: str, judged: bool) -> tuple[float, float]:
        """(modulus, error) of run ev post-processed at strength theta, profiled."""
        return profile_run(ev, self.lab, self.exponent, ev.values[E_KEY],
                           self.postprocess(theta), toe=(view == "toe"),
                           span=self.span_of(ev, judged))

    def unit_error(self, u: float, ev, view: str, judged: bool) -> float:
        """The profiled error of run ev at unit strength u (the refinement's objective)."""
        return self.error_at(ev, self.par.from_unit(float(np.clip(u, 0, 1))), view, judged)[1]

    def fit(self, view: str, pool: list, judged: bool = False):
        """(error, strength, modulus, run): the best over the pool's runs and a grid
        of strengths, refined around the best; judged: each run's modulus kept within
        ``local`` of its own (the error it is judged by), else over the whole span (to
        place the run)."""
        par = self.par
        best = (float("inf"), None, None, None)
        for ev in pool:
            for u in np.linspace(0.02, 0.98, 25):
                theta = tidy(par.from_unit(float(u)))
                E, err = self.error_at(ev, theta, view, judged)
                if err < best[0]:
                    best = (err, theta, E, ev)
        err, theta, E, ev = best
        u0 = par.to_unit(theta)
        res = minimize_scalar(self.unit_error, args=(ev, view, judged),
                              bounds=(max(0.0, u0 - 0.04), min(1.0, u0 + 0.04)),
                              method="bounded", options={"xatol": 1e-3})
        if res.fun < err:
            theta = tidy(par.from_unit(float(res.x)))
            E, err = self.error_at(ev, theta, view, judged)
        return err, theta, tidy(E), ev

    def judged_fit(self, view: str, pool: list):
        """(error, strength, modulus, run, comparison): the judged fit in a view and the
        comparison of its curve with the lab."""
        err, th, E_v, ev = self.fit(view, pool, judged=True)
        c = compare(self.postprocess(th)(scaled_curve(
            ev.result.curve, E_v / ev.values[E_KEY], self.exponent)), self.lab)
        return err, th, E_v, ev, c

    def extra_runs(self, baseline_evs: list, runner: Runner, log) -> tuple[list, float, object]:
        """(the runs at the fitted modulus, that modulus, their objective): one run of the
        bare model there, and one more where its best modulus is on its span's edge."""
        _, theta, E, _ = self.fit("measured", baseline_evs)
        # the run is of the bare model (the effect acts on its curve only, and every curve
        # in the pool must be bare for the fit to apply it once)
        case = self.case
        bare = Case(values=dict(case.values), source=case.source,
                    effects={k: v for k, v in case.effects.items() if k != self.name})
        obj = LabObjective(bare, self.lab, runner.store, runner.profile, runner.executor,
                           pack_dir=runner.pack_dir)
        got = evaluate_batch(obj, [{E_KEY: E}], log)
        if got and self.local:
            E_j = self.fit("measured", got, judged=True)[2]
            if self.near.at_edge(got[0], E_j):
                got += evaluate_batch(obj, [{E_KEY: E_j}], log)
        return got, theta, E, obj

    def run(self, baseline_evs: list, baseline_error: float, runner: Runner, log) -> Fit:
        """Fit on the baseline's runs, run once at the fitted modulus, fit each view."""
        key, pname, lab = self.key, self.pname, self.lab
        got, theta, E, obj = self.extra_runs(baseline_evs, runner, log)
        pool = list(baseline_evs) + got
        run_cmp = compare(self.postprocess(theta)(got[0].result.curve), lab) if got else None
        fits = {}
        for v in VIEWS:
            err, th, E_v, _, c = self.judged_fit(v, pool)
            fits[v] = ViewFit({E_KEY: E_v, key: th}, c, err, view_error(run_cmp, v), E)
        m, t = fits["measured"], fits["toe"]
        log(f"  {self.name}: {pname} = {quantity(key, m.parameters[key])}, "
            f"E = {quantity(E_KEY, m.parameters[E_KEY])}: error {m.error:.2%}; "
            f"toe view: {pname} = {quantity(key, t.parameters[key])}, "
            f"error {t.error:.2%} ({len(got)} run)")
        return Fit(baseline_error, m.error, dict(m.parameters), 1,
                   views={v: (float("nan"), fits[v].error) for v in VIEWS}, fits=fits,
                   comparison=m.comparison, runs=len(got), packings=tuple(obj.packings))
