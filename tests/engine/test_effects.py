"""The effect catalogue: what each effect renders, "off" renders nothing, effects
compose, bounds errors name the key, the crushing decision, the signature
features, add-effect; and real small runs (marker liggghts) in which each DEM
effect leaves its declared signature against the baseline on the same packing. (real LIGGGHTS)"""


from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from helpers.effects import case, run, two_sizes  # noqa: F401

from liggghts_oedo.analysis.parse import iter_dump, read_data_file
from liggghts_oedo.case.geometry import geometry
from liggghts_oedo.effects import (
    CATALOGUE,
    curve_features,
)
from liggghts_oedo.effects.signatures import residual_features
from liggghts_oedo.engine import simulation
from liggghts_oedo.engine.runner import Profile
from liggghts_oedo.engine.simulation import (
    analyse,
    pack,
)


def declared_signature_holds(name, with_effect, without):
    """Every declared feature moved the declared way, and the score is clearly positive."""
    eff = CATALOGUE[name]
    fe, fb = curve_features(with_effect.curve), curve_features(without.curve)
    res = residual_features(fe, fb)
    moved = {k: (res[k], d) for k, d in eff.signature_features.items() if res[k] is not None}
    wrong = {k: v for k, v in moved.items() if v[0] * v[1] <= 0}
    return eff.signature_score(res), moved, wrong


@pytest.mark.liggghts
def test_contact_plasticity_leaves_more_permanent_strain_than_hertz(engine_run):
    """Measured: permanent strain ratio 0.60 (Hertz) -> 0.82 (lambda_p = 0.5),
    unload/load stiffness 1.37 -> 2.63."""
    base = engine_run.result
    on = run(engine_run, engine_run.case.with_effect("contact_plasticity", {"plasticity_ratio": 0.5}))
    fb, fe = curve_features(base.curve), curve_features(on.curve)
    assert fe["permanent_strain_ratio"] > fb["permanent_strain_ratio"] + 0.1
    assert fe["unload_stiffness_ratio"] > 1.4 * fb["unload_stiffness_ratio"]
    score, moved, wrong = declared_signature_holds("contact_plasticity", on, base)
    assert not wrong and score > 0.5, moved


@pytest.mark.liggghts
def test_hysteretic_plasticity_yields_linearly_and_keeps_a_permanent_strain(engine_run):
    """The family's second law (Walton-Braun, edinburgh/stiffness) on the same packing:
    a valid run (energy gate) whose unloading keeps more strain and is stiffer than
    Hertz's, and whose virgin loading stiffens less with stress (linear contacts): the
    secant modulus from 1 to 5 MPa over that from 0.2 to 1 MPa is smaller than Hertz's."""
    base = engine_run.result
    on = run(engine_run, engine_run.case.with_effect("hysteretic_plasticity",
                                                     {"plasticity_ratio": 0.6}))
    assert on.valid, on.summary["validity"]
    fb, fe = curve_features(base.curve), curve_features(on.curve)
    assert fe["permanent_strain_ratio"] > fb["permanent_strain_ratio"] + 0.1
    assert fe["unload_stiffness_ratio"] > 1.4 * fb["unload_stiffness_ratio"]
    score, moved, wrong = declared_signature_holds("hysteretic_plasticity", on, base)
    assert not wrong and score > 0.5, moved

    def hardening(curve):
        c = curve[curve["branch"] == "load"]            # seating and the first loading
        s, e = c["axial_stress_MPa"].to_numpy(), c["axial_strain"].to_numpy()
        eps = [e[np.argmax(s >= x)] for x in (0.2, 1.0, 4.5)]   # first crossings
        return ((4.5 - 1.0) / (eps[2] - eps[1])) / ((1.0 - 0.2) / (eps[1] - eps[0]))
    assert hardening(on.curve) < hardening(base.curve)


@pytest.mark.liggghts
def test_wall_friction_makes_the_top_stress_exceed_the_bottom_stress(engine_run):
    """Measured: bottom/top 1.000 -> 0.54 with mu_w = 0.5; the ring carries the rest
    (the particles drag it down: ring_force_N is negative while loading)."""
    base = engine_run.result
    on = run(engine_run, engine_run.case.with_effect("wall_friction", {"friction": 0.5}))
    fb, fe = curve_features(base.curve), curve_features(on.curve)
    assert abs(fb["bottom_top_ratio"] - 1) < 0.02
    assert fe["bottom_top_ratio"] < 0.8
    c = on.curve[(on.curve["axial_stress_MPa"] > 2) & (on.curve["branch"] == "load")]
    area = geometry(on.case).area
    top, bottom = c["axial_stress_MPa"] * 1e6 * area, c["bottom_stress_MPa"] * 1e6 * area
    # the particles drag the ring down (ring_force_N < 0 while loading);
    # force balance: top = bottom + what the ring carries (+ weight, negligible at MPa)
    np.testing.assert_allclose(top, bottom - c["ring_force_N"], rtol=0.05, atol=0.5)
    assert (-c["ring_force_N"] > 0.15 * top).all()
    score, moved, wrong = declared_signature_holds("wall_friction", on, base)
    assert not wrong and score > 0.5, moved


@pytest.mark.liggghts
def test_particle_crushing_shrinks_particles_and_softens_at_high_stress(engine_run):
    """Same packing and the same timestep (set by the comminution limit): a huge
    strength changes nothing, 30 MPa crushes a few particles above 5 MPa and the
    strain at 10 MPa grows (measured 0.036 -> 0.049, 13 particles)."""
    case = engine_run.case
    # min_size_ratio 0.7: one crushing per particle, and a timestep of 0.7 (not 0.5) x
    strong = run(engine_run, case.with_effect("particle_crushing", {"strength": "5 GPa",
                                                                    "min_size_ratio": 0.7}))
    weak = run(engine_run, case.with_effect("particle_crushing", {"strength": "30 MPa",
                                                                  "min_size_ratio": 0.7}))
    packed = read_data_file(engine_run.pack_dir / "packed.data")
    r0 = packed.radius[np.argsort(packed.id)]

    *_, snap = iter_dump(strong.run_dir / "snapshots.dump")
    assert np.array_equal(snap.radius[np.argsort(snap.id)], r0)
    assert strong.curve["crushed_particles"].max() == 0
    *_, last = iter_dump(weak.run_dir / "snapshots.dump")
    rw = last.radius[np.argsort(last.id)]
    ids = np.sort(last.id)
    # what the script decided is what LIGGGHTS did, particle by particle: the events
    # decided before the last snapshot (a decision at step t is applied after step t)
    events = pd.read_csv(weak.run_dir / "crushing_events.txt", sep=" ")
    assert len(events) > 0
    applied = events[events["step"] < last.step].groupby("id")["diameter_after_m"].last()
    expected = r0.copy()
    expected[np.searchsorted(ids, applied.index.to_numpy())] = applied.to_numpy() / 2
    np.testing.assert_allclose(rw, expected, rtol=1e-8)
    assert (rw < r0).sum() == len(applied) > 0
    log = pd.read_csv(weak.run_dir / "crushing_log.txt", sep=" ")
    assert int(log["crushed_total"].iloc[-1]) == len(events)
    assert int(weak.curve["crushed_particles"].iloc[-1]) == len(events)
    assert (events["mean_stress_Pa"] >= events["strength_Pa"]).all()
    assert weak.curve["fines_fraction"].iloc[-1] > 0
    assert weak.curve["permeability_m2"].iloc[-1] < strong.curve["permeability_m2"].iloc[-1]
    e_strong, e_weak = (float(r.curve["axial_strain"].iloc[-1]) for r in (strong, weak))
    assert e_weak > e_strong + 0.005
    fs, fw = curve_features(strong.curve), curve_features(weak.curve)
    assert fw["stiffness_growth"] < fs["stiffness_growth"] - 0.1


@pytest.mark.liggghts
def test_rolling_resistance_packs_looser(engine_run):
    """Measured: initial porosity 0.453 -> 0.486 with mu_r = 0.3 (its own packing)."""
    on_case = engine_run.case.with_effect("rolling_resistance", {"coefficient": 0.3})
    pack_dir = pack(on_case, engine_run.store, Profile(), progress=False)
    assert pack_dir != engine_run.pack_dir
    on = run(engine_run, on_case, pack_dir)
    base = engine_run.result
    assert on.summary["initial_porosity"] > base.summary["initial_porosity"] + 0.015
    score, moved, wrong = declared_signature_holds("rolling_resistance", on, base)
    assert not wrong and score > 0.5, moved


@pytest.mark.liggghts
def test_apparatus_compliance_on_a_real_curve_needs_no_rerun(engine_run):
    M = 1e9
    on = engine_run.case.with_effect("apparatus_compliance", {"modulus": M})
    assert (simulation.test_definition(on, engine_run.pack_dir)
            == simulation.test_definition(engine_run.case, engine_run.pack_dir))
    res = analyse(on, engine_run.test_dir, engine_run.pack_dir)
    base = engine_run.result.curve
    np.testing.assert_allclose(res.curve["axial_strain"] - base["axial_strain"],
                               (base["axial_stress_MPa"] * 1e6 - 50e3) / M, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(res.curve["porosity"], base["porosity"])
    score, moved, wrong = declared_signature_holds("apparatus_compliance", res, engine_run.result)
    assert not wrong and score > 0.3, moved


@pytest.mark.liggghts
def test_preloading_starts_the_record_on_a_reload(engine_run):
    """A preload to 8 MPa before a record of 5 / 1 / 10 MPa on the same packing: the
    record starts at zero strain at the seating stress with the record's stages, denser,
    its first loading to 5 MPa a reload (stiffer than virgin loading), less of the strain
    reached kept after the first unload, and the whole run, preload included, passes the
    energy gate. Measured: secant to 5 MPa 1.25 x, permanent strain ratio 0.56 -> 0.47,
    initial porosity 0.4554 -> 0.4518."""
    base = engine_run.result
    on = run(engine_run, engine_run.case.with_effect("preloading", {"stress": 8e6}))
    c, b = on.curve, base.curve
    assert c["axial_strain"].iloc[0] == 0.0 and c["stage"].iloc[0] == 0
    assert sorted(set(c["stage"])) == sorted(set(b["stage"]))
    assert on.summary["valid"], on.summary["validity"]

    def secant(curve):
        first = curve[curve["stage"] <= 1]
        return float(first["axial_stress_MPa"].iloc[-1] / first["axial_strain"].iloc[-1])

    assert secant(c) > 1.1 * secant(b)
    assert on.summary["initial_porosity"] < base.summary["initial_porosity"] - 0.002
    fb, fe = curve_features(b), curve_features(c)
    assert fe["permanent_strain_ratio"] < fb["permanent_strain_ratio"] - 0.05
    score, moved, wrong = declared_signature_holds("preloading", on, base)
    assert not wrong and score > 0.3, moved
