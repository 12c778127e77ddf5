"""Reproduce the reference study (DEM PSD effects on proppant packs) in results/paper/.

``liggghts-oedo reproduce paper [--quick]`` reads the study's cases from
decks/paper_*/case.toml, runs every study the paper shows (plan.py), and writes the
result folder: runs.csv, Table 3 ours beside theirs, the findings, figures like Figs.
8-17, pyvista pictures like Figs. 7 and 11, and a README rendered from README.md.j2.
With ``previous`` (an earlier result folder) the README also says what changed.
"""
from __future__ import annotations

import time
from pathlib import Path

import pandas as pd

from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.engine.results import ResultFolder, write_json
from liggghts_oedo.engine.runner import Profile, RunStore
from liggghts_oedo.engine.simulation import ACCEPT_INVALID
from liggghts_oedo.studies.psd_proppant.execute import (
    compute_time,
    full_cell_estimates,
    rate_study,
    run_all,
    run_calibration,
)
from liggghts_oedo.studies.psd_proppant.figures import calibration_figures, make_figures
from liggghts_oedo.studies.psd_proppant.paper import PACK_LABELS, PACKS
from liggghts_oedo.studies.psd_proppant.plan import (
    FULL,
    Settings,
    add_calibration_estimate,
    load_paper_cases,
    plan,
    planned_cost,
)
from liggghts_oedo.studies.psd_proppant.previous import compare, read_previous
from liggghts_oedo.studies.psd_proppant.readme import ReadmeInputs, readme
from liggghts_oedo.studies.psd_proppant.renders import render_packs
from liggghts_oedo.studies.psd_proppant.tables import (
    CURVE_COLUMNS,
    by_energy_gate,
    curve_file,
    findings,
    pack_state,
    run_row,
    table3,
    table3_markdown,
)


def reproduce_paper(settings: Settings = FULL, decks_dir="decks", out_dir=None, store=None,
                    profile=None, jobs: int = 1, lab_dir=None, log=print,
                    budget_hours: float | None = None, progress: bool | None = None,
                    force: bool = False, previous=None) -> Path:
    """Run (or reuse) every run of the reproduction and write the result folder.

    progress: a bar per LIGGGHTS run (None: when stderr is a terminal; never with jobs > 1).
    previous: an earlier result folder to compare with (read before anything runs).
    """
    t_start = time.time()
    store = store or RunStore()
    profile = profile or Profile()
    out_dir = Path(out_dir or ("results/paper" if settings.name == "full" else
                               f"results/paper-{settings.name}"))
    earlier = read_previous(previous) if previous is not None else None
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
    rates = rate_study(settings, cases, runs, store, profile)
    calib = run_calibration(settings, cases, store, profile, lab_dir, log)
    with folder as d:
        inputs = write_tables(d, settings, cases, records, runs, rates)
        inputs.calibration = calib
        inputs.figures = make_figures(records, runs, rates, settings, d)
        inputs.figures.update(calibration_figures(calib, d))
        inputs.renders = renders(records, d, log) if settings.renders else []
        inputs.full_cells = full_cell_estimates(decks_dir, profile)
        inputs.facts = summary_facts(settings, jobs, profile, t_start, cost, records, calib, rates,
                                     inputs.full_cells)
        write_json(d / "summary.json", inputs.facts)
        if earlier is not None:
            inputs.comparison = compare(earlier, runs, inputs.table3, densities(specs),
                                        energy_verdicts(records))
        (d / "README.md").write_text(readme(inputs))
    log(f"results in {out_dir}/ ({(time.time() - t_start)/60:.1f} min)", flush=True)
    return out_dir


def write_tables(d: Path, settings, cases, records, runs, rates) -> ReadmeInputs:
    """curves/ and runs.csv (the runs that pass the energy gate), invalid_curves/ and
    invalid_runs.csv (those that fail it: the rate study's too fast plates, by design),
    table3.csv/.md, findings.json, rate_<model>.csv; the README's inputs so far
    (figures, renders, facts follow). Under ``accepting_invalid_runs`` (--quick) every run
    is in runs.csv, its energy_valid column saying which fail."""
    for folder, (table, rows) in by_energy_gate(runs, ACCEPT_INVALID.get()).items():
        if rows.empty:
            continue
        (d / folder).mkdir()
        for key in rows["key"]:
            c = records[key].result.curve
            c[[k for k in CURVE_COLUMNS if k in c]].to_csv(d / folder / curve_file(key),
                                                           index=False, float_format="%.7g")
        rows.to_csv(d / table, index=False, float_format="%.6g")
    states = {p: pack_state(records[f"main/hertz/{p}"].result, PACK_LABELS[p]) for p in PACKS}
    t3 = table3(states, cases[("hertz", "0p7mm")]["analysis.kozeny_carman_constant"])
    t3.to_csv(d / "table3.csv", index=False, float_format="%.6g")
    (d / "table3.md").write_text(table3_markdown(t3))
    found = findings(runs)
    write_json(d / "findings.json", found)
    for model, r in rates.items():
        r.table.to_csv(d / f"rate_{model}.csv", index=False, float_format="%.6g")
    return ReadmeInputs(settings, cases, runs, t3, found, rates, calibration={}, figures={},
                        renders=[], full_cells={}, facts={}, states=states)


def renders(records: dict, d: Path, log) -> list[str]:
    """The pictures; a failure costs the pictures, never the numbers (it is written down)."""
    try:
        return render_packs(records, d, log)
    except Exception as exc:
        log(f"renders failed: {type(exc).__name__}: {exc}", flush=True)
        (d / "RENDER_FAILED.txt").write_text(f"{type(exc).__name__}: {exc}\n")
        return []


def summary_facts(settings, jobs, profile, t_start, cost, records, calib, rates,
                  full_cells) -> dict:
    """summary.json: settings, compute time, planned cost, calibration, rate studies."""
    return {"settings": settings.name, "jobs": jobs, "np": profile.np,
            "wall_time_s": time.time() - t_start,
            "compute": compute_time(records, calib.run_dirs()),
            "planned_core_hours": cost.core_hours, "calibration": calib.facts(),
            "rates": {m: r.facts() for m, r in rates.items()}, "full_cells": full_cells}


def densities(specs) -> dict:
    """run key -> particle density of its case (the earlier runs' mass needs it)."""
    return {s.key: s.case["particle.density"] for s in specs}


def energy_verdicts(records: dict) -> dict:
    """run key -> whether this reproduction's run passes the energy gate."""
    return {k: (rec.result.summary.get("energy") or {}).get("valid") for k, rec in records.items()}
