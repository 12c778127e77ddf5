"""Lab folders in: validation with errors that name file, row and column; stages and
branches; case-from-lab (particle count, scaling the cell down).

Curves here are written inline (no LIGGGHTS): a Hertz-like virgin loading
sigma ~ eps^1.5, a stiffer unloading and a reloading.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import SMALL_CASE
from helpers.labs import META, protocol_curve, write_lab

import liggghts_oedo.cli.lab as cli_lab
from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli.main import main
from liggghts_oedo.core.errors import LabDataError
from liggghts_oedo.lab.format import case_from_lab, read_lab, stages_from_reversals

STAGES = [["load", 5], ["unload", 1], ["load", 10]]








def test_reads_a_lab_folder_with_its_branches(tmp_path):
    lab = read_lab(write_lab(tmp_path / "lab"))
    assert [s.label() for s in lab.stages] == ["load to 5 MPa", "unload to 1 MPa",
                                               "load to 10 MPa"]
    br = lab.branches()
    assert [b[2] for b in br] == ["load", "unload", "reload"]
    c = lab.curve
    # each branch ends at its turning point
    assert c["axial_stress_MPa"].iloc[br[0][1] - 1] == pytest.approx(5.0)
    assert c["axial_stress_MPa"].iloc[br[1][1] - 1] == pytest.approx(1.0)
    assert lab.initial_porosity == 0.45
    assert lab.seating_stress == pytest.approx(50e3)
    assert lab.specimen["diameter_m"] == pytest.approx(6e-3)
    assert lab.particles["sizes_m"] == pytest.approx([0.7e-3])
    assert lab.test["loading_rate_m_s"] == pytest.approx(1e-5)


def test_missing_column_is_named(tmp_path):
    folder = write_lab(tmp_path / "lab", columns=("strain", "axial_stress_MPa"))
    with pytest.raises(LabDataError, match=r"curve\.csv.*missing column 'axial_strain'.*'strain'"):
        read_lab(folder)
    lab = read_lab(folder, strain_column="strain")      # the CLI option names it
    assert len(lab.branches()) == 3


def test_nan_names_file_row_and_column(tmp_path):
    e, s = protocol_curve()
    s = s.astype(object)
    s[7] = ""
    folder = write_lab(tmp_path / "lab", stress=s)
    with pytest.raises(LabDataError,
                       match=r"curve\.csv, row 8 \(line 9\), column 'axial_stress_MPa': value is empty"):
        read_lab(folder)


def test_text_in_a_number_column(tmp_path):
    e, s = protocol_curve()
    e = e.astype(object)
    e[3] = "0.1o"
    with pytest.raises(LabDataError, match=r"row 4 \(line 5\), column 'axial_strain': value is "
                       r"'0.1o' is not a number"):
        read_lab(write_lab(tmp_path / "lab", strain=e))


def test_strain_in_percent_is_refused_then_declared(tmp_path):
    e, s = protocol_curve()
    folder = write_lab(tmp_path / "lab", strain=e * 100)
    with pytest.raises(LabDataError, match=r"column 'axial_strain'.*percent.*--strain-unit %"):
        read_lab(folder)
    lab = read_lab(folder, strain_unit="%")
    assert lab.curve["axial_strain"].max() == pytest.approx(e.max())


def test_small_percent_strain_caught_by_the_porosity(tmp_path):
    # a curve to 0.45 % written as 0.45: below 0.5 but it would empty the pores
    e, s = protocol_curve()
    e = e / e.max() * 0.45
    with pytest.raises(LabDataError, match=r"porosity of .* percent"):
        read_lab(write_lab(tmp_path / "lab", strain=e))


def test_stress_in_kpa_is_refused_then_declared(tmp_path):
    e, s = protocol_curve()
    folder = write_lab(tmp_path / "lab", stress=s * 1000)
    with pytest.raises(LabDataError, match=r"column 'axial_stress_MPa'.*looks like kPa"):
        read_lab(folder)
    meta = dict(META, columns={"axial_strain": "1", "axial_stress_MPa": "kPa"})
    lab = read_lab(write_lab(tmp_path / "lab2", stress=s * 1000, meta=meta))
    assert lab.curve["axial_stress_MPa"].max() == pytest.approx(10.0)


def test_curve_that_never_reaches_its_stage(tmp_path):
    e, s = protocol_curve()
    cut = len(s) - 30      # the reload stops near 7.5 MPa
    folder = write_lab(tmp_path / "lab", strain=e[:cut], stress=s[:cut])
    with pytest.raises(LabDataError, match=r"never reaches stage 3 \(load to 10 MPa\).*up to 7\.\d+ MPa"):
        read_lab(folder)


def test_unknown_unit_and_bad_meta(tmp_path):
    meta = dict(META, columns={"axial_strain": "1", "axial_stress_MPa": "bars"})
    with pytest.raises(LabDataError, match=r"unknown stress unit 'bars'"):
        read_lab(write_lab(tmp_path / "a", meta=meta))
    meta = dict(META, specimen={"diameter_mm": 6, "height_mm": 5.8, "initial_porosity": 45})
    with pytest.raises(LabDataError, match=r"initial_porosity.*percent"):
        read_lab(write_lab(tmp_path / "b", meta=meta))
    meta = dict(META, particles={"sizes_mm": [0.5, 2], "fractions": [50, 50]})
    with pytest.raises(LabDataError, match=r"fractions.*sum to 100"):
        read_lab(write_lab(tmp_path / "c", meta=meta))
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "curve.csv").write_text("axial_strain,axial_stress_MPa\n0,0\n")
    (tmp_path / "d" / "meta.json").write_text("{not json")
    with pytest.raises(LabDataError, match=r"meta\.json: not valid JSON"):
        read_lab(tmp_path / "d")


def test_plain_csv_with_options_and_stages_from_reversals(tmp_path):
    e, s = protocol_curve()
    rng = np.random.default_rng(3)
    s_noisy = s + rng.normal(0, 0.02, len(s))        # noise makes no extra reversal
    path = tmp_path / "test7.csv"
    pd.DataFrame({"eps_pct": e * 100, "sig_kPa": s_noisy * 1000}).to_csv(path, index=False)
    lab = read_lab(path, strain_column="eps_pct", stress_column="sig_kPa", strain_unit="%",
                   stress_unit="kPa")
    assert [s.direction for s in lab.stages] == ["load", "unload", "load"]
    assert [s.target / 1e6 for s in lab.stages] == pytest.approx([5, 1, 10], abs=0.1)
    assert any("reversals" in n for n in lab.notes)
    assert lab.initial_porosity is None


def test_stages_from_reversals_ignores_small_wiggles():
    s = np.r_[np.linspace(0, 5, 50), np.linspace(5, 4.9, 3), np.linspace(4.9, 8, 30)]
    st = stages_from_reversals(s)
    assert len(st) == 1 and st[0].target == pytest.approx(8e6)


def test_case_from_lab_matches_the_specimen(tmp_path):
    lab = read_lab(write_lab(tmp_path / "lab"))
    notes = []
    case = case_from_lab(lab, notes=notes)
    # N = (1 - n0) * pi D^2/4 * H / (pi d^3 / 6)
    d, D, H = 0.7e-3, 6e-3, 5.8e-3
    N = (1 - 0.45) * math.pi * D ** 2 / 4 * H / (math.pi * d ** 3 / 6)
    assert case["specimen.particle_count"] == round(N)
    assert case["specimen.cell_diameter"] == pytest.approx(D)
    assert [s.label() for s in case.stages] == ["load to 5 MPa", "unload to 1 MPa",
                                                "load to 10 MPa"]
    assert case["particle.density"] == pytest.approx(2023)
    assert case["particle.friction"] == 0.5
    assert case["test.seating_stress"] == pytest.approx(50e3)
    assert any("25 GPa" in n for n in notes) and any("loading rate" in n for n in notes)


def test_case_from_lab_keeps_the_template_and_scales_a_big_cell_down(tmp_path):
    meta = json.loads(json.dumps(META))
    meta["specimen"] = {"diameter_mm": 75.0, "height_mm": 25.0, "initial_porosity": 0.42}
    lab = read_lab(write_lab(tmp_path / "lab", meta=meta))
    template = Case.load(SMALL_CASE).with_values({"youngs_modulus": "30 GPa"})
    notes = []
    case = case_from_lab(lab, template, max_particles=2000, notes=notes)
    assert case["particle.youngs_modulus"] == pytest.approx(30e9)
    assert case["packing.seed"] == template["packing.seed"]
    n = case["specimen.particle_count"]
    D = case["specimen.cell_diameter"]
    assert abs(n - 2000) <= 2
    assert D >= 12 * 0.7e-3
    assert any("scaled the cell" in x for x in notes)
    assert "scaled" in case["case.description"]
    # floor: a 300-particle cap cannot shrink below 12 d50 across
    notes = []
    small = case_from_lab(lab, template, max_particles=300, notes=notes)
    assert small["specimen.cell_diameter"] == pytest.approx(12 * 0.7e-3)
    assert small["specimen.particle_count"] > 300
    assert any("still above 300" in x for x in notes)


def test_case_from_lab_needs_the_specimen(tmp_path):
    meta = json.loads(json.dumps(META))
    del meta["specimen"]["initial_porosity"]
    lab = read_lab(write_lab(tmp_path / "lab", meta=meta))
    with pytest.raises(LabDataError, match=r"lacks specimen\.initial_porosity"):
        case_from_lab(lab)


def test_cli_case_from_lab(tmp_path, capsys):
    folder = write_lab(tmp_path / "lab")
    out = tmp_path / "case.toml"
    main(["case-from-lab", str(folder), "-o", str(out), "--template", str(SMALL_CASE)])
    case = Case.load(out)
    assert case["specimen.particle_count"] > 400
    assert "particles in a 6 mm cell" in capsys.readouterr().out


def test_case_from_lab_without_the_specimen_size_gets_a_representative_cell(tmp_path):
    """No diameter or height: --max-particles spheres in a cell as tall as wide. For 0.7 mm
    spheres at porosity 0.45, 3000 of them fill (1 - n) pi D^3/4 = N pi d^3/6, so
    D = d (2 N / (3 (1 - n)))^(1/3) = 0.7 mm x (6000/1.65)^(1/3) = 10.76 mm."""
    meta = json.loads(json.dumps(META))
    meta["specimen"] = {"initial_porosity": 0.45}
    lab = read_lab(write_lab(tmp_path / "lab", meta=meta))
    notes = []
    case = case_from_lab(lab, max_particles=3000, notes=notes)
    assert case["specimen.particle_count"] == 3000
    assert case["specimen.cell_diameter"] == pytest.approx(0.7e-3 * (6000 / 1.65) ** (1 / 3),
                                                           rel=1e-6)
    assert any("does not state its specimen size" in n and "3,000 particles" in n for n in notes)
    assert not any("scaled the cell" in n for n in notes)
    # no porosity either: a typical one, said so
    del meta["specimen"]
    notes = []
    case = case_from_lab(read_lab(write_lab(tmp_path / "bare", meta=meta)), notes=notes)
    assert case["specimen.particle_count"] == 3000
    assert any("typical value" in n for n in notes)


def test_semicolon_and_tab_separated_with_a_decimal_comma_read_as_the_comma_csv(tmp_path):
    """Lab exports in a European locale: the same curve, semicolon or tab separated, the
    decimal mark a comma, gives the same numbers as the plain CSV."""
    plain = read_lab(write_lab(tmp_path / "plain"))
    for name, sep in (("semicolon", ";"), ("tab", "\t")):
        folder = write_lab(tmp_path / name)
        df = pd.read_csv(folder / "curve.csv")
        df.to_csv(folder / "curve.csv", sep=sep, decimal=",", index=False)
        assert "," in (folder / "curve.csv").read_text().splitlines()[1]
        lab = read_lab(folder)
        pd.testing.assert_frame_equal(lab.curve, plain.curve)


def test_a_porosity_in_percent_is_refused_then_declared_and_a_void_ratio_gives_one(tmp_path):
    e, s = protocol_curve()
    n = 1 - (1 - 0.45) / (1 - e)
    folder = write_lab(tmp_path / "pct", extra={"porosity": 100 * n})
    with pytest.raises(LabDataError, match=r"row 1 \(line 2\), column 'porosity': porosity 45 "
                       r"is not a fraction.*\"columns\": \{\"porosity\": \"%\"\}"):
        read_lab(folder)
    meta = json.loads(json.dumps(META))
    meta["columns"]["porosity"] = "%"
    lab = read_lab(write_lab(tmp_path / "pct", extra={"porosity": 100 * n}, meta=meta))
    assert lab.curve["porosity"].to_numpy() == pytest.approx(n)
    lab = read_lab(write_lab(tmp_path / "e", extra={"void_ratio": n / (1 - n)}))
    assert lab.curve["porosity"].to_numpy() == pytest.approx(n)
    assert any("porosity from the void_ratio column" in x for x in lab.notes)
    with pytest.raises(LabDataError, match="porosity 1.05 is not a fraction"):
        read_lab(write_lab(tmp_path / "above", extra={"porosity": n + 0.6}))


def test_a_lateral_or_bottom_stress_in_kpa_or_in_tension_is_refused(tmp_path):
    """The axial stress in MPa, the lateral one written in kPa and undeclared: K0 would be
    450; the same column negative (tension positive): K0 -0.45. Both name the row, the
    column and the way out; declared in kPa it reads as K0 0.45."""
    e, s = protocol_curve()
    for col in ("lateral_stress_MPa", "bottom_stress_MPa"):
        with pytest.raises(LabDataError, match=rf"column '{col}': .* x the largest axial stress"
                           rf".*\"columns\": \{{\"{col}\": \"kPa\"\}}"):
            read_lab(write_lab(tmp_path / col, extra={col: 450 * s}))
    with pytest.raises(LabDataError, match="negative beyond noise"):
        read_lab(write_lab(tmp_path / "neg", extra={"lateral_stress_MPa": -0.45 * s}))
    meta = json.loads(json.dumps(META))
    meta["columns"]["lateral_stress_MPa"] = "kPa"
    lab = read_lab(write_lab(tmp_path / "kpa", extra={"lateral_stress_MPa": 450 * s}, meta=meta))
    assert (lab.curve["lateral_stress_MPa"] / lab.curve["axial_stress_MPa"]).to_numpy() == \
        pytest.approx(0.45)


def test_rows_out_of_order_repeated_rows_and_a_disagreeing_porosity_are_said(tmp_path):
    e, s = protocol_curve()
    rng = np.random.default_rng(0)
    order = rng.permutation(len(e))
    lab = read_lab(write_lab(tmp_path / "shuffled", strain=e[order], stress=s[order]))
    assert any("are the rows in test order" in w for w in lab.warnings)
    assert not any("test order" in w for w in read_lab(write_lab(tmp_path / "ok")).warnings)
    # a crushing specimen: its stress drops by 10 % of the range again and again on
    # loading while its strain keeps growing; the rows are in order
    drops = s.copy()
    drops[5:55:5] *= 0.2
    lab = read_lab(write_lab(tmp_path / "drops", stress=np.maximum(drops, 0.06)))
    assert not any("test order" in w for w in lab.warnings)
    rep = np.r_[0, 1, 2, 3, 3, 3, 4:len(e)]
    lab = read_lab(write_lab(tmp_path / "rep", strain=e[rep], stress=s[rep]))
    assert len(lab.curve) == len(e) and any("2 rows repeat" in x for x in lab.notes)
    n = 1 - (1 - 0.40) / (1 - e)
    lab = read_lab(write_lab(tmp_path / "n0", extra={"porosity": n}))   # meta says 0.45
    assert any("[specimen.initial_porosity] 0.45 but" in w for w in lab.warnings)


def test_stage_targets_with_units_a_seating_stress_above_them_and_a_density_in_g_cm3(tmp_path):
    meta = json.loads(json.dumps(META))
    meta["test"]["stages"] = [["load", "5 MPa"], ["unload", "1000 kPa"], ["load", "10 MPa"]]
    lab = read_lab(write_lab(tmp_path / "units", meta=meta))
    assert [st.label() for st in lab.stages] == ["load to 5 MPa", "unload to 1 MPa",
                                                 "load to 10 MPa"]
    meta = json.loads(json.dumps(META))
    meta["test"]["seating_stress_kPa"] = 5000
    with pytest.raises(LabDataError, match=r"\[test.seating_stress_kPa\]: the seating stress "
                       r"5000 kPa is not below the first stage's target \(load to 5 MPa\)"):
        read_lab(write_lab(tmp_path / "seat", meta=meta))
    with pytest.raises(LabDataError, match=r"^--seating-stress: "):
        read_lab(write_lab(tmp_path / "ok"), seating_stress_kPa=6000)
    with pytest.raises(LabDataError, match=r"^the stages given \(--lab-stages\) stage 1: "):
        read_lab(write_lab(tmp_path / "ok"), stages=["load to 5", "unload to 1 MPa"])
    meta = json.loads(json.dumps(META))
    meta["particles"]["density_kg_m3"] = 2.023
    with pytest.raises(LabDataError, match=r"g/cm3\? 2.023 g/cm3 is 2023 kg/m3"):
        read_lab(write_lab(tmp_path / "rho", meta=meta))


def test_compression_prints_the_labs_warnings_as_case_from_lab_does(tmp_path, capsys):
    e, s = protocol_curve()
    folder = write_lab(tmp_path / "lab", extra={"porosity": 1 - (1 - 0.40) / (1 - e)})
    assert main(["compression", str(folder)]) in (0, None)
    assert "warning: " in capsys.readouterr().err


def test_a_record_starting_far_above_its_seating_stress_is_said(tmp_path):
    e, s = protocol_curve()
    keep = np.arange(len(s)) >= 20      # the first 20 rows cut: it starts near 1 MPa
    lab = read_lab(write_lab(tmp_path / "cut", strain=e[keep] - e[keep][0], stress=s[keep]))
    [w] = [w for w in lab.warnings if "does not start at seating" in w]
    assert "preloading" in w
    assert not any("does not start" in w for w in read_lab(write_lab(tmp_path / "ok")).warnings)


def test_a_synthetic_k0_cell_reads_the_lateral_stress_on_its_own_gauge(tmp_path):
    """synth's ``lateral``: the ring's lateral stress with the same relative noise, a
    column the lab reader takes, and the other channels drawn as without it."""
    from liggghts_oedo.lab.synth import lab_frame
    e, s = protocol_curve()
    model = pd.DataFrame({"axial_strain": e, "axial_stress_MPa": s,
                          "bottom_stress_MPa": 0.9 * s, "lateral_stress_MPa": 0.45 * s})
    plain = lab_frame(model, 0.004, np.random.default_rng(3), 0.44)
    cell = lab_frame(model, 0.004, np.random.default_rng(3), 0.44, lateral=True)
    assert "lateral_stress_MPa" not in plain
    pd.testing.assert_frame_equal(cell[list(plain.columns)], plain)
    miss = cell["lateral_stress_MPa"] - model["lateral_stress_MPa"]
    assert 0.5 < miss.std() / (0.004 * 0.45 * s.max()) < 1.5
    meta = {**META, "columns": {**META["columns"], "lateral_stress_MPa": "MPa"}}
    lab = read_lab(write_lab(tmp_path / "lab", strain=cell["axial_strain"],
                             stress=cell["axial_stress_MPa"], meta=meta,
                             extra={"lateral_stress_MPa": cell["lateral_stress_MPa"]}))
    assert lab.curve["lateral_stress_MPa"].to_numpy() == pytest.approx(
        cell["lateral_stress_MPa"].to_numpy())


def test_synth_lateral_reaches_the_lab_writer(monkeypatch, tmp_path, capsys):
    """`synth --lateral` asks synth for the K0 cell's channel; without it, none."""
    asked = []

    def fake_synth(case, out, **kw):
        asked.append(kw["lateral"])
        return Path(out)
    monkeypatch.setattr(cli_lab, "synth", fake_synth)
    assert main(["synth", str(SMALL_CASE), "-o", str(tmp_path / "a"), "--lateral"]) in (0, None)
    assert main(["synth", str(SMALL_CASE), "-o", str(tmp_path / "b")]) in (0, None)
    assert asked == [True, False]
