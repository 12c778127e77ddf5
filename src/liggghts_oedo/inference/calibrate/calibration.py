"""The whole calibration: the error before, the packing friction first (if asked), then
the modulus, then the other parameters; the error after and its sensitivity."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from liggghts_oedo.case.schema import Case
from liggghts_oedo.inference.calibrate.general import NMResult, nelder_mead
from liggghts_oedo.inference.calibrate.identifiability import identifiability
from liggghts_oedo.inference.calibrate.interval import (
    interval_seeds,
    modulus_interval,
    other_procedure,
)
from liggghts_oedo.inference.calibrate.modulus import (
    SearchResult,
    Surrogate,
    search_modulus,
)
from liggghts_oedo.inference.calibrate.objective import Evaluation, LabObjective
from liggghts_oedo.inference.calibrate.packing import (
    PackingSearch,
    search_packing_friction,
)
from liggghts_oedo.inference.calibrate.parameters import (
    CalibrationError,
    bound_side,
    make_parameter,
    modulus_at_bound,
    modulus_exponent,
)
from liggghts_oedo.inference.calibrate.report import Calibration, Sensitivity
from liggghts_oedo.lab.compare import cell_mismatch, same_stress_path
from liggghts_oedo.lab.noise import lab_noise


@dataclass
class _Progress:
    """What the steps of a calibration have found so far."""
    objective: LabObjective
    before: Evaluation
    first: Evaluation | None            # a run at the start values on the current base case
    after: Evaluation
    values: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    packing: PackingSearch | None = None
    modulus: SearchResult | None = None
    general: NMResult | None = None
    at_bound: dict = field(default_factory=dict)   # key -> "lower" | "upper"
    intervals: dict = field(default_factory=dict)  # key -> Interval
    identifiability: object = None      # identifiability.Identifiability of the general search


def calibrate(case: Case, lab, params=("youngs_modulus",), *, store=None, profile=None,
              executor=None, packing_friction: bool = False, porosity_tol: float = 0.003,
              max_runs: int = 5, max_packings: int = 4, bounds: dict | None = None,
              rel_tol: float = 0.003, sensitivity_runs: bool = False, packings: int = 3,
              procedures: bool = True, log=print) -> Calibration:
    """Calibrate ``params`` of ``case`` against ``lab``.

    params: names (aliases, dotted keys, effects.<name>.<param>). A single
    modulus uses the physics search; anything else Nelder-Mead (after the
    modulus search when a modulus is among them). packing_friction: first
    match the lab's initial porosity within porosity_tol by the packing
    friction. max_runs: compression budget of the modulus search (the general
    search gets 10 per parameter more). sensitivity_runs: measure the error at
    +-5 % of each value with real runs (otherwise the modulus's comes from the
    fixed-fabric surrogate and the others are not given). packings: the calibrated
    modulus is rerun on this many packings in all (other seeds) for its interval
    (interval.py); 1: no interval. procedures: and on the grains packed another way
    (interval.other_procedure), the lab's porosity matched again when it was matched.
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
    before = objective.evaluate({})
    log(f"before: error {before.error:.2%}")
    run = _Progress(objective, before, first=before, after=before)
    if packing_friction:
        _packing_step(run, case, porosity_tol, max_packings, log)
    current = objective.case
    mod_keys = [k for k in keys if modulus_exponent(current, k) is not None]
    if mod_keys:
        objective.pack_ahead(interval_seeds(current, packings))   # idle workers pack them
        _modulus_step(run, mod_keys[0], bounds.get(mod_keys[0]), max_runs, rel_tol, log)
        _interval_step(run, mod_keys[0], bounds.get(mod_keys[0]), packings,
                       procedures and packings >= 2, porosity_tol, max_packings, log)
    noise = lab_noise(lab)[0]
    if [k for k in keys if k not in run.values]:
        ps = _general_step(run, current, keys, bounds, max_runs, log)
        evs = run.general.evaluations
        run.identifiability = identifiability([e.values for e in evs], [e.error for e in evs],
                                              ps, noise)
    values = run.values
    if run.packing is not None:
        values = {"packing.friction": run.packing.value, **values}
    calibrated = case.with_values(values) if values else case
    rose = rise_note(before, run.after)
    if rose:
        run.notes.append(rose)
    sensitivity = _sensitivity(objective, run.after, values, run.modulus, sensitivity_runs)
    beyond = beyond_noise_note(run.after.error, noise)
    if beyond:
        run.notes.append(beyond)
    cell = cell_mismatch(case, lab)
    if cell:
        run.notes.append(cell)
    return Calibration(   # the counts after the sensitivity's runs
        case=calibrated, parameters=values, error_before=before.error,
        error_after=run.after.error, before=before, after=run.after,
        runs=objective.compressions, packings=len({str(e.pack_dir) for e in objective.history}),
        executed=objective.executed, liggghts_wall_s=objective.liggghts_wall_s,
        wall_s=time.time() - t0, sensitivity=sensitivity, modulus=run.modulus,
        packing=run.packing, general=run.general, notes=run.notes,
        at_bound=run.at_bound, lab_noise=noise, intervals=run.intervals,
        identifiability=run.identifiability)


def _packing_step(run: _Progress, case: Case, tol: float, max_packings: int, log):
    """The packing friction to the lab's initial porosity; the objective moves onto it."""
    target = run.objective.lab.initial_porosity
    if target is None:
        run.notes.append("the lab gives no initial porosity: packing friction not calibrated")
        return
    packing = search_packing_friction(
        run.objective, target, tol=tol, max_packings=max_packings,
        first_porosity=float(run.before.result.summary["initial_porosity"]), log=log)
    run.packing = packing
    if packing.value != case["packing.friction"]:
        run.objective.rebase(packing.case, packing.pack_dir)
        run.first = None
    if abs(packing.porosity - target) > tol:
        run.notes.append(f"initial porosity {packing.porosity:.4f} still misses the lab's "
                         f"{target:.4f} by more than {tol:g} after "
                         f"{len(packing.trials)} packings")


def _modulus_step(run: _Progress, key: str, bounds, max_runs: int, rel_tol: float, log):
    """The physics search of the modulus ``key``; its answer run becomes the best so far."""
    m = search_modulus(run.objective, key, bounds=bounds, max_runs=max_runs, rel_tol=rel_tol,
                       first=run.first, log=log)
    run.modulus = m
    run.values[key] = m.value
    run.after = next(e for e in m.evaluations if e.values[key] == m.value)
    par = make_parameter(run.objective.case, key, *(bounds or (None, None)))
    side = bound_side(m.value, par)
    if side is not None:
        run.at_bound[key] = side
        run.notes.append(modulus_at_bound(m.value, par, run.objective.case[key]))
    if m.invalid:
        run.notes.append(f"{len(m.invalid)} run(s) of the {key} search failed the energy gate "
                         "(a dynamic event, not a quasi-static test) and were left out: at "
                         + ", ".join(f"{v:.4g}" for v in m.invalid))
    if not m.converged:
        run.notes.append(f"the {key} search spent its {max_runs} runs before converging; the "
                         "run nearest the final estimate is reported")


def _interval_step(run: _Progress, key: str, bounds, packings: int, procedures: bool,
                   porosity_tol: float, max_packings: int, log):
    """The modulus rerun on the other packings: its interval (none on a search bound,
    where there is no estimate to put one around). With ``procedures``, one of them
    packs the grains another way, at the lab's porosity when the first packing was
    matched to it."""
    if key in run.at_bound or packings < 2:
        return
    obj = run.objective
    par = make_parameter(obj.case, key, *(bounds or (None, None)))
    other = {}
    if procedures:
        values = other_procedure(obj.case)
        how = f"insertion {values['packing.insertion_volume_fraction']:g}"
        if run.packing is not None:
            log(f"interval: packing friction of the grains packed another way ({how})")
            ps = search_packing_friction(obj, run.packing.target, tol=porosity_tol,
                                         max_packings=max_packings, values=values, log=log)
            values = {**values, "packing.friction": ps.value}
            if abs(ps.porosity - ps.target) > porosity_tol:
                run.notes.append(f"the grains packed another way ({how}) reach initial porosity "
                                 f"{ps.porosity:.4f}, not the lab's {ps.target:.4f}")
        other = {how: values}
    log(f"interval: the calibrated {key} on {packings - 1 + len(other)} more packing(s)")
    iv = modulus_interval(obj, key, run.after, modulus_exponent(obj.case, key),
                          (par.lo, par.hi), packings, other)
    if iv is not None:
        run.intervals[key] = iv


def _general_step(run: _Progress, current: Case, keys: list, bounds: dict, max_runs: int,
                  log) -> list:
    """Nelder-Mead over every key, from the values found so far; returns its Parameters."""
    objective = run.objective
    objective.rebase(current.with_values(run.values) if run.values else current,
                     objective.pack_dir)
    ps = [make_parameter(objective.case, k, *(bounds.get(k) or (None, None))) for k in keys]
    start = {p.key: objective.case.get(p.key) for p in ps}
    general = nelder_mead(objective, ps, start, max_runs=max_runs + 10 * len(ps), log=log)
    run.general = general
    run.values.update(general.values)
    if general.error < run.after.error:
        run.after = next(e for e in general.evaluations if e.values == general.values)
    return ps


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


def _sensitivity(objective: LabObjective, after: Evaluation, values: dict,
                 modulus: SearchResult | None, real_runs: bool) -> dict[str, Sensitivity]:
    out = {}
    for k, v in values.items():
        if k == "packing.friction":
            continue
        if real_runs:
            base = dict(after.values)
            evs = objective.evaluate_many([{**base, k: v * 0.95}, {**base, k: v * 1.05}])
            out[k] = Sensitivity(evs[0].error, evs[1].error, "measured by two runs")
        elif modulus is not None and k == modulus.key:
            sur = Surrogate([after], k, modulus_exponent(objective.case, k), objective.lab,
                            objective.modulus_range)
            minus, at, plus = sur(v * 0.95), sur(v), sur(v * 1.05)
            out[k] = Sensitivity(minus, plus, "toe-corrected error predicted at fixed "
                                 "fabric from the calibrated run", at=at)
    return out


BEYOND_NOISE = 3.0   # a misfit this many times the lab's own noise is not noise


def beyond_noise_note(error: float, noise: float) -> str | None:
    """Words for a calibrated misfit well above the lab's own noise: the model lacks
    something the lab has, the fitted values absorb it, and no scatter shown bounds them."""
    if not noise > 0 or not error > BEYOND_NOISE * noise:
        return None
    return (f"the calibrated model still misses the lab by {error / noise:.1f} x the lab's own "
            f"noise ({noise:.2%}): model and lab disagree beyond noise. The model lacks "
            "something the lab has (its fabric, or a physical effect: `diagnose` asks which), "
            "the fitted values absorb it, and their error is larger than any scatter shown here")


def matches_porosity(lab, asked: bool | None) -> bool:
    """Whether a calibration first matches the lab's stated initial porosity: as
    ``asked``, else whenever the lab states one (what it states before what it does not)."""
    return lab.initial_porosity is not None if asked is None else asked
