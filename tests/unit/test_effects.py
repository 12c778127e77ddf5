"""The effect catalogue: what each effect renders, "off" renders nothing, effects
compose, bounds errors name the key, the crushing decision, the signature
features, add-effect; and real small runs (marker liggghts) in which each DEM
effect leaves its declared signature against the baseline on the same packing."""


from __future__ import annotations

import argparse
import importlib
import math
import pkgutil
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import SMALL_CASE
from helpers.effects import case, run, two_sizes  # noqa: F401

from liggghts_oedo import effects
from liggghts_oedo.case.effect_table import write_effect
from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli.effects import add_commands
from liggghts_oedo.core.errors import CaseError
from liggghts_oedo.core.format import quantity, short_name
from liggghts_oedo.decks.context import render_pack, render_test
from liggghts_oedo.decks.context import test_context as oedometer_context  # not a test
from liggghts_oedo.effects import (
    CATALOGUE,
    FEATURES,
    Effect,
    crushing_step,
    curve_features,
    register,
)
from liggghts_oedo.effects.apparatus_compliance import frame_strain
from liggghts_oedo.effects.bedding import closure_strain
from liggghts_oedo.effects.particle_crushing import SCRIPT
from liggghts_oedo.effects.signatures import branch_labels, residual_features
from liggghts_oedo.engine.simulation import (
    templates_version,
)

NAMES = {"contact_plasticity", "particle_crushing", "wall_friction", "rolling_resistance",
         "apparatus_compliance", "size_dependent_stiffness", "bedding", "preloading",
         "hysteretic_plasticity"}


MM = 1e-3


def test_deck(case) -> str:
    return render_test(case).files["oedometer.in"]


test_deck.__test__ = False   # a helper, not a test


def property_values(deck: str, name: str) -> np.ndarray:
    m = re.search(rf"^fix\s+\S+\s+all\s+property/global\s+{name}\s+(\S+)\s+(.*)$", deck, re.M)
    assert m, f"no {name} in the deck"
    vals = np.array(m.group(2).split(), float)
    if m.group(1) == "peratomtypepair":
        n = int(vals[0])
        return vals[1:].reshape(n, n)
    return vals


def line_with(deck: str, start: str) -> str:
    lines = [n for n in (" ".join(l.split()) for l in deck.splitlines()) if n.startswith(start)]
    assert lines, f"no line starting with {start!r}"
    return lines[0]


def crushing_args(**kw):
    a = dict(strength=1e8, reference_size=1e-3, weibull_modulus=5.0, size_ratio=0.8,
             min_size_ratio=0.5, fragment_ratio=0.1, seed=7)
    a.update(kw)
    argv = ["d", "c"] + [x for k, v in a.items() for x in (f"--{k.replace('_', '-')}", str(v))]
    return crushing_step.parse_args(argv)


def fresh_state(atoms):
    return {"original_diameter": {str(i): 2 * r for i, (r, *_) in atoms.items()},
            "generation": {}, "fines": {}, "crushed_total": 0}


def loaded_atoms(n, mean_stress, d=0.7e-3):
    v = math.pi / 6 * d ** 3
    s = -mean_stress * v      # s1 = s2 = s3: mean stress = -(3 s)/(3 V)
    return {i: (d / 2, s, s, s) for i in range(1, n + 1)}


def loading_loop_curve(permanent=0.5, n=200):
    """Load to 10 (strain ~ sigma^(2/3)), unload to 1 along a stiffer line, reload to 12."""
    s_load = np.linspace(0.05, 10, n)
    e_load = 0.03 * (s_load / 10) ** (2 / 3)
    e_top = e_load[-1]
    s_un = np.linspace(10, 1, n // 2)
    e_end = permanent * e_top
    e_un = e_end + (e_top - e_end) * (s_un - 1) / 9
    s_re = np.linspace(1, 12, n)
    e_re = np.where(s_re <= 10, e_end + (e_top - e_end) * (s_re - 1) / 9 * 0.95,
                    e_top + 0.03 * ((s_re / 10) ** (2 / 3) - 1))
    strain = np.concatenate([e_load, e_un, e_re])
    stress = np.concatenate([s_load, s_un, s_re])
    branch = ["load"] * n + ["unload"] * (n // 2) + ["reload"] * n
    return pd.DataFrame({"axial_strain": strain, "axial_stress_MPa": stress, "branch": branch,
                         "bottom_stress_MPa": 0.9 * stress, "porosity": 0.42})


TINY_EFFECT = '''
from pathlib import Path

from liggghts_oedo.effects.catalogue import Effect, EffectContext, Param, register

SCRIPT = Path(__file__).with_name("tiny_step.py")


def apply(ctx: EffectContext, case, params: dict) -> None:
    if ctx.phase == "test":
        ctx.lines.append(f"variable tiny equal {params['level']:g}")


EFFECT = register(Effect(name="tiny_effect", models="m", signature="s",
                         parameters={"level": Param("float", 2.0, 0.0, 5.0, doc="d")},
                         materials=apply, engine_scripts=(SCRIPT,)))
'''


def test_catalogue_holds_its_effects_by_their_names():
    assert set(CATALOGUE) == NAMES


@pytest.mark.parametrize("name", sorted(NAMES))
def test_each_effect_is_documented_and_its_defaults_lie_in_bounds(name):
    eff = CATALOGUE[name]
    assert eff.models and eff.signature and eff.parameters
    for p, spec in eff.parameters.items():
        assert spec.lo <= spec.default <= spec.hi, (name, p)
        assert spec.doc, (name, p)
    assert set(eff.signature_features) <= set(FEATURES)
    assert all(v in (-1, 1) for v in eff.signature_features.values())
    assert eff.fit_parameters(), f"{name} has nothing to calibrate"
    assert (eff.materials is None) != (eff.postprocess is None) or name == "particle_crushing"


@pytest.mark.parametrize("name", sorted(NAMES))
def test_each_parameter_with_a_unit_is_printed_in_it(name):
    # what the diagnosis logs and reports of a strength, stress or size
    for p, spec in CATALOGUE[name].parameters.items():
        if spec.kind in ("pressure", "length") and spec.default > 0:
            shown = quantity(f"effects.{name}.{p}", spec.default)
            assert shown.endswith(("MPa", "GPa", "mm")), (name, p, shown)


def test_a_fitted_parameter_list_never_prints_two_frictions_alike():
    # a rolling-resistance fit lists its packing friction beside a wall friction's row
    assert short_name("effects.wall_friction.friction") == "friction"
    assert short_name("packing.friction") == "packing_friction"
    assert short_name("particle.youngs_modulus") == "youngs_modulus"
    names = [short_name(f"effects.{n}.{p}") for n in NAMES for p in CATALOGUE[n].parameters]
    assert "packing_friction" not in names


def test_a_signature_feature_outside_the_vocabulary_is_refused():
    with pytest.raises(ValueError, match="unknown signature features"):
        register(Effect(name="bogus", models="m", signature="s",
                        signature_features={"stiffness_growht": 1}))
    assert "bogus" not in CATALOGUE


def test_off_renders_nothing(case, tmp_path):
    """A case without effects, one with an empty [effects] table, and one whose effect
    was added then removed again give the same decks, byte for byte."""
    plain_text = SMALL_CASE.read_text()
    (tmp_path / "empty.toml").write_text(plain_text + "\n[effects]\n")
    empty = Case.load(tmp_path / "empty.toml")
    with_then_without = case.with_effect("wall_friction")
    with_then_without.effects.pop("wall_friction")
    for other in (empty, with_then_without):
        assert render_test(other).files == render_test(case).files
        assert render_pack(other).files == render_pack(case).files


def test_contact_plasticity_renders_eepa_with_its_unloading_stiffness(case):
    base = test_deck(case)
    deck = test_deck(case.with_effect("contact_plasticity", {"plasticity_ratio": 0.5}))
    assert line_with(deck, "pair_style").startswith("pair_style gran model edinburgh tangential history")
    assert "wall/gran model edinburgh tangential history" in line_with(deck, "fix walls")
    np.testing.assert_allclose(property_values(deck, "UnloadingStiffness"), 2.0)   # k2/k1 = 1/(1-0.5)
    for name in ("coefficientAdhesionStiffness", "pullOffForce", "surfaceEnergy"):
        np.testing.assert_array_equal(property_values(deck, name), 0.0)
    assert property_values(deck, "overlapExponent").tolist() == [1.5]
    # the restitution EEPA sees is matched to the case's Hertz damping: closer to 1
    e = property_values(deck, "coefficientRestitution")
    assert np.all((e > property_values(base, "coefficientRestitution")) & (e < 1))
    assert "model hertz" in line_with(base, "pair_style")
    # unloading is k2/k1 = 2 times as stiff as Hertz at every overlap: the timestep keeps
    # the baseline's margin on it, the Rayleigh time's fraction over sqrt(2)
    assert timestep_of(deck) == pytest.approx(timestep_of(base) / math.sqrt(2.0), rel=1e-6)
    assert timestep_of(base) == pytest.approx(0.15 * rayleigh(case), rel=1e-6)
    # the packing is not touched
    assert render_pack(case.with_effect("contact_plasticity")).files == render_pack(case).files


def test_the_summarys_timestep_fractions_count_eepas_stiffer_unloading(case):
    """LIGGGHTS' check reports fractions of Hertz's critical times; with EEPA at
    lambda_p 0.75 (k2/k1 = 4) the summary reports them twice as large."""
    import pandas as pd

    from liggghts_oedo.engine.simulation import _timestep_facts
    curve = pd.DataFrame({"dt_rayleigh_fraction": [0.1, 0.15], "dt_hertz_fraction": [0.02, 0.04]})
    plain = _timestep_facts(case, curve, {"timestep_s": 8e-8})
    eepa = _timestep_facts(case.with_effect("contact_plasticity", {"plasticity_ratio": 0.75}),
                           curve, {"timestep_s": 8e-8})
    assert plain["timestep_rayleigh_fraction"] == pytest.approx(0.15)
    assert eepa["timestep_rayleigh_fraction"] == pytest.approx(0.30)
    assert eepa["timestep_hertz_fraction_max"] == pytest.approx(2 * plain["timestep_hertz_fraction_max"])


def test_contact_plasticity_needs_the_hertz_model(case):
    linear = case.with_values({"contact.model": "linear", "contact.effective_modulus": "1.9 GPa"})
    with pytest.raises(CaseError, match=r"effects\.contact_plasticity.*hertz"):
        render_test(linear.with_effect("contact_plasticity"))


def timestep_of(deck: str) -> float:
    return float(re.search(r"^timestep\s+(\S+)$", deck, re.M).group(1))


def rayleigh(case) -> float:
    """The Rayleigh time of the small case's 0.7 mm spheres, by hand."""
    G = 25e9 / (2 * 1.2)
    return math.pi * 0.35e-3 * math.sqrt(2023 / G) / (0.1631 * 0.2 + 0.8766)


def test_hysteretic_plasticity_renders_walton_braun_meeting_hertz_at_the_mean_force(case):
    """edinburgh/stiffness with exponent 1; k1 equals the Hertz tangent stiffness at the
    reference force (the mean contact force of a 50 kPa - 10 MPa test) at 25 GPa, is
    proportional to the modulus (the fixed-fabric scaling holds) and is the material's:
    the same case loaded to 70 MPa keeps it; the timestep follows the stiffer unloading
    branch."""
    from liggghts_oedo.effects.hysteretic_plasticity import reference_force
    on = case.with_effect("hysteretic_plasticity", {"plasticity_ratio": 0.75})
    deck = test_deck(on)
    assert line_with(deck, "pair_style").startswith(
        "pair_style gran model edinburgh/stiffness tangential history")
    assert property_values(deck, "overlapExponent").tolist() == [1.0]
    np.testing.assert_allclose(property_values(deck, "UnloadingStiffness"), 4.0)  # 1/(1-0.75)
    k1 = property_values(deck, "LoadingStiffness")
    # Hertz by hand, two 0.7 mm spheres of 25 GPa, nu 0.2, at F = sigma_ref d^2
    F, d = reference_force(on), 0.7e-3
    assert F == pytest.approx(math.sqrt(50e3 * 10e6) * d * d)
    e_star, r_star = 25e9 / (2 * (1 - 0.2 ** 2)), d / 4
    delta = (3 * F / (4 * e_star * math.sqrt(r_star))) ** (2 / 3)
    assert k1[0, 0] == pytest.approx(2 * e_star * math.sqrt(r_star * delta), rel=1e-4)
    high = on.with_values({"test.stages": ["load to 70 MPa"], "test.seating_stress": "200 kPa"})
    np.testing.assert_array_equal(property_values(test_deck(high), "LoadingStiffness"), k1)
    stiff = test_deck(on.with_values({"particle.youngs_modulus": "50 GPa"}))
    np.testing.assert_allclose(property_values(stiff, "LoadingStiffness")[:1, :1],
                               2 * k1[:1, :1], rtol=1e-4)
    # the critical time of the k2 branch, sqrt(m*/k2), is below Hertz's Rayleigh time here
    m = 2023 * math.pi / 6 * (0.7e-3) ** 3
    t_k2 = math.sqrt(m / 2 / (4 * k1[0, 0]))
    dt_on, dt_off = timestep_of(deck), timestep_of(test_deck(case))
    assert dt_on == pytest.approx(min(dt_off, dt_off * t_k2 / rayleigh(case)), rel=0.02)
    assert render_pack(on).files == render_pack(case).files


def test_the_plasticity_family_is_tried_whole():
    from liggghts_oedo.effects import family_members, family_of
    from liggghts_oedo.inference.diagnose.run import checked_effects
    assert family_of("hysteretic_plasticity") == family_of("contact_plasticity")
    assert family_members("contact_plasticity") == ["contact_plasticity", "hysteretic_plasticity"]
    assert checked_effects(["wall_friction", "contact_plasticity"]) == [
        "wall_friction", "contact_plasticity", "hysteretic_plasticity"]
    assert checked_effects(["wall_friction"]) == ["wall_friction"]


def test_wall_friction_edits_the_wall_row_and_column_only(case):
    deck = test_deck(case.with_effect("wall_friction", {"friction": 0.35}))
    mu = property_values(deck, "coefficientFriction")
    assert mu.tolist() == [[0.5, 0.35], [0.35, 0.35]]   # particle-particle stays 0.5
    assert property_values(test_deck(case), "coefficientFriction")[0, 1] == 0.0   # wall.friction
    # the packing keeps wall.friction
    assert render_pack(case.with_effect("wall_friction")).files == render_pack(case).files


def test_rolling_resistance_renders_epsd2_in_both_decks_and_changes_the_packing(case):
    on = case.with_effect("rolling_resistance", {"coefficient": 0.2})
    for deck in (test_deck(on), render_pack(on).files["pack.in"]):
        assert "rolling_friction epsd2" in line_with(deck, "pair_style")
        assert "rolling_friction epsd2" in line_with(deck, "fix walls")
        np.testing.assert_allclose(property_values(deck, "coefficientRollingFriction"), 0.2)
        # keyword order: model, tangential, (cohesion), rolling_friction, (surface)
        assert re.search(r"model \S+ tangential \S+ rolling_friction", line_with(deck, "pair_style"))
    assert on.packing_definition() != case.packing_definition()
    other = case.with_effect("wall_friction")
    assert other.packing_definition() == case.packing_definition()


def test_apparatus_compliance_renders_no_deck_line(case):
    on = case.with_effect("apparatus_compliance")
    assert render_test(on).files == render_test(case).files
    assert not CATALOGUE["apparatus_compliance"].needs_dem


def test_size_dependent_stiffness_sets_class_moduli_and_the_timestep(two_sizes):
    on = two_sizes.with_effect("size_dependent_stiffness", {"exponent": 1.0})
    E = property_values(test_deck(on), "youngsModulus")
    d_ref = math.sqrt(0.5 * 0.9) * MM      # mass-weighted geometric mean
    np.testing.assert_allclose(E, [25e9 * (0.5 * MM / d_ref) ** -1, 25e9 * (0.9 * MM / d_ref) ** -1,
                                   25e9], rtol=1e-9)
    # the stiffest class (the small one) sets the timestep
    dt_on, dt_off = oedometer_context(on).dt, oedometer_context(two_sizes).dt
    np.testing.assert_allclose(dt_on / dt_off, math.sqrt(25e9 / E[0]), rtol=1e-9)
    # a reference size: the largest class keeps E
    E2 = property_values(test_deck(two_sizes.with_effect(
        "size_dependent_stiffness", {"exponent": 2.0, "reference_size": 0.9 * MM})), "youngsModulus")
    np.testing.assert_allclose(E2, [25e9 * (0.5 / 0.9) ** -2, 25e9, 25e9], rtol=1e-9)


def test_size_dependent_stiffness_leaves_one_size_unchanged(case):
    on = case.with_effect("size_dependent_stiffness", {"exponent": 2.0})
    assert property_values(test_deck(on), "youngsModulus").tolist() == [25e9, 25e9]


def test_size_dependent_stiffness_scales_the_linear_stiffness(two_sizes):
    lin = two_sizes.with_values({"contact.model": "linear", "contact.effective_modulus": "1.9 GPa"})
    on = lin.with_effect("size_dependent_stiffness", {"exponent": 1.0})
    kn0 = property_values(test_deck(lin), "kn")
    kn1 = property_values(test_deck(on), "kn")
    d_ref = math.sqrt(0.5 * 0.9)
    f = np.array([(0.5 / d_ref) ** -1, (0.9 / d_ref) ** -1])
    np.testing.assert_allclose(kn1[0, 0] / kn0[0, 0], f[0], rtol=1e-9)
    np.testing.assert_allclose(kn1[0, 1] / kn0[0, 1], 2 / (1 / f[0] + 1 / f[1]), rtol=1e-9)
    np.testing.assert_allclose(kn1[1, 2] / kn0[1, 2], f[1], rtol=1e-9)     # particle-wall
    assert oedometer_context(on).dt < oedometer_context(lin).dt


def test_particle_crushing_renders_its_setup_and_a_check_in_every_stage(case):
    on = case.with_effect("particle_crushing", {"strength": "40 MPa", "min_size_ratio": 0.6})
    deck = test_deck(on)
    assert "compute crush_stress all stress/atom pair" in " ".join(deck.split())
    n_stages = len(case.stages) + 1     # + seating
    assert len(re.findall(r"^include\s+crush_cmds\.txt$", deck, re.M)) == n_stages
    assert deck.count("--init") == n_stages    # guarded by crush_ready, done once
    shell = re.search(r'"shell (\S+) -I (\S+) crush\.dump crush_cmds\.txt (.*?)"', deck).groups()
    assert shell[1].endswith("crushing_step.py") and "--strength 40000000 " in shell[2]
    # the timestep is set for the smallest size a particle may shrink to
    np.testing.assert_allclose(oedometer_context(on).dt, 0.6 * oedometer_context(case).dt)
    # the setup sits after the integrator, never in the packing
    assert deck.index("fix             integrate") < deck.index("crush_strength")
    assert "crush" not in render_pack(on).files["pack.in"]


def test_two_effects_compose(case, two_sizes):
    both = case.with_effect("contact_plasticity").with_effect("wall_friction", {"friction": 0.4})
    deck = test_deck(both)
    assert "model edinburgh" in line_with(deck, "pair_style")
    assert property_values(deck, "coefficientFriction")[0, 1] == 0.4
    both = two_sizes.with_effect("rolling_resistance").with_effect(
        "size_dependent_stiffness", {"exponent": 1.0}).with_effect("particle_crushing")
    deck = test_deck(both)
    assert "rolling_friction epsd2" in line_with(deck, "pair_style")
    assert len(set(property_values(deck, "youngsModulus"))) == 3
    assert "include         crush_cmds.txt" in deck
    assert "rolling_friction epsd2" in render_pack(both).files["pack.in"]


def test_out_of_bounds_parameter_names_the_key(write_case, case):
    text = SMALL_CASE.read_text() + '\n[effects.wall_friction]\nfriction = 3\n'
    with pytest.raises(CaseError, match=r"\[effects\.wall_friction\.friction\].*out of range"):
        Case.load(write_case(text))
    with pytest.raises(CaseError, match=r"effects\.particle_crushing\.strength.*out of range"):
        case.with_values({"effects.particle_crushing.strength": "1 kPa"})
    with pytest.raises(CaseError, match=r"effects\.contact_plasticity\.plasticity_ratio"):
        case.with_effect("contact_plasticity", {"plasticity_ratio": 1.0})


def test_unknown_effect_and_parameter_suggest_the_closest(write_case, case):
    with pytest.raises(CaseError, match="wall_friction"):
        Case.load(write_case(SMALL_CASE.read_text() + "\n[effects.wall_fricton]\n"))
    with pytest.raises(CaseError, match=r"effects\.particle_crushing\.strenght.*strength"):
        case.with_effect("particle_crushing", {"strenght": 1e7})


def test_a_case_file_writes_units_but_code_may_pass_si_numbers(write_case, case):
    text = SMALL_CASE.read_text() + '\n[effects.apparatus_compliance]\nmodulus = 1000\n'
    with pytest.raises(CaseError, match=r"effects\.apparatus_compliance\.modulus.*unit"):
        Case.load(write_case(text))
    assert case.with_values({"effects.apparatus_compliance.modulus": 1e9}).effects[
        "apparatus_compliance"]["modulus"] == 1e9
    assert case.with_effect("apparatus_compliance", {"modulus": "800 MPa"}).effects[
        "apparatus_compliance"]["modulus"] == 8e8


def test_effects_round_trip_through_toml(case, tmp_path):
    on = case.with_effect("particle_crushing", {"strength": "45 MPa"}).with_effect("wall_friction")
    path = tmp_path / "c.toml"
    path.write_text(on.to_toml())
    back = Case.load(path)
    assert back.effects.keys() == on.effects.keys()
    for name, params in on.effects.items():
        for p, v in params.items():
            assert back.effects[name][p] == pytest.approx(v, rel=1e-9)


def test_add_effect_writes_one_table_and_keeps_the_rest_of_the_file(tmp_path):
    path = tmp_path / "case.toml"
    text = "# my specimen\n" + SMALL_CASE.read_text()
    path.write_text(text)
    write_effect(path, "particle_crushing", {"strength": "50 MPa", "weibull_modulus": "4"})
    write_effect(path, "wall_friction", {})
    write_effect(path, "particle_crushing", {"strength": 8e7})    # replaces, keeps m = 4
    new = path.read_text()
    assert new.startswith(text.rstrip("\n"))
    assert new.count("[effects.particle_crushing]") == 1
    c = Case.load(path)
    assert c.effects["particle_crushing"]["strength"] == 8e7
    assert c.effects["particle_crushing"]["weibull_modulus"] == 4
    assert c.effects["wall_friction"]["friction"] == CATALOGUE["wall_friction"].parameters["friction"].default
    write_effect(path, "particle_crushing", remove=True)
    assert set(Case.load(path).effects) == {"wall_friction"}
    write_effect(path, "wall_friction", remove=True)
    assert Case.load(path).effects == {}
    assert path.read_text().strip() == text.strip()


def test_add_effect_refuses_a_bad_value_and_leaves_the_file_alone(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(SMALL_CASE.read_text())
    with pytest.raises(CaseError, match=r"effects\.wall_friction\.friction"):
        write_effect(path, "wall_friction", {"friction": "3"})
    assert path.read_text() == SMALL_CASE.read_text()
    with pytest.raises(CaseError, match="nothing to remove"):
        write_effect(path, "wall_friction", remove=True)


def test_add_effect_command_line(tmp_path, capsys):
    ap = argparse.ArgumentParser()
    add_commands(ap.add_subparsers(dest="command"), lambda p: None)
    path = tmp_path / "case.toml"
    path.write_text(SMALL_CASE.read_text())
    args = ap.parse_args(["add-effect", str(path), "apparatus_compliance", "--set", "modulus=1.5 GPa"])
    args.func(args)
    assert "apparatus_compliance" in capsys.readouterr().out
    assert Case.load(path).effects["apparatus_compliance"]["modulus"] == 1.5e9


def test_compliance_adds_exactly_the_frame_strain(case):
    stress = np.array([0.05, 1.0, 5.0, 2.0, 1.0, 10.0])
    curve = pd.DataFrame({"axial_strain": np.linspace(0, 0.03, 6), "axial_stress_MPa": stress,
                          "porosity": np.linspace(0.43, 0.40, 6)})
    M = 1.2e9
    on = case.with_effect("apparatus_compliance", {"modulus": M})
    out = CATALOGUE["apparatus_compliance"].postprocess(curve, on, on.effects["apparatus_compliance"])
    np.testing.assert_allclose(out["axial_strain"] - curve["axial_strain"],
                               (stress * 1e6 - 50e3) / M, rtol=0, atol=1e-15)
    assert out["axial_strain"].iloc[0] == 0.0              # zero at the seating stress
    np.testing.assert_array_equal(out["porosity"], curve["porosity"])
    np.testing.assert_array_equal(out["specimen_axial_strain"], curve["axial_strain"])
    assert frame_strain(10e6, 50e3, M) == pytest.approx(9.95e6 / M)


def test_bedding_closes_with_the_largest_stress_so_far_and_stays_closed(case):
    """Zero at the seating stress, 1 - 1/e of its strain at one closure stress above it,
    unchanged on unloading and on reloading below the peak: the permanent strain grows by
    the strain it added, and the specimen's own strain and porosity are kept."""
    stress = np.array([0.05, 1.05, 5.0, 2.0, 1.0, 10.0])
    curve = pd.DataFrame({"axial_strain": np.linspace(0, 0.03, 6), "axial_stress_MPa": stress,
                          "porosity": np.linspace(0.43, 0.40, 6)})
    on = case.with_effect("bedding", {"strain": 2e-3, "closure_stress": 1e6})
    out = CATALOGUE["bedding"].postprocess(curve, on, on.effects["bedding"])
    added = (out["axial_strain"] - curve["axial_strain"]).to_numpy()
    assert added[0] == 0.0
    assert added[1] == pytest.approx(2e-3 * (1 - math.exp(-1)))
    assert added[3] == pytest.approx(added[2]) and added[4] == pytest.approx(added[2])
    assert added[5] == pytest.approx(2e-3, rel=1e-4)      # beyond the peak: saturated
    np.testing.assert_array_equal(out["porosity"], curve["porosity"])
    np.testing.assert_array_equal(out["specimen_axial_strain"], curve["axial_strain"])
    assert closure_strain([0.05e6, 0.01e6], 0.05e6, 1e-3, 1e6).tolist() == [0.0, 0.0]
    assert not CATALOGUE["bedding"].needs_dem
    assert render_test(on).files == render_test(case).files


def test_preloading_runs_its_history_before_the_record_and_cuts_it(case):
    """The deck loads to the preload and back to seating before the case's stages; the
    curve keeps the record alone, from the end of that unload, its strain zeroed there,
    its stages and branches the record's."""
    on = case.with_effect("preloading", {"stress": 8e6})
    assert [s.label() for s in on.run_stages] == (
        ["load to 8 MPa", "unload to 0.05 MPa"] + [s.label() for s in case.stages])
    deck = test_deck(on)
    assert "8000000" in deck and deck.count("label") > test_deck(case).count("label")
    # seating (0), preload (1, 2), then the record: load 5 (3), unload 1 (4), load 10 (5)
    stage = np.array([0, 1, 1, 2, 2, 3, 3, 4, 5, 5])
    strain = np.array([0, .01, .02, .018, .017, .019, .021, .020, .022, .03])
    curve = pd.DataFrame({"axial_strain": strain, "axial_stress_MPa": np.linspace(.05, 9, 10),
                          "stage": stage, "branch": ["load"] * 10})
    out = CATALOGUE["preloading"].postprocess(curve, on, on.effects["preloading"])
    assert out["stage"].tolist() == [0, 1, 1, 2, 3, 3]
    assert out["branch"].tolist() == ["load", "load", "load", "unload", "reload", "reload"]
    np.testing.assert_allclose(out["axial_strain"], strain[4:] - 0.017)
    assert len(CATALOGUE["preloading"].postprocess(curve[stage <= 2], on,
                                                   on.effects["preloading"])) == 0
    with pytest.raises(CaseError, match="effects.preloading.stress"):
        case.with_effect("preloading", {"stress": 0.08e6}).run_stages


def test_a_crushing_strength_is_searched_where_the_lab_load_can_reveal_it():
    """Far below the lab's peak stress the specimen collapses (a run that never reaches
    its stages), far above nothing breaks: the search spans 1-10 x the peak, inside the
    parameter's own bounds, and falls back on those without a lab stress."""
    p = CATALOGUE["particle_crushing"].parameters["strength"]
    assert p.bounds_for(10e6) == pytest.approx((10e6, 100e6))
    assert p.bounds_for(None) == (p.lo, p.hi)
    assert p.bounds_for(2e9) == pytest.approx((2e9, p.hi))      # clipped at the top
    assert p.bounds_for(1e3) == (p.lo, p.hi)     # a band below the bounds: the bounds
    # an effect parameter without lab bounds keeps its own whatever the lab
    w = CATALOGUE["wall_friction"].parameters["friction"]
    assert w.bounds_for(10e6) == (w.lo, w.hi)


def test_strengths_are_reproducible_and_larger_particles_are_weaker():
    u1 = [crushing_step.uniform(3, i, 0) for i in range(2000)]
    assert u1 == [crushing_step.uniform(3, i, 0) for i in range(2000)]
    assert u1 != [crushing_step.uniform(4, i, 0) for i in range(2000)]
    assert 0 < min(u1) and max(u1) < 1 and abs(np.mean(u1) - 0.5) < 0.03
    m = 4.0
    small = np.median([crushing_step.strength(0.5e-3, 1e-3, 1e8, m, u) for u in u1])
    large = np.median([crushing_step.strength(2e-3, 1e-3, 1e8, m, u) for u in u1])
    assert small / large == pytest.approx(4.0 ** (3 / m), rel=1e-12)   # sigma ~ d^(-3/m)
    # Weibull: at the reference size, 1/e of the particles survive sigma0
    surv = np.mean([crushing_step.strength(1e-3, 1e-3, 1e8, m, u) > 1e8 for u in u1])
    assert surv == pytest.approx(math.exp(-1), abs=0.03)


def test_a_huge_strength_crushes_nothing_and_a_low_one_shrinks_with_mass_kept():
    atoms = loaded_atoms(300, 30e6)
    state = fresh_state(atoms)
    cmds, n, worst = crushing_step.decide(crushing_args(strength=1e12), dict(atoms), state)
    assert cmds == [] and n == 0 and 0 < worst < 1e-3
    atoms2 = dict(atoms)
    state = fresh_state(atoms)
    cmds, n, worst = crushing_step.decide(crushing_args(strength=1e6), atoms2, state)
    assert n == 300 and worst > 1
    assert sum(c.endswith(f"diameter {0.8 * 0.7e-3:.9g}") for c in cmds) == 300
    v0 = 300 * math.pi / 6 * 0.7e-3 ** 3
    v_particles = sum(math.pi / 6 * (2 * r) ** 3 for r, *_ in atoms2.values())
    assert v_particles + sum(state["fines"].values()) == pytest.approx(v0, rel=1e-12)
    # crushed again and again: never below min_size_ratio, then no longer crushable
    for _ in range(5):
        crushing_step.decide(crushing_args(strength=1e6), atoms2, state)
    assert min(2 * r for r, *_ in atoms2.values()) == pytest.approx(0.5 * 0.7e-3)
    cmds, n, _ = crushing_step.decide(crushing_args(strength=1e6), atoms2, state)
    assert n == 0 and state["crushed_total"] == 300 * 4   # 0.8, 0.64, 0.512, then 0.5


def test_crushing_step_script_round_trip(tmp_path):
    """The script as LIGGGHTS runs it: --init gives strengths, a dump at high stress
    gives diameters and new strengths; the log holds the evolving PSD."""
    def dump(path, atoms, stresses=True):
        cols = "id radius f_s[1] f_s[2] f_s[3]" if stresses else "id radius"
        rows = [f"{i} {r} {s1} {s2} {s3}" if stresses else f"{i} {r}"
                for i, (r, s1, s2, s3) in atoms.items()]
        path.write_text(f"ITEM: TIMESTEP\n1200\nITEM: NUMBER OF ATOMS\n{len(atoms)}\n"
                        "ITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\n"
                        f"ITEM: ATOMS {cols}\n" + "\n".join(rows) + "\n")
    atoms = loaded_atoms(40, 200e6)      # ids 1..40 far above their strength
    atoms.update({i + 40: v for i, v in loaded_atoms(40, 1e3).items()})   # 41..80 barely loaded
    args = ["d.dump", str(tmp_path / "c.txt"), "--strength", "1e8", "--reference-size", "1e-3",
            "--weibull-modulus", "5", "--size-ratio", "0.8", "--min-size-ratio", "0.5",
            "--fragment-ratio", "0.1", "--seed", "1"]
    dump(tmp_path / "d.dump", atoms, stresses=False)
    args[0] = str(tmp_path / "d.dump")
    assert crushing_step.main(args + ["--init"]) == 0
    init = (tmp_path / "c.txt").read_text().splitlines()
    assert sum(l.startswith("set atom ") and "property/atom crushStrength" in l for l in init) == 80
    dump(tmp_path / "d.dump", atoms)
    crushing_step.main(args)
    cmds = (tmp_path / "c.txt").read_text().splitlines()
    crushed = {int(l.split()[2]) for l in cmds if " diameter " in l}
    assert crushed and crushed <= set(range(1, 41))    # only the loaded half
    log = pd.read_csv(tmp_path / "crushing_log.txt", sep=" ")
    assert list(log.columns) == list(crushing_step.LOG_COLUMNS)
    assert log["crushed_total"].tolist() == [0, len(crushed)]
    assert log["fines_fraction"].iloc[0] == 0 and log["fines_fraction"].iloc[1] > 0
    assert log["specific_surface_per_m"].iloc[1] > log["specific_surface_per_m"].iloc[0]


def test_curve_features_of_a_known_curve():
    f = curve_features(loading_loop_curve(permanent=0.6))
    assert f["permanent_strain_ratio"] == pytest.approx(0.6, rel=1e-6)
    assert f["bottom_top_ratio"] == pytest.approx(0.9)
    assert f["initial_porosity"] == 0.42
    assert 0.2 < f["stiffness_growth"] < 0.5        # sigma^(2/3) strain: M ~ sigma^(1/3)
    assert f["unload_stiffness_ratio"] > 1
    assert f["loop_width"] > 0
    assert f["K0"] is None                           # no lateral stress measured
    c = loading_loop_curve(permanent=0.6)
    c["lateral_stress_MPa"] = 0.4 * c["axial_stress_MPa"]
    assert curve_features(c)["K0"] == pytest.approx(0.4)


def test_branches_are_found_from_the_stress_alone():
    c = loading_loop_curve()
    c["lateral_stress_MPa"] = 0.4 * c["axial_stress_MPa"]
    derived = branch_labels(c["axial_stress_MPa"])
    assert (derived == c["branch"].to_numpy()).mean() > 0.98
    f1 = curve_features(c)
    f2 = curve_features(c.drop(columns="branch"))
    for k in FEATURES:
        assert f2[k] == pytest.approx(f1[k], rel=0.05, abs=1e-3)


def test_signature_scores_follow_the_declared_directions():
    plastic = CATALOGUE["contact_plasticity"]
    assert plastic.signature_score({"permanent_strain_ratio": 0.2, "unload_stiffness_ratio": 1.0,
                                    "loop_width": 0.05}) > 0.9
    assert plastic.signature_score({"permanent_strain_ratio": -0.2, "unload_stiffness_ratio": -1.0,
                                    "loop_width": -0.05}) < -0.9
    assert plastic.signature_score({}) == 0.0
    assert plastic.signature_score({"permanent_strain_ratio": None}) == 0.0
    wall = CATALOGUE["wall_friction"]
    assert wall.signature_score({"bottom_top_ratio": -0.3}) > 0.9
    # a residual scale (e.g. packing scatter) makes the same residual count less
    small = wall.signature_score({"bottom_top_ratio": -0.01})
    assert wall.signature_score({"bottom_top_ratio": -0.01}, {"bottom_top_ratio": 0.1}) < small
    res = residual_features(loading_loop_curve(0.7), loading_loop_curve(0.5))
    assert res["permanent_strain_ratio"] == pytest.approx(0.2, rel=1e-6)
    assert plastic.signature_score(res) > 0.5
    assert CATALOGUE["apparatus_compliance"].signature_score(res) < 0


def test_an_edit_of_the_crushing_step_re_keys_the_runs(tmp_path, monkeypatch):
    """The crushing step is Python a deck runs mid-run: its code defines a run as much as
    the templates do."""
    assert SCRIPT in effects.ENGINE_SCRIPTS
    before = templates_version()
    edited = tmp_path / SCRIPT.name
    edited.write_text(SCRIPT.read_text() + "\n# a changed rule\n")
    monkeypatch.setattr(effects, "ENGINE_SCRIPTS", (edited,))
    assert templates_version() != before


def test_every_effect_module_is_registered_and_declares_its_scripts():
    """The package finds every one of its modules that defines EFFECT, and the scripts
    decks run mid-run are exactly those the effects declare."""
    with_effect = {m.name for m in pkgutil.iter_modules(effects.__path__)
                   if hasattr(importlib.import_module(f"{effects.__name__}.{m.name}"), "EFFECT")}
    assert with_effect == set(effects.EFFECT_MODULES) == NAMES
    for module in effects.EFFECT_MODULES.values():
        assert CATALOGUE[module.EFFECT.name] is module.EFFECT
    declared = {s for m in effects.EFFECT_MODULES.values() for s in m.EFFECT.engine_scripts}
    assert set(effects.ENGINE_SCRIPTS) == declared == {Path(crushing_step.__file__)}
    assert all(p.is_file() for p in effects.ENGINE_SCRIPTS)


def test_writing_one_module_adds_an_effect(tmp_path, monkeypatch, case):
    """A module dropped on the package's path is discovered, registered, renders its
    deck lines through the EffectContext, and its script joins the engine scripts."""
    (tmp_path / "tiny_effect.py").write_text(TINY_EFFECT)
    monkeypatch.setattr(effects, "__path__", [*effects.__path__, str(tmp_path)])
    monkeypatch.setitem(CATALOGUE, "tiny_effect", None)        # undone: removed again
    monkeypatch.delitem(sys.modules, f"{effects.__name__}.tiny_effect", raising=False)
    try:
        found = effects.effect_modules()
        assert "tiny_effect" in found and CATALOGUE["tiny_effect"] is found["tiny_effect"].EFFECT
        assert tmp_path / "tiny_step.py" in effects.engine_scripts(found)
        deck = render_test(case.with_effect("tiny_effect", {"level": 3.0})).files["oedometer.in"]
        assert "variable tiny equal 3" in deck
        assert "variable tiny" not in render_test(case).files["oedometer.in"]
    finally:
        sys.modules.pop(f"{effects.__name__}.tiny_effect", None)
