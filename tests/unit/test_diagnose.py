"""Diagnosis of the missing physics, the pieces without LIGGGHTS: the noise estimate,
the verdict rule, feature evidence, fits on stand-in curves. The real diagnoses are in
tests/engine/test_diagnose.py (one, by default) and tests/slow/test_diagnose.py (the
hidden-effect sets); across specimens in tests/slow/test_across.py."""


from __future__ import annotations

import json
import math
import shlex
import shutil
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from helpers import ROOT, SMALL_CASE
from helpers.diagnose import synth_lab  # noqa: F401
from helpers.labs import META, stand_in_curve, stand_in_lab, write_lab

from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli.main import main
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.effects.signatures import curve_features
from liggghts_oedo.engine.simulation import pack_definition
from liggghts_oedo.inference.calibrate import (
    PACK_AHEAD_PRIORITY,
    LabObjective,
    make_parameter,
)
from liggghts_oedo.inference.calibrate.packing import PackingTrial
from liggghts_oedo.inference.diagnose import (
    E_KEY,
    GRID,
    LEVEL,
    Candidate,
    Diagnosis,
    DiagnosisError,
    Evidence,
    Fit,
    Judgement,
    NoiseFloor,
    NullModel,
    Profiles,
    ViewFit,
    add_effect_command,
    curve_as_lab,
    diagnose,
    false_positive_rate,
    feature_evidence,
    feature_misfit,
    grid_values,
    judge,
    lab_noise,
    merged,
    misfit_dof,
    modulus_at_bound,
    next_strength,
    no_effect_lines,
    porosity_unmatched,
    realisation_shapes,
    rivals,
    strength_parameter,
    with_strain_limit,
)
from liggghts_oedo.inference.diagnose.features import (
    failures_in_words,
    feature_residual,
)
from liggghts_oedo.inference.diagnose.fit import (
    PACK_KEY,
    StrengthSearch,
    fitted_run,
    packs_anew,
)
from liggghts_oedo.inference.diagnose.pairs import fit_pair
from liggghts_oedo.inference.diagnose.strength import friction_guess
from liggghts_oedo.inference.diagnose.verdict import LEVEL, SIGNATURE_VETO, contradicts
from liggghts_oedo.inference.diagnose.views import VIEWS
from liggghts_oedo.lab.compare import compare
from liggghts_oedo.lab.format import read_lab

DIAGNOSIS_CASE = ROOT / "tests" / "data" / "diagnosis_case.toml"


def cand(name, after, sig=0.5, evidence=0.0, note="", parameters=None, added=1, views=None,
         fits=None, baseline_views=None, chi2=None, own_floors=None, sig_z=1.0):
    return Candidate(name, Fit(0.0, after, parameters or {}, added, views or {}, fits or {}),
                     Evidence(signature_score=sig, signature_z=sig_z, feature_evidence=evidence,
                              feature_note=note,
                              feature_chi2=chi2 or {}, baseline_views=baseline_views or {},
                              own_floors=own_floors or {}))


def viewed(name, measured, toe, **kw):
    return cand(name, measured, views={"measured": (float("nan"), measured),
                                       "toe": (float("nan"), toe)}, **kw)


def flat(pairs):
    return [x for p in pairs for x in p]


def test_lab_noise_grows_with_the_noise_put_in(tmp_path):
    quiet = lab_noise(stand_in_lab(tmp_path / "a", noise=0.0))[0]
    low = lab_noise(stand_in_lab(tmp_path / "b", noise=0.003, seed=1))[0]
    high = lab_noise(stand_in_lab(tmp_path / "c", noise=0.01, seed=1))[0]
    assert quiet < 0.002
    assert quiet < low < high
    # the estimate is of the order of the noise put in (0.3 %, 1 % of full scale)
    assert 0.001 < low < 0.01 and 0.004 < high < 0.03


def test_a_model_curve_posing_as_lab_compares_to_zero_with_itself(tmp_path):
    lab = stand_in_lab(tmp_path, noise=0.0)
    curve = stand_in_curve(30e9).assign(bottom_stress_MPa=lambda d: d["axial_stress_MPa"])
    as_lab = curve_as_lab(curve, lab, "model")
    assert [b[2] for b in as_lab.branches()] == ["load", "unload", "reload"]
    assert compare(curve, as_lab).error == pytest.approx(0.0, abs=1e-12)
    assert compare(stand_in_curve(25e9), as_lab).error > 0.02


def test_verdict_none_when_the_baseline_fits_to_noise():
    verdict, ranked = judge([cand("wall_friction", 0.035), cand("contact_plasticity", 0.03)],
                            e0=0.04, floor=0.03, dof=5)
    assert verdict == "none"
    assert "not below" in ranked[0].why and "floor of 3.00%" in ranked[0].why
    assert "of controls like this" in ranked[0].why


def test_verdict_names_the_lowest_ic_and_prefers_fewer_parameters_on_a_tie():
    """IC = nu (error / floor)^2 + chi2_features + 2 k against the baseline's: equal
    errors, the effect with fewer parameters ranks first."""
    a = cand("wall_friction", 0.02)
    b = cand("particle_crushing", 0.02, added=3)
    verdict, ranked = judge([b, a, cand("apparatus_compliance", 0.25)], e0=0.30, floor=0.02,
                            dof=5)
    assert verdict == "wall_friction"
    assert [c.effect for c in ranked] == ["wall_friction", "particle_crushing",
                                          "apparatus_compliance"]
    assert ranked[0].aic == pytest.approx(5 * (1 - 15 ** 2) + 2)
    assert ranked[1].aic - ranked[0].aic == pytest.approx(4.0)


def test_a_contradicting_signature_is_not_a_verdict_and_the_miss_is_unexplained():
    """The baseline misses by 15 x its floor and the one candidate that closes the gap
    contradicts the lab: no effect is named, and "none" (nothing to explain) would be
    wrong: the answer is "unexplained", with where the baseline fails and the nearest
    candidate in words."""
    verdict, ranked = judge([cand("apparatus_compliance", 0.02, sig=-0.9, sig_z=-3.0)], e0=0.30,
                            floor=0.02, dof=5)
    assert verdict == "unexplained" and "contradicts" in ranked[0].why
    lines = no_effect_lines(verdict, ranked, 0.30, 0.02,
                            ["unloading keeps 37 % of the strain reached, lab 67 %"])
    assert lines[0].startswith("verdict: unexplained - the baseline misses the lab by 30.00%, "
                               "15.0 x its noise floor")
    assert "where it fails: unloading keeps 37 %" in lines[1]
    assert "nearest candidates: apparatus_compliance (30.00% -> 2.00%" in lines[2]
    assert "contradicts" in lines[2]
    assert no_effect_lines("none", ranked, 0.03, 0.02, [])[0].startswith(
        "verdict: none - the baseline is within its noise floor")


def test_judge_returns_new_candidates_and_leaves_the_given_ones_as_they_were():
    given = viewed("wall_friction", 0.02, 0.03)
    verdict, [judged] = judge([given], {"measured": 0.30, "toe": 0.30},
                              {"measured": 0.02, "toe": 0.02}, dof=3)
    assert verdict == "wall_friction" and judged is not given
    assert given.judgement is None and not given.significant and given.why == ""
    assert math.isnan(given.views["measured"][0]) and given.error_before == 0.0
    assert judged.views["measured"] == (0.30, 0.02) and judged.error_before == 0.30


def test_a_candidate_that_repacks_is_judged_against_the_best_of_the_baselines_packings():
    """A control with no effect whose seed packing fits far better than the baseline's
    own: a rolling resistance near zero, another packing at each run, beats the
    baseline's packing, but against the best of the baseline's packings
    (Evidence.baseline_views) it gains nothing."""
    e0, floor = {"measured": 0.0624, "toe": 0.0154}, {"measured": 0.0176, "toe": 0.0166}
    params = {"effects.rolling_resistance.coefficient": 0.0206}
    rolling = viewed("rolling_resistance", 0.0164, 0.0090, parameters=params)
    assert judge([rolling], e0, floor, dof=3)[0] == "rolling_resistance"
    rolling = viewed("rolling_resistance", 0.0164, 0.0090,
                     baseline_views={"measured": 0.0143, "toe": 0.0154})
    verdict, [judged] = judge([rolling], e0, floor, dof=3)
    assert verdict == "none"
    assert judged.views["measured"] == (0.0143, 0.0164)


def test_a_candidate_clear_only_with_the_toe_mapped_is_judged_in_that_view():
    # measured view: packing scatter 2.6 % hides a fall of 5.0 -> 4.4 %; toe view: the
    # scatter is 1 % and the same fit takes 5.3 -> 2.0 %
    e0 = {"measured": 0.050, "toe": 0.053}
    floor = {"measured": 0.026, "toe": 0.0105}
    key = "effects.contact_plasticity.plasticity_ratio"
    plastic = viewed("contact_plasticity", 0.044, 0.020,
                     fits={"measured": ViewFit({key: 0.2}), "toe": ViewFit({key: 0.5})})
    verdict, ranked = judge([plastic, viewed("wall_friction", 0.057, 0.044)], e0, floor,
                            dof=3)
    assert verdict == "contact_plasticity"
    best = ranked[0]
    assert best.view == "toe" and best.views["toe"] == (0.053, 0.020)
    assert (best.error_before, best.error_after) == (0.053, 0.020)   # the judged view's
    assert best.parameters == {key: 0.5}                              # fitted in that view
    assert best.to_json()["parameters_by_view"]["measured"] == {key: 0.2}
    assert best.views["measured"] == (0.050, 0.044)
    assert "toe view" in best.why
    assert ranked[1].effect == "wall_friction" and ranked[1].aic > best.aic


def test_a_fall_noise_often_gives_means_none_and_each_view_says_why():
    e0 = {"measured": 0.050, "toe": 0.030}
    floor = {"measured": 0.026, "toe": 0.0105}
    verdict, ranked = judge([viewed("apparatus_compliance", 0.045, 0.027)], e0, floor, dof=3)
    assert verdict == "none"
    why = ranked[0].why
    assert "measured view" in why and "toe view" in why


def test_a_fit_that_leaves_several_floors_is_not_named():
    """Hooke contacts under a Hertz model (bench_confusion's lab outside the catalogue):
    the baseline misses by 8 floors as measured and fits with the toe mapped; an
    apparatus compliance halves the measured miss, a fall far beyond noise, but leaves
    3.7 floors: it is not named, the verdict is "none" and its words say where the
    baseline misses. The same fit leaving 1.7 floors is named; with the baseline
    outside its floor in both views, the fit is named in the view where it comes within
    its floor (the toe view), and where it comes within it in neither the miss is
    unexplained."""
    e0 = {"measured": 0.1156, "toe": 0.0209}
    floor = {"measured": 0.0144, "toe": 0.0122}
    verdict, ranked = judge([viewed("apparatus_compliance", 0.0534, 0.0136),
                             viewed("preloading", 0.0687, 0.0183)], e0, floor, dof=3)
    assert verdict == "none"
    assert ranked[0].effect == "apparatus_compliance" and ranked[0].aic < -100
    assert "leaves 5.34% in the measured view, 3.7 x its floor" in ranked[0].why
    views = {v: {"baseline_error": e0[v], "floor": floor[v]} for v in e0}
    lines = no_effect_lines(verdict, ranked, e0["measured"], floor["measured"], [], (), views)
    assert lines[0].startswith("verdict: none - the baseline is within its noise floor in the "
                               "toe view and no candidate")
    assert lines[1] == ("  but in the measured view it misses by 11.56%, 8.0 x its floor of "
                        "1.44%: what differs is in what the toe view maps away")
    assert len(no_effect_lines(verdict, ranked, 0.01, 0.0144, [], (),
                               {"measured": {"baseline_error": 0.01, "floor": 0.0144}})) == 1
    closer = viewed("apparatus_compliance", 0.025, 0.0136)
    assert judge([closer], e0, floor, dof=3)[0] == "apparatus_compliance"
    e0["toe"] = 0.05
    verdict, [named, _] = judge(ranked, e0, floor, dof=3)
    assert verdict == "apparatus_compliance" and named.view == "toe", named.why
    far = viewed("apparatus_compliance", 0.0534, 0.040)
    assert judge([far], e0, floor, dof=3)[0] == "unexplained"


def test_a_feature_match_counts_on_a_curve_at_its_noise_if_the_curve_stays_there():
    """A baseline curve within twice its floors, its pack denser than the lab's by about
    5 packing scatters: a rolling resistance that matches the porosity (feature chi2
    -24.5) and leaves the curve near where it was is named; the same feature match with
    the curve spoiled costs its IC back, and it is not."""
    e0 = {"measured": 0.0143, "toe": 0.0181}
    floor = {"measured": 0.0173, "toe": 0.0103}
    chi2 = {"measured": -24.5, "toe": -24.5}
    null = NullModel({"measured": 3, "toe": 3}, {"measured": 1.0, "toe": 1.0}, n_features=5)
    rolling = viewed("rolling_resistance", 0.0171, 0.0187, chi2=chi2)
    verdict, ranked = judge([rolling, viewed("particle_crushing", 0.0132, 0.0154)], e0, floor,
                            3, null)
    assert verdict == "rolling_resistance"
    assert "features -24.5" in ranked[0].why
    worse = viewed("rolling_resistance", 0.0400, 0.0320, chi2=chi2)
    verdict, ranked = judge([worse], e0, floor, 3, null)
    assert verdict == "none" and "not below" in ranked[0].why


def test_a_realisation_has_the_shapes_its_pair_misfits_spread_by():
    """m = 2 mean(d^2)^2 / var(d^2): misfits drawn as sigma chi2_m / m give back m; nu
    is floor^2 over sigma_pack^2 / m + sigma_lab^2 / n_eff."""
    rng = np.random.default_rng(3)
    for m in (1, 4, 12):
        d = 0.01 * np.sqrt(rng.chisquare(m, size=4000) / m)
        assert realisation_shapes(d, 500) == pytest.approx(m, rel=0.15)
    assert realisation_shapes(d, 5) == 5                # at most the lab's points
    assert realisation_shapes(d[:2], 500) == 1.0        # too few pairs: one shape
    assert misfit_dof(4, 0.01, 0.0, 500) == pytest.approx(4)          # packing alone
    assert misfit_dof(4, 0.0, 0.01, 500) == pytest.approx(500)        # lab noise alone
    assert misfit_dof(4, 0.01, 0.01, 400) == pytest.approx(2e-4 / (0.25e-4 + 0.25e-6))


def test_the_rule_names_an_effect_on_controls_at_its_stated_false_positive_rate():
    """Controls drawn from the null the rule assumes (nu (error / floor)^2 ~ chi2_nu for
    the baseline and for each of three one-parameter candidates), judged by judge: an
    effect is named in LEVEL of them within sampling error, and false_positive_rate says
    so; a fall far beyond the null's is named, with how rare it is."""
    rng = np.random.default_rng(11)
    nu, floor, n = 4.0, 0.02, 1500
    names = ("wall_friction", "contact_plasticity", "particle_crushing")
    named = 0
    for _ in range(n):
        e0 = floor * math.sqrt(rng.chisquare(nu) / nu)
        cands = [cand(name, floor * math.sqrt(rng.chisquare(nu) / nu)) for name in names]
        named += judge(cands, e0, floor, nu)[0] not in ("none", "unexplained")
    se = math.sqrt(LEVEL * (1 - LEVEL) / n)
    assert named / n == pytest.approx(LEVEL, abs=4 * se)
    null = NullModel({"measured": nu}, {"measured": 1.0})
    cands = [cand(name, 0.02) for name in names]
    assert false_positive_rate(cands, null) == pytest.approx(LEVEL, abs=0.005)
    verdict, ranked = judge([cand("wall_friction", 0.005)] + cands[1:], 0.06, floor, nu)
    assert verdict == "wall_friction" and ranked[0].judgement.p < 0.001
    assert "noise alone falls this far in 0.0% of controls" in ranked[0].why


def named(name, aic, added=1):
    """A candidate the rule names, with its IC change, scored in the measured view."""
    return replace(cand(name, 0.01, added=added), judgement=Judgement(
        aic, True, "", "measured", {}, 0.02, 0.01, {}))


def test_a_verdict_within_only_its_own_models_floor_says_so():
    """A fit leaving 6 % against a baseline floor of 1.28 %, named because its own model's
    realisations scatter by 4.33 % (at least 3.19 %): the words give the floors; a fit
    within twice the baseline's floor, or judged in it, adds nothing."""
    def diag(after, own, low):
        c = Candidate("preloading", Fit(0.1156, after), Evidence(
            own_floors={"measured": own}, own_floors_low={"measured": low}),
            Judgement(-45.8, True, "", "measured", {}, 0.1156, after, {}))
        return Diagnosis("preloading", {"error": 0.1156, "parameters": {}}, [c],
                         {"floor": 0.0128, "views": {"measured": {"floor": 0.0128}}}, [],
                         0, 0, 0.0).verdict_lines()
    [words] = [x for x in diag(0.0600, 0.0433, 0.0319) if "own model's floor" in x]
    assert "it leaves 6.00%, 4.7 x the baseline's floor of 1.28%" in words
    assert "3.4 times" in words and "4.33%, at least 3.19%" in words
    assert not any("own model's floor" in x for x in diag(0.0200, 0.0433, 0.0319))
    assert not any("own model's floor" in x for x in diag(0.0785, 0.0100, 0.0100))


def test_a_fit_is_not_made_to_close_the_gap_by_an_irreproducible_model():
    """What a fit may leave is twice the lower confidence bound of its own model's floor
    (its IC still in the point estimate): 7.85 % is beyond twice 3.19 % and is refused
    for it, whatever its IC; the same floor measured on many packings (bound 4.33 %)
    lets it through. of_model's bound is at most the estimate and grows to it with the
    misfits measured."""
    own = Evidence(own_floors={"measured": 0.0433}, own_floors_low={"measured": 0.0319})
    c = Candidate("preloading", Fit(0.1156, 0.0785), own)
    verdict, [j] = judge([c], 0.1156, 0.0128, 6.0)
    assert verdict == "unexplained" and not j.significant and j.judgement.short_of_floor
    assert "x its floor of 3.19% (its own model's 4.33% at least" in j.why
    sure = replace(c, evidence=replace(own, own_floors_low={"measured": 0.0433}))
    assert judge([sure], 0.1156, 0.0128, 6.0)[0] == "preloading"
    floor = NoiseFloor(0.005, 0.0, {"measured": 0.01}, {"measured": 0.0112}, {}, {}, {}, 0, 2,
                       100.0, {}, {"measured": 5.0}, {"measured": 6.0})
    few, many = [0.06, 0.062], [0.06, 0.062] * 20
    point = floor.of_model({"measured": few})["measured"]
    low_few = floor.of_model({"measured": few}, low=LEVEL)["measured"]
    low_many = floor.of_model({"measured": many}, low=LEVEL)["measured"]
    assert low_few < low_many < point
    assert low_many == pytest.approx(point, rel=0.1)


def test_two_equally_good_candidates_are_told_apart_only_in_level_of_labs():
    """Two fits explaining the lab equally well: their IC changes share the baseline's
    terms and differ by w (X_A - X_B) + chi2 features - lab noise gained, X ~ chi2_m, as
    the null model says. rivals reports the second beside the first in 1 - LEVEL of such
    labs; a candidate far behind the first, or one the rule does not name, is not."""
    rng = np.random.default_rng(5)
    m, w, nf, n = 3.0, 0.8, 5, 3000
    null = NullModel({"measured": m}, {"measured": w}, n_features=nf)
    apart = 0
    for _ in range(n):
        ic = [-40 + w * rng.chisquare(m) + rng.chisquare(nf) - (1 - w) * rng.chisquare(1) + 2
              for _ in range(2)]
        ranked = sorted([named("bedding", ic[0]), named("rolling_resistance", ic[1])],
                        key=lambda c: c.aic)
        apart += not rivals(ranked, null)
    se = math.sqrt(LEVEL * (1 - LEVEL) / n)
    assert apart / n == pytest.approx(LEVEL, abs=4 * se)
    ranked = [named("bedding", -16.2), named("rolling_resistance", -13.8)]
    [r] = rivals(ranked, null)
    assert r.effect == "rolling_resistance" and r.p > 0.5
    diag = Diagnosis("bedding", {"error": 0.02, "parameters": {}}, ranked, {"floor": 0.01},
                     [], 0, 0, 0.0, rivals=[r])
    [words] = [x for x in diag.verdict_lines() if "not told apart" in x]
    assert "rolling_resistance (IC change -13.8, 2.4 above" in words
    assert diag.to_json()["not_told_apart"] == [r.to_json()]
    assert rivals([named("wall_friction", -321.9), named("rolling_resistance", -16.4)],
                  null) == []
    unnamed = replace(named("preloading", -15.0), judgement=replace(
        named("preloading", -15.0).judgement, significant=False))
    assert rivals([named("bedding", -16.2), unnamed], null) == []
    assert rivals([unnamed, named("bedding", -16.2)], null) == []     # no verdict, no rival


def test_rivals_are_told_whether_a_lateral_stress_measurement_would_separate_them():
    """K0 on first loading (above 0.2 x its peak, the unload ignored) from the lateral
    stress: rivals 0.10 apart against packings 0.01 apart are told apart, 0.01 apart not."""
    from liggghts_oedo.effects.signatures import first_loading_k0
    from liggghts_oedo.inference.diagnose.features import k0_contrast

    def with_k0(k0):
        c = stand_in_curve(30e9)
        return c.assign(lateral_stress_MPa=k0 * c["axial_stress_MPa"])
    c = with_k0(0.45)
    c.loc[c.index[-40:], "lateral_stress_MPa"] = 0.0     # later branches do not count
    assert first_loading_k0(c) == pytest.approx(0.45)
    assert first_loading_k0(stand_in_curve(30e9)) is None
    packings = [with_k0(k) for k in (0.45, 0.46, 0.44)]
    far = k0_contrast("bedding", with_k0(0.45), "rolling_resistance", with_k0(0.35), packings)
    assert "0.450 with bedding, 0.350 with rolling_resistance" in far
    assert "would tell them apart (7.1 standard errors)" in far
    near = k0_contrast("bedding", with_k0(0.45), "preloading", with_k0(0.44), packings)
    assert "would not tell them apart either" in near
    assert k0_contrast("bedding", stand_in_curve(30e9), "preloading", with_k0(0.44),
                       packings) == ""


def test_k0_counts_in_the_features_only_for_a_lab_that_measured_the_lateral_stress(tmp_path):
    """A K0 cell's lab adds K0 to every candidate's feature chi2 and to the features the
    null counts; a lab without the lateral stress counts what it counted before."""
    from liggghts_oedo.inference.diagnose.features import feature_chi2, feature_misses

    def with_k0(c, k0):
        return c.assign(lateral_stress_MPa=k0 * c["axial_stress_MPa"])
    model = with_k0(stand_in_curve(30e9), 0.50)
    model["bottom_stress_MPa"] = 0.9 * model["axial_stress_MPa"]
    lab = stand_in_curve(30e9)
    lab["bottom_stress_MPa"] = 0.9 * lab["axial_stress_MPa"]
    scales = {"bottom_top_ratio": 0.02, "K0": 0.02}
    blind = curve_features(lab)
    assert blind["K0"] is None
    assert len(feature_misses(blind, scales, model)) == 1        # the bottom/top ratio
    assert feature_chi2(blind, scales, model) == pytest.approx(0.0, abs=1e-12)
    k0_cell = curve_features(with_k0(lab, 0.30))
    assert k0_cell["K0"] == pytest.approx(0.30)
    assert len(feature_misses(k0_cell, scales, model)) == 2
    assert feature_chi2(k0_cell, scales, model) == pytest.approx(((0.30 - 0.50) / 0.02) ** 2)
    meta = {**META, "columns": {**META["columns"], "lateral_stress_MPa": "MPa"}}
    k0_lab = read_lab(write_lab(tmp_path / "lab", strain=lab["axial_strain"],
                                stress=lab["axial_stress_MPa"], meta=meta,
                                extra={"lateral_stress_MPa": 0.3 * lab["axial_stress_MPa"]}))
    words = failures_in_words(compare(model, k0_lab), k0_lab, model, 0.01)
    assert "K0 on first loading 0.500, lab 0.300" in words
    assert not any("K0" in w for w in failures_in_words(compare(model, k0_lab), k0_lab,
                                                        with_k0(stand_in_curve(30e9), 0.31),
                                                        0.01))


def test_feature_evidence_counts_a_feature_only_where_the_fit_moved_it():
    eff = CATALOGUE["wall_friction"]             # declares bottom_top_ratio: -1
    residual = {"bottom_top_ratio": -0.40}
    scales = {"bottom_top_ratio": 0.02}
    z, note = feature_evidence(eff, residual, scales, {"bottom_top_ratio": 1.0},
                               {"bottom_top_ratio": 0.62})
    assert z == pytest.approx(20.0) and "bottom_top_ratio" in note
    z, _ = feature_evidence(eff, residual, scales, {"bottom_top_ratio": 1.0},
                            {"bottom_top_ratio": 0.95})          # the fit did not follow
    assert z == 0.0


def test_feature_misfit_counts_the_effects_features_in_packing_scatters():
    lab = stand_in_curve(30e9)
    lab["bottom_stress_MPa"] = 0.6 * lab["axial_stress_MPa"]
    model = stand_in_curve(30e9)
    model["bottom_stress_MPa"] = 0.8 * model["axial_stress_MPa"]
    lab_feats, scales = curve_features(lab), {"bottom_top_ratio": 0.02}
    wall = CATALOGUE["wall_friction"]
    assert feature_misfit(wall, lab_feats, scales, model) == pytest.approx(10.0 ** 2)
    model["bottom_stress_MPa"] = 0.6 * model["axial_stress_MPa"]
    assert feature_misfit(wall, lab_feats, scales, model) == pytest.approx(0.0, abs=1e-12)
    # an effect that declares no feature, or a lab that lacks it, adds nothing
    assert feature_misfit(CATALOGUE["size_dependent_stiffness"], lab_feats, scales, model) == 0.0
    assert feature_misfit(wall, curve_features(stand_in_curve(30e9)), scales, model) == 0.0


def test_a_porosity_no_packing_friction_reaches_is_said_in_words():
    ps = SimpleNamespace(porosity=0.4508, target=0.4720, value=1.1, trials=[0] * 4)
    words = porosity_unmatched(ps)
    assert "0.4508" in words and "1.1" in words and "4 packings" in words and "loose" in words
    assert porosity_unmatched(SimpleNamespace(porosity=0.470, target=0.472, value=0.3,
                                              trials=[0])) is None


def test_a_modulus_on_its_search_bound_is_said_in_words():
    case = Case.load(SMALL_CASE)                      # 25 GPa: bounds 5-125 GPa
    par = make_parameter(case, E_KEY)
    low = modulus_at_bound(5.05e9, par, 25e9)
    assert "lower search bound" in low and "5.05 GPa" in low and "0.2 x" in low
    assert "upper search bound" in modulus_at_bound(124e9, par, 25e9)
    assert modulus_at_bound(30e9, par, 25e9) is None


def test_an_unknown_effect_names_the_closest(tmp_path):
    lab = stand_in_lab(tmp_path)
    with pytest.raises(DiagnosisError, match="did you mean 'wall_friction'"):
        diagnose(lab, Case.load(SMALL_CASE), ["wall_fricton"])


def test_a_candidate_is_asked_to_reach_the_floor_of_its_own_model():
    """Crushing: every packing breaks its own grains, so the truth itself missed another
    packing's curve by 9.65 % (a pair misfit: a scatter of 6.8 %, 7.36 % with the lab's
    2.77 % noise) against the baseline's floor of 3.12 %. A crushing fit leaving 2.6 of
    the baseline's floors is refused for that alone (short_of_floor); judged in its own
    model's floor it is named. On the Hooke lab a crushing fit took 11.56 % to 8.92 %
    with an own floor of 8.57 %: a fall its own scatter gives by luck, not named. A
    larger own floor never lowers what is asked."""
    e0 = {"measured": 0.2399, "toe": 0.1445}
    floor = {"measured": 0.0312, "toe": 0.0288}
    crushing = viewed("particle_crushing", 0.0826, 0.0900)
    verdict, [judged] = judge([crushing], e0, floor, dof=3)
    assert verdict == "unexplained" and judged.judgement.short_of_floor
    assert "2.6 x its floor of 3.12%" in judged.why
    # its lower bound on two packings of three shapes each: 6.8 % x sqrt(6 / 12.6), with
    # the lab's noise
    own = replace(crushing, evidence=replace(crushing.evidence,
                                             own_floors={"measured": 0.0736, "toe": 0.0700},
                                             own_floors_low={"measured": 0.0545, "toe": 0.052}))
    verdict, [judged] = judge([own], e0, floor, dof=3)
    assert verdict == "particle_crushing" and not judged.judgement.short_of_floor
    assert own.floor_in("measured", 0.0312) == 0.0736
    hooke = viewed("particle_crushing", 0.0892, 0.0174,
                   own_floors={"measured": 0.0857, "toe": 0.0800})
    verdict, [judged] = judge([hooke], {"measured": 0.1156, "toe": 0.0209},
                              {"measured": 0.0144, "toe": 0.0122}, dof=3)
    assert verdict == "none" and judged.aic > -5 and "not below" in judged.why
    assert own.floor_in("toe", 0.0288) == 0.0700 and own.floor_in("x", 0.0288) == 0.0288
    assert own.floor_in("measured", 0.2) == 0.2
    # refused for its signature as well: not short of the floor alone, no runs asked
    vetoed = viewed("particle_crushing", 0.0826, 0.0900, sig=-0.9, sig_z=-3.0)
    assert not judge([vetoed], e0, floor, dof=3)[1][0].judgement.short_of_floor


def test_own_floors_are_measured_for_the_singles_short_of_the_floor_alone(monkeypatch):
    """with_own_floors asks own_floors only of singles the rule refuses for what they
    leave, puts the result in their evidence, counts the compressions and logs each."""
    import liggghts_oedo.inference.diagnose.run as run
    e0 = {"measured": 0.2399, "toe": 0.1445}
    floor = {"measured": 0.0312, "toe": 0.0288}
    cands = judge([viewed("particle_crushing", 0.0826, 0.0900),
                   viewed("wall_friction", 0.2395, 0.1444),
                   viewed("particle_crushing+bedding", 0.0800, 0.0900, added=2)],
                  e0, floor, dof=3)[1]
    asked, said = [], []
    monkeypatch.setattr(run, "own_floors",
                        lambda c, fitter: (asked.append(c.effect)
                                           or ({"measured": 0.0736, "toe": 0.07},
                                               {"measured": 0.0545, "toe": 0.052}, 2)))
    fitter = SimpleNamespace(log=said.append, floor=SimpleNamespace(floors=floor))
    out, spent = run.with_own_floors(cands, fitter, None)
    assert asked == ["particle_crushing"] and spent == 2
    got = {c.effect: c.evidence.own_floors for c in out}
    assert got == {"particle_crushing": {"measured": 0.0736, "toe": 0.07}, "wall_friction": {},
                   "particle_crushing+bedding": {}}
    assert said == ["  particle_crushing: the floor of its own model in the measured view "
                    "7.36%, at least 5.45% (the baseline's 3.12%)", "  particle_crushing: the "
                    "floor of its own model in the toe view 7.00%, at least 5.20% (the "
                    "baseline's 2.88%)"]
    assert judge(out, e0, floor, dof=3)[0] == "particle_crushing"
    # a named candidate with a lower IC: the short one could not change the verdict
    named = judge(cands + [viewed("contact_plasticity", 0.040, 0.040)], e0, floor, dof=3)[1]
    asked.clear()
    assert run.with_own_floors(named, fitter, None)[1] == 0 and asked == []


class StandInObjective:
    """A candidate's objective without LIGGGHTS: each run's curve is a stand-in whose
    plastic part is set by its packing seed (another packing, another curve)."""

    def __init__(self, plastic_of_seed):
        self.plastic_of_seed, self.history, self.rejected = plastic_of_seed, [], {}

    @property
    def compressions(self):
        return len(self.history)

    def evaluate(self, vals):
        curve = stand_in_curve(vals[E_KEY], self.plastic_of_seed(vals.get("packing.seed")))
        ev = SimpleNamespace(values=dict(vals), result=SimpleNamespace(curve=curve))
        self.history.append(ev)
        return ev

    def evaluate_each(self, batch, on_failure=None):
        return [self.evaluate(v) for v in batch]


@pytest.mark.parametrize("scatter", [0.0, 0.3])
def test_own_floors_profile_the_fit_on_the_other_packings(tmp_path, monkeypatch, scatter):
    """own_floors remakes the candidate's fitted run on each seed packing and profiles it
    against that run in both views: packings that give the same curve leave the
    baseline's floor; packings that differ raise it, and their runs are counted."""
    import liggghts_oedo.inference.diagnose.run as run
    lab = stand_in_lab(tmp_path, E_true=30e9)
    seeds = [{"packing.seed": 2000}, {"packing.seed": 3000}]
    import liggghts_oedo.inference.diagnose.fit as fit
    monkeypatch.setattr(fit, "candidate_objective", lambda *a: StandInObjective(
        lambda seed: 0.0 if seed is None else scatter * (seed / 1000 - 1)))
    floor = SimpleNamespace(lab=0.003, packing={"measured": 0.01, "toe": 0.008},
                            floors={"measured": 0.0104, "toe": 0.0085},
                            shapes={"measured": 3.0, "toe": 3.0})
    floor.of_model = lambda m, low=None: NoiseFloor.of_model(floor, m, low)
    fitter = SimpleNamespace(base=SimpleNamespace(case=Case.load(SMALL_CASE),
                                                  seed_values=seeds),
                             lab=lab, runner=None, log=lambda *a: None, floor=floor,
                             profiles=SimpleNamespace(exponent=-2 / 3))
    key = "effects.contact_plasticity.plasticity_ratio"
    c = judge([viewed("contact_plasticity", 0.05, 0.05, fits={
        v: ViewFit({E_KEY: 30e9, key: 0.3}, run_modulus=30e9) for v in ("measured", "toe")})],
        {"measured": 0.2, "toe": 0.2}, floor.floors, dof=3)[1][0]
    got, low, spent = run.own_floors(c, fitter)
    assert spent == 2 and set(got) == {"measured", "toe"}
    assert all(low[v] <= got[v] for v in got)
    if scatter == 0.0:
        assert got == {"measured": pytest.approx(0.0104, abs=1e-4),
                       "toe": pytest.approx(0.0085, abs=1e-4)}
    else:
        assert got["measured"] > 0.02 and got["toe"] > 0.02, got
    assert run.own_floors(replace(c, effect="apparatus_compliance"), fitter) == ({}, {}, 0)


def test_the_floor_of_a_model_takes_the_larger_packing_scatter():
    f = SimpleNamespace(lab=0.003, packing={"measured": 0.01, "toe": 0.02})
    got = NoiseFloor.of_model(f, {"measured": [0.05 * math.sqrt(2)], "toe": [0.001], "x": []})
    assert got == {"measured": pytest.approx(math.hypot(0.003, 0.05)),
                   "toe": pytest.approx(math.hypot(0.003, 0.02))}


def test_a_candidate_fitted_to_its_off_value_is_no_verdict():
    """A wall friction fitted to 0 is the baseline at another modulus: what it gains is
    a luckier realisation, no verdict."""
    e0 = {"measured": 0.0774, "toe": 0.0155}
    floor = {"measured": 0.0113, "toe": 0.0098}
    wall = viewed("wall_friction", 0.0202, 0.0189,
                  parameters={"effects.wall_friction.friction": 0.0})
    verdict, ranked = judge([wall], e0, floor, dof=3)
    assert verdict == "none" and "off value" in ranked[0].why
    wall = viewed("wall_friction", 0.0202, 0.0189,
                  parameters={"effects.wall_friction.friction": 0.2755})
    assert judge([wall], e0, floor, dof=3)[0] == "wall_friction"


def test_a_judged_profile_stays_near_its_run_and_says_when_it_hits_the_edge():
    prof = Profiles(None, -2 / 3, (1e9, 1e11), local=1.25)
    assert prof.span_of(20e9) == pytest.approx((16e9, 25e9))
    assert prof.span_of(1.1e9) == pytest.approx((1e9, 1.375e9))
    run = SimpleNamespace(values={E_KEY: 20e9})
    assert prof.at_edge(run, 24.99e9) and prof.at_edge(run, 16.01e9)
    assert not prof.at_edge(run, 22e9)
    assert not Profiles(None, -2 / 3, (1e9, 1e11)).at_edge(run, 60e9)


def test_the_next_strength_is_the_predicted_minimum_at_its_nearest_runs_modulus():
    E = {GRID[0]: 10e9, GRID[1]: 20e9, GRID[2]: 40e9}
    # the curve alone: error^2 a parabola with its minimum at 0.6
    rows = [(u, math.sqrt(0.01 + (u - 0.6) ** 2), E[u], {}) for u in GRID]
    [(u, E_next)] = next_strength(rows, 0.0, 1 / 3)
    assert u == pytest.approx(0.6, abs=0.005)
    assert E_next == 20e9                       # the modulus the run at 0.5 was made at
    # a failed run (inf) is left out; a worse rerun at one strength does not count
    rows2 = rows + [(0.9, float("inf"), 5e9, {}), (GRID[1], 1.0, 1e9, {})]
    assert flat(next_strength(rows2, 0.0, 1 / 3)) == pytest.approx([u, E_next])
    # a softening effect: at the middle strength the run at the case's 25 GPa beat the
    # one at the baseline's 9.2 GPa, at the top strength the other way round; the next
    # run, just above the middle, goes at 25 GPa, not a modulus interpolated between
    rows3 = [(GRID[1], 0.100, 25e9, {}), (GRID[1], 0.202, 9.17e9, {}),
             (GRID[2], 0.232, 9.17e9, {}), (GRID[2], 0.411, 25e9, {}),
             (GRID[0], 0.30, 25e9, {})]
    [(u, E_next)] = next_strength(rows3, 0.0, 1 / 3)
    assert GRID[1] + 0.03 < u < GRID[1] + 0.08 and E_next == 25e9


def test_a_round_that_promises_less_than_one_runs_scatter_is_not_run():
    """error^2 = 0.02^2 + (u - 0.6)^2 / 100: the best grid run (u = 1/2) is at 2.02 %,
    the predicted best (u = 0.6) at 2.00 %: a promise of 0.02 %. A run there is a
    lottery ticket when a run scatters by 0.5 % (its outcome is the packing's, not the
    strength's); at 0.01 % scatter the promise is worth a run."""
    rows = [(u, math.sqrt(0.02 ** 2 + (u - 0.6) ** 2 / 100), 20e9, {}) for u in GRID]
    assert next_strength(rows, 0.0, 1 / 3, min_gain=0.005) == []
    [(u, _)] = next_strength(rows, 0.0, 1 / 3, min_gain=0.0001)
    assert u == pytest.approx(0.6, abs=0.005)
    # a steep objective promises much (10 % at the best grid run, half that predicted
    # nearer 0.6) and is run at any realistic scatter
    steep = [(u, math.sqrt(0.01 ** 2 + (u - 0.6) ** 2), 20e9, {}) for u in GRID]
    [(u, _)] = next_strength(steep, 0.0, 1 / 3, min_gain=0.005)
    assert 0.53 < u <= 0.6


def test_a_feature_that_moves_steadily_places_the_strength_where_the_curve_cannot():
    """Contact plasticity: the curve error is flat at the grid's middle
    and both ends nearly equal, while the permanent strain ratio, moving steadily with
    the strength, crosses the lab's value at 0.63: the prediction goes there."""
    lab, scatter = 0.869, 0.025
    psr = {GRID[0]: 0.676, GRID[1]: 0.808, GRID[2]: 0.924}
    err = {GRID[0]: 0.058, GRID[1]: 0.036, GRID[2]: 0.034}
    rows = [(u, err[u], 25e9, {"permanent_strain_ratio": (lab - psr[u]) / scatter})
            for u in GRID]
    [(u, _)] = next_strength(rows, 0.0117 ** 2, 1 / 3)
    cross = GRID[1] + (lab - psr[GRID[1]]) / (psr[GRID[2]] - psr[GRID[1]]) * (1 / 3)
    assert u == pytest.approx(cross, abs=0.01)


def test_the_next_strength_looks_beyond_the_grid_and_stops_on_a_run():
    # the feature crosses the lab beyond the lowest strength: up to one spacing beyond
    rows = [(u, 0.02, 20e9, {"f": (u - 0.05) * 10}) for u in GRID]
    [(u, E)] = next_strength(rows, 1.0, 1 / 3)
    assert u == pytest.approx(0.05, abs=0.005) and E == pytest.approx(20e9)
    # the predicted best on a run: nothing more to run
    rows = [(u, 0.02, 20e9, {"f": (u - GRID[1]) * 10}) for u in GRID]
    assert next_strength(rows, 1.0, 1 / 3) == []
    assert next_strength([], 1.0, 1 / 3) == []
    # one run: nowhere better to go
    assert next_strength([(0.5, 0.02, 2e9, {})], 0.0, 1 / 3) == []


def test_a_failed_run_keeps_the_next_strength_off_its_side_and_tilts_nothing():
    """Crushing whose lowest grid strength collapsed, the features of the two that
    finished pointing below them. The collapse owns the strengths nearer to it than to
    a finished run: the next run goes to the edge of that, not into it."""
    done = [(u, err, 10e9, {"stiffness_growth": z}) for u, err, z in
            [(GRID[1], 0.20, 4.0), (GRID[2], 0.22, 8.0)]]
    [(u, _)] = next_strength(done, 0.02 ** 2, 1 / 3)
    assert u < GRID[1] - 0.1                  # without the failure: toward the collapse
    [(u, _)] = next_strength(done, 0.02 ** 2, 1 / 3, failed=[GRID[0]])
    assert u == pytest.approx((GRID[0] + GRID[1]) / 2, abs=0.005)
    # the curve alone, its best at the middle and a shallow rise above: a failure made
    # up as twice the worst error would move the parabola's minimum above the best run;
    # left out, it stays there (a prediction on the run: nothing to run)
    curve = [(GRID[1], 0.10, 25e9, {}), (GRID[2], 0.23, 25e9, {})]
    assert next_strength(curve, 0.0, 1 / 3, failed=[GRID[0]]) == []
    [(u, _)] = next_strength(curve + [(GRID[0], 0.46, 25e9, {})], 0.0, 1 / 3)
    assert u > GRID[1] + 0.03


def test_a_grid_at_the_cases_modulus_follows_a_softened_baseline_and_a_stiffened_one_if_asked():
    """The baseline bent its modulus from the case's 25 GPa up to 39.7 GPa (a missing
    stiffening): a grid at 39.7 GPa whose best run (in either view) has its best modulus
    beyond a profile's reach back toward 25 GPa asks for the grid there too; one whose best
    runs stay near 39.7 GPa, or go further up, does not; a grid whose runs all failed
    does. Bent down to 11 GPa (a missing softening, which a fixed-fabric profile does not
    bring back): the grid at 25 GPa is run whatever the first grid's profiles say (seen: a
    crushing lab's best run lay at 29.7 GPa while the grid at 11 GPa pointed nowhere)."""
    key = "effects.wall_friction.friction"

    def search(best_E):          # (measured, toe) best modulus of the best run
        def choose(ev, view):
            best = ev.values[key] == 0.3
            return (best_E[VIEWS.index(view)] if best else ev.values[E_KEY],
                    0.01 if best else 0.05)
        return StrengthSearch("wall_friction", key, None, None, choose, choose)

    def runs(E):
        return [SimpleNamespace(values={key: f, E_KEY: E}) for f in (0.1, 0.3, 0.5)]
    assert search((29e9, 38e9)).wants_case_modulus(runs(39.7e9), 39.7e9, 25e9)
    assert search((38e9, 30e9)).wants_case_modulus(runs(39.7e9), 39.7e9, 25e9)
    assert not search((33e9, 36e9)).wants_case_modulus(runs(39.7e9), 39.7e9, 25e9)
    assert not search((60e9, 60e9)).wants_case_modulus(runs(39.7e9), 39.7e9, 25e9)
    assert search((33e9, 36e9)).wants_case_modulus([], 39.7e9, 25e9)
    assert search((11e9, 11e9)).wants_case_modulus(runs(11e9), 11e9, 25e9)


def test_nearly_equal_runs_of_the_two_views_are_run_once():
    out = merged([(0.60, 20e9), (0.62, 20e9 * 1.21), (0.9, 5e9)])
    assert flat(out) == pytest.approx([0.61, 22e9, 0.9, 5e9])
    assert merged([]) == []
    # asked at moduli beyond a profile's reach of each other: two runs
    assert flat(merged([(0.5, 9.2e9), (0.52, 25e9)])) == pytest.approx([0.5, 9.2e9, 0.52, 25e9])


def test_a_candidate_run_stops_at_twice_the_labs_strain_but_not_below_five_percent():
    case = Case.load(SMALL_CASE)
    assert case["test.max_strain"] == pytest.approx(0.3)
    lab = SimpleNamespace(curve=pd.DataFrame({"axial_strain": [0.0, 0.04, 0.0665, 0.05]}))
    assert with_strain_limit(case, lab)["test.max_strain"] == pytest.approx(0.133)
    lab.curve["axial_strain"] *= 0.1                       # a stiff lab: the floor holds
    assert with_strain_limit(case, lab)["test.max_strain"] == pytest.approx(0.05)
    lab.curve["axial_strain"] *= 100                       # a soft lab: the case's own limit
    assert with_strain_limit(case, lab) is case


def test_the_packings_a_candidate_grid_needs_are_packed_ahead_as_its_runs_will_ask():
    """While the baseline's modulus search runs one compression at a time, an idle
    worker packs the grids of the candidates that change the packing: those packings
    must be the ones the candidate's runs look up later, at whatever modulus."""
    submitted, priorities = [], []
    executor = SimpleNamespace(jobs=2, submit=lambda fn, job, priority=0: (
        submitted.append(job), priorities.append(priority)))
    lab = SimpleNamespace(curve=pd.DataFrame({"axial_stress_MPa": [0.0, 12.0, 30.0]}))
    case = Case.load(DIAGNOSIS_CASE)
    obj = LabObjective(case, None, None, None, executor)
    c, key, par = strength_parameter("rolling_resistance", case, lab)
    obj.pack_ahead(grid_values(par, key), case=c)
    assert len(submitted) == len(GRID)
    assert priorities == [PACK_AHEAD_PRIORITY] * len(GRID) and PACK_AHEAD_PRIORITY < 0
    # the candidate's grid: at the calibrated modulus, with its strain limit
    later = c.with_values({"particle.youngs_modulus": 9.2e9, "test.max_strain": 0.07})
    for job, g in zip(submitted, grid_values(par, key)):
        assert job.case.effects["rolling_resistance"]["coefficient"] == g[key]
        assert pack_definition(job.case) == pack_definition(later.with_values(g))
    assert len({json.dumps(pack_definition(j.case), sort_keys=True) for j in submitted}) == 3
    # with one worker nothing is packed ahead: it would only serialise the same work
    assert LabObjective(case, None, None, None, SimpleNamespace(jobs=1)).pack_ahead(
        grid_values(par, key), case=c) == []


def test_the_add_effect_command_of_a_verdict_writes_its_fitted_parameters(tmp_path):
    params = {"particle.youngs_modulus": 20.86e9,
              "effects.size_dependent_stiffness.exponent": 0.7542,
              "effects.size_dependent_stiffness.reference_size": 1.183e-3}
    cmd = add_effect_command("size_dependent_stiffness", params)
    case = tmp_path / "case.toml"
    shutil.copy(SMALL_CASE, case)
    argv = shlex.split(cmd)
    assert argv[:3] == ["liggghts-oedo", "add-effect", "CASE"]
    main(["add-effect", str(case)] + argv[3:])
    eff = Case.load(case).effects["size_dependent_stiffness"]
    assert eff["exponent"] == pytest.approx(0.7542)
    assert eff["reference_size"] == pytest.approx(1.183e-3)


def test_a_pair_counts_only_where_it_beats_its_first_effect_by_the_rules_margin():
    """A+B against A alone: the same rule, A the baseline; a pair that gains little over
    A is no verdict, and A is."""
    e0, floor = {"measured": 0.08, "toe": 0.08}, {"measured": 0.01, "toe": 0.01}
    single = viewed("wall_friction", 0.019, 0.019)
    close = viewed("wall_friction+bedding", 0.0187, 0.0187, added=2)
    verdict, ranked = judge([single, close], e0, floor, 3)
    assert verdict == "wall_friction"
    pair = next(c for c in ranked if c.effect == "wall_friction+bedding")
    assert not pair.significant and "below wall_friction alone" in pair.why
    far = viewed("wall_friction+bedding", 0.004, 0.004, added=2)
    assert judge([single, far], e0, floor, 3)[0] == "wall_friction+bedding"
    assert add_effect_command("wall_friction+bedding", {
        "effects.wall_friction.friction": 0.3, "effects.bedding.strain": 2e-3}) == (
        "liggghts-oedo add-effect CASE wall_friction --set friction=0.3 && "
        "liggghts-oedo add-effect CASE bedding --set strain=0.002")


def test_a_pair_of_curve_effects_is_fitted_on_the_runs_without_a_compression(tmp_path):
    """A lab with a compliant frame and bedding both: apparatus compliance at its own fit,
    bedding fitted on top of it on the baseline's run, recovers the bedding strain and
    takes the error to about zero, with no run."""
    case = Case.load(SMALL_CASE)
    like = stand_in_lab(tmp_path)
    bare = stand_in_curve(30e9)
    on = case.with_effect("apparatus_compliance", {"modulus": 4e8}).with_effect(
        "bedding", {"strain": 2e-3})
    truth = CATALOGUE["bedding"].postprocess(CATALOGUE["apparatus_compliance"].postprocess(
        bare, on, on.effects["apparatus_compliance"]), on, on.effects["bedding"])
    lab = curve_as_lab(truth, like, "lab")
    run = SimpleNamespace(values={E_KEY: 30e9}, result=SimpleNamespace(curve=bare),
                          comparison=None, run_dir=tmp_path / "run")
    key = "effects.apparatus_compliance.modulus"
    a = viewed("apparatus_compliance", 0.02, 0.02, fits={
        v: ViewFit({E_KEY: 30e9, key: 4e8}) for v in ("measured", "toe")})
    fit = fit_pair(a, "bedding", case.with_values({E_KEY: 30e9}), lab, None, [run], 0.05, 30e9)
    assert fit.runs == 0 and fit.added_parameters == 2
    assert fit.error_after < 0.003
    assert fit.parameters["effects.bedding.strain"] == pytest.approx(2e-3, rel=0.1)
    assert fit.parameters[key] == 4e8


def test_a_verdict_in_the_plasticity_family_names_its_law_and_the_other_laws_fit():
    """Both laws of contact plasticity are candidates; the one that fits is named, and the
    verdict says how the other law did; the JSON carries each candidate's family."""
    from liggghts_oedo.inference.diagnose import Diagnosis
    verdict, ranked = judge([cand("contact_plasticity", 0.05), cand("hysteretic_plasticity", 0.02),
                             cand("wall_friction", 0.2)], e0=0.30, floor=0.02, dof=5)
    assert verdict == "hysteretic_plasticity"
    diag = Diagnosis(verdict, {"error": 0.30, "parameters": {}}, ranked, {"floor": 0.02}, [],
                     0, 0, 0.0)
    lines = diag.verdict_lines()
    kin = [x for x in lines if "other laws of its family (contact_plasticity)" in x]
    assert len(kin) == 1 and "contact_plasticity 5.00%" in kin[0]
    assert "wall_friction" not in kin[0]
    assert [c["family"] for c in diag.to_json()["ranking"]] == [
        "contact_plasticity", "contact_plasticity", "wall_friction"]


def test_a_verdict_whose_curve_fits_worse_says_its_features_decide_not_a_fall():
    """A candidate named on its declared features while its curve misfits more than the
    baseline's (a rolling resistance on a lab looser than any packing friction makes) is
    not reported as a fall: the verdict says the error rises and what carried it."""
    why = "IC -78.9 in the toe view (curve +1.6, features -82.5, 1 parameter(s))"

    def named(before, after):
        c = Candidate("rolling_resistance", Fit(before, after), Evidence(), Judgement(
            -78.9, True, why, "toe", {"toe": (before, after)}, before, after, {}))
        return Diagnosis("rolling_resistance", {"error": before, "parameters": {}}, [c],
                         {"floor": 0.012}, [], 0, 0, 0.0).verdict_lines()

    worse = named(0.0087, 0.0113)
    assert "falls" not in worse[0] and "rises from 0.87% to 1.13%" in worse[0]
    assert "features decide" in worse[0] and worse[1] == f"  why: {why}"
    better = named(0.0298, 0.0120)
    assert better[0].endswith("the error falls from 2.98% to 1.20% (2.5-fold, toe view)")
    assert not any(x.startswith("  why:") for x in better)


def test_the_baselines_features_come_from_its_best_modulus_curve_in_each_view():
    """The baseline's feature chi2 is taken from the curve its error comes from (its best
    run at its best modulus, per view), as each candidate's is: not from its best raw run,
    another realisation whose features would hand every candidate a chi2 fall for nothing."""
    from liggghts_oedo.inference.diagnose.run import Baseline, baseline_curves
    runs = [SimpleNamespace(name=n, result=SimpleNamespace(curve=f"raw {n}")) for n in "xyz"]
    profiled = {("x", "measured"): 0.05, ("y", "measured"): 0.02, ("z", "measured"): 0.03,
                ("x", "toe"): 0.04, ("y", "toe"): 0.06, ("z", "toe"): 0.01}

    class Prof:
        def __call__(self, ev, view):
            return 30e9, profiled[(ev.name, view)]

        def comparison(self, ev, view):
            return SimpleNamespace(model_curve=f"{ev.name} at its best modulus, {view} view")

    base = Baseline(None, runs, runs[0], None, None, [], [])   # best raw run: x
    curves = baseline_curves(base, Prof())
    assert curves == {"measured": "y at its best modulus, measured view",
                      "toe": "z at its best modulus, toe view"}


def test_a_candidate_that_moves_the_porosity_matches_it_and_a_matched_porosity_is_no_evidence():
    """An effect that declares the initial porosity among its features moves it (rolling
    resistance loosens the pour, a preload densifies the specimen before its record): its
    fit matches the lab's porosity at each strength, on packings of its own. Where the
    baseline's packing friction reached the lab's porosity, what is left of the miss is
    the search's tolerance and enters no signature: 0.003 of it alone would count
    against the preloading candidate."""
    moving = {n for n, e in CATALOGUE.items() if e.moves_porosity}
    assert moving == {"rolling_resistance", "preloading"}
    assert packs_anew("rolling_resistance", None)           # it acts on the packing deck
    assert packs_anew("preloading", 0.44) and not packs_anew("preloading", None)
    assert not packs_anew("wall_friction", 0.44)
    # the baseline matched to 0.003 on the dense side; a little less strain kept after
    # the first unload in the lab, as a preload leaves
    lab = {"initial_porosity": 0.4393, "permanent_strain_ratio": 0.495, "loop_width": None}
    base = {"initial_porosity": 0.4363, "permanent_strain_ratio": 0.500, "loop_width": 0.01}
    free = feature_residual(lab, base)
    assert free["initial_porosity"] == pytest.approx(0.003)
    assert free["loop_width"] is None
    kept = feature_residual(lab, base, matched=("initial_porosity",))
    assert kept["initial_porosity"] is None
    assert kept["permanent_strain_ratio"] == pytest.approx(-0.005)
    pre = CATALOGUE["preloading"]
    assert pre.signature_z(free) < 0 < pre.signature_z(kept)


def test_a_signature_vetoes_a_candidate_only_beyond_noise():
    """A candidate is not fitted when its declared features go against the lab by more
    than noise alone puts them in LEVEL of labs. Lab and baseline are each one packing:
    drawn so, without the effect, the veto falls in 5 % of labs for every signature in the
    catalogue; with the effect it falls more rarely; and the strong preload's record (its
    one feature 0.3 of a packing scatter the wrong way) is fitted, as 3 scatters is not."""
    rng = np.random.default_rng(7)
    n = 20000
    for name, eff in CATALOGUE.items():
        if not eff.signature_features:
            continue
        scales = {f: 0.01 * (k + 1) for k, f in enumerate(eff.signature_features)}
        draws = {f: s * (rng.standard_normal(n) - rng.standard_normal(n))
                 for f, s in scales.items()}
        z = np.array([eff.signature_z({f: d[i] for f, d in draws.items()}, scales)
                      for i in range(n)])
        assert abs(np.mean(z < SIGNATURE_VETO) - LEVEL) < 0.01, name
        shifted = {f: d + eff.signature_features[f] * scales[f] for f, d in draws.items()}
        z1 = np.array([eff.signature_z({f: d[i] for f, d in shifted.items()}, scales)
                       for i in range(n)])
        assert np.mean(z1 < SIGNATURE_VETO) < 0.5 * LEVEL, name
    pre = CATALOGUE["preloading"]
    scale = {"permanent_strain_ratio": 0.03}
    assert not contradicts(pre.signature_z({"permanent_strain_ratio": 0.009}, scale))
    assert contradicts(pre.signature_z({"permanent_strain_ratio": 0.09}, scale))
    assert pre.signature_z({}) == 0.0


ROLLING_KEY = "effects.rolling_resistance.coefficient"


def rolling_porosity(v):
    """A pour that rolling resistance loosens the more, the higher its packing friction."""
    return 0.45 + (0.01 + 0.1 * v[ROLLING_KEY]) * v[PACK_KEY]


class PorosityProbes:
    """The probes a packing-friction search asks for, each with rolling_porosity, and
    the values asked (``probes``)."""

    def __init__(self):
        self.case = Case.load(SMALL_CASE).with_effect("rolling_resistance", {"coefficient": 0.1})
        self.probes = []

    def evaluate_many(self, batch, kind=None):
        self.probes.extend(batch)
        return [SimpleNamespace(result=SimpleNamespace(
            summary={"initial_porosity": rolling_porosity(v)}), pack_dir="pack") for v in batch]


def test_a_candidate_that_acts_on_the_packing_matches_the_labs_porosity_at_each_strength():
    """Rolling resistance loosens a pack the more, the higher the packing friction: each
    strength gets the friction that gives the lab's porosity with it on (found once a
    strength, the moduli sharing it), and its fitted run carries that friction."""
    key, porosity = ROLLING_KEY, rolling_porosity
    obj = PorosityProbes()
    case = obj.case
    batch = [{E_KEY: 25e9, key: 0.0833}, {E_KEY: 25e9, key: 0.25}, {E_KEY: 30e9, key: 0.25}]
    search = StrengthSearch("rolling_resistance", key, make_parameter(case, key), None, None,
                            None, porosity=0.466)
    out = search.packed(obj, batch, log=lambda *a: None)
    assert [abs(porosity(v) - 0.466) <= 0.003 for v in out] == [True] * 3
    assert out[1][PACK_KEY] == out[2][PACK_KEY] < out[0][PACK_KEY]
    assert {v[key] for v in obj.probes} == {0.0833, 0.25}
    assert [{k: v[k] for k in (E_KEY, key)} for v in out] == batch
    # its fit's run is found again at its friction; without a porosity nothing changes
    vf = ViewFit({E_KEY: 27e9, key: 0.25, PACK_KEY: out[1][PACK_KEY]}, run_modulus=25e9)
    runner = SimpleNamespace(store=None, profile=None, executor=None, pack_dir=None)
    lab = SimpleNamespace(curve=pd.DataFrame({"axial_strain": [0.0, 0.05],
                                              "axial_stress_MPa": [0.05, 10.0]}))
    _, vals = fitted_run("rolling_resistance", vf, case, lab, runner)
    assert vals == {E_KEY: 25e9, key: 0.25, PACK_KEY: out[1][PACK_KEY]}
    plain = StrengthSearch("rolling_resistance", key, None, None, None, None)
    assert plain.packed(obj, batch, log=lambda *a: None) == batch


def test_a_rounds_strength_starts_its_packing_friction_where_the_matched_strengths_put_it():
    """A round's strength between two matched ones starts its packing friction where
    their frictions, interpolated in strength, put it: one probe, where the baseline's
    friction (the case's 0.2 here) misses the porosity and takes more."""
    key = ROLLING_KEY
    assert PorosityProbes().case[PACK_KEY] == 0.2

    def searched(grid):
        obj = PorosityProbes()
        search = StrengthSearch("rolling_resistance", key, make_parameter(obj.case, key), None,
                                None, None, porosity=0.466)
        if grid:
            search.packed(obj, [{E_KEY: 25e9, key: th} for th in grid], log=lambda *a: None)
        obj.probes.clear()
        [out] = search.packed(obj, [{E_KEY: 25e9, key: 0.15}], log=lambda *a: None)
        assert abs(rolling_porosity(out) - 0.466) <= 0.003
        return len(obj.probes)
    assert searched([0.0833, 0.25]) == 1
    assert searched([]) >= 2
    # beyond the matched strengths the friction is continued along the end segment
    mu, slope = friction_guess(0.4, {0.1: [PackingTrial(0.8, 0.466, None)],
                                     0.2: [PackingTrial(0.6, 0.466, None)]}, 0.466)
    assert mu == pytest.approx(0.3) and slope is None
    mu, slope = friction_guess(0.1, {0.1: [PackingTrial(0.5, 0.46, None),
                                           PackingTrial(0.8, 0.475, None)]}, 0.466)
    assert slope == pytest.approx(0.05) and mu == pytest.approx(0.5 + 0.006 / 0.05)
    assert friction_guess(0.1, {}, 0.466) == (None, None)


def test_a_verdict_scored_in_the_toe_view_says_what_it_leaves_as_measured():
    """Named in the toe view (2.09 -> 1.74 %), the fit leaves 11.60 % as measured against
    a floor of 1.28 %: the words say 9.1 floors, and that what it leaves is in the seating
    toe, which the toe view maps away; a fit within the floor as measured gets no such
    words."""
    def lines(measured_after):
        c = Candidate("particle_crushing", Fit(0.1156, measured_after), Evidence(),
                      Judgement(-18.1, True, "", "toe",
                                {"measured": (0.1156, measured_after), "toe": (0.0209, 0.0174)},
                                0.0209, 0.0174, {}))
        return Diagnosis("particle_crushing", {"error": 0.1156, "parameters": {}}, [c],
                         {"floor": 0.0128, "views": {"measured": {"floor": 0.0128}}}, [],
                         0, 0, 0.0).verdict_lines()
    [words] = [x for x in lines(0.1160) if "as measured" in x]
    assert "11.56% -> 11.60%; it leaves 9.1 x the floor of 1.28% there" in words
    assert "what it leaves is in the seating toe" in words and "maps away" in words
    [words] = [x for x in lines(0.0200) if "as measured" in x]
    assert "floor" not in words
