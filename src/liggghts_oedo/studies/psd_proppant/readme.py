"""The result folder's README.md: README.md.j2 (beside this module) rendered with
StrictUndefined from the computed tables, settings and case values. The functions
here gather each section's numbers; the template holds only wording and layout."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd

from liggghts_oedo.analysis.energy import CHECK_FROM_STRESS, QUASI_STATIC_FRACTION
from liggghts_oedo.analysis.permeability import kozeny_carman, void_ratio
from liggghts_oedo.core.format import number
from liggghts_oedo.decks.render import GRAVITY
from liggghts_oedo.studies.psd_proppant.paper import (
    MM,
    MODEL_LABELS,
    MODELS,
    PACK_LABELS,
    STUDY_CELL_MM,
    STUDY_HERTZ_BEST_E,
    STUDY_LAB_MODULUS_MPA,
    STUDY_LAB_POROSITY,
    STUDY_PACKING_PRESSURE_PA,
    STUDY_PLATE_SPEED_MM_S,
    STUDY_TABLE3,
    STUDY_TITLE,
    UNIFORM,
)
from liggghts_oedo.studies.psd_proppant.previous import Comparison
from liggghts_oedo.studies.psd_proppant.renders import MIN_FORCE_FRACTION
from liggghts_oedo.studies.psd_proppant.tables import (
    STUDY_PSD,
    runs_markdown,
    scatter,
    significant,
    size_conclusion,
    study_k_mismatches,
    table3_markdown,
)

MAIN_COLUMNS = ["label", "cell_diameter_mm", "initial_height_mm", "particles", "initial_porosity",
                "initial_porosity_window", "final_porosity", "constrained_modulus_MPa",
                "max_strain", "pack_loop_s", "test_loop_s"]
SIZE_COLUMNS = ["label", "cell_ratio", "cell_diameter_mm", "initial_height_mm", "particles",
                "initial_porosity", "initial_porosity_window", "constrained_modulus_MPa",
                "max_strain", "pack_loop_s", "test_loop_s"]
SEED_COLUMNS = ["seed", "particles", "initial_porosity", "initial_porosity_window",
                "constrained_modulus_MPa", "max_strain"]
FIGURE_CAPTIONS = (("hertz_uniform", "Hertz, uniform packs (Fig. 16)"),
                   ("hertz_gap", "Hertz, 0.7 mm against gap-graded (Fig. 17)"),
                   ("linear_uniform", "linear, uniform packs (Fig. 14)"),
                   ("linear_gap", "linear, 0.7 mm against gap-graded (Fig. 15)"),
                   ("E32", "Hertz 0.7 mm at E = 25 and 32 GPa (Fig. 13's range)"),
                   ("permeability", "Kozeny-Carman permeability along the loading, Hertz"))


@dataclass
class ReadmeInputs:
    """Everything the README reports, as the reproduction computed it."""
    settings: object                  # plan.Settings
    cases: dict                       # (model, pack) -> Case as in decks/ (before settings)
    runs: pd.DataFrame                # runs.csv
    table3: pd.DataFrame
    findings: list
    rates: dict                       # model -> execute.RateStudy
    calibration: object               # execute.Calibration
    figures: dict
    renders: list
    full_cells: dict
    facts: dict                       # summary.json
    states: dict = field(default_factory=dict)   # pack -> tables.PackState
    comparison: Comparison | None = None


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and not np.isfinite(v))


def environment() -> jinja2.Environment:
    """Jinja over this folder; ``num`` formats through core.format.number ("-" when none)."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(Path(__file__).parent)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = lambda v, spec=".4g": number(None if _missing(v) else v, spec, "-")
    env.filters["sig"] = significant
    env.filters["verdict"] = lambda h: {True: "**holds**", False: "**does not hold**",
                                        None: "not measured"}[h]
    return env


def readme(inp: ReadmeInputs) -> str:
    main = inp.runs[inp.runs["study"] == "main"].set_index("key")
    ctx = {"intro": intro(inp), "findings": findings_section(inp, main),
           "table3": table3_section(inp), "main_runs": main_runs(inp),
           "size": size_section(inp), "seeds": seeds_section(inp),
           "rate": rate_section(inp, main), "calibration": calibration_section(inp),
           "renders": inp.renders, "min_force_fraction": MIN_FORCE_FRACTION,
           "full_cells": [(PACK_LABELS[p], t) for p, t in inp.full_cells.items()],
           "study_cell": STUDY_CELL_MM, "why": why_section(inp, main),
           "ref_pack": PACK_LABELS["0p7mm"],
           "previous": previous_section(inp.comparison), "energy": energy_section(inp)}
    return environment().get_template("README.md.j2").render(**ctx)


def _gpa(case) -> float:
    return case["particle.youngs_modulus"] / 1e9


def _joined(values) -> str:
    """0.5, 0.7 and 2"""
    text = [f"{v:g}" for v in values]
    return ", ".join(text[:-1]) + " and " + text[-1] if len(text) > 1 else "".join(text)


def intro(inp: ReadmeInputs) -> dict:
    s, comp = inp.settings, inp.facts["compute"]
    return {"title": STUDY_TITLE, "quick": s.name != "full", "name": s.name,
            "uniform_sizes": _joined(float(STUDY_PSD[p].d[0]) / MM for p in UNIFORM),
            "gap_label": PACK_LABELS["gap_graded"],
            "cmd": "liggghts-oedo reproduce paper" + (" --quick" if s.name == "quick" else ""),
            "packings": comp["packings"], "compressions": comp["compressions"],
            "total_min": comp["total_loop_s"] / 60, "packing_min": comp["packing_loop_s"] / 60,
            "test_min": comp["test_loop_s"] / 60, "wall_min": inp.facts["wall_time_s"] / 60,
            "jobs": inp.facts["jobs"]}


def findings_section(inp: ReadmeInputs, main: pd.DataFrame) -> dict:
    """The judged claims and the two moduli of the 0.7 mm Hertz pack against the lab's M."""
    base, best = inp.cases[("hertz", "0p7mm")], inp.cases[("hertz", "0p7mm_E32")]
    lo, hi = base["analysis.modulus_stress_range"]
    out = {"stress_range_MPa": (lo / 1e6, hi / 1e6), "rows": inp.findings, "moduli": None}
    if "main/hertz/0p7mm_E32" in main.index and "main/hertz/0p7mm" in main.index:
        e_low, e_high = _gpa(base), _gpa(best)
        m_low = main.loc["main/hertz/0p7mm", "constrained_modulus_MPa"]
        m_high = main.loc["main/hertz/0p7mm_E32", "constrained_modulus_MPa"]
        lab = STUDY_LAB_MODULUS_MPA
        out["moduli"] = {"e_low": e_low, "e_high": e_high, "m_low": m_low, "m_high": m_high,
                         "ratio": m_high / m_low, "hertz_ratio": (e_high / e_low) ** (2 / 3),
                         "closer": e_low if abs(m_low - lab) <= abs(m_high - lab) else e_high,
                         "lab": lab, "figure": inp.figures["E32"]}
    return out


def table3_section(inp: ReadmeInputs) -> dict:
    case = inp.cases[("hertz", "0p7mm")]
    snaps = ", ".join(f"{PACK_LABELS[p]}: {st.window_last_snapshot[0]:.3g} MPa, porosity "
                      f"{st.window_last_snapshot[1]:.3f}" for p, st in inp.states.items()
                      if st.window_last_snapshot is not None)
    C = case["analysis.kozeny_carman_constant"]
    return {"markdown": table3_markdown(inp.table3), "snapshots": snaps or "none",
            "modulus_GPa": _gpa(case), "seating_kPa": case["test.seating_stress"] / 1e3,
            "kc_constant": C, "mismatches": study_k_mismatches(C)}


def main_runs(inp: ReadmeInputs) -> dict:
    """The stress-strain figures (captions) and each model's table of main runs."""
    e_low, e_high = _gpa(inp.cases[("hertz", "0p7mm")]), _gpa(inp.cases[("hertz", "0p7mm_E32")])
    captions = dict(FIGURE_CAPTIONS)
    captions["E32"] = f"Hertz 0.7 mm at E = {e_low:g} and {e_high:g} GPa (Fig. 13's range)"
    tables = []
    for model in MODELS:
        sub = inp.runs[(inp.runs["study"] == "main") & (inp.runs["model"] == model)].copy()
        sub["label"] = [k.split("/", 2)[2] for k in sub["key"]]
        tables.append((MODEL_LABELS[model], runs_markdown(sub, MAIN_COLUMNS)))
    return {"figures": [(captions[k], inp.figures[k]) for k, _ in FIGURE_CAPTIONS
                        if k in inp.figures], "tables": tables}


def size_section(inp: ReadmeInputs) -> dict | None:
    runs = inp.runs
    size = runs[runs["study"] == "size"]
    if not len(size):
        return None
    seeds_h = runs[(runs["study"] == "seeds") & (runs["model"] == "hertz")]
    band = {k: scatter(seeds_h[k]) for k in ("initial_porosity_window", "constrained_modulus_MPa")}
    concl = size_conclusion(size[size["key"].str.startswith("size/hertz/0p7mm")], band)
    gap = size[size["key"].str.startswith("size/hertz/gap_graded")].sort_values("cell_ratio")
    return {"markdown": runs_markdown(size, SIZE_COLUMNS), "plateau_from": concl["plateau_from"],
            "tol": concl["tolerances"], "figure": inp.figures.get("size"),
            "gap": (gap.iloc[0], gap.iloc[-1]) if len(gap) >= 2 else None}


def seeds_section(inp: ReadmeInputs) -> list:
    seeds = inp.runs[inp.runs["study"] == "seeds"]
    out = []
    for model in inp.settings.seed_models:
        s = seeds[seeds["model"] == model]
        if not len(s):
            continue
        out.append({"label": MODEL_LABELS[model], "M": scatter(s["constrained_modulus_MPa"]),
                    "n": scatter(s["initial_porosity"]),
                    "w": scatter(s["initial_porosity_window"]),
                    "markdown": runs_markdown(s, SEED_COLUMNS),
                    "figure": inp.figures.get(f"seeds_{model}"), "model": model})
    return out


def rate_section(inp: ReadmeInputs, main: pd.DataFrame) -> dict | None:
    """Each model's plate speeds, misfits and inertial numbers, and the first speed whose
    misfit exceeds the tolerance."""
    if not inp.rates:
        return None
    s = inp.settings
    models = []
    for model, r in inp.rates.items():
        bad = r.table[~r.table["passes"]]
        models.append({"model": model, "label": MODEL_LABELS[model], "study": r,
                       "rows": r.table.to_dict("records"),
                       "first_fail": None if not len(bad) else
                       (float(bad["plate_speed_mm_s"].min()), float(bad["strain_rate_per_s"].min())),
                       "figure": inp.figures.get(f"rate_{model}")})
    qs = main["inertial_number_at_max_stress"] if "inertial_number_at_max_stress" in main else None
    slowest = min(s.rate_speeds_mm_s)
    return {"cell": s.rate_cell, "stages": ", ".join(s.rate_stages), "tolerance": s.rate_tolerance,
            "slowest": slowest, "study_speed": STUDY_PLATE_SPEED_MM_S,
            "steps_ratio": STUDY_PLATE_SPEED_MM_S / slowest, "study_height": STUDY_CELL_MM[1],
            "models": models,
            "inertial": (qs.min(), qs.max()) if qs is not None and len(qs) else None}


def calibration_section(inp: ReadmeInputs) -> dict:
    calib, s = inp.calibration, inp.settings
    rows, blocks = [], []
    for model in s.calibration_models:
        r = calib.models.get(model)
        if r is not None:
            rows.append({"label": MODEL_LABELS[model], "r": r,
                         "truth": f"{STUDY_HERTZ_BEST_E / 1e9:g} GPa" if model == "hertz"
                         else "(Hertz curve)"})
        figs = [(k, inp.figures[k]) for k in (f"calibration_{model}", f"calibration_{model}_ba")
                if k in inp.figures]
        blocks.append({"figures": figs, "description": r.description if r else None})
    return {"done": calib.status == "done",
            "lab_name": Path(calib.lab).name if calib.lab else None,
            "lab": calib.lab or "not made", "reason": calib.reason or calib.status,
            "best_GPa": STUDY_HERTZ_BEST_E / 1e9, "truth_seed": s.calibration_truth_seed,
            "noise": s.calibration_noise, "rows": rows, "blocks": blocks}


def _k_ratio(n1, n2) -> float:
    """K-C permeability at porosity n1 over that at n2 (same specific surface)."""
    if not (np.isfinite(n1) and np.isfinite(n2)):
        return float("nan")
    return float(kozeny_carman(void_ratio(n1), 1.0) / kozeny_carman(void_ratio(n2), 1.0))


def why_section(inp: ReadmeInputs, main: pd.DataFrame) -> dict:
    """The numbers behind "why ours differ": the study's cell against ours, its packing
    pressure against our pour's own weight, specimen against window porosity."""
    def g(key, col):
        return main.loc[key, col] if key in main.index else float("nan")

    case = inp.cases[("hertz", "0p7mm")]
    n_s = g("main/hertz/0p7mm", "initial_porosity")
    n_w = g("main/hertz/0p7mm", "initial_porosity_window")
    H = g("main/hertz/0p7mm", "initial_height_mm")
    d_mm = {p: float(STUDY_PSD[p].d.max()) / MM for p in UNIFORM}
    ratios = [STUDY_CELL_MM[0] / d for d in d_mm.values()]
    n_weight = n_s if np.isfinite(n_s) else STUDY_LAB_POROSITY
    keys = [f"main/hertz/{p}" for p in UNIFORM]
    speeds = [g(k, "plate_speed_mm_s") for k in keys]
    return {"cell": STUDY_CELL_MM, "ratios": ", ".join(f"{x:.0f}" for x in ratios),
            "i_ratio": max(d_mm.values()) / min(d_mm.values()),
            "speeds": ", ".join(number(x, ".3g") for x in speeds),
            "sizes": ", ".join(f"{d:g}" for d in d_mm.values()),
            "ratio_range": (min(ratios), max(ratios)),
            "ratio_u": g("main/hertz/0p7mm", "cell_ratio"),
            "h_ratio": H / (float(case.psd.d.max()) / MM),
            "ratio_g": g("main/hertz/gap_graded", "cell_ratio"),
            "pressure_hertz_MPa": STUDY_PACKING_PRESSURE_PA["hertz"] / 1e6,
            "pressure_linear_kPa": STUDY_PACKING_PRESSURE_PA["linear"] / 1e3,
            "seating_kPa": case["test.seating_stress"] / 1e3,
            "weight_Pa": case["particle.density"] * (1 - n_weight) * GRAVITY * H * MM,
            "lab_porosity": STUDY_LAB_POROSITY, "study_porosity": STUDY_TABLE3["0p7mm"][0],
            "n_s": n_s, "n_w": n_w, "gap_w": g("main/hertz/gap_graded", "initial_porosity_window"),
            "k_ratio": _k_ratio(n_s, n_w)}


def energy_section(inp: ReadmeInputs) -> dict:
    """How many runs pass the energy gate, the worst kinetic energy of those that do, and
    the keys of those that fail (the bound is the gate's own)."""
    r = inp.runs
    ok = r["energy_valid"].eq(True)
    good = r[ok]
    return {"bound": QUASI_STATIC_FRACTION, "check_from_MPa": CHECK_FROM_STRESS / 1e6,
            "passed": int(ok.sum()), "runs": len(r),
            "sustained_max": float(good["kinetic_to_work_sustained_max"].max()) if len(good) else None,
            "raw_max": float(good["kinetic_to_work_max"].max()) if len(good) else None,
            "raw_max_key": (str(good.loc[good["kinetic_to_work_max"].idxmax(), "key"])
                            if len(good) else None),
            "failed": r.loc[~ok, "key"].tolist(),
            "failed_studies": sorted(set(r.loc[~ok, "study"])),
            "failed_outside": r.loc[~ok & (r["study"] != "rate"), "key"].tolist(),
            "k0": (float(good["K0_virgin"].min()), float(good["K0_virgin"].max()))
                  if good["K0_virgin"].notna().any() else None}


def previous_section(comparison: Comparison | None) -> dict | None:
    """The earlier reproduction against this one, and each earlier run's energy gate."""
    if comparison is None:
        return None
    e = comparison.energy
    failed = ~e["valid"].astype(bool)
    return {"folder": comparison.folder.name, "runs": comparison.runs.to_dict("records"),
            "table3": comparison.table3.to_dict("records"), "energy": e.to_dict("records"),
            "failed": int(failed.sum()), "checked": len(e),
            "fixed": int((failed & e["new_valid"].eq(True)).sum())}
