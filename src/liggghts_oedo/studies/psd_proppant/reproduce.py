"""Reproduce the reference study (DEM PSD effects on proppant packs) in results/paper/.

``liggghts-oedo reproduce paper [--quick]`` reads the study's cases from
decks/paper_*/case.toml, runs every study the paper shows, and writes
results/paper/ (README.md with the findings, Table 3 ours beside theirs,
figures like Figs. 8-17, pyvista pictures like Figs. 7 and 11).

Studies, each reusing packings where the physics allows (the RunStore keys a
packing by the packing-relevant keys only, so E = 25 and 32 GPa share one):

* main: four PSDs x two contact models (Table 1 linear, Table 2 Hertz), plus
  the 0.7 mm Hertz pack at E = 32 GPa, the study's quoted best match;
* size: the 0.7 mm Hertz pack in cells of D/d = 8..20 at a fixed height, and
  the gap-graded pack at two cell diameters;
* seeds: four packings of the 0.7 mm pack with different seeds (Fig. 8);
* rate: plate speeds 1 to 1000 mm/s on one packing with the inertial number
  of each (Figs. 9, 12), through :func:`liggghts_oedo.inference.rate_check.rate_check`,
  on a small specimen and a short protocol (load to 5 MPa): 1 mm/s needs 200x
  the steps of 200 mm/s;
* calibration: E against a lab-format curve (Figs. 10, 13) through the
  package's calibrate module (see :func:`calibration_study`).

``--quick`` shrinks every cell and protocol so that the whole pipeline runs in
minutes; its numbers prove the plumbing, not the physics.
"""
from __future__ import annotations

import json
import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.analysis.parse import iter_dump, read_data_file
from liggghts_oedo.analysis.permeability import kozeny_carman, void_ratio
from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.core.psd import PSD
from liggghts_oedo.decks import render
from liggghts_oedo.decks.context import geometry
from liggghts_oedo.engine.estimate import (
    THROUGHPUT_PACK,
    THROUGHPUT_TEST,
    cost_estimate,
)
from liggghts_oedo.engine.results import ResultFolder, write_json
from liggghts_oedo.engine.runner import Profile, RunStore
from liggghts_oedo.engine.simulation import (
    analyse,
    compress,
    pack_definition,
    test_definition,
)
from liggghts_oedo.engine.simulation import pack as run_pack
from liggghts_oedo.inference.calibrate import calibrate
from liggghts_oedo.inference.rate_check import rate_check
from liggghts_oedo.lab.compare import plot_comparison
from liggghts_oedo.lab.format import read_lab
from liggghts_oedo.lab.synth import synth
from liggghts_oedo.report.plots import finish as _finish
from liggghts_oedo.report.plots import stress_strain

MM = 1e-3
PACKS = ("0p5mm", "0p7mm", "2mm", "gap_graded")
MODELS = ("hertz", "linear")
PACK_LABELS = {"0p5mm": "0.5 mm", "0p7mm": "0.7 mm", "2mm": "2 mm",
               "gap_graded": "50 % 0.5 mm + 50 % 2 mm"}
MODEL_LABELS = {"hertz": "Hertz", "linear": "linear"}

# ---------------------------------------------------------------------------
# What the study states (numbers as printed)

# Table 3: pack -> initial porosity, initial void ratio, final porosity, final void
# ratio, initial K (mm^2), final K (mm^2), reduction (%)
STUDY_TABLE3 = {
    "0p5mm": ("0.407", "0.69", "0.359", "0.56", "2.63e-4", "1.57e-4", "40.3"),
    "0p7mm": ("0.407", "0.69", "0.362", "0.57", "5.22e-4", "3.17e-4", "39.2"),
    "2mm": ("0.407", "0.69", "0.364", "0.57", "4.26e-3", "2.66e-3", "37.5"),
    "gap_graded": ("0.323", "0.48", "0.27", "0.37", "2.61e-4", "1.35e-4", "48.2"),
}
STUDY_LAB_MODULUS_MPA = 450.0      # section 2.2.1: slope of the lab curve
STUDY_LAB_POROSITY = 0.40          # lab specimen (void ratio 0.65)
STUDY_CELL_MM = (75.0, 25.0)       # diameter, height
STUDY_HERTZ_BEST_E = 32e9          # Fig. 13
STUDY_CLAIMS = {
    "hertz_uniform": "Hertz: the 2 mm pack is softer than the 0.5 and 0.7 mm packs (Fig. 16)",
    "hertz_gap": "Hertz: the gap-graded pack is stiffer than the uniform 0.7 mm pack (Fig. 17)",
    "linear_uniform": "linear: the uniform packs respond alike (Fig. 14)",
    "linear_gap": "linear: the gap-graded and the 0.7 mm packs respond alike (Fig. 15)",
    "denser": "the gap-graded pack is the densest (Table 3: porosity 0.323 against 0.407)",
    "permeability": "the gap-graded pack loses the most permeability (Table 3: 48.2 % "
                    "against 37.5-40.3 %)",
}


# ---------------------------------------------------------------------------
# Settings of a reproduction

@dataclass(frozen=True)
class Settings:
    """What to run. Cell ratios are cell diameter / particle diameter (largest size)."""
    name: str = "full"
    size_ratios: tuple = (8, 12, 16, 20)         # D/d of the 0.7 mm size study (Hertz)
    gap_size_ratios: tuple = (6, 10)             # D/d_large of the gap-graded check (Hertz)
    seeds: tuple = (10007, 20011, 30011, 40009)  # the first is the case files' seed
    seed_models: tuple = ("hertz", "linear")
    rate_speeds_mm_s: tuple = (1, 10, 100, 200, 600, 1000)
    rate_models: tuple = ("hertz", "linear")
    rate_cell: tuple = (8, 6)                    # D/d, H/d of the rate specimen
    rate_stages: tuple = ("load to 5 MPa",)
    rate_tolerance: float = 0.01
    calibration: bool = True
    calibration_models: tuple = ("hertz", "linear")
    calibration_truth_seed: int = 50021          # the lab-format curve's own packing
    calibration_noise: float = 0.004
    renders: bool = True
    # overrides of the case files (None: as written in decks/)
    uniform_cell: tuple | None = None            # D/d, H/d
    gap_cell: tuple | None = None                # D/d_large, H/d_large
    stages: tuple | None = None
    plate_speed: float | None = None             # m/s, replaces the strain rate
    window_margin: float | None = None
    snapshots: int | None = None


FULL = Settings()
QUICK = Settings(name="quick", size_ratios=(6, 8), gap_size_ratios=(), seeds=(10007, 20011),
                 seed_models=("hertz",), rate_speeds_mm_s=(100, 200, 1000),
                 rate_models=("hertz",), rate_cell=(6, 4), rate_stages=("load to 2 MPa",),
                 uniform_cell=(6, 5), gap_cell=(4, 2.5), stages=("load to 5 MPa",),
                 plate_speed=0.2, window_margin=1.0, snapshots=8, calibration_models=("hertz",))


@dataclass
class RunSpec:
    key: str          # unique: "main/hertz/0p7mm", "size/hertz/0p7mm/D12", ...
    study: str        # main | size | seeds | calibration | rate
    case: Case
    label: str        # legend label


# ---------------------------------------------------------------------------
# Cases

def case_dir_name(model: str, pack: str) -> str:
    return f"paper_{model}_{pack}"


def load_paper_cases(decks_dir) -> dict:
    """(model, pack) -> Case from decks/paper_<model>_<pack>/case.toml, plus
    ("hertz", "0p7mm_E32"). Raises naming the missing file."""
    decks_dir = Path(decks_dir)
    out = {}
    for model in MODELS:
        for pack in PACKS:
            path = decks_dir / case_dir_name(model, pack) / "case.toml"
            out[(model, pack)] = Case.load(path)
    out[("hertz", "0p7mm_E32")] = Case.load(decks_dir / "paper_hertz_0p7mm_E32" / "case.toml")
    return out


def _cell_changes(case: Case, cell: tuple) -> dict:
    ratio_d, ratio_h = cell
    d = max(case.psd.d)
    return {"specimen.cell_diameter": ratio_d * d, "specimen.fill_height": ratio_h * d}


def apply_settings(case: Case, pack: str, settings: Settings) -> Case:
    """The case as run under ``settings`` (the full settings leave it unchanged)."""
    changes = {}
    cell = settings.gap_cell if pack.startswith("gap") else settings.uniform_cell
    if cell is not None:
        changes.update(_cell_changes(case, cell))
    if settings.stages is not None:
        changes["test.stages"] = list(settings.stages)
    if settings.plate_speed is not None:
        changes["test.plate_speed"] = settings.plate_speed
    if settings.window_margin is not None:
        changes["analysis.window_margin"] = settings.window_margin
    if settings.snapshots is not None:
        changes["test.snapshots"] = settings.snapshots
    return with_tall_ring(case.with_values(changes)) if changes else case


def with_tall_ring(case: Case) -> Case:
    """The case with a packing ring that reaches 2 largest diameters above the insertion
    cloud: a sphere splashed up by the pour cannot leave over the rim (a 4 x 2.5 mm
    gap-graded cell lost one that way). The test deck cuts the ring to the pack, so this
    costs nothing there; a case that is tall enough already is returned unchanged."""
    geo = geometry(case)
    need = geo.insertion_zhi + 2 * max(case.psd.d)
    if geo.cell_height >= need:
        return case
    return case.with_values({"specimen.cell_height": need})


def cell_ratio(case: Case) -> float:
    return case["specimen.cell_diameter"] / max(case.psd.d)


def rate_base_case(case: Case, settings: Settings) -> Case:
    ch = _cell_changes(case, settings.rate_cell)
    ch["test.stages"] = list(settings.rate_stages)
    ch["test.snapshots"] = 2
    ch["analysis.window_margin"] = 1.0
    return with_tall_ring(case.with_values(ch))


def plan(settings: Settings, cases: dict) -> list[RunSpec]:
    """Every compression of the reproduction, in run order (main first)."""
    main = {k: apply_settings(c, k[1].replace("_E32", ""), settings) for k, c in cases.items()}
    specs = []
    for model in MODELS:
        for pack in PACKS:
            specs.append(RunSpec(f"main/{model}/{pack}", "main", main[(model, pack)],
                                 PACK_LABELS[pack]))
    specs.append(RunSpec("main/hertz/0p7mm_E32", "main", main[("hertz", "0p7mm_E32")],
                         "0.7 mm, E = 32 GPa"))
    base = main[("hertz", "0p7mm")]
    d = max(base.psd.d)
    for r in settings.size_ratios:
        specs.append(RunSpec(f"size/hertz/0p7mm/D{r:g}", "size",
                             with_tall_ring(base.with_values({"specimen.cell_diameter": r * d})),
                             f"D/d = {r:g}"))
    gap = main[("hertz", "gap_graded")]
    dl = max(gap.psd.d)
    for r in settings.gap_size_ratios:
        specs.append(RunSpec(f"size/hertz/gap_graded/D{r:g}", "size",
                             with_tall_ring(gap.with_values({"specimen.cell_diameter": r * dl})),
                             f"gap-graded, D/d_large = {r:g}"))
    for model in settings.seed_models:
        b = main[(model, "0p7mm")]
        for s in settings.seeds:
            specs.append(RunSpec(f"seeds/{model}/{s}", "seeds", b.with_values({"packing.seed": s}),
                                 f"seed {s}"))
    if settings.calibration:
        specs.append(RunSpec("calibration/lab_truth", "calibration",
                             calibration_lab_case(main[("hertz", "0p7mm")], settings),
                             f"lab-format truth: E = {STUDY_HERTZ_BEST_E/1e9:g} GPa, seed "
                             f"{settings.calibration_truth_seed}"))
    for model in settings.rate_models:
        b = rate_base_case(main[(model, "0p7mm")], settings)
        for v in settings.rate_speeds_mm_s:
            specs.append(RunSpec(f"rate/{model}/{v:g}mm_s", "rate",
                                 b.with_values({"test.plate_speed": v * MM}), f"{v:g} mm/s"))
    return specs


# ---------------------------------------------------------------------------
# Cost, before anything runs

@dataclass
class PlannedCost:
    rows: pd.DataFrame          # per spec: key, particles, pack_s, test_s, cached
    core_hours: float
    packings: int
    compressions: int

    def describe(self) -> str:
        by = self.rows.groupby("study", sort=False)[["pack_s", "test_s"]].sum().sum(axis=1) / 60
        parts = ", ".join(f"{k} {v:.0f} min" for k, v in by.items())
        cached = int(self.rows["cached"].sum())
        return (f"plan: {self.compressions} compressions on {self.packings} packings "
                f"({cached} already in the run store); estimated {self.core_hours:.2f} "
                f"core-hours ({parts}) by liggghts_oedo.engine.estimate.cost_estimate (its packing "
                "part is an upper bound: a third of the settling limit)")


def planned_cost(specs: list[RunSpec], store, profile=None) -> PlannedCost:
    """Cost of the runs not yet in the store; a packing shared by several specs counts once."""
    seen_packs, seen_tests, rows = set(), set(), []
    for s in specs:
        est = cost_estimate(s.case, profile)
        pdir = store.path("pack", pack_definition(s.case))
        tdir = store.path("test", test_definition(s.case, pdir))
        pack_s = 0.0 if (pdir in seen_packs or store.is_done(pdir)) else \
            est.particles * est.pack_steps / THROUGHPUT_PACK
        test_s = 0.0 if (tdir in seen_tests or store.is_done(tdir)) else \
            est.particles * est.test_steps / THROUGHPUT_TEST
        rows.append({"key": s.key, "study": s.study, "particles": est.particles,
                     "pack_s": pack_s, "test_s": test_s,
                     "cached": store.is_done(tdir) and store.is_done(pdir)})
        seen_packs.add(pdir)
        seen_tests.add(tdir)
    df = pd.DataFrame(rows)
    return PlannedCost(df, float((df["pack_s"] + df["test_s"]).sum() / 3600),
                       len(seen_packs), len(seen_tests))


def add_calibration_estimate(cost: PlannedCost, settings: Settings, cases: dict, store,
                             profile=None, max_runs: int = 5) -> PlannedCost:
    """The modulus searches: up to ``max_runs`` compressions each on the case's packing,
    the first of which is the main run (counted already). An upper bound: the search
    stops when it converges, and repeated values are found in the run store."""
    if not settings.calibration:
        return cost
    rows = []
    for model in settings.calibration_models:
        c = apply_settings(cases[(model, "0p7mm")], "0p7mm", settings)
        est = cost_estimate(c, profile)
        rows.append({"key": f"calibration/{model} (<= {max_runs - 1} more)", "study": "calibration",
                     "particles": est.particles, "pack_s": 0.0,
                     "test_s": (max_runs - 1) * est.particles * est.test_steps / THROUGHPUT_TEST,
                     "cached": False})
    df = pd.concat([cost.rows, pd.DataFrame(rows)], ignore_index=True)
    return PlannedCost(df, float((df["pack_s"] + df["test_s"]).sum() / 3600), cost.packings,
                       cost.compressions + (max_runs - 1) * len(rows))


# ---------------------------------------------------------------------------
# Running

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


# ---------------------------------------------------------------------------
# Table 3

@dataclass
class PackState:
    """Initial and final state of a pack (porosity of the specimen and of the central
    window) and its specific surface, for Table 3."""
    label: str
    specific_surface: float                    # S0, 1/m
    porosity: tuple                            # specimen (initial, final)
    porosity_window: tuple | None = None       # central window (initial, final at the peak)
    final_stress_MPa: float | None = None
    window_last_snapshot: tuple | None = None  # (stress MPa, window porosity) of the last dump


def window_at_peak(n_last: float, z_last: float, z_peak: float) -> float:
    """Window porosity carried from the last particle snapshot (plate at z_last) to the
    peak (plate at z_peak) at the specimen's strain: an affine uniaxial compression scales
    the solid fraction everywhere by z_last / z_peak."""
    return 1.0 - (1.0 - n_last) * z_last / z_peak


def pack_state(result, label: str) -> PackState:
    s, c = result.summary, result.curve
    win = last = None
    if "window" in s and len(result.snapshots):
        snaps = result.snapshots
        n0w, n_last = s["window"]["initial_porosity"], s["window"]["final_porosity"]
        z_last = float(snaps["plate_z_m"].iloc[-1])
        stress_last = float(np.interp(snaps["step"].iloc[-1], c["step"], c["axial_stress_MPa"]))
        win = (n0w, window_at_peak(n_last, z_last, float(c["plate_z_m"].iloc[-1])))
        last = (stress_last, n_last)
    return PackState(label, result.case.psd.specific_surface(),
                     (s["initial_porosity"], s["final_porosity"]), win,
                     float(c["axial_stress_MPa"].iloc[-1]), last)


def _kc_mm2(n, S0, C):
    return float(kozeny_carman(void_ratio(n), S0, C)) * 1e6


def _row(pack, source, n0, n1, S0, C, stress=None):
    k0, k1 = _kc_mm2(n0, S0, C), _kc_mm2(n1, S0, C)
    return {"pack": PACK_LABELS.get(pack, pack), "source": source,
            "initial_porosity": n0, "initial_void_ratio": float(void_ratio(n0)),
            "final_porosity": n1, "final_void_ratio": float(void_ratio(n1)),
            "initial_K_mm2": k0, "final_K_mm2": k1, "reduction_pct": 100 * (1 - k1 / k0),
            "final_stress_MPa": stress}


def table3(states: dict, kc_constant: float = 5.0) -> pd.DataFrame:
    """Table 3 ours beside theirs. ``states``: pack key ("0p5mm", ...) -> PackState.

    Per pack four rows: the study as printed; Kozeny-Carman (our code) on the
    study's own porosities; ours from the specimen height; ours in the central
    window (sphere-clipped, ``analysis.window_margin`` from ring and plates).
    """
    rows = []
    study_psd = {"0p5mm": PSD((0.5 * MM,), (1.0,)), "0p7mm": PSD((0.7 * MM,), (1.0,)),
                 "2mm": PSD((2 * MM,), (1.0,)), "gap_graded": PSD((0.5 * MM, 2 * MM), (0.5, 0.5))}
    for pack in PACKS:
        if pack not in states and pack not in STUDY_TABLE3:
            continue
        p = STUDY_TABLE3[pack]
        rows.append({"pack": PACK_LABELS[pack], "source": "study (Table 3, as printed)",
                     "initial_porosity": float(p[0]), "initial_void_ratio": float(p[1]),
                     "final_porosity": float(p[2]), "final_void_ratio": float(p[3]),
                     "initial_K_mm2": float(p[4]), "final_K_mm2": float(p[5]),
                     "reduction_pct": float(p[6]), "final_stress_MPa": None})
        S0 = study_psd[pack].specific_surface()
        rows.append(_row(pack, "K-C (our code) of the study's porosities", float(p[0]),
                         float(p[2]), S0, kc_constant))
        st = states.get(pack)
        if st is None:
            continue
        rows.append(_row(pack, "ours: specimen (plate height)", *st.porosity,
                         st.specific_surface, kc_constant, st.final_stress_MPa))
        if st.porosity_window is not None:
            rows.append(_row(pack, "ours: central window", *st.porosity_window,
                             st.specific_surface, kc_constant, st.final_stress_MPa))
    return pd.DataFrame(rows)


def _sig(x, digits=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}g}" if abs(x) >= 1e-2 else f"{x:.{digits - 1}e}".replace("e-0", "e-")


def table3_markdown(df: pd.DataFrame) -> str:
    head = ("| pack | source | initial porosity | initial void ratio | final porosity | "
            "final void ratio | initial K (mm²) | final K (mm²) | reduction (%) | at (MPa) |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in df.itertuples():
        lines.append(f"| {r.pack} | {r.source} | {r.initial_porosity:.3f} | "
                     f"{r.initial_void_ratio:.2f} | {r.final_porosity:.3f} | "
                     f"{r.final_void_ratio:.2f} | {_sig(r.initial_K_mm2)} | {_sig(r.final_K_mm2)} | "
                     f"{r.reduction_pct:.1f} | "
                     f"{'-' if r.final_stress_MPa is None or pd.isna(r.final_stress_MPa) else format(r.final_stress_MPa, '.3g')} |")
    return head + "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# Numbers behind the findings

def run_row(rec: RunRecord) -> dict:
    """One line of runs.csv: what a run was and what it gave."""
    r, c = rec.result, rec.spec.case
    s = r.summary
    win = s.get("window", {})
    pack_done = json.loads((rec.pack_dir / "done.json").read_text())
    test_done = json.loads((rec.test_dir / "done.json").read_text())
    return {"key": rec.spec.key, "study": rec.spec.study, "label": rec.spec.label,
            "model": c["contact.model"], "psd": "+".join(f"{d*1e3:g}" for d in c.psd.d),
            "youngs_modulus_GPa": c["particle.youngs_modulus"] / 1e9,
            "effective_modulus_GPa": (c["contact.effective_modulus"] or float("nan")) / 1e9,
            "seed": c["packing.seed"], "plate_speed_mm_s": c.plate_speed * 1e3,
            "cell_diameter_mm": c["specimen.cell_diameter"] * 1e3,
            "cell_ratio": cell_ratio(c), "initial_height_mm": s["seating"]["initial_height_m"] * 1e3,
            "particles": s["particle_count"],
            "initial_porosity": s["initial_porosity"], "final_porosity": s["final_porosity"],
            "initial_porosity_window": win.get("initial_porosity"),
            "final_porosity_window": win.get("final_porosity"),
            "constrained_modulus_MPa": s.get("constrained_modulus_MPa"),
            "max_stress_MPa": s["max_axial_stress_MPa"], "max_strain": s["max_axial_strain"],
            "permeability_reduction_pct": s["permeability_reduction_percent"],
            "inertial_number_at_max_stress": s["quasi_static"]["inertial_number_at_max_stress"],
            "pack_loop_s": pack_done.get("loop_time_s"), "test_loop_s": test_done.get("loop_time_s"),
            "pack_dir": rec.pack_dir.name, "test_dir": rec.test_dir.name}


def scatter(values) -> dict:
    v = np.asarray([x for x in values if x is not None], float)
    if v.size == 0:
        return {"mean": None, "std": None, "range": None, "rel_range_pct": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "range": float(np.ptp(v)), "rel_range_pct": float(100 * np.ptp(v) / v.mean()),
            "n": int(v.size)}


def findings(runs: pd.DataFrame) -> list[dict]:
    """Each of the study's claims against our numbers: holds True/False, with the evidence.

    A difference in constrained modulus counts as an effect when it exceeds the
    range of the four seed packings of the same model (0.7 mm pack).
    """
    main = runs[runs["study"] == "main"].set_index("key")
    out = []

    def M(model, pack):
        k = f"main/{model}/{pack}"
        return main.loc[k, "constrained_modulus_MPa"] if k in main.index else None

    for model in MODELS:
        seeds = runs[(runs["study"] == "seeds") & (runs["model"] == model)]
        sc = scatter(seeds["constrained_modulus_MPa"]) if len(seeds) else scatter([])
        noise = sc["range"] if sc["range"] is not None and sc["n"] >= 2 else None
        Ms = {p: M(model, p) for p in PACKS}
        if any(v is None or not np.isfinite(v) for v in Ms.values()):
            continue
        uni = [Ms[p] for p in ("0p5mm", "0p7mm", "2mm")]
        spread = max(uni) - min(uni)
        uni_effect = None if noise is None else spread > noise
        softest = min(("0p5mm", "0p7mm", "2mm"), key=lambda p: Ms[p])
        gap_diff = Ms["gap_graded"] - Ms["0p7mm"]
        gap_effect = None if noise is None else abs(gap_diff) > noise
        ev_noise = (f"seed range {noise:.0f} MPa over {sc['n']} packings" if noise is not None
                    else "no seed scatter measured")
        uni_text = (f"M (secant, first loading) 0.5 / 0.7 / 2 mm = {Ms['0p5mm']:.0f} / "
                    f"{Ms['0p7mm']:.0f} / {Ms['2mm']:.0f} MPa: spread {spread:.0f} MPa, "
                    f"{ev_noise}; softest: {PACK_LABELS[softest]}")
        gap_text = (f"M gap-graded {Ms['gap_graded']:.0f} MPa against 0.7 mm {Ms['0p7mm']:.0f} MPa "
                    f"({100 * gap_diff / Ms['0p7mm']:+.0f} %), {ev_noise}")
        if model == "hertz":
            holds_u = None if uni_effect is None else bool(uni_effect and softest == "2mm")
            holds_g = None if gap_effect is None else bool(gap_effect and gap_diff > 0)
        else:
            holds_u = None if uni_effect is None else (not uni_effect)
            holds_g = None if gap_effect is None else (not gap_effect)
        out.append({"claim": STUDY_CLAIMS[f"{model}_uniform"], "holds": holds_u,
                    "evidence": uni_text})
        out.append({"claim": STUDY_CLAIMS[f"{model}_gap"], "holds": holds_g,
                    "evidence": gap_text})
    for model in MODELS:
        keys = {p: f"main/{model}/{p}" for p in PACKS}
        if not all(k in main.index for k in keys.values()):
            continue
        n0 = {p: main.loc[k, "initial_porosity"] for p, k in keys.items()}
        nw = {p: main.loc[k, "initial_porosity_window"] for p, k in keys.items()}
        red = {p: main.loc[k, "permeability_reduction_pct"] for p, k in keys.items()}
        uni = ("0p5mm", "0p7mm", "2mm")
        dense = n0["gap_graded"] < min(n0[p] for p in uni)
        win_ok = all(v is not None and np.isfinite(v) for v in nw.values())
        if win_ok:
            dense = dense and nw["gap_graded"] < min(nw[p] for p in uni)
        out.append({"claim": f"{MODEL_LABELS[model]} packing: " + STUDY_CLAIMS["denser"],
                    "holds": bool(dense),
                    "evidence": "initial porosity (specimen" + (" / window" if win_ok else "") +
                                ") " + ", ".join(
                                    f"{PACK_LABELS[p]} {n0[p]:.3f}" +
                                    (f" / {nw[p]:.3f}" if win_ok else "") for p in PACKS)})
        out.append({"claim": f"{MODEL_LABELS[model]}: " + STUDY_CLAIMS["permeability"],
                    "holds": bool(red["gap_graded"] > max(red[p] for p in uni)),
                    "evidence": "K-C reduction (specimen) " + ", ".join(
                        f"{PACK_LABELS[p]} {red[p]:.1f} %" for p in PACKS)})
    return out


# ---------------------------------------------------------------------------
# Figures (matplotlib; stress-strain through liggghts_oedo.report.plots)

def _mpl():
    import matplotlib.pyplot as plt
    return plt


def finish(*args, **kw):
    return _finish(*args, **kw)


def figure_stress_strain(curves: dict, path, title: str):
    """Figs. 14-17 (and 8): label -> curve DataFrame."""
    stress_strain(curves, path, title=title)
    return Path(path)


def figure_size_study(rows: pd.DataFrame, curves: dict, path, seed_band: dict | None = None):
    """Left: stress-strain at each D/d; right: initial porosity (specimen, window) and
    the constrained modulus against D/d, with the seed scatter as a band."""
    plt = _mpl()
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(15, 4.4))
    for label, c in curves.items():
        a1.plot(c["axial_strain"] * 100, c["axial_stress_MPa"], label=label)
    a1.set_xlabel("axial strain (%)")
    a1.set_ylabel("axial stress (MPa)")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    r = rows.sort_values("cell_ratio")
    a2.plot(r["cell_ratio"], r["initial_porosity"], "o-", label="specimen (plate height)")
    if r["initial_porosity_window"].notna().any():
        a2.plot(r["cell_ratio"], r["initial_porosity_window"], "s-", label="central window")
    a3.plot(r["cell_ratio"], r["constrained_modulus_MPa"], "o-", color="C2")
    if seed_band:
        for ax, key, col in ((a2, "initial_porosity", "C0"), (a2, "initial_porosity_window", "C1"),
                             (a3, "constrained_modulus_MPa", "C2")):
            b = seed_band.get(key)
            if b and b.get("mean") is not None and b.get("n", 0) >= 2:
                lo, hi = b["mean"] - b["range"] / 2, b["mean"] + b["range"] / 2
                ax.axhspan(lo, hi, color=col, alpha=0.15,
                           label=f"seed range ({b['n']} packings)" if ax is a3 or key == "initial_porosity" else None)
    a2.set_xlabel("cell diameter / particle diameter")
    a2.set_ylabel("initial porosity (at seating)")
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    a3.set_xlabel("cell diameter / particle diameter")
    a3.set_ylabel("constrained modulus M (MPa)")
    a3.grid(alpha=0.3)
    a3.legend(fontsize=8)
    fig.suptitle("size study: uniform 0.7 mm, Hertz")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)


def figure_rate(curves: dict, table: pd.DataFrame, path, title: str, zoom_strain: float = 0.006):
    """Figs. 9 and 12: stress-strain at each plate speed, and the initial part enlarged
    (the study's inset), labels with the inertial number at 10 % of the peak."""
    plt = _mpl()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.4))
    speeds = table["plate_speed_mm_s"].to_numpy(float)
    for label, c in curves.items():
        v = float(label.split()[0])
        near = np.isclose(speeds, v, rtol=1e-6)
        I = float(table["inertial_number_10pct"].to_numpy()[near][0]) if near.any() else None
        lab = f"{label}, I = {I:.1e}" if I is not None else label
        for ax in (a1, a2):
            ax.plot(c["axial_strain"] * 100, c["axial_stress_MPa"], label=lab)
    a2.set_xlim(0, zoom_strain * 100)
    top = max(float(c.loc[c["axial_strain"] <= zoom_strain, "axial_stress_MPa"].max())
              for c in curves.values() if (c["axial_strain"] <= zoom_strain).any())
    a2.set_ylim(0, 1.1 * top)
    for ax in (a1, a2):
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel("axial stress (MPa)")
        ax.grid(alpha=0.3)
    a1.legend(fontsize=7)
    a2.set_title(f"first {zoom_strain:.1%} of strain", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)


def figure_permeability(curves: dict, path, title: str):
    """K / K0 (Kozeny-Carman, specimen and window) against axial stress per pack."""
    plt = _mpl()
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for i, (label, c) in enumerate(curves.items()):
        load = c[c["branch"] == "load"]
        ax.plot(load["axial_stress_MPa"], load["permeability_m2"] / load["permeability_m2"].iloc[0],
                "-", color=f"C{i}", label=f"{label}, specimen")
        if "permeability_window_m2" in load and load["permeability_window_m2"].notna().sum() > 1:
            w = load[load["permeability_window_m2"].notna()]
            ax.plot(w["axial_stress_MPa"], w["permeability_window_m2"] / w["permeability_window_m2"].iloc[0],
                    "--", color=f"C{i}", label=f"{label}, window")
    return finish(fig, ax, path, "axial stress (MPa)", "K / K at seating (Kozeny-Carman)", title,
                  legend=7)


# ---------------------------------------------------------------------------
# Calibration (Figs. 10, 13) through the package's calibrate module

def calibration_lab_case(case: Case, settings: Settings) -> Case:
    """The truth of the lab-format curve: the study's best match (E = 32 GPa) on a
    packing of its own (another seed), so the calibration meets packing scatter as it
    would with a real lab test."""
    return case.with_values({"particle.youngs_modulus": STUDY_HERTZ_BEST_E,
                             "packing.seed": settings.calibration_truth_seed})


CALIBRATION_PARAMS = {"hertz": "youngs_modulus", "linear": "effective_modulus"}


def calibration_study(case: Case, lab_dir: Path, store, profile, param="youngs_modulus",
                      max_runs: int = 5, log=print) -> dict:
    """Calibrate ``param`` of ``case`` against the lab folder ``lab_dir`` with
    :func:`liggghts_oedo.inference.calibrate.calibrate` (one packing, the physics search on the
    modulus). Keys starting with "_" hold the objects behind the figures."""
    lab = read_lab(lab_dir)
    key = case.resolve_key(param)
    cal = calibrate(case, lab, (param,), store=store, profile=profile, max_runs=max_runs,
                    log=lambda *a, **k: log("  calibrate: " + " ".join(map(str, a)), flush=True))
    trials = [(float(e.values.get(key, case.get(key))), float(e.error), e.result.curve)
              for e in (cal.modulus.evaluations if cal.modulus else [cal.before, cal.after])]
    return {"status": "done", "key": key, "start": float(case.get(key)),
            "value": float(cal.parameters.get(key, case.get(key))),
            "error_before": float(cal.error_before), "error_after": float(cal.error_after),
            "runs": int(cal.runs), "executed": int(cal.executed), "packings": int(cal.packings),
            "converged": bool(cal.modulus.converged) if cal.modulus else None,
            "describe": cal.describe(), "trials": [(v, e) for v, e, _ in trials],
            "_trials": trials, "_before": cal.before.comparison, "_after": cal.after.comparison,
            "_lab": lab, "_run_dirs": [(Path(e.pack_dir), Path(e.run_dir))
                                       for e in cal.modulus.evaluations] if cal.modulus else []}


def figure_calibration(lab, trials: list, path, title: str, key: str):
    """Figs. 10 and 13: the lab-format curve and the model at every modulus the search
    tried (label: value and error), the calibrated one bold."""
    plt = _mpl()
    fig, ax = plt.subplots(figsize=(6.8, 4.8))
    lc = lab.curve
    ax.plot(lc["axial_strain"] * 100, lc["axial_stress_MPa"], "k.", ms=2.5, label="lab-format curve")
    best = min(trials, key=lambda t: t[1])
    unit = 1e9
    for i, (v, err, c) in enumerate(sorted(trials, key=lambda t: t[0])):
        load = c[c["branch"] == "load"]
        ax.plot(load["axial_strain"] * 100, load["axial_stress_MPa"], color=f"C{i}",
                lw=2.4 if v == best[0] else 1.1,
                label=f"{key.split('.')[-1]} = {v / unit:.4g} GPa: error {err:.1%}")
    return finish(fig, ax, path, "axial strain (%)", "axial stress (MPa)", title, legend=7.5)


# ---------------------------------------------------------------------------
# Renders (Figs. 7, 11)

def render_packs(records: dict, out: Path, log=print) -> list[str]:
    """Packed specimens coloured by size and their contact force networks (after
    packing and at the end of the test) for the Hertz packs."""
    made = []
    for pack in PACKS:
        rec = records.get(f"main/hertz/{pack}")
        if rec is None:
            continue
        case = rec.spec.case
        atoms = read_data_file(rec.pack_dir / "packed.data")
        label = f"{PACK_LABELS[pack]}, {len(atoms.id)} spheres, D = {case['specimen.cell_diameter']*1e3:g} mm"
        t0 = time.time()
        name = f"render_pack_{pack}.png"
        render.render_packing(atoms.xyz, atoms.radius, out / name, title=label)
        made.append(name)
        if pack in ("0p7mm", "gap_graded"):
            net = render.network_of(case, atoms, "pack")
            name = f"render_forces_{pack}_packed.png"
            render.render_force_network(net, out / name, title=f"{label}: after packing (gravity), "
                                        f"coordination {net.coordination_number():.2f}")
            made.append(name)
            last = None
            for snap in iter_dump(rec.test_dir / "snapshots.dump"):
                last = snap
            if last is not None:
                net = render.network_of(case, last, "test")
                stress = float(np.interp(last.step, rec.result.curve["step"],
                                         rec.result.curve["axial_stress_MPa"]))
                name = f"render_forces_{pack}_loaded.png"
                render.render_force_network(net, out / name, title=f"{label}: at {stress:.3g} MPa, "
                                            f"coordination {net.coordination_number():.2f}")
                made.append(name)
        log(f"rendered {pack} ({time.time() - t0:.0f} s)", flush=True)
    return made


# ---------------------------------------------------------------------------
# The whole reproduction

def _curve_file(key: str) -> str:
    return key.replace("/", "__") + ".csv"


CURVE_COLUMNS = ["axial_strain", "axial_stress_MPa", "bottom_stress_MPa", "porosity",
                 "void_ratio", "permeability_m2", "porosity_window", "permeability_window_m2",
                 "stage", "branch", "step", "plate_z_m", "kinetic_energy_J"]


def size_conclusion(rows: pd.DataFrame, seed_band: dict) -> dict:
    """The smallest D/d from which every larger cell agrees with it (initial window
    porosity and modulus) within the seed range; None if no such cell was run."""
    r = rows.sort_values("cell_ratio").reset_index(drop=True)
    tol = {k: (seed_band.get(k) or {}).get("range") for k in
           ("initial_porosity_window", "constrained_modulus_MPa")}
    if any(v is None for v in tol.values()) or len(r) < 2:
        return {"plateau_from": None, "tolerances": tol}
    for i in range(len(r) - 1):
        ok = True
        for k, t in tol.items():
            ref = r.loc[i, k]
            later = r.loc[i + 1:, k]
            if ref is None or not np.isfinite(ref) or (np.abs(later - ref) > t).any():
                ok = False
        if ok:
            return {"plateau_from": float(r.loc[i, "cell_ratio"]), "tolerances": tol}
    return {"plateau_from": None, "tolerances": tol}


def reproduce_paper(settings: Settings = FULL, decks_dir="decks", out_dir=None, store=None,
                    profile=None, jobs: int = 1, lab_dir=None, log=print,
                    budget_hours: float | None = None, progress: bool | None = None,
                    force: bool = False) -> Path:
    """Run (or reuse) every run of the reproduction and write the result folder.

    progress: a bar per LIGGGHTS run (None: when stderr is a terminal; never with jobs > 1).
    """
    t_start = time.time()
    store = store or RunStore()
    profile = profile or Profile()
    out_dir = Path(out_dir or ("results/paper" if settings.name == "full" else
                               f"results/paper-{settings.name}"))
    folder = ResultFolder(out_dir, force=force)
    cases = load_paper_cases(decks_dir)
    specs = plan(settings, cases)
    cost = add_calibration_estimate(planned_cost(specs, store, profile), settings, cases, store,
                                    profile)
    log(cost.describe(), flush=True)
    if budget_hours is not None and cost.core_hours > budget_hours:
        raise OedoError(f"the reproduction is estimated at {cost.core_hours:.1f} core-hours, over "
                        f"the budget of {budget_hours:g}: rerun with --yes or --budget-hours")
    records = run_all(specs, store, profile, cost, jobs, log, progress)
    runs = pd.DataFrame([run_row(records[s.key]) for s in specs])

    # rate study: the compressions are in the store; rate_check compares them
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
        rates[model] = {"table": t, "recommended_mm_s": (rc.recommended_speed or float("nan")) * 1e3,
                        "reference_mm_s": rc.reference_speed * 1e3, "height_mm": H / MM}

    calib = {"status": "not run", "reason": "switched off"}
    if settings.calibration:
        calib = run_calibration(settings, cases, store, profile, lab_dir, log)

    with folder as d:
        (d / "curves").mkdir()
        for key, rec in records.items():
            c = rec.result.curve
            c[[k for k in CURVE_COLUMNS if k in c]].to_csv(d / "curves" / _curve_file(key),
                                                           index=False, float_format="%.7g")
        runs.to_csv(d / "runs.csv", index=False, float_format="%.6g")
        states = {p: pack_state(records[f"main/hertz/{p}"].result, PACK_LABELS[p]) for p in PACKS}
        t3 = table3(states, cases[("hertz", "0p7mm")]["analysis.kozeny_carman_constant"])
        t3.to_csv(d / "table3.csv", index=False, float_format="%.6g")
        found = findings(runs)
        write_json(d / "findings.json", found)
        figs = make_figures(records, runs, rates, settings, d)
        figs.update(calibration_figures(calib, d))
        for model, r in rates.items():
            r["table"].to_csv(d / f"rate_{model}.csv", index=False, float_format="%.6g")
        renders = []
        if settings.renders:
            try:
                renders = render_packs(records, d, log)
            except Exception as exc:   # a picture must not cost the numbers; say why
                renders = []
                log(f"renders failed: {type(exc).__name__}: {exc}", flush=True)
                (d / "RENDER_FAILED.txt").write_text(f"{type(exc).__name__}: {exc}\n")
        full_cells = {}
        for pack in PACKS:
            path = Path(decks_dir) / f"paper_full_hertz_{pack}" / "case.toml"
            if path.exists():
                full_cells[pack] = cost_estimate(Case.load(path), profile).describe()
        compute = compute_time(records, [x for m in MODELS for x in
                                         (calib.get(m) or {}).get("_run_dirs", [])])
        facts = {"settings": settings.name, "jobs": jobs, "np": profile.np,
                 "wall_time_s": time.time() - t_start, "compute": compute,
                 "planned_core_hours": cost.core_hours, "calibration": _jsonable(calib),
                 "rates": {m: {k: v for k, v in r.items() if k != "table"} for m, r in rates.items()},
                 "full_cells": full_cells}
        write_json(d / "summary.json", facts)
        (d / "table3.md").write_text(table3_markdown(t3))
        (d / "README.md").write_text(readme(settings, runs, t3, found, rates, calib, figs, renders,
                                            full_cells, facts, states))
    log(f"results in {out_dir}/ ({(time.time() - t_start)/60:.1f} min)", flush=True)
    return out_dir


def _jsonable(obj):
    """JSON-ready copy; keys starting with "_" (objects behind figures) are left out."""
    def strip(o):
        if isinstance(o, dict):
            return {k: strip(v) for k, v in o.items() if not str(k).startswith("_")}
        if isinstance(o, (list, tuple)):
            return [strip(v) for v in o]
        return o
    return json.loads(json.dumps(strip(obj), default=lambda o: o.item() if hasattr(o, "item") else str(o)))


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


def run_calibration(settings: Settings, cases: dict, store, profile, lab_dir, log) -> dict:
    """Make the lab-format curve (unless one is given) and calibrate each model's
    modulus against it (E for Hertz, E* for linear), starting from the case files."""
    base = {m: apply_settings(cases[(m, "0p7mm")], "0p7mm", settings) for m in MODELS}
    if lab_dir is None:
        lab_dir = Path(store.root) / f"paper-lab-{settings.name}"
        truth = calibration_lab_case(base["hertz"], settings)
        synth(truth, lab_dir, noise=settings.calibration_noise, seed=1, store=store,
              profile=profile, progress=False)
        log(f"lab-format curve: {lab_dir} (truth: Hertz, E = {STUDY_HERTZ_BEST_E/1e9:g} GPa, seed "
            f"{settings.calibration_truth_seed}, noise {settings.calibration_noise:.1%})", flush=True)
    out = {"lab": str(lab_dir), "made_here": lab_dir == Path(store.root) / f"paper-lab-{settings.name}"}
    for model in settings.calibration_models:
        t0 = time.time()
        out[model] = calibration_study(base[model], Path(lab_dir), store, profile,
                                       CALIBRATION_PARAMS[model], log=log)
        r = out[model]
        if r["status"] == "done":
            log(f"calibration {model}: {r['key']} {r['start']/1e9:.4g} -> {r['value']/1e9:.4g} GPa, "
                f"error {r['error_before']:.1%} -> {r['error_after']:.1%}, {r['runs']} compressions "
                f"({time.time() - t0:.0f} s)", flush=True)
    out["status"] = ("done" if all(out[m]["status"] == "done" for m in settings.calibration_models)
                     else "not run")
    if out["status"] != "done":
        out["reason"] = "; ".join(out[m].get("reason", "") for m in settings.calibration_models
                                  if out[m]["status"] != "done")
    return out


def calibration_figures(calib: dict, d: Path) -> dict:
    figs = {}
    for model, fig in (("hertz", "fig13"), ("linear", "fig10")):
        r = calib.get(model)
        if not r or r.get("status") != "done":
            continue
        name = f"{fig}_calibration_{model}.png"
        figure_calibration(r["_lab"], r["_trials"], d / name,
                           f"{MODEL_LABELS[model]}, 0.7 mm: {r['key'].split('.')[-1]} against the "
                           f"lab-format curve (like Fig. {fig[3:]})", r["key"])
        figs[f"calibration_{model}"] = name
        name = f"{fig}_calibration_{model}_before_after.png"
        r["_before"].label, r["_after"].label = "before (case file)", "calibrated"
        plot_comparison([r["_before"], r["_after"]], d / name,
                        f"{MODEL_LABELS[model]}: before and after calibration")
        figs[f"calibration_{model}_ba"] = name
    return figs


def make_figures(records: dict, runs: pd.DataFrame, rates: dict, settings: Settings, d: Path) -> dict:
    figs = {}

    def curves(keys_labels):
        return {lab: records[k].result.curve for k, lab in keys_labels if k in records}

    for model, uni, gap in (("linear", "fig14", "fig15"), ("hertz", "fig16", "fig17")):
        name = f"{uni}_{model}_uniform.png"
        figure_stress_strain(curves([(f"main/{model}/{p}", PACK_LABELS[p]) for p in
                                     ("0p5mm", "0p7mm", "2mm")]), d / name,
                             f"{MODEL_LABELS[model]}: uniform packs (like the study's Fig. {uni[3:]})")
        figs[f"{model}_uniform"] = name
        name = f"{gap}_{model}_0p7mm_vs_gap_graded.png"
        figure_stress_strain(curves([(f"main/{model}/0p7mm", "uniform 0.7 mm"),
                                     (f"main/{model}/gap_graded", "gap-graded 50/50 0.5 + 2 mm")]),
                             d / name, f"{MODEL_LABELS[model]}: uniform against gap-graded "
                             f"(like the study's Fig. {gap[3:]})")
        figs[f"{model}_gap"] = name
    name = "fig13_hertz_E25_vs_E32.png"
    figure_stress_strain(curves([("main/hertz/0p7mm", "E = 25 GPa"),
                                 ("main/hertz/0p7mm_E32", "E = 32 GPa")]), d / name,
                         "Hertz, uniform 0.7 mm: E = 25 GPa (Table 2) and 32 GPa (Fig. 13)")
    figs["E32"] = name
    name = "permeability_hertz.png"
    figure_permeability(curves([(f"main/hertz/{p}", PACK_LABELS[p]) for p in PACKS]), d / name,
                        "Hertz: Kozeny-Carman permeability during loading")
    figs["permeability"] = name
    for model in settings.seed_models:
        name = f"fig08_seeds_{model}.png"
        figure_stress_strain(curves([(f"seeds/{model}/{s}", f"seed {s}") for s in settings.seeds]),
                             d / name, f"{MODEL_LABELS[model]}, 0.7 mm: four packings (like Fig. 8)")
        figs[f"seeds_{model}"] = name
    size = runs[(runs["study"] == "size") & runs["key"].str.startswith("size/hertz/0p7mm")]
    if len(size):
        seeds = runs[(runs["study"] == "seeds") & (runs["model"] == "hertz")]
        band = {k: scatter(seeds[k]) for k in ("initial_porosity", "initial_porosity_window",
                                              "constrained_modulus_MPa")}
        figure_size_study(size, curves([(k, lab) for k, lab in zip(size["key"], size["label"])]),
                          d / "size_study.png", band)
        figs["size"] = "size_study.png"
    for model, r in rates.items():
        fig = "fig12" if model == "hertz" else "fig09"
        name = f"{fig}_rate_{model}.png"
        figure_rate(curves([(f"rate/{model}/{v:g}mm_s", f"{v:g} mm/s") for v in settings.rate_speeds_mm_s]),
                    r["table"], d / name, f"{MODEL_LABELS[model]}, 0.7 mm, H0 = {r['height_mm']:.2g} mm: "
                    f"plate speed (like Fig. {fig[3:]})")
        figs[f"rate_{model}"] = name
    return figs


# ---------------------------------------------------------------------------
# README

def _yes(h):
    return {True: "**holds**", False: "**does not hold**", None: "not measured"}[h]


def _f(x, spec=".3f"):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _runs_table(df: pd.DataFrame, cols: list) -> str:
    names = {"label": "run", "cell_ratio": "D/d", "cell_diameter_mm": "D (mm)",
             "initial_height_mm": "H0 (mm)", "particles": "particles",
             "initial_porosity": "n0 specimen", "initial_porosity_window": "n0 window",
             "final_porosity": "n specimen at peak", "constrained_modulus_MPa": "M (MPa)",
             "max_strain": "strain at peak", "pack_loop_s": "pack (s)", "test_loop_s": "test (s)",
             "seed": "seed"}
    fmt = {"cell_ratio": ".3g", "cell_diameter_mm": ".3g", "initial_height_mm": ".3g",
           "particles": "d", "initial_porosity": ".4f", "initial_porosity_window": ".4f",
           "final_porosity": ".4f", "constrained_modulus_MPa": ".0f", "max_strain": ".4f",
           "pack_loop_s": ".0f", "test_loop_s": ".0f", "seed": "d"}
    out = ["| " + " | ".join(names.get(c, c) for c in cols) + " |",
           "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if c in fmt and v is not None and not (isinstance(v, float) and not np.isfinite(v)):
                cells.append(format(int(v) if fmt[c] == "d" else float(v), fmt[c]))
            else:
                cells.append(str(v) if v is not None and v == v else "-")
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def readme(settings, runs, t3, found, rates, calib, figs, renders, full_cells, facts,
           states: dict | None = None) -> str:
    main = runs[runs["study"] == "main"].set_index("key")
    L = []
    cmd = "liggghts-oedo reproduce paper" + (" --quick" if settings.name == "quick" else "")
    L.append("# Reproduction of the reference study: PSD effects on proppant packs in DEM\n")
    L.append("The study (`/work/shared/reference/paper_dem_psd_proppant_packs.txt`, PFC2D/PFC3D) "
             "compares uniform 0.5, 0.7 and 2 mm packs and a gap-graded pack (50 % 0.5 mm + "
             "50 % 2 mm by mass) under uniaxial strain with a linear (Table 1) and a Hertz "
             "(Table 2) contact model. This folder is the same set of tests run with LIGGGHTS 3.8 "
             "through liggghts-oedo, every number below produced by the command in COMMAND.txt:\n")
    L.append(f"```sh\n{cmd}            # regenerates this folder from decks/paper_*/case.toml\n```\n")
    if settings.name != "full":
        L.append(f"> **These are `--{settings.name}` results**: tiny cells and short protocols that "
                 "prove the pipeline in minutes. Their numbers say nothing about the physics; "
                 "the full run writes results/paper/.\n")
    comp = facts["compute"]
    L.append(f"Compute: {comp['packings']} packings and {comp['compressions']} compressions, "
             f"{comp['total_loop_s']/60:.1f} min of LIGGGHTS loop time "
             f"({comp['packing_loop_s']/60:.1f} packing + {comp['test_loop_s']/60:.1f} compression; "
             f"runs found in the run store count with the time they took when they ran); this "
             f"invocation took {facts['wall_time_s']/60:.1f} min of wall time with {facts['jobs']} "
             "job(s) at a time.\n")

    # ---- findings
    L.append("## The study's findings against ours\n")
    L.append("An effect on the stiffness counts when it is larger than the range of the "
             "constrained modulus over the seed packings of the same model (0.7 mm pack). M is "
             "the secant constrained modulus of the first loading between "
             "2 and 10 MPa (the case files' `analysis.modulus_stress_range`).\n")
    L.append("| the study says | here | our numbers |\n|---|---|---|")
    for f in found:
        L.append(f"| {f['claim']} | {_yes(f['holds'])} | {f['evidence']} |")
    L.append("")
    if "main/hertz/0p7mm_E32" in main.index and "main/hertz/0p7mm" in main.index:
        m25 = main.loc["main/hertz/0p7mm", "constrained_modulus_MPa"]
        m32 = main.loc["main/hertz/0p7mm_E32", "constrained_modulus_MPa"]
        closer = 25 if abs(m25 - STUDY_LAB_MODULUS_MPA) <= abs(m32 - STUDY_LAB_MODULUS_MPA) else 32
        L.append(f"**E = 25 or 32 GPa.** Table 2 lists E = 25 GPa as calibrated, the text "
                 f"(Fig. 13) calls E = 32 GPa the best match to the lab curve, whose constrained "
                 f"modulus is {STUDY_LAB_MODULUS_MPA:.0f} MPa. Ours, 0.7 mm Hertz: M = {m25:.0f} MPa "
                 f"at 25 GPa and {m32:.0f} MPa at 32 GPa (ratio {m32/m25:.3f}; Hertz at fixed fabric "
                 f"predicts (32/25)^(2/3) = {(32/25)**(2/3):.3f}). With our packing, E = {closer} GPa "
                 f"is the closer to the lab's {STUDY_LAB_MODULUS_MPA:.0f} MPa "
                 f"([figure]({figs['E32']})).\n")

    # ---- Table 3
    L.append("## Table 3, ours beside theirs (Hertz, E = 25 GPa)\n")
    L.append(table3_markdown(t3))
    snaps = ", ".join(f"{PACK_LABELS[p]}: {st.window_last_snapshot[0]:.3g} MPa, porosity "
                      f"{st.window_last_snapshot[1]:.3f}" for p, st in (states or {}).items()
                      if st.window_last_snapshot is not None)
    L.append("Initial = at the seating stress (50 kPa, the strain origin); final = at the peak "
             "of the test (ours: the last row, stress in the last column). The window's final "
             "porosity is its last particle snapshot carried to the peak at the specimen's "
             "strain (an affine uniaxial compression scales the solid fraction by the plate "
             f"heights' ratio); the last snapshots: {snaps or 'none'}. K from "
             "Kozeny-Carman with C = 5 and S0 = sum w_i 6/d_i (`liggghts_oedo.analysis."
             "permeability`). Our code reproduces the study's K from its own porosities to its "
             "rounding except the 0.5 mm initial value: K-C gives 2.66e-4 mm² at porosity 0.407, "
             "the table prints 2.63e-4 (which needs porosity 0.406; tests/test_permeability.py).\n")

    # ---- figures 14-17
    L.append("## Stress-strain (like Figs. 14-17)\n")
    for k, cap in (("hertz_uniform", "Hertz, uniform packs (Fig. 16)"),
                   ("hertz_gap", "Hertz, 0.7 mm against gap-graded (Fig. 17)"),
                   ("linear_uniform", "linear, uniform packs (Fig. 14)"),
                   ("linear_gap", "linear, 0.7 mm against gap-graded (Fig. 15)"),
                   ("E32", "Hertz 0.7 mm at E = 25 and 32 GPa (Fig. 13's range)"),
                   ("permeability", "Kozeny-Carman permeability along the loading, Hertz")):
        if k in figs:
            L.append(f"![{cap}]({figs[k]})\n")
    cols = ["label", "cell_diameter_mm", "initial_height_mm", "particles", "initial_porosity",
            "initial_porosity_window", "final_porosity", "constrained_modulus_MPa", "max_strain",
            "pack_loop_s", "test_loop_s"]
    for model in MODELS:
        sub = runs[(runs["study"] == "main") & (runs["model"] == model)].copy()
        sub["label"] = [k.split("/", 2)[2] for k in sub["key"]]
        L.append(f"{MODEL_LABELS[model]} runs:\n")
        L.append(_runs_table(sub, cols))

    # ---- size study
    size = runs[(runs["study"] == "size")]
    if len(size):
        L.append("## Size study: cell diameter / particle diameter\n")
        seeds_h = runs[(runs["study"] == "seeds") & (runs["model"] == "hertz")]
        band = {k: scatter(seeds_h[k]) for k in ("initial_porosity_window", "constrained_modulus_MPa")}
        uni = size[size["key"].str.startswith("size/hertz/0p7mm")]
        concl = size_conclusion(uni, band)
        L.append("Uniform 0.7 mm, Hertz, fill height fixed (as in the case file), ring diameter "
                 "varied; the gap-graded rows vary the ring in large diameters.\n")
        L.append(_runs_table(size, ["label", "cell_ratio", "cell_diameter_mm", "initial_height_mm",
                                    "particles", "initial_porosity", "initial_porosity_window",
                                    "constrained_modulus_MPa", "max_strain", "pack_loop_s",
                                    "test_loop_s"]))
        t = concl["tolerances"]
        if concl["plateau_from"] is not None:
            L.append(f"From D/d = {concl['plateau_from']:g} on, every larger cell agrees within "
                     f"the seed range (window porosity {_f(t['initial_porosity_window'], '.4f')}, "
                     f"M {_f(t['constrained_modulus_MPa'], '.0f')} MPa). ")
        else:
            L.append("No cell of this study agrees with every larger one within the seed range "
                     f"(window porosity {_f(t['initial_porosity_window'], '.4f')}, M "
                     f"{_f(t['constrained_modulus_MPa'], '.0f')} MPa): the cell size still "
                     "matters at the largest ratio run, and the results carry that bias. ")
        L.append("The specimen porosity (from the plate height) keeps the loose layer along the "
                 "ring and the plates, which shrinks as the ring widens; the central window "
                 "excludes it.\n")
        gap = size[size["key"].str.startswith("size/hertz/gap_graded")].sort_values("cell_ratio")
        if len(gap) >= 2:
            a, b = gap.iloc[0], gap.iloc[-1]
            L.append(f"Gap-graded, D/d_large = {a['cell_ratio']:g} -> {b['cell_ratio']:g}: window "
                     f"porosity {_f(a['initial_porosity_window'], '.4f')} -> "
                     f"{_f(b['initial_porosity_window'], '.4f')}, M "
                     f"{_f(a['constrained_modulus_MPa'], '.0f')} -> "
                     f"{_f(b['constrained_modulus_MPa'], '.0f')} MPa (seed range of the 0.7 mm "
                     f"pack: {_f(t['initial_porosity_window'], '.4f')}, "
                     f"{_f(t['constrained_modulus_MPa'], '.0f')} MPa). The results' gap-graded "
                     f"cell, {b['cell_ratio']:g} large diameters, has {int(b['particles'])} "
                     f"spheres (packing {_f(b['pack_loop_s'], '.0f')} s + test "
                     f"{_f(b['test_loop_s'], '.0f')} s of LIGGGHTS loop time).\n")
        if "size" in figs:
            L.append(f"![size study]({figs['size']})\n")

    # ---- seeds
    seeds = runs[runs["study"] == "seeds"]
    if len(seeds):
        L.append("## Seeds (like Fig. 8)\n")
        for model in settings.seed_models:
            s = seeds[seeds["model"] == model]
            if not len(s):
                continue
            sm, sn, sw = (scatter(s[k]) for k in ("constrained_modulus_MPa", "initial_porosity",
                                                  "initial_porosity_window"))
            L.append(f"{MODEL_LABELS[model]}, 0.7 mm, {sm['n']} packings: M = {_f(sm['mean'], '.0f')} "
                     f"± {_f(sm['std'], '.0f')} MPa (standard deviation; range {_f(sm['range'], '.0f')} "
                     f"MPa, {_f(sm['rel_range_pct'], '.1f')} % of the mean); initial porosity "
                     f"{_f(sn['mean'], '.4f')} ± {_f(sn['std'], '.4f')} (specimen), "
                     f"{_f(sw['mean'], '.4f')} ± {_f(sw['std'], '.4f')} (window).\n")
            L.append(_runs_table(s, ["seed", "particles", "initial_porosity", "initial_porosity_window",
                                     "constrained_modulus_MPa", "max_strain"]))
            if f"seeds_{model}" in figs:
                L.append(f"![seeds, {model}]({figs[f'seeds_{model}']})\n")

    # ---- rate
    if rates:
        L.append("## Loading rate (like Figs. 9 and 12)\n")
        L.append(f"One packing per model, a small specimen (D/d = {settings.rate_cell[0]:g}, "
                 f"H/d = {settings.rate_cell[1]:g}) and a short protocol "
                 f"({', '.join(settings.rate_stages)}): at 1 mm/s a test takes 200 times the steps "
                 "of 200 mm/s. Misfit: RMS stress difference on the first loading at matched strain "
                 "against the slowest speed, over the peak stress (`liggghts_oedo.inference.rate_check`); "
                 "I = (v/H) d sqrt(rho/sigma), the inertial number, at 10 % and 100 % of the peak. "
                 "The study's plate speed with the same strain rate is v x 25 mm / H0.\n")
        for model, r in rates.items():
            t = r["table"]
            L.append(f"{MODEL_LABELS[model]} (H0 = {r['height_mm']:.3g} mm; reference "
                     f"{r['reference_mm_s']:g} mm/s; fastest within "
                     f"{settings.rate_tolerance:.0%}: {_f(r['recommended_mm_s'], 'g')} mm/s):\n")
            L.append("| plate speed (mm/s) | strain rate (1/s) | study's speed at that rate (mm/s) | "
                     "misfit | I at 10 % peak | I at peak | steps |\n|---|---|---|---|---|---|---|")
            for _, x in t.iterrows():
                L.append(f"| {x['plate_speed_mm_s']:g} | {x['strain_rate_per_s']:.3g} | "
                         f"{x['study_equivalent_speed_mm_s']:.3g} | {x['misfit']:.2%} | "
                         f"{x['inertial_number_10pct']:.2e} | {x['inertial_number_peak']:.2e} | "
                         f"{int(x['steps'])} |")
            L.append("")
            slow_bad = t[~t["passes"]]
            if len(slow_bad):
                v = float(slow_bad["plate_speed_mm_s"].min())
                L.append(f"The misfit exceeds {settings.rate_tolerance:.0%} from {v:g} mm/s "
                         f"here, i.e. a strain rate of "
                         f"{float(slow_bad['strain_rate_per_s'].min()):.3g} /s. This bounds the "
                         "dynamic effect from above, it does not measure it: on a specimen this "
                         "small a rerun of the same packing at any other speed rearranges "
                         "otherwise (1,200 spheres run at two moduli 8 % apart already differ "
                         "by a few % of the stress range, `liggghts_oedo.inference.diagnose`).\n")
            else:
                L.append("No speed run here departs from the slowest by more than the tolerance.\n")
            if f"rate_{model}" in figs:
                L.append(f"![rate, {model}]({figs[f'rate_{model}']})\n")
        qs = main["inertial_number_at_max_stress"] if "inertial_number_at_max_stress" in main else None
        if qs is not None and len(qs):
            L.append(f"The results' runs (strain rate of the case files) reach inertial numbers "
                     f"{qs.min():.1e}-{qs.max():.1e} at the peak stress.\n")

    # ---- calibration
    L.append("## Calibration of E (like Figs. 10 and 13)\n")
    if calib.get("status") == "done":
        L.append(f"The study's lab curve exists only as its Fig. 6, so the target here is a "
                 f"lab-format curve (`{Path(calib['lab']).name}`: curve.csv + meta.json) made by "
                 f"`liggghts_oedo.lab.synth` from the 0.7 mm Hertz case at E = "
                 f"{STUDY_HERTZ_BEST_E/1e9:g} GPa (the study's best match) on a packing of its own "
                 f"(seed {settings.calibration_truth_seed}) with {settings.calibration_noise:.1%} "
                 "noise. `liggghts_oedo.inference.calibrate.calibrate` varies the modulus only, as the study "
                 "did, on one packing of the case (seed of the case file), starting from the "
                 "case file's value. Error: RMS stress misfit at matched strain over the lab "
                 "stress range (`liggghts_oedo.lab.compare`).\n")
        L.append("| model | parameter | start | calibrated | truth | error before | error after | "
                 "compressions |\n|---|---|---|---|---|---|---|---|")
        for model in settings.calibration_models:
            r = calib.get(model, {})
            if r.get("status") != "done":
                continue
            truth = f"{STUDY_HERTZ_BEST_E/1e9:g} GPa" if model == "hertz" else "(Hertz curve)"
            L.append(f"| {MODEL_LABELS[model]} | {r['key']} | {r['start']/1e9:.4g} GPa | "
                     f"{r['value']/1e9:.4g} GPa | {truth} | {r['error_before']:.2%} | "
                     f"{r['error_after']:.2%} | {r['runs']} |")
        L.append("")
        for model in settings.calibration_models:
            for k in (f"calibration_{model}", f"calibration_{model}_ba"):
                if k in figs:
                    L.append(f"![{k}]({figs[k]})\n")
            r = calib.get(model, {})
            if r.get("describe"):
                L.append(f"```\n{r['describe']}\n```\n")
    else:
        L.append(f"Not run: {calib.get('reason', calib.get('status'))}. The lab-format curve "
                 f"({calib.get('lab', 'not made')}) is made by `liggghts_oedo.lab.synth` from the "
                 f"0.7 mm Hertz case at E = {STUDY_HERTZ_BEST_E/1e9:g} GPa on a packing of its own "
                 f"(seed {settings.calibration_truth_seed}) with {settings.calibration_noise:.1%} "
                 "noise, since the study's lab curve exists only as its Fig. 6; "
                 "`reproduce.calibration_study` is the hook for the package's calibrate.\n")

    # ---- pictures
    if renders:
        L.append("## Pictures (like Figs. 7 and 11)\n")
        L.append("pyvista, off screen (VTK's EGL window on Mesa, no X server: see "
                 "`liggghts_oedo.decks.render`). Spheres coloured by diameter (left: whole specimen; "
                 "right: the half y > 0 seen from the cut). Force networks: one tube per "
                 "particle-particle contact between the centres, radius and colour by the normal "
                 "force computed from the overlaps in the particle file with the contact law "
                 "(Hertz with the packing modulus after packing, the test model at the end of the "
                 "test); contacts under 2 % of the largest force are left out.\n")
        for name in renders:
            L.append(f"![{name}]({name})\n")

    # ---- full cell
    if full_cells:
        L.append("## The lab cell itself (75 mm x 25 mm)\n")
        L.append("decks/paper_full_hertz_*/ hold the study's full cell as cases; "
                 "`liggghts-oedo estimate` prints (not run here):\n")
        for pack, text in full_cells.items():
            L.append(f"- {PACK_LABELS[pack]}: {text}")
        L.append("")

    # ---- why ours differ
    L.append("## Why ours differ\n")
    L.append(why_ours_differ(runs, settings))

    L.append("## Files\n")
    L.append("`runs.csv` (one row per run: what it was and what it gave, with its run "
             "directories), `table3.csv`/`table3.md`, `findings.json`, `rate_<model>.csv`, "
             "`curves/<study>__<model>__<run>.csv` (the curves behind every figure), "
             "`summary.json` (compute time, settings), the PNG figures, `COMMAND.txt`.\n")
    return "\n".join(L)


def why_ours_differ(runs: pd.DataFrame, settings: Settings) -> str:
    main = runs[runs["study"] == "main"].set_index("key")

    def g(key, col):
        return main.loc[key, col] if key in main.index else float("nan")

    n_s, n_w = g("main/hertz/0p7mm", "initial_porosity"), g("main/hertz/0p7mm", "initial_porosity_window")
    gap_w = g("main/hertz/gap_graded", "initial_porosity_window")
    ratio_u = g("main/hertz/0p7mm", "cell_ratio")
    ratio_g = g("main/hertz/gap_graded", "cell_ratio")
    H = g("main/hertz/0p7mm", "initial_height_mm")
    rho_g_h = 2023 * (1 - (n_s if np.isfinite(n_s) else 0.4)) * 9.81 * H * MM
    study_ratios = ", ".join(f"{STUDY_CELL_MM[0] / d:.0f}" for d in (0.5, 0.7, 2.0))
    return (
        f"*Cell size.* The study's packs fill its 75 mm x 25 mm cell (D/d = {study_ratios} for "
        f"0.5, 0.7, 2 mm); ours are geometrically similar small cells, D/d = {ratio_u:.3g} and "
        f"H/d ~ {H / 0.7:.3g} for the uniform packs and D = {ratio_g:.3g} large diameters for "
        "the gap-graded one, chosen from the size study above. Both contact laws are free of a "
        "length scale in a uniform pack (Hertz: sigma ~ F/d^2 with F = 4/3 E* sqrt(d/4) delta^1.5 "
        "depends on delta/d only; linear: k_n = pi r E*/2 for equal spheres, eq. 15 with the "
        "contact area pi r^2, again sigma ~ E* delta/d), and our uniform cells are similar and "
        "loaded at one strain rate, so our uniform packs can differ only by packing scatter and "
        "by gravity (negligible against 50 kPa of seating). A size effect among uniform packs in "
        "the study therefore needs something that is not scale-free there: the cell (D/d from "
        "37.5 to 150 in one ring), the packing procedure, or the loading rate at a fixed plate "
        "speed. *Packing procedure.* The study packs by PFC's material genesis at a packing "
        "pressure of 4 MPa (Hertz) or 150 kPa (linear) with a low friction mu_CA; ours pours the "
        "spheres under gravity and lets them settle with mu_CA and a soft packing modulus, so "
        f"the pack starts under its own weight (about {rho_g_h:.0f} Pa at the bottom) and the "
        "first part of our curve is the seating of a loose fabric that the study's 4 MPa "
        "pre-stress had already closed; the gap-graded pack poured from a random cloud may also "
        "keep less of its small spheres in the large ones' voids than a pack grown in place. "
        f"*Measurement window.* The study quotes porosity measured at the centre "
        f"({STUDY_LAB_POROSITY:g} for its reference, as the lab's; Table 3: 0.407). Our specimen porosity from the plate height (0.7 mm: "
        f"{_f(n_s, '.3f')}) includes the loose layers at the ring, the plates and the free "
        f"surface; the central window (0.7 mm: {_f(n_w, '.3f')}, gap-graded: {_f(gap_w, '.3f')}) "
        "excludes them and is the number to set beside the study's. Kozeny-Carman, K ~ "
        f"e^3/(1+e), makes these differences large: the specimen's porosity gives a K "
        f"{_k_ratio(n_s, n_w)} times the window's for the same 0.7 mm pack; and the reduction "
        "percentage depends on both the initial porosity and the strain reached.\n")


def _k_ratio(n1, n2) -> str:
    if not (np.isfinite(n1) and np.isfinite(n2)):
        return "-"
    return f"{float(kozeny_carman(void_ratio(n1), 1.0) / kozeny_carman(void_ratio(n2), 1.0)):.2f}"


# ---------------------------------------------------------------------------
# Command line
