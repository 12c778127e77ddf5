"""The energy gate, lateral stress and contact overlaps on tables whose answers are
worked out by hand (no LIGGGHTS)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from helpers import FIXTURES

from liggghts_oedo.analysis.curve import lateral_stress, oedometer_curve
from liggghts_oedo.analysis.energy import (
    QUASI_STATIC_FRACTION,
    energy_balance,
    plate_work,
)
from liggghts_oedo.analysis.overlap import (
    K0_TYPICAL,
    overlap_summary,
    predicted_overlaps,
    relative_overlaps,
)
from liggghts_oedo.analysis.parse import TEST_COLUMNS, parse_table, read_data_file

AREA = math.pi * 0.003 ** 2


def ramp(n=201, k=2e9, h0=0.006, dz=3e-4, ke=1e-9, spin=0.0, stage=1):
    """A linear load ramp: stress k (h0 - z) / h0 as the plate goes down by dz."""
    z = np.linspace(h0, h0 - dz, n)
    s = k * (h0 - z) / h0
    return pd.DataFrame({"axial_stress_MPa": s / 1e6, "plate_z_m": z,
                         "axial_strain": (h0 - z) / h0, "stage": stage,
                         "kinetic_energy_J": np.full(n, ke),
                         "spin_energy_J": np.full(n, spin)})


def test_plate_work_of_a_linear_ramp_is_half_force_times_travel():
    c = ramp()
    net, through = plate_work(c["axial_stress_MPa"] * 1e6, c["plate_z_m"], AREA)
    s_end = c["axial_stress_MPa"].iloc[-1] * 1e6
    expect = 0.5 * s_end * AREA * 3e-4
    assert net[-1] == pytest.approx(expect, rel=1e-12)      # trapezoids are exact on a line
    assert through[-1] == pytest.approx(expect, rel=1e-12)


def test_unloading_returns_work_but_the_throughput_keeps_counting():
    up = ramp()
    down = up.iloc[::-1].reset_index(drop=True)
    c = pd.concat([up, down], ignore_index=True)
    net, through = plate_work(c["axial_stress_MPa"] * 1e6, c["plate_z_m"], AREA)
    assert net[-1] == pytest.approx(0.0, abs=1e-15)          # an elastic loop: no net work
    assert through[-1] == pytest.approx(2 * through[len(up) - 1], rel=1e-12)


def test_a_quiet_run_is_valid_and_reports_its_affine_motion():
    c = ramp(ke=1e-9)
    mass, v = 2e-4, 0.2
    e = energy_balance(c, area=AREA, specimen_mass=mass, plate_speed=v)
    assert e.valid and e.crossing is None
    assert e.affine_kinetic_energy_J == pytest.approx(mass * v * v / 6)
    assert e.kinetic_to_affine_max == pytest.approx(1e-9 / (mass * v * v / 6))
    assert e.kinetic_to_work_sustained_max == pytest.approx(e.kinetic_to_work_max) and e.bursts == 0
    # checked from 1 MPa on: the worst ratio is the first row at or past 1 MPa
    s = c["axial_stress_MPa"].to_numpy()
    i = int(np.nonzero(s >= 1.0)[0][0])
    _, through = plate_work(s * 1e6, c["plate_z_m"], AREA)
    assert e.kinetic_to_work_max == pytest.approx(1e-9 / through[i])
    assert e.check_from_MPa == 1.0


def test_a_spinning_run_is_invalid_and_says_where_and_why():
    c = ramp(ke=1e-9, spin=0.0)
    hot = c["axial_stress_MPa"] > 1.5                        # from 1.5 MPa on, a spin-up
    _, through = plate_work(c["axial_stress_MPa"] * 1e6, c["plate_z_m"], AREA)
    c.loc[hot, "kinetic_energy_J"] = 3 * QUASI_STATIC_FRACTION * through[hot.to_numpy()]
    c.loc[hot, "spin_energy_J"] = 0.99 * c.loc[hot, "kinetic_energy_J"]
    e = energy_balance(c, area=AREA, specimen_mass=2e-4, plate_speed=0.2,
                       stage_labels={1: "load to 2 MPa"})
    assert not e.valid
    first = int(np.nonzero(hot.to_numpy())[0][0])
    # the running median (0.25 % strain = 11 rows here) names it within half a window
    assert abs(e.crossing["row"] - first) <= 5 and e.crossing["stage_label"] == "load to 2 MPa"
    row = e.crossing["row"]
    assert e.crossing["stress_MPa"] == pytest.approx(c["axial_stress_MPa"].iloc[row])
    assert e.spin_share_at_peak == pytest.approx(0.99)
    text = e.describe()
    assert text.startswith("INVALID") and "load to 2 MPa" in text and "rigid rotation" in text


def test_a_burst_of_rearrangement_is_reported_but_does_not_invalidate():
    """A loose pack collapses locally: kinetic energy jumps for a few rows and damps out.
    The raw peak passes the bound, the sustained kinetic energy does not."""
    c = ramp(ke=1e-9)
    _, through = plate_work(c["axial_stress_MPa"] * 1e6, c["plate_z_m"], AREA)
    c.loc[100:102, "kinetic_energy_J"] = 5 * QUASI_STATIC_FRACTION * through[100:103]
    e = energy_balance(c, area=AREA, specimen_mass=2e-4, plate_speed=0.2)
    assert e.valid and e.bursts == 1
    assert e.kinetic_to_work_max == pytest.approx(5 * QUASI_STATIC_FRACTION)
    assert e.kinetic_to_work_sustained_max < 0.01 * QUASI_STATIC_FRACTION
    assert "1 transient burst" in e.describe()


def test_a_low_stress_test_is_checked_from_half_its_peak():
    c = ramp(k=1e7)                                          # peaks at 0.5 MPa
    e = energy_balance(c, area=AREA, specimen_mass=2e-4, plate_speed=0.2)
    assert e.check_from_MPa == pytest.approx(0.5 * c["axial_stress_MPa"].max())


def test_lateral_stress_is_radial_force_over_the_wetted_ring():
    assert lateral_stress(2 * math.pi * 0.003 * 0.005 * 4e6, 0.003, 0.005) == pytest.approx(4e6)


def test_overlaps_of_two_spheres_and_their_walls():
    r = np.array([1e-3, 0.5e-3])
    xyz = np.array([[0.0, 0.0, 2e-3], [1.45e-3, 0.0, 2e-3]])   # gap 1.45 mm, radii sum 1.5 mm
    rel = relative_overlaps(xyz, r)
    assert rel.tolist() == pytest.approx([0.05e-3 / 0.5e-3])   # over the smaller radius
    # the big one touches the bottom plate (z = 0.95 mm) and the ring (R = 1.9 mm at x = 1 mm)
    xyz2 = np.array([[0.95e-3, 0.0, 0.95e-3]])
    rel2 = relative_overlaps(xyz2, r[:1], ring_radius=1.9e-3, top=5e-3)
    assert sorted(rel2) == pytest.approx([0.05, 0.05])
    s = overlap_summary(np.concatenate([rel, rel2]))
    assert s["max"] == pytest.approx(0.1) and s["contacts"] == 3
    assert overlap_summary(np.zeros(0))["contacts"] == 0


def test_predicted_overlaps_balance_the_mean_contact_force_and_scale_like_hertz():
    sigma, d, Es = 20e6, 0.7e-3, 1.3e10
    mean, p99 = predicted_overlaps(sigma, d, Es)
    r = d / 2
    force = 4 / 3 * Es * math.sqrt(r / 2) * (mean * r) ** 1.5        # Hertz, equal spheres
    p = sigma * (1 + 2 * K0_TYPICAL) / 3
    assert force == pytest.approx(math.pi * d * d * p / 3.6, rel=1e-12)
    assert p99 / mean == pytest.approx(math.log(100) ** (2 / 3))
    # size-free, and delta/r ~ (sigma/E*)^(2/3)
    assert predicted_overlaps(sigma, 2e-3, Es)[0] == pytest.approx(mean, rel=1e-12)
    assert predicted_overlaps(8 * sigma, d, 8 * Es)[0] == pytest.approx(mean, rel=1e-12)
    assert predicted_overlaps(8 * sigma, d, Es)[0] == pytest.approx(4 * mean, rel=1e-12)
    lin_mean, lin_p99 = predicted_overlaps(sigma, d, Es, hertz=False)
    assert math.pi * r * Es / 2 * lin_mean * r == pytest.approx(math.pi * d * d * p / 3.6)
    assert lin_p99 / lin_mean == pytest.approx(math.log(100))


def test_the_gate_on_a_stored_liggghts_table():
    """The stored 120-sphere run (tests/fixtures, analytic ring, 8 /s): quasi-static, its
    kinetic energy of the order of the specimen's own motion, K0 a dense pack's."""
    fixtures = FIXTURES
    table = parse_table(fixtures / "test_table.txt", TEST_COLUMNS)
    atoms = read_data_file(fixtures / "packed.data")
    R = 0.002                                                  # the fixtures' 4 mm ring
    curve, _ = oedometer_curve(
        table, area=math.pi * R * R, solid_volume=float(np.sum(4 / 3 * np.pi * atoms.radius ** 3)),
        specific_surface=6 / 0.7e-3, seating_stress=5e4,
        stage_directions={0: "load", 1: "load", 2: "unload", 3: "load"}, ring_radius=R)
    mass = float(np.sum(4 / 3 * np.pi * atoms.radius ** 3 * atoms.extra["density"]))
    e = energy_balance(curve, area=math.pi * R * R, specimen_mass=mass,
                       plate_speed=8 * 0.0033)                  # 8 /s over the fill height
    assert e.valid and e.kinetic_to_work_sustained_max < 0.3 * QUASI_STATIC_FRACTION
    load = curve[(curve["stage"] == 1) & (curve["axial_stress_MPa"] > 1)]
    assert len(load) >= 3 and load["K0"].between(0.3, 0.7).all()
