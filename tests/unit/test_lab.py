"""Lab folders in: validation with errors that name file, row and column; stages and
branches; case-from-lab (particle count, scaling the cell down).

Curves here are written inline (no LIGGGHTS): a Hertz-like virgin loading
sigma ~ eps^1.5, a stiffer unloading and a reloading.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from helpers import SMALL_CASE
from helpers.labs import META, protocol_curve, write_lab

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
