"""Running the plan through the run store: every compression (``jobs`` at a time, one
progress line each), the rate study compared by rate_check, the calibration of each
model's modulus against a lab-format curve, and the LIGGGHTS time all of it took."""
from __future__ import annotations

import json
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.estimate import cost_estimate
from liggghts_oedo.engine.simulation import analyse, compress
from liggghts_oedo.engine.simulation import pack as run_pack
from liggghts_oedo.inference.calibrate import calibrate
from liggghts_oedo.inference.rate_check import rate_check
from liggghts_oedo.lab.format import read_lab
from liggghts_oedo.lab.synth import synth
from liggghts_oedo.studies.psd_proppant.paper import (
    MM,
    MODELS,
    PACKS,
    STUDY_CELL_MM,
    STUDY_HERTZ_BEST_E,
)
from liggghts_oedo.studies.psd_proppant.plan import (
    CALIBRATION_PARAMS,
    PlannedCost,
    RunSpec,
    Settings,
    apply_settings,
    calibration_lab_case,
    rate_base_case,
)


@dataclass
class RunRecord:
    spec: RunSpec
    result: object              # simulation.Result
    pack_dir: Path
    test_dir: Path
    wall_s: float


def run_spec(spec: RunSpec, store, profile, progress=False) -> RunRecord:
    t0 = time.time()
    pdir = run_pack(spec.case, store, profile, progress)
    tdir = compress(spec.case, store, profile, progress, pack_dir=pdir)
    return RunRecord(spec, analyse(spec.case, tdir, pdir), pdir, tdir, time.time() - t0)


def run_all(specs: list[RunSpec], store, profile, cost: PlannedCost, jobs: int = 1,
            log=print, progress: bool | None = None) -> dict:
    """Run every spec (``jobs`` at a time); one progress line per finished run, with
    the time left scaled by how the measured runs compare with their estimates."""
    est = dict(zip(cost.rows["key"], cost.rows["pack_s"] + cost.rows["test_s"]))
    total = sum(est.values())
    done_est, t0, out = 0.0, time.time(), {}
    n = len(specs)

    def line(i, rec):
        nonlocal done_est
        done_est += est[rec.spec.key]
        elapsed = time.time() - t0
        left = max(0.0, total - done_est)
        if done_est > min(30.0, 0.05 * total):   # rescale by how the runs so far compare
            left *= elapsed / done_est
        s = rec.result.summary
        M = s.get("constrained_modulus_MPa")
        log(f"[{i:>3}/{n}] {rec.spec.key:<30} {s['particle_count']:>6} particles  "
            f"n0 {s['initial_porosity']:.3f}  M {M if M is None else round(M):>5} MPa  "
            f"{rec.wall_s:6.0f} s (est {est[rec.spec.key]:5.0f} s)  elapsed "
            f"{elapsed/60:5.1f} min, ~{left/60:.0f} min left", flush=True)

    if jobs <= 1:
        for i, s in enumerate(specs, 1):
            out[s.key] = rec = run_spec(s, store, profile, progress=progress)
            line(i, rec)
        return out
    with ThreadPoolExecutor(max_workers=jobs) as pool:   # each run is its own process
        futures = [pool.submit(run_spec, s, store, profile, False) for s in specs]
        for i, f in enumerate(futures, 1):
            rec = f.result()
            out[rec.spec.key] = rec
            line(i, rec)
    return out



@dataclass
class RateStudy:
    """One model's plate speeds compared by rate_check, with each speed's strain rate
    and the study's plate speed at that strain rate (its cell height)."""
    table: object               # rate_check's table plus strain_rate_per_s, study_equivalent_speed_mm_s
    recommended_mm_s: float     # fastest speed within the tolerance (nan: none)
    reference_mm_s: float       # the slowest, the reference
    height_mm: float            # initial specimen height of the rate runs

    def facts(self) -> dict:
        return {"recommended_mm_s": self.recommended_mm_s, "reference_mm_s": self.reference_mm_s,
                "height_mm": self.height_mm}


def rate_study(settings: Settings, cases: dict, runs, store, profile) -> dict:
    """model -> RateStudy; the compressions are in the store already (the plan ran them)."""
    rates = {}
    for model in settings.rate_models:
        base = rate_base_case(apply_settings(cases[(model, "0p7mm")], "0p7mm", settings), settings)
        speeds = [v * MM for v in settings.rate_speeds_mm_s]
        rc = rate_check(base, speeds, settings.rate_tolerance, min(speeds), store, profile)
        t = rc.table.copy()
        H = float(runs.loc[runs["key"] == f"rate/{model}/{settings.rate_speeds_mm_s[0]:g}mm_s",
                           "initial_height_mm"].iloc[0]) * MM
        t["strain_rate_per_s"] = t["plate_speed_mm_s"] * MM / H
        t["study_equivalent_speed_mm_s"] = t["strain_rate_per_s"] * STUDY_CELL_MM[1]
        rates[model] = RateStudy(t, (rc.recommended_speed or float("nan")) * 1e3,
                                 rc.reference_speed * 1e3, H / MM)
    return rates


# ---------------------------------------------------------------------------
# Calibration (Figs. 10, 13) through the package's calibrate module

@dataclass
class ModulusCalibration:
    """One model's modulus calibrated against the lab-format curve, with what the
    figures draw (every modulus tried, the comparisons before and after)."""
    key: str                  # the case key varied
    start: float
    value: float
    error_before: float
    error_after: float
    runs: int
    executed: int
    packings: int
    converged: bool | None
    description: str          # calibrate's own account
    trials: list              # (value, error, curve) of every modulus the search tried
    before: object            # lab.compare comparisons before and after
    after: object
    lab: object               # the lab record calibrated against
    run_dirs: list            # (pack dir, test dir) of the search's runs

    def facts(self) -> dict:
        return {"status": "done", "key": self.key, "start": self.start, "value": self.value,
                "error_before": self.error_before, "error_after": self.error_after,
                "runs": self.runs, "executed": self.executed, "packings": self.packings,
                "converged": self.converged, "describe": self.description,
                "trials": [[v, e] for v, e, _ in self.trials]}


@dataclass
class Calibration:
    """The calibration study: the lab-format curve and each model's calibration."""
    status: str                                   # done | not run
    reason: str | None = None
    lab: str | None = None                        # the lab folder
    made_here: bool = False                       # made by this reproduction (synth)
    models: dict = field(default_factory=dict)    # model -> ModulusCalibration

    def facts(self) -> dict:
        if self.lab is None:
            return {"status": self.status, "reason": self.reason}
        out = {"lab": self.lab, "made_here": self.made_here}
        out.update({m: c.facts() for m, c in self.models.items()})
        out["status"] = self.status
        return out

    def run_dirs(self) -> list:
        return [x for c in self.models.values() for x in c.run_dirs]


def calibration_study(case: Case, lab_dir: Path, store, profile, param="youngs_modulus",
                      max_runs: int = 5, log=print) -> ModulusCalibration:
    """Calibrate ``param`` of ``case`` against the lab folder ``lab_dir`` with
    :func:`liggghts_oedo.inference.calibrate.calibrate` (one packing, the physics search on
    the modulus; no interval, which would cost two more packings per model)."""
    lab = read_lab(lab_dir)
    key = case.resolve_key(param)
    cal = calibrate(case, lab, (param,), store=store, profile=profile, max_runs=max_runs,
                    packings=1,
                    log=lambda *a, **k: log("  calibrate: " + " ".join(map(str, a)), flush=True))
    evaluations = cal.modulus.evaluations if cal.modulus else [cal.before, cal.after]
    trials = [(float(e.values.get(key, case.get(key))), float(e.error), e.result.curve)
              for e in evaluations]
    return ModulusCalibration(
        key, float(case.get(key)), float(cal.parameters.get(key, case.get(key))),
        float(cal.error_before), float(cal.error_after), int(cal.runs), int(cal.executed),
        int(cal.packings), bool(cal.modulus.converged) if cal.modulus else None, cal.describe(),
        trials, cal.before.comparison, cal.after.comparison, lab,
        [(Path(e.pack_dir), Path(e.run_dir)) for e in cal.modulus.evaluations]
        if cal.modulus else [])


def compute_time(records: dict, extra_dirs=()) -> dict:
    """LIGGGHTS loop time of every distinct packing and compression used (s);
    ``extra_dirs``: (pack dir, test dir) pairs of runs outside the plan (calibration)."""
    packs, tests = {}, {}
    pairs = [(rec.pack_dir, rec.test_dir) for rec in records.values()] + list(extra_dirs)
    for pdir, tdir in pairs:
        for d, into in ((Path(pdir), packs), (Path(tdir), tests)):
            if d.name not in into and (d / "done.json").exists():
                into[d.name] = json.loads((d / "done.json").read_text()).get("loop_time_s") or 0.0
    return {"packings": len(packs), "compressions": len(tests),
            "packing_loop_s": float(sum(packs.values())), "test_loop_s": float(sum(tests.values())),
            "total_loop_s": float(sum(packs.values()) + sum(tests.values()))}


def run_calibration(settings: Settings, cases: dict, store, profile, lab_dir, log) -> Calibration:
    """Make the lab-format curve (unless one is given) and calibrate each model's
    modulus against it (E for Hertz, E* for linear), starting from the case files."""
    if not settings.calibration:
        return Calibration("not run", "switched off")
    base = {m: apply_settings(cases[(m, "0p7mm")], "0p7mm", settings) for m in MODELS}
    made_here = lab_dir is None
    if made_here:
        lab_dir = Path(store.root) / f"paper-lab-{settings.name}"
        truth = calibration_lab_case(base["hertz"], settings)
        synth(truth, lab_dir, noise=settings.calibration_noise, seed=1, store=store,
              profile=profile, progress=False)
        log(f"lab-format curve: {lab_dir} (truth: Hertz, E = {STUDY_HERTZ_BEST_E/1e9:g} GPa, seed "
            f"{settings.calibration_truth_seed}, noise {settings.calibration_noise:.1%})", flush=True)
    out = Calibration("done", lab=str(lab_dir), made_here=made_here)
    for model in settings.calibration_models:
        t0 = time.time()
        r = out.models[model] = calibration_study(base[model], Path(lab_dir), store, profile,
                                                  CALIBRATION_PARAMS[model], log=log)
        log(f"calibration {model}: {r.key} {r.start/1e9:.4g} -> {r.value/1e9:.4g} GPa, "
            f"error {r.error_before:.1%} -> {r.error_after:.1%}, {r.runs} compressions "
            f"({time.time() - t0:.0f} s)", flush=True)
    return out


def full_cell_estimates(decks_dir, profile) -> dict:
    """pack -> cost_estimate's description of the study's full cell (decks/paper_full_*),
    for the packs whose case exists."""
    out = {}
    for pack in PACKS:
        path = Path(decks_dir) / f"paper_full_hertz_{pack}" / "case.toml"
        if path.exists():
            out[pack] = cost_estimate(Case.load(path), profile).describe()
    return out
