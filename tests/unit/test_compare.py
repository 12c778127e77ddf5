"""Model against lab: the stated normalisation, branch matching, regions, the
JSON keys, the picture, and assert_matches_lab's message. Curves are inline
(no LIGGGHTS), except the last test which compares a real run."""


from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from helpers import SMALL_CASE
from helpers.compare import lab  # noqa: F401
from helpers.labs import META, elog_curve, model_from, protocol_curve, write_lab

from liggghts_oedo.case.schema import Case
from liggghts_oedo.lab.compare import (
    REGIONS,
    ComparisonError,
    cell_mismatch,
    compare,
    plot_comparison,
    plot_compression,
)
from liggghts_oedo.lab.format import read_lab
from liggghts_oedo.testing import assert_matches_lab


def test_identical_curves_have_no_error(lab):
    cmp = compare(model_from(lab), lab)
    assert cmp.error == pytest.approx(0, abs=1e-12)
    assert all(v == pytest.approx(0, abs=1e-12) for v in cmp.regions.values() if v is not None)
    assert cmp.constrained_modulus_MPa["model"] == pytest.approx(cmp.constrained_modulus_MPa["lab"])


def test_headline_is_rms_stress_misfit_over_the_lab_range_along_strain(tmp_path):
    # one virgin loading sigma = k eps^1.5 to 10 MPa, sampled unevenly in strain; the model
    # 10 % stiffer: r(eps) = 0.1 sigma(eps) / R, so error^2 = int r^2 d eps / eps_max
    k, e_max = 1.1e4, (10 / 1.1e4) ** (2 / 3)
    e = np.sort(np.r_[np.linspace(0, e_max, 40), np.linspace(0.8 * e_max, e_max, 200)])
    e = np.unique(e)
    s = np.maximum(k * e ** 1.5, 0.05)
    meta = dict(META, test=dict(META["test"], stages=[["load", 10]]))
    lab = read_lab(write_lab(tmp_path / "one", strain=e, stress=s, meta=meta))
    cmp = compare(model_from(lab, stress=1.1 * lab.curve["axial_stress_MPa"]), lab)
    R = s.max() - s.min()
    fine = np.linspace(0, e_max, 20001)
    sig = np.maximum(k * fine ** 1.5, 0.05)
    expected = math.sqrt(np.trapezoid((0.1 * sig / R) ** 2, fine) / e_max)
    assert cmp.error == pytest.approx(expected, rel=2e-3)   # sampling density does not matter
    assert cmp.normalisation["stress_range_MPa"] == pytest.approx(R)
    assert cmp.bias["high"] > 0 and "stiffer" in cmp.describe()


def test_strain_misfit_at_matched_stress(lab):
    c = lab.curve
    shift = 0.0004
    cmp = compare(model_from(lab, strain=c["axial_strain"] + shift), lab)
    R_e = c["axial_strain"].max() - c["axial_strain"].min()
    assert cmp.strain_error == pytest.approx(shift / R_e, rel=0.02)
    assert cmp.error > 0.01        # a strain offset is a stress misfit at matched strain too


def test_a_stiff_model_that_stops_short_is_extended_along_its_end_tangent(lab):
    c = lab.curve
    # 30 % less strain everywhere: the model's branches end before the lab's strains
    cmp = compare(model_from(lab, strain=0.7 * c["axial_strain"]), lab)
    assert np.isfinite(cmp.points["stress_model_MPa"]).all()
    cmp2 = compare(model_from(lab, strain=0.85 * c["axial_strain"]), lab)
    assert cmp.error > cmp2.error > 0.02


def test_regions_locate_the_misfit(lab):
    c = lab.curve
    s = c["axial_stress_MPa"].to_numpy().copy()
    br = lab.branches()
    unload = slice(br[1][0], br[1][1])
    s[unload] = s[unload] * 1.1                       # only the unloading branch is off
    cmp = compare(model_from(lab, stress=s), lab)
    for name in REGIONS:
        if name == "unloading":
            assert cmp.regions[name] > 0.005
        else:
            assert cmp.regions[name] < 0.003, name
    # above 65 % of the peak: only the virgin part of the reload (past 5 MPa) is 'high'
    pts = cmp.points
    high = pts[pts["region"] == "high"]
    assert (high["axial_stress_MPa"] >= 6.5).all() and (high["branch"] == "reload").all()
    rel = pts[pts["region"] == "reloading"]
    assert (rel["axial_stress_MPa"] <= 5.0 + 1e-9).all()


def test_json_keys_exactly(lab, tmp_path):
    cmp = compare(model_from(lab, n0=0.44), lab)
    doc = cmp.to_json()
    assert set(doc) == {"error", "regions", "initial_porosity", "constrained_modulus_MPa",
                        "compression", "lateral_error"}
    assert set(doc["regions"]) == set(REGIONS)
    assert doc["initial_porosity"] == {"model": 0.44, "lab": 0.45}
    assert set(doc["constrained_modulus_MPa"]) == {"model", "lab"}
    json.dumps(doc)
    path = plot_comparison(cmp, tmp_path / "cmp.png")
    assert path.stat().st_size > 10_000


def test_protocol_mismatch(lab):
    first = lab.branches()[0]
    c = lab.curve.iloc[: first[1]]
    model = pd.DataFrame({"axial_strain": c["axial_strain"], "axial_stress_MPa": c["axial_stress_MPa"],
                          "stage": c["stage"], "branch": c["branch"]})
    with pytest.raises(ComparisonError, match=r"1 branch\(es\) and the lab curve 3"):
        compare(model, lab)


def test_assert_matches_lab_passes_and_fails_with_where_and_how_much(lab):
    assert_matches_lab(model_from(lab).pipe(lambda m: compare(m, lab)), lab, rtol=0.001)
    s = lab.curve["axial_stress_MPa"] * 1.2
    cmp = compare(model_from(lab, stress=s), lab)
    with pytest.raises(AssertionError) as info:
        assert_matches_lab(cmp, lab, rtol=0.02, region_rtol=0.05, porosity_atol=0.001)
    msg = str(info.value)
    assert "headline error" in msg and "exceeds rtol 2.00%" in msg
    assert "region 'high'" in msg
    assert "largest misfit: reload branch (high)" in msg and "MPa" in msg


def test_pytest_plugin_fixture_loads_a_shipped_set_by_name(oedo_lab):
    lab = oedo_lab("small_e32_noise0p4")
    assert lab.name == "small_e32_noise0p4"
    assert [b[2] for b in lab.branches()] == ["load", "unload", "reload"]
    assert 0.4 < lab.initial_porosity < 0.5


def test_a_longer_seating_toe_is_reported_and_corrected(lab):
    """The model's toe 0.1 % strain longer, the rest of the curve the lab's shifted by it:
    the headline counts the offset everywhere, the toe-corrected error hardly at all."""
    c = lab.curve
    e = c["axial_strain"].to_numpy().copy()
    s = c["axial_stress_MPa"].to_numpy()
    extra = 0.001 * np.clip(np.maximum.accumulate(s) / 0.5, 0, 1)   # grows over the toe
    first = lab.branches()[0][1]
    extra[first:] = 0.001
    cmp = compare(model_from(lab, strain=e + extra), lab)
    assert cmp.error > 0.03
    assert cmp.toe_corrected_error < 0.2 * cmp.error
    assert cmp.toe["model_strain"] - cmp.toe["lab_strain"] == pytest.approx(0.001, rel=0.05)
    assert "toe-corrected error" in cmp.describe()


def test_compression_model_beside_lab_with_the_difference(tmp_path):
    """Lab on e-log lines Cc 0.10, Cs 0.02 from e0 = 0.8 (no porosity column: e from the
    stated initial porosity and the strain); the model on Cc 0.12, same Cs, with its own
    porosity column. The section holds both and model - lab."""
    lab_c = elog_curve(0.8, 0.10, 0.02, s3=10.0)
    meta = dict(META, specimen=dict(META["specimen"], initial_porosity=0.8 / 1.8),
                test=dict(META["test"], stages=[["load", 5], ["unload", 1], ["load", 10]]))
    lab = read_lab(write_lab(tmp_path / "elog", strain=lab_c["axial_strain"],
                             stress=lab_c["axial_stress_MPa"], meta=meta))
    m = elog_curve(0.8, 0.12, 0.02, s3=10.0)
    model = m.assign(porosity=m["void_ratio"] / (1 + m["void_ratio"])).drop(columns="void_ratio")
    doc = compare(model, lab).to_json()["compression"]
    assert set(doc) == {"model", "lab", "difference"}
    assert doc["lab"]["Cc"] == pytest.approx(0.10, rel=1e-6)
    assert doc["model"]["Cc"] == pytest.approx(0.12, rel=1e-6)
    assert doc["difference"]["Cc"] == pytest.approx(0.02, rel=1e-5)
    assert doc["difference"]["Cs"] == [pytest.approx(0.0, abs=1e-9)]
    assert doc["lab"]["K0_virgin"] is None and doc["difference"]["K0_virgin"] is None
    assert doc["lab"]["Cc_range_MPa"][1] == pytest.approx(lab_c["axial_stress_MPa"][:200].max())
    cmp = compare(model, lab)
    assert "yield, Pacheco Silva" in cmp.describe()
    assert plot_compression(cmp, tmp_path / "elog.png").stat().st_size > 10_000


def test_lateral_stress_read_and_compared(tmp_path):
    """Lab sigma_h = 0.4 sigma_v, written in kPa (declared); the model's is 0.5 sigma_v on the
    same axial curve. The lateral misfit is (0.5 - 0.4) sigma_v / (0.4 R) = 0.25 sigma_v / R
    at every lab point: the headline's error of a model 25 % stiffer in axial stress. The
    first-loading K0 differs by 0.1."""
    e, s = protocol_curve()
    meta = dict(META, columns=dict(META["columns"], lateral_stress_MPa="kPa"))
    lab = read_lab(write_lab(tmp_path / "lat", meta=meta, extra={"lateral_stress_MPa": 400 * s}))
    assert lab.curve["lateral_stress_MPa"].to_numpy() == pytest.approx(0.4 * s)
    model = model_from(lab).assign(lateral_stress_MPa=0.5 * lab.curve["axial_stress_MPa"])
    cmp = compare(model, lab)
    stiffer = compare(model_from(lab, stress=1.25 * lab.curve["axial_stress_MPa"]), lab)
    assert cmp.lateral_error == pytest.approx(stiffer.error, rel=1e-9)
    assert cmp.error == pytest.approx(0, abs=1e-12)
    doc = cmp.to_json()
    assert doc["lateral_error"] == pytest.approx(stiffer.error)
    assert doc["compression"]["lab"]["K0_virgin"] == pytest.approx(0.4)
    assert doc["compression"]["difference"]["K0_virgin"] == pytest.approx(0.1)
    assert "lateral stress misfit" in cmp.describe()
    assert compare(model_from(lab), lab).lateral_error is None   # the model has none


def test_a_runs_k0_is_read_as_the_labs_lateral_over_axial_stress(tmp_path):
    """A run's K0 column is against the mean of its plates; with wall friction the bottom
    carries 0.7 of the top and that K0 is 0.4 / 0.85 of the top's. A K0 cell reads its
    lateral over its axial stress: the model is read alike, in the comparison and in the
    diagnosis' feature, and a model with the lab's lateral stress shows no K0 miss."""
    from liggghts_oedo.effects.signatures import curve_features
    e, s = protocol_curve()
    meta = dict(META, columns=dict(META["columns"], lateral_stress_MPa="MPa"))
    lab = read_lab(write_lab(tmp_path / "lat", meta=meta, extra={"lateral_stress_MPa": 0.4 * s}))
    sig = lab.curve["axial_stress_MPa"]
    model = model_from(lab).assign(bottom_stress_MPa=0.7 * sig, lateral_stress_MPa=0.4 * sig,
                                   K0=0.4 / 0.85)
    doc = compare(model, lab).to_json()["compression"]
    assert doc["lab"]["K0_virgin"] == pytest.approx(0.4)
    assert doc["difference"]["K0_virgin"] == pytest.approx(0.0, abs=1e-12)
    assert curve_features(model)["K0"] == pytest.approx(curve_features(lab.curve)["K0"])
    assert curve_features(model.drop(columns="lateral_stress_MPa"))["K0"] == \
        pytest.approx(0.4 / 0.85)          # a K0 column alone is the curve's own ratio


def test_a_lab_cell_of_another_width_in_particle_diameters_is_named(tmp_path):
    case = Case.load(SMALL_CASE)          # 6 mm ring, 0.7 mm spheres: 8.6 d50 across
    same = read_lab(write_lab(tmp_path / "same"))
    assert cell_mismatch(case, same) is None
    wide = read_lab(write_lab(tmp_path / "wide", meta={
        **META, "specimen": {**META["specimen"], "diameter_mm": 7.5}}))
    words = cell_mismatch(case, wide)
    assert "7.5 mm across (10.7 d50)" in words and "the model's 6 mm (8.6 d50)" in words
    assert "weighs more in the model" in words
    # the same 6 mm cell with grains half the size is twice as wide in d50
    fine = read_lab(write_lab(tmp_path / "fine", meta={
        **META, "particles": {**META["particles"], "sizes_mm": [0.35]}}))
    assert "(17.1 d50)" in cell_mismatch(case, fine)
