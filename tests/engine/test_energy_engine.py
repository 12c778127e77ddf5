"""The energy gate on real runs to 20 MPa: the deck of before (a faceted frictionless
ring) spins the specimen up and fails it; today's analytic ring stays quasi-static, and
its lateral stress gives a K0 where dense frictional packs have it."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import FIXTURES, SMALL_CASE

from liggghts_oedo.analysis.curve import oedometer_curve
from liggghts_oedo.analysis.energy import QUASI_STATIC_FRACTION, energy_balance
from liggghts_oedo.analysis.overlap import predicted_overlaps
from liggghts_oedo.analysis.parse import parse_table, read_data_file
from liggghts_oedo.case.geometry import geometry
from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import InvalidRunError
from liggghts_oedo.engine.runner import Profile, execute
from liggghts_oedo.engine.simulation import (
    accepting_invalid_runs,
    analyse,
    compress,
    pack,
    stage_directions,
    stage_labels,
)

FACETED = FIXTURES / "faceted_ring"
STAGES = ["load to 5 MPa", "unload to 1 MPa", "load to 20 MPa"]   # as the fixture deck

liggghts = pytest.mark.liggghts


@pytest.fixture(scope="module")
def case_20():
    return Case.load(SMALL_CASE).with_values({"test.stages": STAGES})


@pytest.fixture(scope="module")
def runs_20(case_20, engine_store, tmp_path_factory):
    """The packing, today's compression of it, and the faceted deck run on it."""
    pack_dir = pack(case_20, engine_store, Profile(), progress=False)
    test_dir = compress(case_20, engine_store, Profile(), progress=False, pack_dir=pack_dir)
    today = analyse(case_20, test_dir, pack_dir)
    old = tmp_path_factory.mktemp("faceted")
    for f in FACETED.iterdir():
        shutil.copyfile(f, old / f.name)
    shutil.copyfile(pack_dir / "packed.data", old / "packed.data")
    execute(old, "oedometer.in", Profile())
    return today, old, pack_dir


def faceted_balance(case, old: Path, pack_dir: Path):
    table = parse_table(old / "test_table.txt")
    geo = geometry(case)
    atoms = read_data_file(pack_dir / "packed.data")
    curve, _ = oedometer_curve(
        table, area=geo.area, solid_volume=float(np.sum(4 / 3 * np.pi * atoms.radius ** 3)),
        specific_surface=case.psd.specific_surface(),
        seating_stress=case["test.seating_stress"], stage_directions=stage_directions(case))
    mass = float(np.sum(4 / 3 * np.pi * atoms.radius ** 3 * atoms.extra["density"]))
    return curve, energy_balance(curve, area=geo.area, specimen_mass=mass,
                                 plate_speed=case.plate_speed, stage_labels=stage_labels(case))


@liggghts
def test_faceted_ring_fails_the_gate_and_the_analytic_ring_passes(case_20, runs_20):
    today, old, pack_dir = runs_20
    curve, before = faceted_balance(case_20, old, pack_dir)
    assert curve["axial_stress_MPa"].max() >= 20 and today.curve["axial_stress_MPa"].max() >= 20
    assert not before.valid
    assert before.crossing["stage"] >= 1 and before.describe().startswith("INVALID")
    e = today.summary["energy"]
    assert today.valid and e["valid"] and e["crossing"] is None
    assert e["kinetic_to_work_sustained_max"] < QUASI_STATIC_FRACTION
    # at 20 MPa the faceted specimen holds orders of magnitude more kinetic energy
    ke_before = curve["kinetic_energy_J"].iloc[-1]
    ke_today = today.curve["kinetic_energy_J"].iloc[-1]
    assert ke_before > 100 * ke_today
    # today's kinetic energy at the peak is of the order of the specimen's own motion
    assert ke_today < 20 * e["affine_kinetic_energy_J"]
    # and none of it is a rigid rotation about the axis
    assert today.curve["spin_energy_J"].max() < 1e-3 * today.curve["kinetic_energy_J"].max()


@liggghts
def test_K0_of_a_dense_elastic_frictional_pack(runs_20):
    """Frictionless walls, Hertz spheres with friction 0.5: K0 on first loading lies
    where dense frictional packs have it (0.3-0.6, Jaky's 1 - sin phi for phi of
    25-45 degrees), and unloading leaves lateral stress locked in (K0 rises), as in
    over-consolidated soils."""
    today, _, _ = runs_20
    lat = today.summary["lateral"]
    assert 0.3 < lat["K0_virgin"] < 0.6, lat
    c = today.curve
    unload_end = c[c["stage"] == 2].iloc[-1]
    assert unload_end["K0"] > lat["K0_virgin"] + 0.1
    # the ring's lateral stress is a stress of the specimen: below the vertical one on loading
    load = c[(c["stage"] == 1) & (c["axial_stress_MPa"] > 1)]
    assert (load["lateral_stress_MPa"] < load["axial_stress_MPa"]).all()


@liggghts
def test_overlap_is_measured_at_the_peak(runs_20):
    today, _, _ = runs_20
    ov = today.summary["overlap"]
    assert ov["stage"] == 3                    # the last stage ends at the peak stress
    # Hertz at 20 MPa, 25 GPa: a few per cent of a radius, within the contact law's range
    assert 0.01 < ov["p99"] < ov["max"] < 2 * ov["limit"] and ov["p99"] < ov["limit"]
    assert not ov["beyond_contact_model"]
    assert today.summary["validity"]["warnings"] == []
    # the mean overlap is where the stress-force relation and Hertz put it
    E, nu = today.case["particle.youngs_modulus"], today.case["particle.poisson_ratio"]
    mean, _ = predicted_overlaps(20e6, 0.7e-3, E / (2 * (1 - nu ** 2)))
    assert 0.67 < ov["mean"] / mean < 1.5, (ov, mean)


@liggghts
def test_a_fast_plate_fails_the_gate_and_the_deck_says_where(case_20, runs_20, engine_store):
    """At 170 /s (about 1 m/s) the small specimen is loaded dynamically: the run is
    invalid, says in which stage, and is refused unless invalid runs are accepted."""
    _, _, pack_dir = runs_20
    fast = case_20.with_values({"test.strain_rate": "170 1/s", "test.stages": ["load to 3 MPa"]})
    res = analyse(fast, compress(fast, engine_store, Profile(), progress=False,
                                 pack_dir=pack_dir), pack_dir)
    e = res.summary["energy"]
    assert not res.valid and e["crossing"]["stage"] == 1
    assert e["crossing"]["stage_label"] == "load to 3 MPa"
    assert "stage 1 (load to 3 MPa)" in res.summary["validity"]["reasons"][0]
    with pytest.raises(InvalidRunError, match="--accept-invalid"):
        res.require_valid()
    with accepting_invalid_runs():
        assert res.require_valid() is res
