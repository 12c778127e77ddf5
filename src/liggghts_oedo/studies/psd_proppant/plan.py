"""The reproduction's plan: its settings, the study's cases, every compression to run
(a RunSpec each, in run order) and their cost before anything runs.

Studies, each reusing packings where the physics allows (the RunStore keys a packing
by the packing-relevant keys only, so two moduli share one): main (four PSDs x two
contact models, plus the 0.7 mm Hertz pack at the study's best-match modulus), size
(ring diameters at a fixed height), seeds, rate (plate speeds on one small packing)
and calibration (the lab-format curve's own truth run). ``QUICK`` shrinks every cell
and protocol so the whole pipeline runs in minutes: its numbers prove the plumbing,
not the physics.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from liggghts_oedo.case.schema import Case
from liggghts_oedo.decks.context import geometry
from liggghts_oedo.engine.estimate import (
    THROUGHPUT_PACK,
    THROUGHPUT_TEST,
    cost_estimate,
)
from liggghts_oedo.engine.simulation import pack_definition, test_definition
from liggghts_oedo.studies.psd_proppant.paper import (
    MM,
    MODELS,
    PACK_LABELS,
    PACKS,
    STUDY_HERTZ_BEST_E,
)

CALIBRATION_PARAMS = {"hertz": "youngs_modulus", "linear": "effective_modulus"}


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
    cloud, so that a sphere splashed up by the pour cannot leave over the rim. The test
    deck cuts the ring to the pack, so this costs nothing there; a case that is tall
    enough already is returned unchanged."""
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
    for pack, ratios, label in (("0p7mm", settings.size_ratios, "D/d"),
                                ("gap_graded", settings.gap_size_ratios, "gap-graded, D/d_large")):
        base = main[("hertz", pack)]
        d = max(base.psd.d)   # the cell in diameters of the largest particle
        for r in ratios:
            specs.append(RunSpec(f"size/hertz/{pack}/D{r:g}", "size",
                                 with_tall_ring(base.with_values({"specimen.cell_diameter": r * d})),
                                 f"{label} = {r:g}"))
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


def calibration_lab_case(case: Case, settings: Settings) -> Case:
    """The truth of the lab-format curve: the study's best match on a packing of its
    own (another seed), so the calibration meets packing scatter as it would with a
    real lab test."""
    return case.with_values({"particle.youngs_modulus": STUDY_HERTZ_BEST_E,
                             "packing.seed": settings.calibration_truth_seed})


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


