"""The diagnosis of one lab: baseline, noise floor, candidates, verdict.

1. **Baseline.** The case (or the one built from the lab folder) is calibrated without
   effects: packing friction to the lab's initial porosity, then the particle modulus
   (``calibrate.search_modulus``, stopped where it settles, its last runs realisations
   beside the other seeds). Where it still fails is put in plain words.
2. **Noise.** Lab noise and packing scatter, in both views (:mod:`.floor`).
3. **Candidates.** Each effect's strength calibrated together with the modulus
   (:mod:`.fit`). A candidate whose signature contradicts the lab beyond noise
   (``verdict.SIGNATURE_VETO``) is not fitted: the verdict rule would refuse it anyway; nor is
   one that needs more size classes than the specimen has (``Effect.min_sizes``: a
   size-dependent modulus on a one-size pack is another modulus; across specimens of
   several sizes it is judged by ``across.py``).
4. **Own floors** of the candidates the rule refuses only for what they leave: the fit
   run again on the other packings, whose scatter is that model's (:func:`own_floors`).
5. **Pairs** where the best single leaves the residual above twice its floor: each fitted
   candidate with each effect that acts on the curve alone, on its runs (:mod:`.pairs`).
6. **Ranking and verdict** by one rule (:mod:`.verdict`), with its false-positive rate
   on controls drawn from this floor and the candidates the lab does not tell from it.
"""
from __future__ import annotations

import difflib
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.columns import LATERAL
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.effects import CATALOGUE, family_members
from liggghts_oedo.effects.signatures import curve_features
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.inference.calibrate import (
    LabObjective,
    make_parameter,
    modulus_exponent,
    realisations,
    search_modulus,
    search_packing_friction,
    tidy,
)
from liggghts_oedo.inference.calibrate.modulus import LOCAL_RANGE
from liggghts_oedo.inference.calibrate.parameters import modulus_at_bound
from liggghts_oedo.inference.diagnose.candidate import PAIR, Candidate, Evidence, Fit
from liggghts_oedo.inference.diagnose.features import (
    failures_in_words,
    feature_chi2,
    feature_evidence,
    feature_misses,
    feature_residual,
    k0_contrast,
    porosity_unmatched,
)
from liggghts_oedo.inference.diagnose.fit import (
    FeatureTarget,
    Runner,
    evaluate_batch,
    fit_effect,
    fitted_run,
    packs_anew,
)
from liggghts_oedo.inference.diagnose.floor import NoiseFloor, against_run, noise_floor
from liggghts_oedo.inference.diagnose.pairs import needs_pairs, pair_candidates
from liggghts_oedo.inference.diagnose.report import Diagnosis
from liggghts_oedo.inference.diagnose.strength import grid_values, strength_parameter
from liggghts_oedo.inference.diagnose.verdict import (
    LEVEL,
    NO_EFFECT,
    contradiction,
    contradicts,
    false_positive_rate,
    judge,
    rivals,
)
from liggghts_oedo.inference.diagnose.views import (
    E_KEY,
    E_SPAN,
    PROFILE_LOCAL,
    VIEWS,
    Profiles,
)
from liggghts_oedo.lab.compare import cell_mismatch
from liggghts_oedo.lab.format import LabTest, case_from_lab

SETTLE = LOCAL_RANGE   # the baseline's search stops where calibrate's would turn local


class DiagnosisError(OedoError, ValueError):
    pass


class timed_log:  # lower case: called as the log factory it is, timed_log(fh, t0)
    """A ``log`` for :func:`diagnose` that writes each line to ``fh`` with the seconds
    since ``t0`` (default: now), flushed: where a diagnosis spends its time."""

    def __init__(self, fh, t0: float | None = None):
        self.fh, self.t0 = fh, time.time() if t0 is None else t0

    def __call__(self, *a, **k):
        self.fh.write(f"{time.time() - self.t0:7.1f} s  " + " ".join(map(str, a)) + "\n")
        self.fh.flush()


@dataclass(frozen=True)
class BaselineRuns:
    """The calibrated baseline's finished runs, its other packings' runs, their
    :class:`Profiles` and the baseline case: what a diagnosis across specimens
    recalibrates each specimen from."""
    runs: list
    seed_runs: list
    profiles: Profiles
    case: Case


@dataclass
class Baseline:
    """The baseline calibration: its objective, runs and best run, the calibrated case,
    the packing-friction search (None when not fitted), and the other seeds' values and
    runs."""
    objective: LabObjective
    runs: list
    best: object
    case: Case
    porosity_search: object
    seed_values: list
    seed_runs: list


def checked_effects(effects) -> list[str]:
    """The candidates' names (default: the whole catalogue), each with every other law of
    its family (an effect asked for is tried in every law the catalogue has for it); an
    unknown one is an error that names the closest."""
    names = list(effects) if effects else list(CATALOGUE)
    unknown = [n for n in names if n not in CATALOGUE]
    if unknown:
        hints = {n: difflib.get_close_matches(n, list(CATALOGUE), 1) for n in unknown}
        raise DiagnosisError("unknown effect(s) " + ", ".join(
            f"{n!r}" + (f" (did you mean {h[0]!r}?)" if h else "") for n, h in hints.items())
            + f"; the catalogue has: {', '.join(CATALOGUE)}")
    return list(dict.fromkeys(m for n in names for m in family_members(n)))


def calibrate_baseline(case: Case, lab: LabTest, names: list, runner: Runner, seeds: int,
                       packing_friction: bool, max_runs: int, log) -> Baseline:
    """Packing friction to the lab's initial porosity, then the modulus, then the other
    seeds. The modulus search runs one compression at a time: the packings later steps
    need and the modulus does not define are packed meanwhile by idle workers (the other
    seeds', then the grids of the candidates that change the packing). Every error the
    diagnosis judges is a run's at its own best modulus at fixed fabric, so the search
    stops once it settles within SETTLE of a run: the rest of its ``max_runs`` are
    realisations near its estimate, run side by side with the other seeds there (the
    reruns a modulus search makes near its answer are realisations too; see
    :mod:`.floor`)."""
    log("baseline: packing friction and modulus")
    obj = LabObjective(case, lab, runner.store, runner.profile, runner.executor)
    ps = None
    if packing_friction and lab.initial_porosity is not None:
        # the porosity is read at seating: a probe, not a whole compression, which the
        # search would throw away whenever the friction moves (a lab's seed alone moves it)
        ps = search_packing_friction(obj, lab.initial_porosity, log=log)
        if ps.value != case["packing.friction"]:
            obj.rebase(ps.case, ps.pack_dir)
    seed0 = obj.case["packing.seed"]
    seed_vals = [{"packing.seed": seed0 + 1000 * (k + 1)} for k in range(seeds)]
    prefetch = obj.pack_ahead(seed_vals)
    for name in names:
        if CATALOGUE[name].affects_packing:
            c, key, par = strength_parameter(name, obj.case, lab)
            obj.pack_ahead(grid_values(par, key), case=c)
    mod = search_modulus(obj, E_KEY, max_runs=max_runs, settle=SETTLE, log=log)
    reruns = realisations(mod, max_runs - len(mod.evaluations) - len(mod.invalid)) \
        if mod.settled else []
    for f in prefetch:
        f.exception()       # waits; a failed packing fails again, with its message, below
    if reruns or seeds:
        log(f"  {len(reruns)} realisations near {mod.estimate:.4g} and {seeds} other seeds "
            "there, side by side")
    got = evaluate_batch(obj, [{E_KEY: E} for E in reruns]
                         + [{E_KEY: mod.estimate, **s} for s in seed_vals], log)
    base_evs = list(mod.evaluations) + [e for e in got if "packing.seed" not in e.values]
    seed_evs = [e for e in got if "packing.seed" in e.values]
    best = min(base_evs, key=lambda e: e.error)
    base_case = obj.case.with_values({E_KEY: best.values[E_KEY]})
    return Baseline(obj, base_evs, best, base_case, ps, seed_vals, seed_evs)


def baseline_curves(base: Baseline, profiles: Profiles) -> dict:
    """view -> the baseline's model curve in that view: its best run at its best modulus,
    the curve its error in that view comes from. A candidate's features are taken from
    its fitted curve in each view, so the baseline's must be too: the best raw run is
    another realisation, whose features can miss the lab by many packing scatters more,
    and every candidate would then gain a feature chi2 for nothing."""
    out = {}
    for v in VIEWS:
        done = [e for e in base.runs if e.result is not None]
        best = min(done, key=lambda e: profiles(e, v)[1]) if done else None
        cmp_v = profiles.comparison(best, v) if best is not None else None
        out[v] = (cmp_v.model_curve if cmp_v is not None and cmp_v.model_curve is not None
                  else base.best.result.curve)
    return out


class CandidateFitter:
    """Fits each candidate against one baseline and gathers its evidence."""

    def __init__(self, lab: LabTest, base: Baseline, e0: float, floor: NoiseFloor,
                 profiles: Profiles, runner: Runner, E_start: float, log):
        self.lab, self.base, self.e0, self.floor = lab, base, e0, floor
        self.profiles, self.runner, self.E_start, self.log = profiles, runner, E_start, log
        self.lab_feats = curve_features(lab.curve)
        curves = baseline_curves(base, profiles)
        self.base_feats = curve_features(curves["measured"])
        # the lab's porosity where the baseline's packing friction was searched for it: a
        # candidate that moves the porosity matches it at each strength. Where the
        # baseline reached it, its leftover miss is the search's tolerance: no evidence
        # for or against an effect (its signature, its feature z)
        ps = base.porosity_search
        self.porosity = lab.initial_porosity if ps is not None else None
        self.residual = feature_residual(
            self.lab_feats, self.base_feats,
            matched=("initial_porosity",) if ps is not None and porosity_unmatched(ps) is None
            else ())
        # view -> the baseline's feature chi2 (the same curve as its error in that view)
        self.chi2_base = {v: feature_chi2(self.lab_feats, floor.scales, c)
                          for v, c in curves.items()}
        self.n_features = len(feature_misses(self.lab_feats, floor.scales, curves["measured"]))

    def skip(self, name: str) -> Candidate | None:
        """The candidate left unfitted, and why, or None to fit it."""
        n_sizes = len(self.base.case.psd.d)
        if n_sizes < CATALOGUE[name].min_sizes:
            why = (f"not fitted: it acts between size classes and this specimen has "
                   f"{n_sizes}; across specimens of several sizes it shows in "
                   "their calibrated moduli (diagnose several labs at once)")
            self.log(f"candidate {name}: {why}")
            return Candidate(name, Fit(self.e0, float("inf"), skipped=why))
        sig = self.signature(name)
        if contradicts(sig.signature_z):
            # the verdict rule would refuse it whatever its fit: no runs spent on it
            why = f"not fitted: {contradiction(sig.signature_z)}"
            self.log(f"candidate {name}: {why}")
            return Candidate(name, Fit(self.e0, float("inf"), skipped=why), sig)
        return None

    def signature(self, name: str) -> Evidence:
        """The lab-minus-baseline residual read along the effect's signature: its score
        and its z (the veto's statistic)."""
        eff, scales = CATALOGUE[name], self.floor.scales
        return Evidence(signature_score=float(eff.signature_score(self.residual, scales)),
                        signature_z=float(eff.signature_z(self.residual, scales)))

    def __call__(self, name: str) -> Candidate:
        skipped = self.skip(name)
        if skipped is not None:
            return skipped
        self.log(f"candidate {name}")
        base, floor = self.base, self.floor
        fit = fit_effect(name, base.case, self.lab,
                         base.runs if not CATALOGUE[name].needs_dem else [base.best],
                         self.runner, E_start=self.E_start, log=self.log,
                         profiles=self.profiles,
                         features=FeatureTarget(self.lab_feats, floor.scales, floor.floors,
                                                floor.packing),
                         porosity=self.porosity)
        fit = replace(fit, error_before=self.e0)
        return Candidate(name, fit, self.evidence(name, fit))

    def evidence(self, name: str, fit: Fit) -> Evidence:
        """The fitted candidate's features against the lab's and the baseline's."""
        scales = self.floor.scales
        fitted = fit.comparison.model_curve if fit.comparison is not None else None
        z, note = feature_evidence(CATALOGUE[name], self.residual, scales, self.base_feats,
                                   curve_features(fitted) if fitted is not None else {})
        chi2 = {}
        for v in VIEWS:
            vf = fit.fits.get(v)
            cmp_v = (vf.comparison if vf else None) or fit.comparison
            if cmp_v is not None and cmp_v.model_curve is not None:
                chi2[v] = (feature_chi2(self.lab_feats, scales, cmp_v.model_curve)
                           - self.chi2_base[v])
        return replace(self.signature(name), feature_evidence=z, feature_note=note,
                       feature_chi2=chi2)


def own_floors(c: Candidate, fitter: CandidateFitter) -> tuple[dict, dict, int]:
    """(view -> the floor of the candidate's own model, view -> its lower confidence
    bound at LEVEL (:meth:`.floor.NoiseFloor.of_model`), the compressions it took): its
    fitted run in its judged view made again on each of the baseline's other packings
    (seeds), each profiled against that run in every view as :func:`.floor.noise_floor`
    profiles the baseline's seeds (one compression a seed, side by side): the scatter of
    its model near its fit, whichever view it is then scored in. Empty for an effect on
    the curve alone, whose scatter is the baseline's."""
    view, base = c.view, fitter.base
    vf = c.fit.fits.get(view)
    if not CATALOGUE[c.effect].needs_dem or vf is None or vf.run_modulus is None:
        return {}, {}, 0
    obj, vals = fitted_run(c.effect, vf, base.case, fitter.lab, fitter.runner)
    best = obj.evaluate(vals)
    seeds = evaluate_batch(obj, [{**vals, **s} for s in base.seed_values], fitter.log)
    spent = obj.compressions - 1        # its best run is among its fit's already
    if best.result is None:
        return {}, {}, spent
    fits = against_run([e for e in seeds if e.result is not None], best, fitter.lab,
                       fitter.profiles.exponent, vf.run_modulus, f"{c.effect} fit")
    misfits = {v: [err for _, err in f] for v, f in fits.items()}
    return (fitter.floor.of_model(misfits), fitter.floor.of_model(misfits, low=LEVEL),
            spent)


def with_own_floors(cands: list, fitter: CandidateFitter, executor) -> tuple[list, int]:
    """(the candidates, each one the rule refuses only for what it leaves, and that ranks
    above every named one, given the floor of its own model, :func:`own_floors`; the
    compressions that took)."""
    named = min((c.aic for c in cands if c.significant), default=float("inf"))
    # those that could change the verdict: below the best one named; a pair carries its
    # first effect's evidence
    short = [c for c in cands if c.judgement is not None and c.judgement.short_of_floor
             and PAIR not in c.effect and c.aic < named]
    if not short:
        return cands, 0
    jobs = getattr(executor, "jobs", 1) if executor is not None else 1
    with ThreadPoolExecutor(max_workers=max(1, min(jobs, len(short)))) as pool:
        got = dict(zip([c.effect for c in short],
                       pool.map(lambda c: own_floors(c, fitter), short)))
    for name, (f, low, _) in got.items():
        for v, x in f.items():
            fitter.log(f"  {name}: the floor of its own model in the {v} view {x:.2%}, at "
                       f"least {low[v]:.2%} (the baseline's {fitter.floor.floors[v]:.2%})")
    return ([replace(c, evidence=replace(c.evidence, own_floors=got[c.effect][0],
                                         own_floors_low=got[c.effect][1]))
             if c.effect in got else c for c in cands],
            sum(n for *_, n in got.values()))


def fit_candidates(fitter: CandidateFitter, names: list, executor) -> list:
    """Every candidate fitted; with a pool of K > 1 workers side by side, each one's
    batches queuing in the one pool, which then does not idle between a candidate's
    phases (every run is the same as one after the other: the run store keys them)."""
    jobs = getattr(executor, "jobs", 1) if executor is not None else 1
    if jobs > 1 and len(names) > 1:
        pool = ThreadPoolExecutor(max_workers=len(names), thread_name_prefix="candidate")
        try:
            return list(pool.map(fitter, names))
        finally:
            pool.shutdown(wait=False, cancel_futures=True)
    return [fitter(n) for n in names]


def baseline_failures(base: Baseline, profiles: Profiles, lab: LabTest, case: Case,
                      floor: float, E_start: float):
    """(the baseline's best run at its best modulus, its comparison, its failures in
    plain words)."""
    best_m = min(base.runs, key=lambda e: profiles(e, "measured")[1])
    base_cmp = profiles.comparison(best_m, "measured")
    failures = failures_in_words(base_cmp, lab, base_cmp.model_curve, floor)
    at_bound = modulus_at_bound(base.case[E_KEY], make_parameter(case, E_KEY), E_start)
    if at_bound:
        failures.insert(0, at_bound)
    loose = porosity_unmatched(base.porosity_search)
    if loose:
        failures.insert(0, loose)
    cell = cell_mismatch(case, lab)
    if cell:
        failures.insert(0, cell)
    return best_m, base_cmp, failures


def with_packing_baselines(cands: list, e0s: dict, seed_done: list,
                           profiles: Profiles, porosity: float | None) -> list:
    """A candidate that packs anew for each run (:func:`.fit.packs_anew`, ``porosity``
    the lab's where the baseline matched it) draws as many packings as it has runs: its
    baseline is the best of the baseline's packings (its own and the other seeds', at
    its modulus, profiled), or it wins by the packing lottery."""
    e0_packings = {v: min([e0s[v]] + [profiles(e, v)[1] for e in seed_done]) for v in VIEWS}
    return [replace(c, evidence=replace(c.evidence, baseline_views=dict(e0_packings)))
            if packs_anew(c.effect, porosity) else c for c in cands]


def diagnose(lab: LabTest, case: Case | None = None, effects=None, **kwargs) -> Diagnosis:
    """Which effect of the catalogue the model lacks (module doc); keywords as
    :func:`diagnose_with_runs`."""
    return diagnose_with_runs(lab, case, effects, **kwargs)[0]


def told_apart_by(rivals: list, ranked: list, lab: LabTest, packings: list) -> list:
    """The rivals, each with words on whether the lateral stress, where the lab did not
    measure it, would tell it from the verdict (``ranked[0]``)."""
    if not rivals or LATERAL in lab.curve or "K0" in lab.curve:
        return rivals
    curves = {c.effect: c.comparison.model_curve if c.comparison is not None else None
              for c in ranked}
    packing_curves = [e.result.curve for e in packings if e.result is not None]
    return [replace(r, apart=k0_contrast(ranked[0].effect, curves[ranked[0].effect], r.effect,
                                         curves.get(r.effect), packing_curves))
            for r in rivals]


def diagnose_with_runs(lab: LabTest, case: Case | None = None, effects=None, *, store=None,
                       profile=None, executor=None, seeds: int = 2,
                       packing_friction: bool = True, max_runs: int = 5,
                       log=print) -> tuple[Diagnosis, BaselineRuns]:
    """The diagnosis, and the baseline's runs a diagnosis across specimens builds on."""
    t0 = time.time()
    store = store or RunStore()
    case = case or case_from_lab(lab)
    names = checked_effects(effects)
    case = Case(values=dict(case.values), source=case.source, effects={})   # baseline: none
    E_start = case[E_KEY]
    runner = Runner(store, profile, executor, None)
    base = calibrate_baseline(case, lab, names, runner, seeds, packing_friction, max_runs, log)
    runner = replace(runner, pack_dir=base.best.pack_dir)
    obj, base_case = base.objective, base.case
    runs = obj.compressions
    packs = {str(e.pack_dir) for e in obj.history}
    exponent = modulus_exponent(base_case, E_KEY)
    E0 = base_case[E_KEY]
    profiles = Profiles(lab, exponent, (min(E0, E_start) / E_SPAN, max(E0, E_start) * E_SPAN),
                        local=PROFILE_LOCAL)
    # the baseline's error in each view: its best run at its best modulus (Profiles)
    e0s = {v: min(profiles(e, v)[1] for e in base.runs) for v in VIEWS}
    seed_evs = base.seed_runs
    floor = noise_floor(lab, base.best, base.runs, seed_evs, exponent, E0)
    noise = floor.to_json(e0s, float(base.best.error), [float(e.error) for e in seed_evs])
    best_m, base_cmp, failures = baseline_failures(base, profiles, lab, case,
                                                   floor.floors["measured"], E_start)
    log(f"baseline error {e0s['measured']:.2%}; noise floor {floor.floors['measured']:.2%} "
        f"(lab {floor.lab:.2%}, packing {floor.packing['measured']:.2%}); toe view: error "
        f"{e0s['toe']:.2%}, floor {floor.floors['toe']:.2%} (packing {floor.packing['toe']:.2%})")
    for f in failures:
        log(f"  - {f}")
    fitter = CandidateFitter(lab, base, e0s["measured"], floor, profiles, runner, E_start, log)
    cands = fit_candidates(fitter, names, executor)
    runs += sum(c.fit.runs for c in cands)
    packs |= {str(p) for c in cands for p in c.fit.packings}   # rolling resistance packs its own
    seed_done = [e for e in seed_evs if e.result is not None]
    cands = with_packing_baselines(cands, e0s, seed_done, profiles, fitter.porosity)
    null = floor.null(fitter.n_features)
    verdict, cands = judge(cands, e0s, floor.floors, floor.dof, null)
    cands, spent = with_own_floors(cands, fitter, executor)
    runs += spent
    verdict, cands = judge(cands, e0s, floor.floors, floor.dof, null)
    if needs_pairs(cands, floor.floors):
        log("the best single candidate leaves the residual above twice its floor: pairs")
        pairs = pair_candidates(cands, names, fitter, runner, log)
        verdict, cands = judge(cands + pairs, e0s, floor.floors, floor.dof, null)
    fp = false_positive_rate(cands, null)
    notes = [cands[0].why] if verdict in NO_EFFECT and cands else []
    baseline = {"error": e0s["measured"], "error_toe_view": e0s["toe"],
                "run_error": float(base.best.error), "parameters": {
                    **({"packing.friction": base_case["packing.friction"]}
                       if packing_friction else {}),
                    E_KEY: tidy(profiles(best_m, "measured")[0])},
                "runs_at_modulus": base_case[E_KEY]}
    diag = Diagnosis(verdict, baseline, cands, noise, failures, runs, len(packs),
                     time.time() - t0, base_cmp, notes, fp,
                     told_apart_by(rivals(cands, null), cands, lab, [base.best] + seed_done))
    return diag, BaselineRuns([e for e in base.runs if e.result is not None], seed_done,
                              profiles, base_case)
