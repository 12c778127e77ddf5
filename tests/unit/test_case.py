"""Case-file validation: every bad input fails before anything runs, naming the
file and the key, and a valid case round-trips through to_toml()."""
from __future__ import annotations

import copy

import pytest
from helpers import SMALL_CASE, base_case

from liggghts_oedo.case.geometry import geometry
from liggghts_oedo.case.schema import DEFAULT_STRAIN_RATE, Case, Stage, parse_stage
from liggghts_oedo.core.errors import CaseError


def edited(**sections) -> dict:
    """base_case() with some keys replaced: edited(psd={"sizes": [...]}).
    A value of None deletes the key."""
    data = copy.deepcopy(base_case())
    for section, keys in sections.items():
        if not isinstance(keys, dict):
            data[section] = keys
            continue
        target = data.setdefault(section, {})
        for k, v in keys.items():
            if v is None:
                target.pop(k, None)
            else:
                target[k] = v
    return data


def case_error(write_case, data, key, *fragments) -> CaseError:
    """Load ``data`` from a file; it must fail on ``key`` with each fragment in the message."""
    path = write_case(data)
    with pytest.raises(CaseError) as info:
        Case.load(path)
    err = info.value
    msg = str(err)
    assert str(path) in msg, f"error does not name the file: {msg}"
    assert err.key == key, f"error names key {err.key!r}, expected {key!r}: {msg}"
    if key:
        assert f"[{key}]" in msg
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"
    return err


def test_base_case_is_valid(write_case):
    case = Case.load(write_case(base_case()))
    assert case["particle.youngs_modulus"] == 25e9
    assert case["test.seating_stress"] == 5e4
    assert case["test.plate_speed"] == pytest.approx(0.2)
    assert case.stages == [Stage("load", 5e6, "stress"), Stage("unload", 1e6, "stress"),
                           Stage("load", 10e6, "stress")]


def test_default_loading_rate_is_a_strain_rate(write_case):
    """Without plate_speed or strain_rate the plate moves at 8 /s x the fill height, so a
    short and a tall specimen are tested at one inertial number (the study's 200 mm/s is
    8 /s on its 25 mm); a given speed or rate is used as given."""
    short = Case.load(write_case(edited(test={"plate_speed": None})))
    tall = Case.load(write_case(edited(test={"plate_speed": None},
                                       specimen={"particle_count": 2000})))
    assert DEFAULT_STRAIN_RATE == pytest.approx(0.2 / 0.025)
    for case in (short, tall):
        assert case.plate_speed == pytest.approx(8.0 * geometry(case).fill_height_estimate)
    assert tall.plate_speed == pytest.approx(4 * short.plate_speed, rel=0.01)
    assert short.plate_speed < 0.05    # a 5 mm specimen: not the study's 200 mm/s
    given = Case.load(write_case(edited(test={"plate_speed": "50 mm/s"})))
    assert given.plate_speed == pytest.approx(0.05)
    rate = Case.load(write_case(edited(test={"plate_speed": None, "strain_rate": "2 1/s"})))
    assert rate.plate_speed == pytest.approx(2.0 * geometry(rate).fill_height_estimate)


# ---- unknown names ----------------------------------------------------------

def test_unknown_section_suggests_the_closest(write_case):
    data = base_case()
    data["partcle"] = data.pop("particle")
    case_error(write_case, data, "partcle", "unknown section", "'particle'")


def test_unknown_key_suggests_the_closest(write_case):
    data = edited(particle={"youngs_modulus": None, "young_modulus": "25 GPa"})
    err = case_error(write_case, data, "particle.young_modulus", "unknown key",
                     "Did you mean 'youngs_modulus'")
    assert "Valid keys:" in str(err) and "poisson_ratio" in str(err)


def test_unknown_effect_is_refused(write_case):
    data = edited(effects={"no_such_effect": {"x": 1.0}})
    case_error(write_case, data, "effects.no_such_effect", "unknown effect")


# ---- units and dimensions ---------------------------------------------------

def test_bare_number_where_a_unit_is_needed(write_case):
    data = edited(particle={"youngs_modulus": 25e9})
    case_error(write_case, data, "particle.youngs_modulus", "has no unit", "GPa")


def test_bare_number_string_where_a_unit_is_needed(write_case):
    data = edited(specimen={"cell_diameter": "6"})
    case_error(write_case, data, "specimen.cell_diameter", "has no unit")


def test_wrong_dimension_names_the_key(write_case):
    data = edited(particle={"youngs_modulus": "25 mm"})
    case_error(write_case, data, "particle.youngs_modulus", "'25 mm' is not a pressure")


def test_wrong_dimension_of_a_speed(write_case):
    data = edited(test={"plate_speed": "200 mm"})
    case_error(write_case, data, "test.plate_speed", "is not a velocity")


def test_unreadable_unit(write_case):
    data = edited(particle={"density": "2023 blorbs"})
    case_error(write_case, data, "particle.density", "cannot read")


def test_unit_where_a_plain_number_is_needed(write_case):
    data = edited(particle={"friction": "0.5 mm"})
    case_error(write_case, data, "particle.friction", "plain number")


def test_out_of_range_value(write_case):
    data = edited(particle={"poisson_ratio": 0.7})
    case_error(write_case, data, "particle.poisson_ratio", "out of range")


def test_missing_required_key(write_case):
    data = edited(particle={"density": None})
    case_error(write_case, data, "particle.density", "is required")


# ---- size distribution and specimen -----------------------------------------

def test_fractions_must_sum_to_one(write_case):
    data = edited(psd={"sizes": ["0.5 mm", "2 mm"], "mass_fractions": [0.5, 0.6]})
    case_error(write_case, data, "psd.mass_fractions", "sum to 1", "1.1")


def test_negative_size(write_case):
    data = edited(psd={"sizes": ["-0.5 mm", "2 mm"], "mass_fractions": [0.5, 0.5]})
    case_error(write_case, data, "psd.sizes", "positive")


def test_negative_mass_fraction(write_case):
    data = edited(psd={"sizes": ["0.5 mm", "2 mm"], "mass_fractions": [1.5, -0.5]})
    case_error(write_case, data, "psd.mass_fractions", ">= 0")


def test_unequal_sizes_and_fractions(write_case):
    data = edited(psd={"sizes": ["0.5 mm", "2 mm"], "mass_fractions": [1.0]})
    case_error(write_case, data, "psd", "equal-length")


def test_sizes_must_ascend(write_case):
    data = edited(psd={"sizes": ["2 mm", "0.5 mm"], "mass_fractions": [0.5, 0.5]})
    case_error(write_case, data, "psd.sizes", "ascending")


def test_ring_narrower_than_four_diameters(write_case):
    data = edited(specimen={"cell_diameter": "2.7 mm"})
    case_error(write_case, data, "specimen.cell_diameter", "narrower than 4 particle diameters",
               "2.8 mm")


def test_ring_of_exactly_four_diameters_is_accepted(write_case):
    assert Case.load(write_case(edited(specimen={"cell_diameter": "2.8 mm"})))


def test_both_fill_height_and_particle_count(write_case):
    data = edited(specimen={"fill_height": "5 mm"})
    case_error(write_case, data, "specimen", "exactly one of fill_height and particle_count")


def test_neither_fill_height_nor_particle_count(write_case):
    data = edited(specimen={"particle_count": None})
    case_error(write_case, data, "specimen", "exactly one of fill_height and particle_count")


def test_cell_height_must_leave_room_for_the_plate(write_case):
    data = edited(specimen={"particle_count": None, "fill_height": "5 mm",
                            "cell_height": "5.5 mm"})
    case_error(write_case, data, "specimen.cell_height", "1.2 x fill_height")


# ---- stages -----------------------------------------------------------------

@pytest.mark.parametrize("stage, fragment", [
    ("compress to 10 MPa", "cannot read stage"),
    ("load 10 MPa", "cannot read stage"),
    ("load to 10 mm", "is not a pressure"),
    ("load to 10", "has no unit"),
    ("load to strain 2", "strain target must be in (0, 0.9)"),
    ("load to strain 0", "strain target must be in (0, 0.9)"),
])
def test_bad_stage_strings(write_case, stage, fragment):
    data = edited(test={"stages": [stage]})
    case_error(write_case, data, "test.stages", fragment)


def test_stages_must_be_a_list(write_case):
    data = edited(test={"stages": "load to 10 MPa"})
    case_error(write_case, data, "test.stages", "non-empty list")


def test_first_stage_must_be_a_load(write_case):
    data = edited(test={"stages": ["unload to 1 MPa", "load to 10 MPa"]})
    case_error(write_case, data, "test.stages", "first stage must be a load")


def test_first_load_must_exceed_the_seating_stress(write_case):
    data = edited(test={"stages": ["load to 40 kPa"]})
    case_error(write_case, data, "test.stages", "must exceed the seating stress")


def test_unload_must_go_below_the_previous_stage(write_case):
    data = edited(test={"stages": ["load to 5 MPa", "unload to 6 MPa"]})
    case_error(write_case, data, "test.stages", "must unload below")


def test_stage_strings_are_parsed():
    assert parse_stage("load to 10 MPa") == Stage("load", 1e7, "stress")
    assert parse_stage("Unload to 500 kPa") == Stage("unload", 5e5, "stress")
    assert parse_stage("load to strain 0.02") == Stage("load", 0.02, "strain")
    assert parse_stage("load to strain 3 %") == Stage("load", 0.03, "strain")
    assert parse_stage("load to strain 3%") == Stage("load", 0.03, "strain")
    assert parse_stage(["load", 10]) == Stage("load", 1e7, "stress")


# ---- contact model and TOML -------------------------------------------------

def test_linear_model_needs_the_effective_modulus(write_case):
    data = edited(contact={"model": "linear"})
    case_error(write_case, data, "contact.effective_modulus", "effective modulus")


def test_linear_model_with_effective_modulus(write_case):
    case = Case.load(write_case(edited(contact={"model": "linear",
                                                "effective_modulus": "1.9 GPa"})))
    assert case["contact.effective_modulus"] == pytest.approx(1.9e9)


def test_unknown_contact_model_suggests_the_closest(write_case):
    data = edited(contact={"model": "herz"})
    case_error(write_case, data, "contact.model", "choose one of hertz, linear", "'hertz'")


def test_invalid_toml(write_case):
    path = write_case('name = "x"\n[specimen\ncell_diameter = "6 mm"\n')
    with pytest.raises(CaseError) as info:
        Case.load(path)
    assert str(path) in str(info.value) and "not valid TOML" in str(info.value)


def test_missing_case_file(tmp_path):
    with pytest.raises(CaseError, match="no such case file"):
        Case.load(tmp_path / "absent.toml")


# ---- round trip and variation -----------------------------------------------

def assert_same_values(a: Case, b: Case):
    assert a.values.keys() == b.values.keys()
    for k, va in a.values.items():
        vb = b.values[k]
        if isinstance(va, float):
            assert vb == pytest.approx(va, rel=1e-9), k
        elif isinstance(va, list) and va and isinstance(va[0], dict):
            assert [Stage(**s) for s in va] == [Stage(**s) for s in vb], k
        elif isinstance(va, list):
            assert vb == pytest.approx(va, rel=1e-9), k
        else:
            assert va == vb, k
    assert a.effects == b.effects


@pytest.mark.parametrize("data", [
    None,  # the stored small case
    edited(contact={"model": "linear", "effective_modulus": "1.9 GPa", "stiffness_ratio": 1.5},
           psd={"sizes": ["0.5 mm", "2 mm"], "mass_fractions": [0.5, 0.5]},
           specimen={"cell_diameter": "12 mm", "particle_count": None, "fill_height": "8 mm",
                     "cell_height": "20 mm"},
           wall={"youngs_modulus": "200 GPa", "friction": 0.1},
           timestep={"value": "5e-8 s"},
           test={"stages": ["load to strain 0.02", "unload to 1 MPa", "load to 20 MPa"]}),
], ids=["small_case", "linear_gap_graded"])
def test_to_toml_round_trip(write_case, data):
    first = Case.load(SMALL_CASE if data is None else write_case(data))
    again = Case.load(write_case(first.to_toml(), name="again.toml"))
    assert_same_values(first, again)
    assert again.name == first.name


def test_with_values_takes_units_and_aliases():
    case = Case.load(SMALL_CASE)
    new = case.with_values({"youngs_modulus": "32 GPa", "packing_friction": 0.3,
                            "test.plate_speed": "20 mm/s", "wall.friction": 0.1})
    assert new["particle.youngs_modulus"] == pytest.approx(32e9)
    assert new["packing.friction"] == 0.3
    assert new["test.plate_speed"] == pytest.approx(0.02)
    assert new["wall.friction"] == 0.1
    assert new.get("youngs_modulus") == pytest.approx(32e9)
    # an SI number is taken as SI, and the original is untouched
    assert case.with_values({"particle.youngs_modulus": 3.2e10})["particle.youngs_modulus"] == 3.2e10
    assert case["particle.youngs_modulus"] == 25e9


def test_with_values_unknown_key_suggests_the_closest():
    case = Case.load(SMALL_CASE)
    with pytest.raises(CaseError) as info:
        case.with_values({"youngs_modulos": "30 GPa"})
    assert info.value.key == "youngs_modulos"
    assert "'youngs_modulus'" in str(info.value) and str(SMALL_CASE) in str(info.value)


def test_with_values_checks_units_and_bounds():
    case = Case.load(SMALL_CASE)
    with pytest.raises(CaseError, match=r"\[particle.youngs_modulus\].*not a pressure"):
        case.with_values({"youngs_modulus": "25 mm"})
    with pytest.raises(CaseError, match=r"\[particle.poisson_ratio\].*out of range"):
        case.with_values({"poisson_ratio": 0.7})
    with pytest.raises(CaseError, match=r"\[particle.youngs_modulus\].*out of range"):
        case.with_values({"youngs_modulus": -1.0})
    with pytest.raises(CaseError, match=r"\[test.stages\].*first stage must be a load"):
        case.with_values({"test.stages": ["unload to 1 MPa"]})


def test_with_values_rechecks_consistency():
    case = Case.load(SMALL_CASE)
    with pytest.raises(CaseError, match=r"\[specimen.cell_diameter\].*narrower"):
        case.with_values({"specimen.cell_diameter": "2 mm"})


def test_unknown_effect_parameter_in_with_values():
    case = Case.load(SMALL_CASE)
    with pytest.raises(CaseError, match="unknown effect parameter"):
        case.with_values({"effects.no_such_effect.x": 1.0})


def test_definition_changes_with_physics_not_name(write_case):
    a = Case.load(write_case(base_case(), name="a.toml"))
    b = Case.load(write_case(edited(name="other_name"), name="b.toml"))
    assert a.definition() == b.definition()
    c = a.with_values({"friction": 0.3})
    assert c.definition() != a.definition()
    # friction of the test does not define the packing; the packing friction does
    assert c.packing_definition() == a.packing_definition()
    assert a.with_values({"packing_friction": 0.3}).packing_definition() != a.packing_definition()


def test_with_values_takes_lists():
    case = Case.load(SMALL_CASE)
    new = case.with_values({"psd.sizes": ["0.5 mm", "2 mm"], "psd.mass_fractions": [0.5, 0.5],
                            "specimen.cell_diameter": "10 mm",
                            "analysis.modulus_stress_range": ["1 MPa", "5 MPa"]})
    assert new["psd.sizes"] == pytest.approx([5e-4, 2e-3])
    assert new.psd.specific_surface() == pytest.approx(7500.0)
    assert new["analysis.modulus_stress_range"] == pytest.approx([1e6, 5e6])
    with pytest.raises(CaseError, match=r"\[psd.mass_fractions\].*sum to 1"):
        case.with_values({"psd.sizes": ["0.5 mm", "2 mm"], "psd.mass_fractions": [0.5, 0.4],
                          "specimen.cell_diameter": "10 mm"})
