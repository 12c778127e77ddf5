"""The real LIGGGHTS on a small specimen (tests/data/small_case.toml, 500 spheres):
weight on the bottom plate, top/bottom stress balance, stage targets, the strain
origin, the run store (cache hits, failed runs kept, finished runs never
overwritten), and the failure modes of a run.

The packing and the compression are done once per session (conftest.engine_run);
the other LIGGGHTS runs here reuse that packing. (real LIGGGHTS)"""


from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import liggghts_oedo.engine.simulation as simulation
from liggghts_oedo.analysis.parse import (
    PACK_COLUMNS,
    TEST_COLUMNS,
    parse_log,
    parse_marker_fields,
    parse_table,
    read_data_file,
)
from liggghts_oedo.case.geometry import geometry
from liggghts_oedo.core.errors import LiggghtsError
from liggghts_oedo.decks.context import render_test
from liggghts_oedo.engine.results import write_result
from liggghts_oedo.engine.runner import Profile, RunStore, execute
from liggghts_oedo.engine.simulation import (
    compress,
    pack,
    parallel_insertion_band,
    run_case,
)

GRAVITY = 9.81


liggghts = pytest.mark.liggghts


def pack_weight(pack_dir: Path) -> float:
    atoms = read_data_file(pack_dir / "packed.data")
    return float(np.sum(4 / 3 * np.pi * atoms.radius ** 3 * atoms.extra["density"])) * GRAVITY


def mtimes(*dirs) -> dict:
    return {p: p.stat().st_mtime_ns for d in dirs for p in Path(d).rglob("*")}


@pytest.fixture(scope="module")
def slow_run(engine_run):
    """The same packing loaded slowly (50 mm/s, about 8 /s on 5.8 mm) to 2 MPa."""
    case = engine_run.case.with_values({"test.plate_speed": "50 mm/s",
                                        "test.stages": ["load to 2 MPa"]})
    d = compress(case, engine_run.store, Profile(), progress=False, pack_dir=engine_run.pack_dir)
    return simulation.analyse(case, d, engine_run.pack_dir)


def mpi_grid(log: Path) -> tuple[int, int, int]:
    """The processor grid LIGGGHTS reports ("  2 by 1 by 1 MPI processor grid")."""
    for line in log.read_text().splitlines():
        if line.strip().endswith("MPI processor grid"):
            a, _, b, _, c = line.split()[:5]
            return int(a), int(b), int(c)
    raise AssertionError(f"{log} names no processor grid")


@liggghts
def test_bottom_plate_carries_the_pack_weight(engine_run):
    done = json.loads((engine_run.pack_dir / "done.json").read_text())
    weight = pack_weight(engine_run.pack_dir)
    assert done["particles"] == 500
    assert done["bottom_force_N"] == pytest.approx(weight, rel=0.02)
    # frictionless ring: it carries no vertical load
    assert abs(done["ring_force_N"]) < 1e-3 * weight


@liggghts
def test_packing_table_and_settling(engine_run):
    table = parse_table(engine_run.pack_dir / "pack_table.txt", PACK_COLUMNS)
    info = parse_log(engine_run.pack_dir / "log.liggghts")
    settled = parse_marker_fields(info.marker("OEDO_SETTLED")[-1])
    assert settled["ke_ratio"] < engine_run.case["packing.settle_kinetic_ratio"]
    assert (table["particles"] == 500).all()
    # sign convention: the bottom force in our tables is positive (the weight)
    assert table["bottom_force_N"].iloc[-1] > 0


@liggghts
def test_force_signs_in_the_test_table(engine_run):
    t = parse_table(engine_run.test_dir / "test_table.txt", TEST_COLUMNS)
    loaded = t["top_force_N"] / geometry(engine_run.case).area > 1e6
    assert loaded.sum() > 10
    assert (t.loc[loaded, "top_force_N"] > 0).all() and (t.loc[loaded, "bottom_force_N"] > 0).all()
    assert (t["particles"] == 500).all()


@liggghts
def test_stage_targets_are_reached(engine_run):
    """Each stage ends at the first output row past its target (the loop checks the
    condition every output interval), so the stress at its end is past the target by
    less than one row's increment, and within 10 % of it here."""
    case = engine_run.case
    t = parse_table(engine_run.test_dir / "test_table.txt", TEST_COLUMNS)
    stress = t["top_force_N"].to_numpy() / geometry(case).area
    info = parse_log(engine_run.test_dir / "log.liggghts")
    done = [parse_marker_fields(m) | {"index": int(m.split()[0])}
            for m in info.marker("OEDO_STAGE_DONE")]
    assert [d["index"] for d in done] == [0, 1, 2, 3]
    targets = [case["test.seating_stress"]] + [s.target for s in case.stages]
    directions = ["load"] + [s.direction for s in case.stages]
    for d, target, direction in zip(done, targets, directions):
        k = d["index"]
        rows = np.nonzero(t["stage"].to_numpy() == k)[0]
        end = rows[-1]
        past = (lambda s: s >= target) if direction == "load" else (lambda s: s <= target)
        assert past(d["stress_Pa"]), (k, d["stress_Pa"], target)
        assert past(stress[end]) and not past(stress[end - 1]), (k, stress[end - 1], stress[end])
        if k > 0:
            assert d["stress_Pa"] == pytest.approx(target, rel=0.10), (k, d["stress_Pa"], target)
    assert t["stage"].is_monotonic_increasing


@liggghts
def test_strain_origin_is_the_seating_point(engine_run):
    case, res = engine_run.case, engine_run.result
    curve, seating = res.curve, res.summary["seating"]
    seat = case["test.seating_stress"]
    assert curve["axial_strain"].iloc[0] == 0.0
    assert curve["axial_stress_MPa"].iloc[0] == pytest.approx(seat / 1e6)
    H0 = seating["initial_height_m"]
    assert curve["plate_z_m"].iloc[0] == pytest.approx(H0)
    # strain is the plate travel from H0 over H0
    assert curve["axial_strain"].to_numpy() == pytest.approx(
        (H0 - curve["plate_z_m"].to_numpy()) / H0, rel=1e-12, abs=1e-15)
    # on the first loading the stress stays at or above the seating stress from there on
    load = curve[curve["branch"] == "load"]
    assert (load["axial_stress_MPa"].iloc[1:] >= seat / 1e6).all()
    # H0 is the plate height where the raw table crosses the seating stress
    t = parse_table(engine_run.test_dir / "test_table.txt", TEST_COLUMNS)
    s = t["top_force_N"].to_numpy() / geometry(case).area
    z = t["plate_z_m"].to_numpy()
    i = int(np.nonzero(z <= H0)[0][0])
    assert s[i - 1] <= seat <= s[i] and z[i] <= H0 <= z[i - 1]
    # and the initial porosity is taken there
    atoms = read_data_file(engine_run.test_dir / "packed.data")
    solid = float(np.sum(4 / 3 * np.pi * atoms.radius ** 3))
    n0 = 1 - solid / (geometry(case).area * H0)
    assert res.summary["initial_porosity"] == pytest.approx(n0, rel=1e-12)
    assert curve["porosity"].iloc[0] == pytest.approx(n0, rel=1e-12)


@liggghts
def test_curve_and_summary(engine_run):
    res = engine_run.result
    c = res.curve
    for col in ("axial_strain", "axial_stress_MPa", "bottom_stress_MPa", "porosity",
                "void_ratio", "permeability_m2", "stage", "branch"):
        assert col in c, col
    assert set(c["branch"]) == {"load", "unload", "reload"}
    assert c["void_ratio"].to_numpy() == pytest.approx(
        (c["porosity"] / (1 - c["porosity"])).to_numpy())
    s = res.summary
    assert s["particle_count"] == 500
    assert 0.3 < s["initial_porosity"] < 0.5 and s["final_porosity"] < s["initial_porosity"]
    assert 0 < s["permeability_reduction_percent"] < 100
    assert s["constrained_modulus_MPa"] is not None and s["constrained_modulus_MPa"] > 0
    assert s["max_axial_stress_MPa"] >= 10.0


@liggghts
def test_top_and_bottom_stress_agree_at_a_slow_rate(slow_run):
    """Frictionless walls: the ring carries nothing, so the bottom plate carries what
    the top plate pushes (plus 60 Pa of weight). Measured: median 0.14 %, largest 2.0 %
    at a collapse of the fabric near 0.75 MPa (at 200 mm/s the largest is 16 %)."""
    c = slow_run.curve
    above = c["axial_stress_MPa"] > 0.5
    assert above.sum() >= 10
    top, bottom = c.loc[above, "axial_stress_MPa"], c.loc[above, "bottom_stress_MPa"]
    imbalance = ((top - bottom).abs() / top).to_numpy()
    assert imbalance.max() < 0.05, imbalance.max()
    assert np.median(imbalance) < 0.005
    assert (c.loc[above, "ring_force_N"].abs() < 1e-6).all()


@liggghts
def test_second_run_is_a_cache_hit(engine_run, monkeypatch):
    before = mtimes(engine_run.pack_dir, engine_run.test_dir)
    calls = []

    def no_liggghts(*args, **kwargs):
        calls.append(args)
        raise AssertionError("LIGGGHTS was run again for a finished run")
    monkeypatch.setattr(simulation, "execute", no_liggghts)
    res = run_case(engine_run.case, engine_run.store, Profile(), progress=False)
    assert res.run_dir == engine_run.test_dir and not calls
    assert mtimes(engine_run.pack_dir, engine_run.test_dir) == before
    # a change of test modulus or friction reuses the packing without running it
    stiffer = engine_run.case.with_values({"youngs_modulus": "50 GPa", "friction": 0.3})
    assert pack(stiffer, engine_run.store, Profile(), progress=False) == engine_run.pack_dir
    assert simulation.test_definition(stiffer, engine_run.pack_dir) != \
        simulation.test_definition(engine_run.case, engine_run.pack_dir)


@liggghts
def test_error_line_is_quoted_and_the_run_kept(engine_run, tmp_path):
    """The test deck without `hard_particles yes`: LIGGGHTS refuses a 25 GPa modulus."""
    store = RunStore(tmp_path)

    def build(d):
        render_test(engine_run.case).write(d)
        shutil.copyfile(engine_run.pack_dir / "packed.data", d / "packed.data")
        deck = (d / "oedometer.in").read_text()
        (d / "oedometer.in").write_text(deck.replace("hard_particles  yes\n", ""))
        execute(d, "oedometer.in", Profile())
        return {}
    with pytest.raises(LiggghtsError) as exc:
        store.run("broken", {"deck": "no hard_particles"}, build)
    msg = str(exc.value)
    assert "ERROR: youngsModulus <= 1e9 required for SI units" in msg
    kept = Path(exc.value.run_dir)
    assert kept.name.startswith("failed-broken-") and (kept / "log.liggghts").exists()


@liggghts
def test_deck_that_stops_early_is_a_failure(tmp_path):
    (tmp_path / "in.deck").write_text('print "hello"\n')
    with pytest.raises(LiggghtsError, match="no OEDO_DONE"):
        execute(tmp_path, "in.deck", Profile())
    (tmp_path / "in.deck").write_text('print "OEDO_FAIL settle: not settled"\nprint "OEDO_DONE"\n')
    with pytest.raises(LiggghtsError, match="run failed: settle: not settled"):
        execute(tmp_path, "in.deck", Profile())


@liggghts
def test_unreachable_stage_names_the_stage_and_keeps_the_run(engine_run):
    """5 MPa particles cannot carry 5 MPa within the plate travel a stage is allowed."""
    case = engine_run.case.with_values({"youngs_modulus": "5 MPa",
                                        "test.stages": ["load to 5 MPa"],
                                        "test.output_strain_interval": 0.01})
    finished = mtimes(engine_run.test_dir)
    with pytest.raises(LiggghtsError) as exc:
        compress(case, engine_run.store, Profile(), progress=False, pack_dir=engine_run.pack_dir)
    msg = str(exc.value)
    assert "stage 1 (load to 5 MPa) not reached" in msg
    kept = Path(exc.value.run_dir)
    assert kept.exists() and kept.name.startswith("failed-test-") and str(kept) in msg
    assert (kept / "log.liggghts").exists() and (kept / "test_table.txt").exists()
    final = engine_run.store.path("test", simulation.test_definition(case, engine_run.pack_dir))
    assert not final.exists()
    assert mtimes(engine_run.test_dir) == finished          # the finished run is untouched


@pytest.mark.liggghts
def test_a_stage_past_max_strain_fails(engine_run):
    """test.max_strain: "a stage not reached by this strain fails" (strain from seating)."""
    case = engine_run.case.with_values({"test.max_strain": 2e-3})
    with pytest.raises(LiggghtsError) as exc:
        compress(case, engine_run.store, Profile(), progress=False, pack_dir=engine_run.pack_dir)
    msg = str(exc.value)
    assert "stage 1 (load to 5 MPa) not reached by the strain limit test.max_strain" in msg
    table = parse_table(Path(exc.value.run_dir) / "test_table.txt")
    z = table["plate_z_m"].to_numpy()
    seated = engine_run.result.summary["seating"]["initial_height_m"]
    # it stopped within a few output rows past 0.2 % strain, far from the 5 MPa target
    assert (seated - z.min()) / seated < 2e-3 + 5 * case["test.output_strain_interval"]


@liggghts
def test_two_ranks_use_the_decks_grid_and_reproduce_the_curve(engine_run, tmp_path):
    """--np 2 under mpirun. The pour is split across the cylinder (2 x 1 x 1, the
    settling pack would leave the upper rank of a z split idle); the test on this
    specimen, taller (5.8 mm) than pi/4 of its 6 mm diameter, is split along z. No
    sphere is lost, and from the same packing the curve is the one-rank curve to
    within the chaos of a changed summation order. That chaos lives in the seating toe
    (the loose top rearranges), so the strain is compared from 1 MPa on."""
    profile = Profile(np=2)
    store = RunStore(tmp_path / "runs")
    # insert/pack keeps a radius off the cut between ranks (15 % of this 6 mm ring):
    # the one-rank cloud's 0.3 solid fraction leaves 26 of 500 spheres out at two
    dilute = engine_run.case.with_values({"packing.insertion_volume_fraction": 0.22})
    assert parallel_insertion_band(dilute, 2) == pytest.approx(0.7 * 6 / (math.pi * 9), rel=1e-6)
    pack_dir = pack(dilute, store, profile, progress=False)
    assert mpi_grid(pack_dir / "log.liggghts") == (2, 1, 1)
    assert json.loads((pack_dir / "done.json").read_text())["particles"] == 500

    case = engine_run.case.with_values({"test.stages": ["load to 5 MPa"]})
    test_dir = compress(case, store, profile, progress=False, pack_dir=engine_run.pack_dir)
    assert mpi_grid(test_dir / "log.liggghts") == (1, 1, 2)
    two = simulation.analyse(case, test_dir, engine_run.pack_dir)
    assert two.summary["particle_count"] == 500
    def strain_past_the_toe(c):
        first = c[c["stage"] <= 1]
        s = np.maximum.accumulate(first["axial_stress_MPa"].to_numpy())
        lo, hi = np.interp([1.0, 4.0], s, first["axial_strain"])
        return float(hi - lo)
    assert strain_past_the_toe(two.curve) == pytest.approx(
        strain_past_the_toe(engine_run.result.curve), rel=0.08)
    m1 = engine_run.result.summary["constrained_modulus_MPa"]
    assert two.summary["constrained_modulus_MPa"] == pytest.approx(m1, rel=0.25)


@liggghts
def test_summary_and_result_folder_carry_the_compression_quantities(engine_run, tmp_path):
    """A real curve: a compression index and a swelling index on its e-log curve (the
    unload swells back less than the first loading compressed), both yield stresses, the
    secant modulus beside the summary's own, and the e-log figure in the result folder."""
    res = engine_run.result
    comp = res.summary["compression"]
    assert comp["void_ratio_source"] == "void_ratio column"
    assert 0 < comp["swelling"][0]["Cs"] < comp["Cc"]
    lo, hi = comp["Cc_range_MPa"]
    assert hi == pytest.approx(res.curve.loc[res.curve["stage"] <= 1, "axial_stress_MPa"].max())
    assert lo == pytest.approx(hi / 10 ** 0.5)
    assert comp["yield_casagrande_MPa"] > 0 and comp["yield_pacheco_silva_MPa"] > 0
    assert comp["secant_modulus_MPa"] == pytest.approx(res.summary["constrained_modulus_MPa"])
    assert comp["tangent_modulus_MPa"] > 0
    json.dumps(comp)
    out = write_result(res, tmp_path / "result")
    assert (out / "e_log_stress.png").stat().st_size > 10_000
    assert json.loads((out / "summary.json").read_text())["compression"]["Cc"] == comp["Cc"]
