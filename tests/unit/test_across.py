"""Diagnosis across specimens of one material (across.py).

Fast tests check the modulus trend and the across judgement on numbers; one real
diagnosis of two small specimens (0.7 and 2 mm, the model's own packings) with a
strong hidden size-dependent modulus runs by default; the 1,200-sphere pair with a
moderate one, and its control, is slow: ``pytest -m slow tests/test_across.py``."""


from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.labs import stand_in_lab

from liggghts_oedo.cli.main import build_parser
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.inference.across import (
    ACROSS,
    MIN_MODULUS_SCATTER,
    SpecimensDiagnosis,
    across_candidate,
    diagnose_specimens,
    joint_candidates,
    judge_across,
    modulus_trend,
    pooled_scatter,
)
from liggghts_oedo.inference.diagnose import (
    E_KEY,
    Candidate,
    Diagnosis,
    DiagnosisError,
    Fit,
    Rival,
)

MM = 1e-3


def candidate(moduli, scatter, before, after, sizes=(0.7 * MM, 2 * MM)):
    e0s = {"measured": before, "toe": before}
    return across_candidate(list(sizes), {v: list(moduli) for v in e0s},
                            {v: list(scatter) for v in e0s}, e0s, lambda E_of_size, v: after)


def specimen(verdict, before, after, floor=0.015):
    c = Candidate("contact_plasticity", Fit(before, after, {}, 1,
                                            {v: (before, after) for v in ("measured", "toe")}))
    noise = {"views": {v: {"baseline_error": before, "floor": floor} for v in ("measured", "toe")}}
    return Diagnosis(verdict, {}, [c], noise, [], 10, 3, 60.0)


def test_the_modulus_trend_recovers_its_exponent_and_its_uncertainty_scales_with_the_scatter():
    d = np.array([0.5, 0.7, 2.0]) * MM
    lnd = np.log(d / 0.9e-3)
    E = 30e9 * (d / 0.9e-3) ** -0.4
    alpha, se, a = modulus_trend(lnd, np.log(E), [0.03] * 3)
    assert alpha == pytest.approx(0.4, abs=1e-9) and math.exp(a) == pytest.approx(30e9)
    _, se2, _ = modulus_trend(lnd, np.log(E), [0.06] * 3)
    assert se2 == pytest.approx(2 * se)
    # two specimens: the standard error is the two scatters in quadrature over ln d1/d2
    _, se_two, _ = modulus_trend(np.log([0.7, 2.0]), np.log(E[1:]), [0.03, 0.04])
    assert se_two == pytest.approx(0.05 / math.log(2.0 / 0.7))


def test_a_modulus_falling_with_size_beyond_its_scatter_is_the_verdict():
    # 0.7 mm and 2 mm at alpha 0.4 (30 and 19.8 GPa), each calibrated modulus known to
    # 3 %; one modulus for both misses by 7 %, the trend by 1.5 %
    c = candidate([30e9, 30e9 * (2 / 0.7) ** -0.4], [0.03, 0.03], 0.07, 0.015)
    assert c.trend["measured"]["alpha"] == pytest.approx(0.4)
    assert c.trend["toe"]["z"] == pytest.approx(0.4 * math.log(2 / 0.7) / math.hypot(0.03, 0.03))
    p = c.parameters
    assert p[f"effects.{ACROSS}.reference_size"] == pytest.approx(math.sqrt(0.7 * 2) * MM,
                                                                    rel=1e-3)
    # the material modulus is the one at d_ref: 30 GPa brought from 0.7 mm to d_ref
    assert p[E_KEY] == pytest.approx(30e9 * (math.sqrt(1.4) / 0.7) ** -0.4, rel=1e-3)
    [judged] = judge_across([c], {"measured": 0.07, "toe": 0.07},
                            {"measured": 0.012, "toe": 0.012}, dofs=8)
    assert judged.significant, judged.why


def test_moduli_within_their_scatter_are_no_verdict_even_where_the_curve_gains():
    # two packings of one material: 30 and 28.5 GPa, 3 % each: 1.2 standard errors
    c = candidate([30e9, 28.5e9], [0.03, 0.03], 0.04, 0.015)
    [judged] = judge_across([c], {"measured": 0.04, "toe": 0.04},
                            {"measured": 0.012, "toe": 0.012}, dofs=8)
    assert not judged.significant
    assert "standard errors, under" in judged.why


def test_larger_grains_stiffer_is_outside_the_effect():
    c = candidate([20e9, 30e9], [0.02, 0.02], 0.07, 0.015)
    assert c.trend["measured"]["alpha"] < 0
    assert c.parameters[f"effects.{ACROSS}.exponent"] == CATALOGUE[ACROSS].parameters[
        "exponent"].lo
    [judged] = judge_across([c], {"measured": 0.07, "toe": 0.07},
                            {"measured": 0.012, "toe": 0.012}, dofs=8)
    assert not judged.significant and "larger grains are the stiffer" in judged.why


def test_the_modulus_scatter_is_pooled_over_the_specimens_as_one_over_root_particles():
    # two specimens of one particle count: their estimates pooled, the same for both
    s = pooled_scatter([0.116, 0.068], [1200, 1200])
    assert s == pytest.approx([math.sqrt((0.116 ** 2 + 0.068 ** 2) / 2)] * 2)
    # four times the particles: half the scatter
    s = pooled_scatter([0.08, 0.04], [1000, 4000])
    assert s[1] == pytest.approx(s[0] / 2)
    assert min(pooled_scatter([0.0, 0.0], [1000, 1000])) == MIN_MODULUS_SCATTER


def test_each_view_is_judged_on_its_own_and_the_significant_one_is_kept():
    e0s = {"measured": 0.06, "toe": 0.06}
    floors = {"measured": 0.02, "toe": 0.01}
    sizes = [0.7 * MM, 2 * MM]
    # measured view: moduli 30 / 25 GPa at 9 % (no trend); toe view: 30 / 17 GPa at 4 %
    c = across_candidate(sizes, {"measured": [30e9, 25e9], "toe": [30e9, 17e9]},
                         {"measured": [0.09] * 2, "toe": [0.04] * 2}, e0s,
                         lambda E_of_size, v: 0.05 if v == "measured" else 0.012)
    [judged] = judge_across([c], e0s, floors, dofs=8)
    assert judged.significant and judged.view == "toe", judged.why
    assert judged.parameters[f"effects.{ACROSS}.exponent"] == pytest.approx(
        math.log(30 / 17) / math.log(2 / 0.7), rel=1e-3)
    assert set(judged.views) == {"measured", "toe"}


def test_specimens_of_one_size_give_no_trend():
    c = candidate([30e9, 25e9], [0.03, 0.03], 0.07, 0.015, sizes=(0.7 * MM, 0.7 * MM))
    assert c.fit.skipped and "differ by less than 5 %" in c.fit.skipped


def test_a_specimens_effect_counts_across_them_only_where_named_and_clear_over_all():
    floors = {"measured": 0.015, "toe": 0.015}
    dofs = {"measured": 2.0, "toe": 2.0}       # one independent shape per specimen
    # named in both, 6 -> 1.5 % in each: the material's effect
    [j] = joint_candidates([specimen("contact_plasticity", 0.06, 0.015),
                            specimen("contact_plasticity", 0.05, 0.015)], ["a", "b"], floors, dofs)
    assert j.significant and j.views["measured"] == pytest.approx(
        (math.sqrt((0.06 ** 2 + 0.05 ** 2) / 2), 0.015)), j.why
    # named in one only, the other spoiled by it: RMS 3.48 -> 2.69 %, IC
    # 2 (3.22 - 5.38) + 4 = -0.3, not the material's effect
    [j] = joint_candidates([specimen("contact_plasticity", 0.045, 0.015),
                            specimen("none", 0.02, 0.035)], ["a", "b"], floors, dofs)
    assert not j.significant and "the verdict of 1 of 2 specimens" in j.why
    assert j.aic == pytest.approx(2 * ((0.0269 / 0.015) ** 2 - (0.0348 / 0.015) ** 2) + 4,
                                  abs=0.1)
    # a clear fall over both, named by neither (each specimen found it within its noise)
    [j] = joint_candidates([specimen("none", 0.06, 0.015), specimen("none", 0.05, 0.015)],
                           ["a", "b"], floors, dofs)
    assert not j.significant


def test_the_across_threshold_is_the_lowest_fall_over_every_candidate_and_both_views():
    """An effect both specimens named, RMS 3.18 -> 1.5 % against a floor of 1.5 % at
    nu = 2 a view: IC 2 (1 - 4.49) + 4 = -3.0. Judged as the only candidate it passes
    the rule's threshold (-1.9); among the nine a diagnosis across specimens fits, over
    both views, noise alone falls to -4.2 in 5 % of controls, and it does not."""
    floors = {"measured": 0.015, "toe": 0.015}
    dofs = {"measured": 2.0, "toe": 2.0}
    diags = [specimen("contact_plasticity", 0.0318, 0.015)] * 2
    [alone] = joint_candidates(diags, ["a", "b"], floors, dofs)
    assert alone.significant and alone.aic == pytest.approx(-2.99, abs=0.01), alone.why
    [among] = joint_candidates(diags, ["a", "b"], floors, dofs, competing=[2] * 8 + [1])
    assert not among.significant and "not below -4.2" in among.why


def test_a_verdict_across_specimens_names_the_candidates_it_is_not_told_apart_from():
    floors = {"measured": 0.015, "toe": 0.015}
    [j] = joint_candidates([specimen("contact_plasticity", 0.06, 0.015)] * 2, ["a", "b"],
                           floors, {"measured": 2.0, "toe": 2.0})
    diag = SpecimensDiagnosis("contact_plasticity", {}, [j], {}, [], [], [], {}, 0.0,
                              [Rival("wall_friction", j.aic + 1.5, 0.62)])
    [words] = [x for x in diag.verdict_lines() if "not told apart" in x]
    assert "wall_friction (IC change" in words and "1.5 above" in words
    assert diag.to_json()["not_told_apart"][0]["effect"] == "wall_friction"


def test_one_lab_is_no_diagnosis_across_specimens(tmp_path):
    with pytest.raises(DiagnosisError, match="at least two labs"):
        diagnose_specimens([stand_in_lab(tmp_path)], None)


def test_the_command_line_takes_several_labs():
    args = build_parser().parse_args(["diagnose", "--lab", "a", "--lab", "b"])
    assert args.lab == ["a", "b"]
    assert build_parser().parse_args(["diagnose", "--lab", "a"]).lab == ["a"]
