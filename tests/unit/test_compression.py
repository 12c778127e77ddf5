"""Compression-curve quantities against hand-computed values on curves whose answer is known."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from helpers.labs import elog_curve
from hypothesis import given, settings
from hypothesis import strategies as st

from liggghts_oedo.analysis.compression import (
    CC_SPAN,
    Line,
    analyse_compression,
    casagrande_point,
    resolved_from,
    stress_noise,
    void_ratio,
)

LN10 = math.log(10)






def bilinear(s0, sy, cr, cc, e0=0.8, decades_above=1.0, n=600):
    """e-log sigma: slope cr from (s0, e0) up to the yield stress sy, cc beyond it."""
    x = np.linspace(math.log10(s0), math.log10(sy) + decades_above, n)
    xy = math.log10(sy)
    e = np.where(x < xy, e0 - cr * (x - math.log10(s0)),
                 e0 - cr * (xy - math.log10(s0)) - cc * (x - xy))
    return pd.DataFrame({"axial_stress_MPa": 10 ** x, "void_ratio": e,
                         "axial_strain": (e0 - e) / (1 + e0), "stage": 1, "branch": "load"})


@settings(max_examples=25, deadline=None)
@given(e0=st.floats(0.4, 1.2), cc=st.floats(0.02, 0.4), ratio=st.floats(0.05, 0.5))
def test_cc_and_cs_of_an_elog_line(e0, cc, ratio):
    cs = cc * ratio
    c = elog_curve(e0, cc, cs)
    r = analyse_compression(c)
    assert r.Cc == pytest.approx(cc, rel=1e-9)
    # the last half log cycle of the first loading (peak 5 MPa)
    assert r.Cc_range_MPa == pytest.approx((5.0 / 10 ** CC_SPAN, 5.0), rel=1e-9)
    assert len(r.swelling) == 1
    sw = r.swelling[0]
    assert sw.branch == 2 and sw.Cs == pytest.approx(cs, rel=1e-9)
    unload = c.loc[c["stage"] == 2, "axial_stress_MPa"]   # its first row is past the peak
    assert sw.range_MPa == pytest.approx((1.0, unload.max()), rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(e0=st.floats(0.4, 1.2), cc=st.floats(0.02, 0.4), ratio=st.floats(0.05, 0.5))
def test_tangent_modulus_of_an_elog_line_is_ln10_1pe0_sigma_over_c(e0, cc, ratio):
    """On e = e0 - C log10 sigma: eps = C log10(sigma)/(1 + e0), so M = ln10 (1 + e0) sigma / C."""
    cs = cc * ratio
    r = analyse_compression(elog_curve(e0, cc, cs), modulus_range=(2e6, 4e6))
    load, unload = r.modulus_curves[0], r.modulus_curves[1]
    assert (load.label, unload.label) == ("load", "unload")
    for curve, c in ((load, cc), (unload, cs)):
        s = np.array(curve.stress_MPa)
        M = np.array(curve.values, float)
        assert np.isfinite(M).sum() >= len(M) - 2
        ok = np.isfinite(M)
        assert M[ok] == pytest.approx(LN10 * (1 + e0) * s[ok] / c, rel=1e-7)
    # beside the secant: tangent at the mid stress 3 MPa, secant (4 - 2)/(eps(4) - eps(2))
    assert r.tangent_modulus_at_MPa == pytest.approx(3.0)
    assert r.tangent_modulus_MPa == pytest.approx(LN10 * (1 + e0) * 3.0 / cc, rel=1e-7)
    secant = 2.0 * (1 + e0) / (cc * math.log10(2.0))
    assert r.secant_modulus_MPa == pytest.approx(secant, rel=2e-3)   # crossings interpolated


def test_tangent_modulus_of_a_linear_curve():
    """sigma = 300 eps + 0.05 MPa: M = 300 MPa at every stress (the smoother is quadratic
    in log sigma, exact to its curvature of eps(log sigma) over +-0.1 decade)."""
    s = np.linspace(0.05, 10, 400)
    c = pd.DataFrame({"axial_strain": (s - 0.05) / 300, "axial_stress_MPa": s,
                      "stage": 1, "branch": "load"})
    r = analyse_compression(c)
    M = np.array(r.modulus_curves[0].values, float)
    stress = np.array(r.modulus_curves[0].stress_MPa)
    ok = np.isfinite(M) & (stress > 0.2)
    assert ok.sum() > 20
    assert M[ok] == pytest.approx(300.0, rel=0.01)
    assert r.Cc is None and "no void ratio" in r.notes[0]


@settings(max_examples=20, deadline=None)
@given(sy=st.floats(0.3, 3.0), L=st.floats(1.2, 1.6), ratio=st.floats(0.15, 0.3),
       cc=st.floats(0.03, 0.3))
def test_pacheco_silva_on_a_bilinear_curve(sy, L, ratio, cc):
    """Hand construction on slopes Cr (to sy) then Cc, from (s0, e0), L = log10(sy/s0):
    the VCL meets e0 at x_y - Cr L/Cc; the curve there is e0 - Cr L (1 - Cr/Cc); the VCL
    meets that level at x_y - L (Cr/Cc)^2. So sigma_p = sy 10^(-L (Cr/Cc)^2)."""
    s0 = sy / 10 ** L
    r = analyse_compression(bilinear(s0, sy, ratio * cc, cc))
    assert r.Cc == pytest.approx(cc, rel=1e-9)
    assert r.yield_pacheco_silva_MPa == pytest.approx(sy * 10 ** (-L * ratio ** 2), rel=1e-6)


@settings(max_examples=20, deadline=None)
@given(sy=st.floats(0.3, 3.0), ratio=st.floats(0.0, 0.3), cc=st.floats(0.03, 0.3))
def test_casagrande_on_a_bilinear_curve_finds_the_bend(sy, ratio, cc):
    """The largest curvature is at the bend, which lies on the VCL, so the bisector from
    there meets the VCL at the bend: sigma_y. The smoothing rounds the bend (by a fraction
    of its half-width), moving the construction by at most 3 %."""
    r = analyse_compression(bilinear(sy / 30, sy, ratio * cc, cc))
    assert r.max_curvature_MPa == pytest.approx(sy, rel=0.02)
    assert r.yield_casagrande_MPa == pytest.approx(sy, rel=0.03)
    assert not r.notes


def test_casagrande_construction_by_hand():
    """From (0, 1.0) with a 45 degree tangent (slope -1) the bisector has slope
    -tan(22.5 deg) = -(sqrt 2 - 1); the VCL e = 0.9 - 2 (x - 0.2) meets it where
    1 - (sqrt2 - 1) x = 1.3 - 2 x: x = 0.3 / (3 - sqrt 2)."""
    vcl = Line(slope=-2.0, x_mean=0.2, e_mean=0.9, range_MPa=(1, 10), points=10)
    assert casagrande_point(0.0, 1.0, -1.0, vcl) == pytest.approx(0.3 / (3 - math.sqrt(2)),
                                                                  rel=1e-12)
    # a horizontal tangent: the bisector is the horizontal, meeting the VCL at e = 1.0
    assert casagrande_point(0.0, 1.0, 0.0, vcl) == pytest.approx(0.15, rel=1e-12)
    # a bisector steeper than the VCL never meets it on the right side
    assert casagrande_point(0.0, 1.0, -50.0, Line(-0.1, 0.2, 0.9, (1, 10), 10)) is None


def test_a_curve_that_steepens_to_its_end_has_no_yield_inside():
    """e = e0 - a sigma^(2/3) (Hertzian spheres): curvature grows to the end; said so."""
    s = np.logspace(math.log10(0.05), 1, 300)
    e = 0.8 - 0.01 * s ** (2 / 3)
    c = pd.DataFrame({"axial_strain": (0.8 - e) / 1.8, "axial_stress_MPa": s, "void_ratio": e,
                      "stage": 1, "branch": "load"})
    r = analyse_compression(c)
    assert any("grows to the end" in n for n in r.notes)


def test_k0_from_lateral_stress_by_hand():
    """sigma_h = 0.4 sigma_v + 0.2 MPa: over 2-4 MPa the incremental K0 is 0.4 and the mean
    ratio is 0.4 + 0.2 * mean(1/sigma_v) over the rows there."""
    c = elog_curve(0.8, 0.1, 0.02, k0=lambda s: 0.4 * s + 0.2)
    r = analyse_compression(c, modulus_range=(2e6, 4e6))
    s = c["axial_stress_MPa"].to_numpy()[:200]
    inside = s[(s >= 2) & (s <= 4)]
    assert r.K0.virgin_incremental == pytest.approx(0.4, rel=1e-9)
    assert r.K0.virgin_mean == pytest.approx(0.4 + 0.2 * np.mean(1 / inside), rel=1e-12)
    assert r.K0.range_MPa == (2.0, 4.0)
    assert [b.label for b in r.K0.branches] == ["load", "unload", "reload"]
    b = r.K0.branches[1]   # unload: 0.4 + 0.2/sigma, smoothed (quadratic in log sigma)
    ok = np.isfinite(np.array(b.values, float))
    assert np.array(b.values, float)[ok] == pytest.approx(
        0.4 + 0.2 / np.array(b.stress_MPa)[ok], rel=2e-3)
    assert r.scalars()["K0_virgin"] == r.K0.virgin_mean


def test_k0_column_alone_and_k0_absent():
    c = elog_curve(0.8, 0.1, 0.02)
    r = analyse_compression(c)
    assert r.K0 is None and r.scalars()["K0_virgin"] is None
    assert "K0: absent" in r.describe()
    assert r.to_json()["K0"] is None
    c["K0"] = 0.45
    r = analyse_compression(c)
    assert r.K0.source == "K0 column"
    assert r.K0.virgin_mean == pytest.approx(0.45) and r.K0.virgin_incremental == pytest.approx(0.45)


def test_void_ratio_sources():
    c = pd.DataFrame({"axial_strain": [0.0, 0.01, 0.02], "axial_stress_MPa": [0.1, 1, 2]})
    assert void_ratio(c)[0] is None
    e, src = void_ratio(c, initial_void_ratio=0.8)
    assert e == pytest.approx([0.8, 0.8 - 1.8 * 0.01, 0.8 - 1.8 * 0.02])
    assert src == "initial void ratio and strain"
    c["porosity"] = [0.5, 0.4, 0.2]
    assert void_ratio(c, 0.8)[0] == pytest.approx([1.0, 0.4 / 0.6, 0.25])


def test_json_is_plain_and_complete():
    import json
    r = analyse_compression(elog_curve(0.8, 0.1, 0.02, k0=lambda s: 0.4 * s))
    doc = json.loads(json.dumps(r.to_json()))
    assert doc["Cc"] == pytest.approx(0.1)
    assert doc["swelling"][0]["Cs"] == pytest.approx(0.02)
    assert "M_MPa" in doc["modulus_curves"][0] and "K0" in doc["K0"]["branches"][0]
    assert doc["smoothing"].startswith("local quadratic")


def test_a_flat_first_loading_has_no_yield_stress():
    s = np.logspace(-1, 1, 100)
    c = pd.DataFrame({"axial_strain": s / 300, "axial_stress_MPa": s,
                      "void_ratio": np.full(100, 0.7), "stage": 1, "branch": "load"})
    r = analyse_compression(c)
    assert r.Cc == pytest.approx(0, abs=1e-12) and r.yield_casagrande_MPa is None and r.yield_pacheco_silva_MPa is None
    assert "no yield stress" in r.notes[0]


def test_cli_compression_of_a_lab_folder_and_of_a_result_folder(tmp_path, capsys):
    """The shipped lab (its porosity column gives e) and the committed demo result (its
    case's 2-10 MPa range: the secant is the summary's own constrained modulus)."""
    import json

    from conftest import ROOT

    from liggghts_oedo.cli.main import main
    from liggghts_oedo.lab.format import read_lab
    lab_dir = ROOT / "lab" / "small_e32_noise0p4"
    main(["compression", str(lab_dir), "--json", str(tmp_path / "lab.json"),
          "-o", str(tmp_path / "out")])
    doc = json.loads((tmp_path / "lab.json").read_text())
    lab = read_lab(lab_dir)
    first = lab.curve.iloc[: lab.branches()[0][1]]
    assert doc["void_ratio_source"] == "porosity column"
    assert doc["Cc_range_MPa"][1] == pytest.approx(first["axial_stress_MPa"].max())
    assert len(doc["swelling"]) == 1 and doc["swelling"][0]["branch"] == 2
    assert (tmp_path / "out" / "e_log_stress.png").stat().st_size > 10_000
    demo = ROOT / "results" / "uniform_0p7mm_hertz"
    capsys.readouterr()
    main(["compression", str(demo)])
    text = capsys.readouterr().out
    secant = json.loads((demo / "summary.json").read_text())["constrained_modulus_MPa"]
    assert f"constrained modulus 2-10 MPa: secant {secant:.1f} MPa" in text
    assert "Casagrande" in text
    k0 = json.loads((demo / "summary.json").read_text())["lateral"]["K0_virgin"]
    assert f"K0 {k0:.3f}" in text and "K0: absent" not in text     # the demo has lateral stress


def test_k0_column_against_its_own_vertical_stress():
    """A run's K0 is sigma_h over the mean plate stress, not the top one: with both columns
    the incremental K0 is d sigma_h / d (sigma_h / K0). sigma_h = 0.45 (0.9 sigma_top)."""
    c = elog_curve(0.8, 0.1, 0.02, k0=lambda s: 0.45 * 0.9 * s)
    c["K0"] = 0.45
    r = analyse_compression(c, modulus_range=(2e6, 4e6))
    assert r.K0.virgin_mean == pytest.approx(0.45)
    assert r.K0.virgin_incremental == pytest.approx(0.45, rel=1e-9)


def test_a_straight_elog_first_loading_has_no_casagrande_point():
    """No bend, no construction; Pacheco Silva on a straight line from e0 ends at the
    start: the VCL meets e0 at the first stress, 0.05 MPa."""
    r = analyse_compression(elog_curve(0.8, 0.1, 0.02))
    assert r.yield_casagrande_MPa is None and any("straight" in n for n in r.notes)
    assert r.yield_pacheco_silva_MPa == pytest.approx(0.05, rel=1e-6)


def smooth_bend(sy=1.0, cc=0.1, w=0.3, e0=0.8, n=400):
    """e = e0 - cc w ln(1 + exp((x - log10 sy) / w)): flat, then slope -cc beyond a bend
    of width w decades at sy; rows evenly in strain, as a constant-rate test records."""
    x = np.linspace(math.log10(sy) - 1.5, math.log10(sy) + 1.0, 20000)
    e = e0 - cc * w * np.log1p(np.exp((x - math.log10(sy)) / w))
    eps = (e0 - e) / (1 + e0)
    grid = np.linspace(0, eps[-1], n)
    return pd.DataFrame({"axial_stress_MPa": 10 ** np.interp(grid, eps, x), "axial_strain": grid,
                         "void_ratio": np.interp(grid, eps, e), "stage": 1, "branch": "load"})


def test_casagrande_is_not_moved_by_noise_below_the_stress_it_resolves():
    """A load cell's noise, 0.4 % of the peak stress, swamps log stress near seating, and
    a broad bend's largest curvature was then the noise's (below 0.3 MPa on a bend at
    1 MPa in half the draws). The search starts where the noise moves log stress by at
    most a quarter of the curvature window, and the construction stays near the clean
    curve's; the noise is read from the record itself."""
    clean = smooth_bend()
    c0 = analyse_compression(clean).yield_casagrande_MPa
    assert stress_noise(clean["axial_stress_MPa"]) < 1e-3 * 0.004 * 10
    casas = []
    for seed in range(8):
        noisy = clean.copy()
        sd = 0.004 * float(clean["axial_stress_MPa"].max())
        noisy["axial_stress_MPa"] += np.random.default_rng(seed).normal(0, sd, len(clean))
        sd_read = stress_noise(noisy["axial_stress_MPa"])
        assert sd_read == pytest.approx(sd, rel=0.2)
        r = analyse_compression(noisy)
        assert r.max_curvature_MPa >= resolved_from(sd_read)
        assert any("searched from" in n for n in r.notes)
        casas.append(r.yield_casagrande_MPa)
    assert np.median(casas) == pytest.approx(c0, rel=0.2)
