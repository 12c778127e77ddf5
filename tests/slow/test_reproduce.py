"""The reproduction of the reference study: plan, Table 3, findings, figures, renders.

The fast tests work on the case files in decks/ and on synthetic inputs; the
engine tests use the session's small packing; the whole ``--quick`` pipeline
is a slow test (several minutes on a shared 2-core machine). (slow studies)"""


from __future__ import annotations

import math
import shutil

import pandas as pd
import pytest
from helpers import ROOT

from liggghts_oedo.analysis.energy import plate_work
from liggghts_oedo.engine import simulation
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.studies.psd_proppant import (
    plan,
    reproduce,
    tables,
)

DECKS = ROOT / "decks"


@pytest.mark.liggghts
@pytest.mark.slow
def test_quick_reproduction_writes_the_whole_folder(tmp_path):
    """``reproduce paper --quick`` end to end (several minutes on a busy 2-core machine);
    a second call finds every run in the store."""
    out = tmp_path / "paper-quick"
    store = RunStore(tmp_path / "runs")
    lines = []
    with simulation.accepting_invalid_runs():   # --quick proves the plumbing, not the physics
        reproduce.reproduce_paper(plan.QUICK, DECKS, out, store, jobs=1,
                                  log=lambda *a, **k: lines.append(a[0]))
    assert lines[0].startswith("plan: ")
    assert sum(line.startswith("[") for line in lines) == len(plan.plan(plan.QUICK, plan.load_paper_cases(DECKS)))
    for name in ("README.md", "COMMAND.txt", "table3.csv", "table3.md", "runs.csv", "findings.json",
                 "summary.json", "fig14_linear_uniform.png", "fig15_linear_0p7mm_vs_gap_graded.png",
                 "fig16_hertz_uniform.png", "fig17_hertz_0p7mm_vs_gap_graded.png",
                 "fig13_hertz_E25_vs_E32.png", "fig12_rate_hertz.png", "size_study.png",
                 "fig08_seeds_hertz.png", "permeability_hertz.png", "render_pack_gap_graded.png",
                 "render_forces_0p7mm_packed.png", "render_forces_gap_graded_loaded.png"):
        assert (out / name).exists(), name
    t3 = pd.read_csv(out / "table3.csv")
    ours = t3[t3["source"].str.contains("specimen")]
    assert len(ours) == 4 and (ours["final_porosity"] < ours["initial_porosity"]).all()
    readme = (out / "README.md").read_text()
    assert "--quick" in readme and "Table 3, ours beside theirs" in readme
    runs = pd.read_csv(out / "runs.csv")
    gap = runs[runs["key"] == "main/hertz/gap_graded"].iloc[0]
    assert gap["particles"] > 500 and gap["max_stress_MPa"] >= 5.0
    again = plan.planned_cost(plan.plan(plan.QUICK, plan.load_paper_cases(DECKS)), store)
    assert again.core_hours == 0 and again.rows["cached"].all()
    # against an "earlier" reproduction: the same folder with one modulus changed and one
    # run's kinetic energy raised to a fifth of the plate's work (a spun-up specimen)
    earlier = tmp_path / "earlier"
    shutil.copytree(out, earlier, ignore=shutil.ignore_patterns("*.png"))
    old_runs = runs.copy()
    old_runs.loc[old_runs["key"] == "main/hertz/0p7mm", "constrained_modulus_MPa"] -= 10.0
    old_runs.to_csv(earlier / "runs.csv", index=False)
    spun = earlier / "curves" / tables.curve_file("main/hertz/2mm")
    spun_up = pd.read_csv(spun)
    D = runs.set_index("key").loc["main/hertz/2mm", "cell_diameter_mm"] * 1e-3
    spun_up["kinetic_energy_J"] = 0.2 * plate_work(spun_up["axial_stress_MPa"] * 1e6,
                                                   spun_up["plate_z_m"], math.pi * D ** 2 / 4)[1]
    spun_up.to_csv(spun, index=False)
    second = tmp_path / "second"
    with simulation.accepting_invalid_runs():
        reproduce.reproduce_paper(plan.QUICK, DECKS, second, store, jobs=1, previous=earlier,
                                  log=lambda *a, **k: None)
    for name in ("table3.csv", "runs.csv", "findings.json"):
        assert (second / name).read_text() == (out / name).read_text(), name
    text = (second / "README.md").read_text()
    assert "## What changed against the earlier reproduction (`earlier`)" in text
    assert str(tmp_path) not in text
    M = runs.set_index("key").loc["main/hertz/0p7mm", "constrained_modulus_MPa"]
    assert (f"| main/hertz/0p7mm | constrained_modulus_MPa | {M - 10:.4g} | {M:.4g} | +10 |"
            in text)
    assert "- `main/hertz/2mm`: the earlier run's sustained kinetic energy was 0.2 of" in text
