"""The reproduction of the reference study: plan, Table 3, findings, figures, renders.

The fast tests work on the case files in decks/ and on synthetic inputs; the
engine tests use the session's small packing; the whole ``--quick`` pipeline
is a slow test (several minutes on a shared 2-core machine)."""


from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from helpers import ROOT

from liggghts_oedo.analysis.permeability import kozeny_carman, void_ratio
from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli.main import main
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.decks.render import (
    hertz_network,
    linear_network,
    render_force_network,
    render_packing,
)
from liggghts_oedo.engine import simulation
from liggghts_oedo.engine.estimate import cost_estimate
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.studies.psd_proppant import (
    figures,
    paper,
    plan,
    previous,
    readme,
    tables,
)

DECKS = ROOT / "decks"


PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def paper_cases():
    return plan.load_paper_cases(DECKS)


def synthetic_states():
    S0 = {"0p5mm": 12000.0, "0p7mm": 6000 / 0.7e-3, "2mm": 3000.0, "gap_graded": 7500.0}
    n = {"0p5mm": (0.43, 0.40), "0p7mm": (0.435, 0.405), "2mm": (0.44, 0.41),
         "gap_graded": (0.33, 0.28)}
    return {p: tables.PackState(paper.PACK_LABELS[p], S0[p], n[p],
                            (n[p][0] - 0.04, n[p][1] - 0.04) if p != "2mm" else None, 32.0,
                            (31.0, n[p][1] - 0.039) if p != "2mm" else None)
            for p in paper.PACKS}


def synthetic_runs(hertz_M, linear_M, seed_M, porosity=None, reduction=None):
    """runs.csv-like rows: main runs of both models and four seeds per model."""
    porosity = porosity or {"0p5mm": 0.43, "0p7mm": 0.43, "2mm": 0.44, "gap_graded": 0.33}
    reduction = reduction or {"0p5mm": 30.0, "0p7mm": 31.0, "2mm": 29.0, "gap_graded": 40.0}
    rows = []
    for model, Ms in (("hertz", hertz_M), ("linear", linear_M)):
        for p in paper.PACKS:
            rows.append({"key": f"main/{model}/{p}", "study": "main", "model": model,
                         "constrained_modulus_MPa": Ms[p], "initial_porosity": porosity[p],
                         "initial_porosity_window": porosity[p] - 0.04,
                         "permeability_reduction_pct": reduction[p]})
        for i, m in enumerate(seed_M[model]):
            rows.append({"key": f"seeds/{model}/{i}", "study": "seeds", "model": model,
                         "constrained_modulus_MPa": m, "initial_porosity": 0.43,
                         "initial_porosity_window": 0.39, "permeability_reduction_pct": 30.0})
    return pd.DataFrame(rows)


def energy_curve(kinetic_share: float) -> pd.DataFrame:
    """A loading curve of a 10 mm x 10 mm specimen whose kinetic energy stays at
    ``kinetic_share`` of the plate's work moved through it."""
    c = study_curve(3000)
    c["plate_z_m"] = 0.01 * (1 - c["axial_strain"])
    area = math.pi * 0.005 ** 2
    dz = np.diff(c["plate_z_m"].to_numpy())
    s = c["axial_stress_MPa"].to_numpy() * 1e6
    work = np.concatenate([[0.0], np.cumsum(np.abs(0.5 * (s[1:] + s[:-1]) * area * dz))])
    c["kinetic_energy_J"] = kinetic_share * work
    return c


def synthetic_previous(folder, shares: dict, modulus: float = 300.0):
    """An earlier result folder: runs.csv, table3.csv and one curve per run."""
    (folder / "curves").mkdir(parents=True)
    rows = []
    for key, share in shares.items():
        energy_curve(share).to_csv(folder / "curves" / tables.curve_file(key), index=False)
        rows.append({"key": key, "study": key.split("/")[0], "cell_diameter_mm": 10.0,
                     "initial_height_mm": 10.0, "initial_porosity": 0.42,
                     "plate_speed_mm_s": 200.0, "constrained_modulus_MPa": modulus})
    pd.DataFrame(rows).to_csv(folder / "runs.csv", index=False)
    pd.DataFrame({"pack": ["0.7 mm"], "source": ["ours: specimen (plate height)"],
                  "reduction_pct": [30.0]}).to_csv(folder / "table3.csv", index=False)
    return folder


def study_curve(stiffness: float, n0: float = 0.43, noise: float = 0.0) -> pd.DataFrame:
    eps = np.linspace(0, 0.05, 120)
    sigma = stiffness * eps ** 1.5 + 0.05 + noise * np.sin(300 * eps)
    n = 1 - (1 - n0) / (1 - eps)
    return pd.DataFrame({"axial_strain": eps, "axial_stress_MPa": sigma, "porosity": n,
                         "porosity_window": n - 0.04, "branch": "load", "stage": 1,
                         "permeability_m2": kozeny_carman(void_ratio(n), 8571.0),
                         "permeability_window_m2": kozeny_carman(void_ratio(n - 0.04), 8571.0)})


def is_png(path) -> bool:
    return path.exists() and path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 5000


def test_paper_cases_follow_the_study_tables(paper_cases):
    for pack in paper.PACKS:
        h, lin = paper_cases[("hertz", pack)], paper_cases[("linear", pack)]
        assert h["contact.model"] == "hertz" and lin["contact.model"] == "linear"
        assert h["particle.youngs_modulus"] == 25e9 and h["particle.poisson_ratio"] == 0.2
        assert h["particle.friction"] == 0.5 and lin["particle.friction"] == 0.5
        assert h["packing.friction"] == 0.2 and lin["packing.friction"] == 0.4     # mu_CA
        assert lin["contact.effective_modulus"] == 1.9e9 and lin["contact.stiffness_ratio"] == 2
        # the study's 200 mm/s over its 25 mm specimen for the 0.7 mm pack; the other
        # uniform packs at its inertial number, I ~ (v/H) d: one plate speed in similar cells
        d = max(h.psd.d)
        rate = 0.2 / 0.025 * (0.7e-3 / d if len(h.psd.d) == 1 else 1.0)
        for c in (h, lin):
            assert c["test.strain_rate"] == pytest.approx(rate)
            if len(c.psd.d) == 1:
                assert c["specimen.fill_height"] == pytest.approx(10 * d)
        assert h.stages[-1].target == 32e6
    gap = paper_cases[("hertz", "gap_graded")]
    assert list(gap.psd.d * 1e3) == [0.5, 2.0] and list(gap.psd.w) == [0.5, 0.5]
    assert gap.psd.number_fractions()[0] / gap.psd.number_fractions()[1] == pytest.approx(64)
    assert paper_cases[("hertz", "0p7mm_E32")]["particle.youngs_modulus"] == 32e9


def test_full_lab_cell_cases_are_the_75_by_25_mm_specimen():
    for pack in paper.PACKS:
        case = Case.load(DECKS / f"paper_full_hertz_{pack}" / "case.toml")
        assert case["specimen.cell_diameter"] == pytest.approx(0.075)
        assert case["specimen.fill_height"] == pytest.approx(0.025)
    est = cost_estimate(Case.load(DECKS / "paper_full_hertz_0p7mm" / "case.toml"))
    assert 3e5 < est.particles < 4.5e5          # "about 370,000 particles at 0.7 mm"
    assert cost_estimate(Case.load(DECKS / "paper_full_hertz_0p5mm" / "case.toml")).particles > 1e6


def test_plan_shares_runs_and_packings_where_the_physics_allows(paper_cases, tmp_path):
    specs = plan.plan(plan.FULL, paper_cases)
    keys = [s.key for s in specs]
    assert len(keys) == len(set(keys))
    by = {s.key: s.case for s in specs}
    store = RunStore(tmp_path)

    def pdir(c):
        return store.path("pack", simulation.pack_definition(c))

    def tdir(c):
        return store.path("test", simulation.test_definition(c, pdir(c)))
    # the size study's D/d = 16 cell and the first seed are the main run itself
    assert tdir(by["size/hertz/0p7mm/D16"]) == tdir(by["main/hertz/0p7mm"])
    assert tdir(by["seeds/hertz/10007"]) == tdir(by["main/hertz/0p7mm"])
    assert tdir(by["size/hertz/gap_graded/D10"]) == tdir(by["main/hertz/gap_graded"])
    # E = 25 and 32 GPa: one packing, two tests
    assert pdir(by["main/hertz/0p7mm_E32"]) == pdir(by["main/hertz/0p7mm"])
    assert tdir(by["main/hertz/0p7mm_E32"]) != tdir(by["main/hertz/0p7mm"])
    # every plate speed of a rate study on one packing
    for model in plan.FULL.rate_models:
        rate = [c for k, c in by.items() if k.startswith(f"rate/{model}/")]
        assert len({pdir(c) for c in rate}) == 1 and len({tdir(c) for c in rate}) == len(rate)
    # Hertz and linear pack with different mu_CA: different packings
    assert pdir(by["main/linear/0p7mm"]) != pdir(by["main/hertz/0p7mm"])
    # the size study keeps the height and varies the ring
    sizes = [by[f"size/hertz/0p7mm/D{r}"] for r in plan.FULL.size_ratios]
    assert [round(plan.cell_ratio(c)) for c in sizes] == list(plan.FULL.size_ratios)
    assert len({c["specimen.fill_height"] for c in sizes}) == 1


def test_planned_cost_counts_a_shared_packing_once(paper_cases, tmp_path):
    specs = plan.plan(plan.FULL, paper_cases)
    cost = plan.planned_cost(specs, RunStore(tmp_path))
    rows = cost.rows.set_index("key")
    assert rows.loc["main/hertz/0p7mm_E32", "pack_s"] == 0      # the 25 GPa packing serves it
    assert rows.loc["main/hertz/0p7mm_E32", "test_s"] > 0
    assert rows.loc["seeds/hertz/10007", "pack_s"] == rows.loc["seeds/hertz/10007", "test_s"] == 0
    # 31 study compressions on 20 packings, and the lab-format curve's truth run on its own
    assert cost.packings == 21 and cost.compressions == 32
    assert cost.core_hours == pytest.approx((rows["pack_s"] + rows["test_s"]).sum() / 3600)
    assert "32 compressions on 21 packings" in cost.describe()
    # the modulus searches: at most 4 more compressions per model, on the main packings
    full = plan.add_calibration_estimate(cost, plan.FULL, paper_cases, RunStore(tmp_path))
    assert full.compressions == 40 and full.packings == 21
    extra = full.rows[full.rows["key"].str.startswith("calibration/hertz")].iloc[0]
    assert extra["pack_s"] == 0 and extra["test_s"] == pytest.approx(
        4 * rows.loc["main/hertz/0p7mm", "test_s"], rel=0.01)


def test_quick_settings_shrink_cells_and_protocols(paper_cases):
    for pack, ratio in (("0p7mm", 6), ("gap_graded", 4)):
        c = plan.apply_settings(paper_cases[("hertz", pack)], pack, plan.QUICK)
        assert plan.cell_ratio(c) == pytest.approx(ratio)
        assert [s.label() for s in c.stages] == ["load to 5 MPa"]
    full = plan.apply_settings(paper_cases[("hertz", "0p7mm")], "0p7mm", plan.FULL)
    assert full.definition() == paper_cases[("hertz", "0p7mm")].definition()


def test_window_porosity_is_carried_to_the_peak_affinely():
    # 2 % more axial strain from the last snapshot: the solid fraction grows by 1/0.98
    assert tables.window_at_peak(0.40, 1.0, 0.98) == pytest.approx(1 - 0.6 / 0.98)
    assert tables.window_at_peak(0.40, 1.0, 1.0) == 0.40


def test_table3_sets_ours_beside_the_study_and_its_recomputed_K():
    states = synthetic_states()
    t = tables.table3(states)
    assert len(t) == 4 * 4 - 1          # study, K-C of the study, specimen, window (not for 2 mm)
    study = t[t["source"].str.startswith("study")].set_index("pack")
    assert study.loc["0.7 mm", "initial_K_mm2"] == 5.22e-4
    assert study.loc[paper.PACK_LABELS["gap_graded"], "reduction_pct"] == 48.2
    kc = t[t["source"].str.startswith("K-C")].set_index("pack")
    # our code on the study's porosities: K-C at the printed porosity, which meets the
    # printed final K within the porosity's rounding (tests/test_permeability.py does all)
    for pack, label in paper.PACK_LABELS.items():
        n1, printed = paper.STUDY_TABLE3[pack][2], float(paper.STUDY_TABLE3[pack][5])
        S0 = {"0p5mm": 12000.0, "0p7mm": 6 / 0.7e-3, "2mm": 3000.0, "gap_graded": 7500.0}[pack]
        K = kc.loc[label, "final_K_mm2"]
        assert K == pytest.approx(kozeny_carman(void_ratio(float(n1)), S0) * 1e6, rel=1e-12)
        h = 0.5 * 10.0 ** -len(n1.split(".")[1])      # half a unit of the last decimal
        lo, hi = (kozeny_carman(void_ratio(float(n1) + x), S0) * 1e6 for x in (-h, h))
        assert lo < printed * 1.002 and hi > printed * 0.998, (pack, lo, printed, hi)
    # ... and the 0.5 mm initial entry is the known exception (2.66e-4 at porosity 0.407)
    assert kc.loc["0.5 mm", "initial_K_mm2"] == pytest.approx(2.66e-4, abs=0.005e-4)
    ours = t[t["source"].str.contains("specimen")].set_index("pack")
    st = states["gap_graded"]
    K0 = kozeny_carman(void_ratio(0.33), st.specific_surface) * 1e6
    K1 = kozeny_carman(void_ratio(0.28), st.specific_surface) * 1e6
    row = ours.loc[paper.PACK_LABELS["gap_graded"]]
    assert row["initial_K_mm2"] == pytest.approx(K0) and row["final_K_mm2"] == pytest.approx(K1)
    assert row["reduction_pct"] == pytest.approx(100 * (1 - K1 / K0))
    assert row["initial_void_ratio"] == pytest.approx(0.33 / 0.67)
    win = t[t["source"].str.contains("window")]
    assert set(win["pack"]) == {paper.PACK_LABELS[p] for p in ("0p5mm", "0p7mm", "gap_graded")}
    md = tables.table3_markdown(t)
    assert md.count("\n") == len(t) + 2 and "| 0.7 mm | study (Table 3, as printed) | 0.407 |" in md


def test_findings_agree_with_the_study_when_the_numbers_do():
    runs = synthetic_runs(
        hertz_M={"0p5mm": 500, "0p7mm": 495, "2mm": 400, "gap_graded": 700},
        linear_M={"0p5mm": 300, "0p7mm": 302, "2mm": 299, "gap_graded": 305},
        seed_M={"hertz": [480, 490, 500, 510], "linear": [295, 300, 305, 310]})
    f = {x["claim"]: x for x in tables.findings(runs)}
    for claim in ("hertz_uniform", "hertz_gap", "linear_uniform", "linear_gap"):
        assert f[paper.STUDY_CLAIMS[claim]]["holds"] is True, f[paper.STUDY_CLAIMS[claim]]
    assert all(x["holds"] is True for x in f.values())
    assert "seed range 30 MPa over 4 packings" in f[paper.STUDY_CLAIMS["hertz_gap"]]["evidence"]


def test_findings_refuse_the_study_when_the_numbers_do():
    runs = synthetic_runs(
        hertz_M={"0p5mm": 500, "0p7mm": 495, "2mm": 505, "gap_graded": 480},   # no size effect
        linear_M={"0p5mm": 300, "0p7mm": 300, "2mm": 200, "gap_graded": 400},  # a PSD effect
        seed_M={"hertz": [480, 490, 500, 510], "linear": [295, 300, 305, 310]},
        porosity={"0p5mm": 0.43, "0p7mm": 0.43, "2mm": 0.44, "gap_graded": 0.45},
        reduction={"0p5mm": 30.0, "0p7mm": 31.0, "2mm": 29.0, "gap_graded": 20.0})
    f = tables.findings(runs)
    assert [x["holds"] for x in f] == [False] * len(f)
    # without seed packings the stiffness claims are not decided
    unknown = tables.findings(runs[runs["study"] == "main"])
    assert [x["holds"] for x in unknown][:4] == [None] * 4


def test_size_conclusion_finds_where_the_cell_stops_mattering():
    rows = pd.DataFrame({"cell_ratio": [8, 12, 16, 20],
                         "initial_porosity_window": [0.41, 0.395, 0.392, 0.391],
                         "constrained_modulus_MPa": [380, 430, 445, 450]})
    band = {"initial_porosity_window": {"range": 0.004}, "constrained_modulus_MPa": {"range": 12}}
    assert tables.size_conclusion(rows, band)["plateau_from"] == 16
    band["constrained_modulus_MPa"]["range"] = 2
    assert tables.size_conclusion(rows, band)["plateau_from"] is None


def test_differences_pair_the_rows_both_have_and_subtract():
    earlier = pd.DataFrame({"key": ["a", "b", "gone"], "M": [100.0, 200.0, 5.0],
                            "n0": [0.40, 0.42, 0.5], "only_earlier": [1, 2, 3]})
    new = pd.DataFrame({"key": ["b", "a", "new"], "M": [210.0, 90.0, 7.0], "n0": [0.41, 0.40, 0.3]})
    d = previous.differences(earlier, new, ["key"], ("M", "n0", "only_earlier"))
    assert list(d.columns) == ["item", "quantity", "earlier", "new", "difference"]
    assert list(zip(d["item"], d["quantity"])) == [("b", "M"), ("b", "n0"), ("a", "M"), ("a", "n0")]
    row = d.set_index(["item", "quantity"]).loc[("b", "M")]
    assert (row["earlier"], row["new"], row["difference"]) == (200.0, 210.0, 10.0)
    assert d.set_index(["item", "quantity"]).loc[("a", "n0"), "difference"] == pytest.approx(0.0)
    # Table 3 rows are matched on pack and source together
    t_old = pd.DataFrame({"pack": ["0.7 mm", "0.7 mm"], "source": ["ours: specimen", "ours: window"],
                          "reduction_pct": [30.0, 35.0]})
    t_new = t_old.assign(reduction_pct=[31.5, 35.0])
    d3 = previous.differences(t_old, t_new, ["pack", "source"], ("reduction_pct",))
    assert d3["item"].tolist() == ["0.7 mm / ours: specimen", "0.7 mm / ours: window"]
    assert d3["difference"].tolist() == pytest.approx([1.5, 0.0])


def test_earlier_runs_are_judged_by_the_energy_gate(tmp_path):
    folder = synthetic_previous(tmp_path / "old", {"main/hertz/0p7mm": 0.2,
                                                   "main/hertz/2mm": 1e-4})
    prev = previous.read_previous(folder)
    e = previous.earlier_energy(prev, {}, 2023.0).set_index("key")
    assert not e.loc["main/hertz/0p7mm", "valid"] and e.loc["main/hertz/2mm", "valid"]
    assert e.loc["main/hertz/0p7mm", "kinetic_to_work"] == pytest.approx(0.2, rel=0.05)
    assert e.loc["main/hertz/0p7mm", "bound"] < 0.2
    runs = pd.DataFrame({"key": ["main/hertz/0p7mm"], "constrained_modulus_MPa": [350.0]})
    t3 = pd.DataFrame({"pack": ["0.7 mm"], "source": ["ours: specimen (plate height)"],
                       "reduction_pct": [33.0]})
    c = previous.compare(prev, runs, t3, {"main/hertz/0p7mm": 2023.0}, {"main/hertz/0p7mm": True})
    assert c.runs.set_index("quantity").loc["constrained_modulus_MPa", "difference"] == 50.0
    assert c.table3["difference"].tolist() == [3.0]
    assert c.energy.set_index("key")["new_valid"].to_dict() == {"main/hertz/0p7mm": True,
                                                                "main/hertz/2mm": None}


def test_an_earlier_folder_without_its_tables_is_refused(tmp_path):
    (tmp_path / "runs.csv").write_text("key\n")
    with pytest.raises(OedoError, match="table3.csv, curves"):
        previous.read_previous(tmp_path)


def test_figure_functions_write_the_figures(tmp_path):
    curves = {f"{d} mm": study_curve(3000 * (1 + i / 10)) for i, d in enumerate((0.5, 0.7, 2))}
    assert is_png(figures.figure_stress_strain(curves, tmp_path / "fig16.png", "uniform"))
    assert is_png(figures.figure_permeability(curves, tmp_path / "k.png", "K"))
    rows = pd.DataFrame({"cell_ratio": [8, 12, 16], "initial_porosity": [0.46, 0.44, 0.435],
                         "initial_porosity_window": [0.40, 0.395, 0.392],
                         "constrained_modulus_MPa": [400, 440, 450]})
    band = {"initial_porosity": tables.scatter([0.43, 0.435, 0.44]),
            "constrained_modulus_MPa": tables.scatter([440, 450, 455])}
    assert is_png(figures.figure_size_study(rows, curves, tmp_path / "size.png", band))
    speeds = {f"{v:g} mm/s": study_curve(3000, noise=0.02 * i) for i, v in enumerate((1, 200, 1000))}
    table = pd.DataFrame({"plate_speed_mm_s": [1.0, 200.0, 1000.0],
                          "inertial_number_10pct": [1e-6, 2e-4, 1e-3]})
    assert is_png(figures.figure_rate(speeds, table, tmp_path / "rate.png", "rate"))
    lab = SimpleNamespace(curve=study_curve(3200))
    trials = [(25e9, 0.08, study_curve(3000)), (31e9, 0.01, study_curve(3200))]
    assert is_png(figures.figure_calibration(lab, trials, tmp_path / "cal.png", "cal",
                                        "particle.youngs_modulus"))


def test_scatter_of_seed_values():
    s = tables.scatter([440.0, 450.0, 455.0, None])
    assert s["n"] == 3 and s["range"] == 15.0 and s["mean"] == pytest.approx(448.333, rel=1e-5)
    assert s["std"] == pytest.approx(np.std([440, 450, 455], ddof=1))
    assert tables.scatter([])["mean"] is None


def test_hertz_forces_of_two_spheres_and_a_sphere_on_the_plate():
    E, nu, r, delta = 1e8, 0.2, 0.35e-3, 2e-6
    xyz = np.array([[0, 0, 1e-3], [2 * r - delta, 0, 1e-3], [0, 5e-3, r - delta]])
    net = hertz_network(xyz, np.full(3, r), E, nu)
    Estar = E / (2 * (1 - nu ** 2))
    assert net.pairs.tolist() == [[0, 1]]
    assert net.force[0] == pytest.approx(4 / 3 * Estar * math.sqrt(r / 2) * delta ** 1.5, rel=1e-9)
    # particle on the flat plate: R* = r, the wall with the same modulus
    assert net.bottom_force[2] == pytest.approx(4 / 3 * Estar * math.sqrt(r) * delta ** 1.5, rel=1e-9)
    assert net.bottom_force[:2].tolist() == [0.0, 0.0]
    assert net.coordination_number() == pytest.approx(2 / 3)


def test_linear_forces_use_the_type_pair_stiffness():
    kn = np.array([[10.0, 20.0, 30.0], [20.0, 40.0, 50.0], [30.0, 50.0, 1.0]])
    xyz = np.array([[0, 0, 1.0], [1.9, 0, 1.0], [0, 5, 0.9]])
    net = linear_network(xyz, np.array([1.0, 1.0, 1.0]), np.array([1, 2, 2]), kn)
    assert net.force.tolist() == pytest.approx([20.0 * 0.1])
    assert net.bottom_force.tolist() == pytest.approx([0.0, 0.0, 50.0 * 0.1])


def test_renders_are_made_off_screen(tmp_path):
    rng = np.random.default_rng(3)
    # a loose cubic lattice with small random overlaps: 64 spheres, two sizes
    g = np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3)
    r = np.where(np.arange(64) % 5 == 0, 0.5e-3, 0.35e-3)
    xyz = g * 0.69e-3 + rng.normal(0, 2e-6, (64, 3)) + [0, 0, 0.35e-3]
    assert is_png(render_packing(xyz, r, tmp_path / "pack.png", "lattice"))
    net = hertz_network(xyz, r, 1e8, 0.2)
    assert len(net.pairs) > 50
    assert is_png(render_force_network(net, tmp_path / "net.png", "lattice"))


def test_reproduce_estimate_prints_the_plan_without_running(tmp_path, capsys):
    main(["reproduce", "paper", "--estimate", "--decks", str(DECKS), "--runs", str(tmp_path)])
    out = capsys.readouterr().out
    assert "40 compressions on 21 packings" in out and "main/hertz/gap_graded" in out
    assert not any(tmp_path.glob("pack-*"))


def test_runs_that_fail_the_energy_gate_are_kept_apart_and_counted():
    """runs.csv and curves/ hold only runs that pass the gate (a missing balance fails);
    the README's energy section counts them, names the others and their study, and its
    K0 range is the passing runs' own."""
    runs = pd.DataFrame({
        "key": ["main/hertz/0p7mm", "rate/hertz/1000mm_s", "rate/hertz/1mm_s", "size/x"],
        "study": ["main", "rate", "rate", "size"],
        "energy_valid": [True, False, True, None],
        "kinetic_to_work_sustained_max": [0.001, 0.3, 0.0002, None],
        "kinetic_to_work_max": [0.004, 0.5, 0.006, None],
        "K0_virgin": [0.42, 0.7, 0.45, None]})
    split = tables.by_energy_gate(runs)
    assert list(split["curves"][1]["key"]) == ["main/hertz/0p7mm", "rate/hertz/1mm_s"]
    assert split["curves"][0] == "runs.csv" and split["invalid_curves"][0] == "invalid_runs.csv"
    assert list(split["invalid_curves"][1]["key"]) == ["rate/hertz/1000mm_s", "size/x"]
    assert len(tables.by_energy_gate(runs, accept_invalid=True)["curves"][1]) == 4
    e = readme.energy_section(SimpleNamespace(runs=runs))
    assert (e["passed"], e["runs"]) == (2, 4)
    assert e["raw_max"] == 0.006 and e["raw_max_key"] == "rate/hertz/1mm_s"
    assert e["sustained_max"] == 0.001 and e["k0"] == (0.42, 0.45)
    assert e["failed_outside"] == ["size/x"] and e["failed_studies"] == ["rate", "size"]
    assert "lateral_stress_MPa" in tables.CURVE_COLUMNS and "K0" in tables.CURVE_COLUMNS
