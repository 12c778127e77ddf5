"""Calibration: the searches on stand-in objectives (no LIGGGHTS: the search loop is apart
from the solver call), then the real thing on the shipped lab set, the CLI and its JSON.

Stand-in model (exact where the search's physics holds): a toe of rearrangement that does
not depend on the modulus, then Hertz-like strain gained beyond it that scales as
E^(-2/3), plus optionally a plastic part that does not scale (the search's fixed-fabric
prediction is then too short and it must iterate)."""


from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from types import SimpleNamespace as NS

import numpy as np
import pandas as pd
import pytest
from helpers import ROOT, SMALL_CASE
from helpers.labs import stand_in_curve, stand_in_lab

from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli.lab import match_porosity
from liggghts_oedo.core.errors import InvalidRunError
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.inference.calibrate import (
    Evaluation,
    Parameter,
    make_parameter,
    nelder_mead,
    parse_grid,
    rise_note,
    search_modulus,
    search_packing_friction,
    tidy,
)
from liggghts_oedo.inference.calibrate import objective as obj_mod
from liggghts_oedo.inference.calibrate.calibration import beyond_noise_note
from liggghts_oedo.inference.calibrate.identifiability import identifiability
from liggghts_oedo.inference.calibrate.parameters import bound_side
from liggghts_oedo.inference.calibrate.report import Calibration
from liggghts_oedo.lab.compare import compare, toe_reference
from liggghts_oedo.lab.format import read_lab
from liggghts_oedo.lab.noise import lab_noise

KEY = "particle.youngs_modulus"


SHIPPED = ROOT / "lab" / "small_e32_noise0p4"




@dataclass
class FakeResult:
    curve: pd.DataFrame
    summary: dict = field(default_factory=lambda: {"initial_porosity": 0.45})


class StandInObjective:
    """The objective's interface (case, lab, modulus_range, evaluate) on the stand-in model."""

    def __init__(self, lab, plastic=0.0):
        self.case = Case.load(SMALL_CASE)
        self.lab, self.plastic, self.modulus_range = lab, plastic, None
        self.history = []

    def evaluate(self, values):
        E = values.get(KEY, self.case[KEY])
        curve = stand_in_curve(E, self.plastic)
        cmp = compare(curve, self.lab)
        ev = Evaluation({KEY: E}, cmp.error, cmp, FakeResult(curve), Path("."), Path("."),
                        True, 0.0)
        self.history.append(ev)
        return ev




def grid_minimum(obj, lo=30e9, hi=34e9, n=81):
    """The fine grid: 0.05 GPa steps around the truth."""
    errs = [(E, obj.evaluate({KEY: E}).error) for E in np.linspace(lo, hi, n)]
    return min(errs, key=lambda t: t[1])


def test_a_search_run_that_fails_the_energy_gate_is_left_out_and_said(tmp_path):
    """The second run of the search (its first step) fails the energy gate: the search is
    not fitted to it, steps off it, spends a run of its budget on it and ends on valid runs."""
    from liggghts_oedo.core.errors import InvalidRunError
    lab = stand_in_lab(tmp_path, noise=0.004, seed=2)

    class Bursting(StandInObjective):
        calls = 0

        def evaluate(self, values):
            self.calls += 1
            if self.calls == 2:
                raise InvalidRunError(["INVALID run: energy: sustained kinetic energy ..."])
            return super().evaluate(values)

    obj = Bursting(lab)
    logged = []
    res = search_modulus(obj, KEY, start=25e9, max_runs=5, log=logged.append)
    assert len(res.invalid) == 1 and res.invalid[0] not in [e.values[KEY] for e in obj.history]
    assert res.value in [e.values[KEY] for e in obj.history]
    assert len(obj.history) + len(res.invalid) <= 5
    assert res.value == pytest.approx(32e9, rel=0.03)
    assert any("left out" in x and "INVALID" in x for x in logged), logged
    assert any("energy gate" in s.why for s in res.steps)


@pytest.mark.parametrize("plastic", [0.0, 0.3, 0.5])
def test_modulus_search_reaches_the_fine_grid_minimum_in_at_most_5_runs(tmp_path, plastic):
    lab = stand_in_lab(tmp_path, plastic=plastic, noise=0.004, seed=2)
    obj = StandInObjective(lab, plastic)
    res = search_modulus(obj, KEY, start=25e9, max_runs=5, log=lambda *a: None)
    runs = len(obj.history)
    E_grid, err_grid = grid_minimum(StandInObjective(lab, plastic))
    assert runs <= 5
    assert res.converged
    assert res.error <= 1.01 * err_grid
    assert res.value == pytest.approx(E_grid, rel=0.01)
    if plastic == 0.0:      # the fixed-fabric law holds: the first prediction is nearly there
        assert runs <= 3 and res.estimates[0] == pytest.approx(32e9, rel=0.01)


@pytest.mark.parametrize("plastic", [0.0, 0.5])
def test_a_settled_search_stops_early_and_leaves_realisations_near_its_estimate(tmp_path,
                                                                            plastic):
    """settle=5 %: the search stops once its estimate is within 5 % of a run that says so
    too (well before the fine-grid minimum is pinned to 0.3 %), and the rest of its
    budget goes to realisations DITHER apart around the estimate, off its runs."""
    from liggghts_oedo.inference.calibrate import realisations
    from liggghts_oedo.inference.calibrate.modulus import DITHER
    lab = stand_in_lab(tmp_path, plastic=plastic, noise=0.004, seed=2)
    full = search_modulus(StandInObjective(lab, plastic), KEY, start=25e9, max_runs=5,
                          log=lambda *a: None)
    obj = StandInObjective(lab, plastic)
    res = search_modulus(obj, KEY, start=25e9, max_runs=5, settle=0.05, log=lambda *a: None)
    assert res.settled and "settled" in res.steps[-1].why
    assert len(obj.history) < len(full.evaluations)
    est = res.surrogate_value
    assert est == pytest.approx(full.value, rel=0.05)
    more = realisations(res, 5 - len(obj.history))
    assert len(more) == 5 - len(obj.history)
    ran = [e.values[KEY] for e in obj.history]
    assert all(min(abs(math.log(x / r)) for r in ran) > 0.003 for x in more)
    assert all(abs(math.log(x / est)) <= 0.05 for x in more)
    assert len(set(more)) == len(more)
    assert any(x == pytest.approx(est * (1 + DITHER), rel=1e-3) or
               x == pytest.approx(est * (1 - DITHER), rel=1e-3) for x in more)
    # without settle nothing changes: the search is the one above
    assert not full.settled


def test_toe_reference_is_the_lab_strain_at_a_fifth_of_the_peak(tmp_path):
    lab = stand_in_lab(tmp_path)
    toe = toe_reference(lab)
    assert toe.stress_MPa == pytest.approx(2.0, rel=0.01)
    c = stand_in_curve(32e9)
    first = c[c["stage"] == 1]
    assert toe.lab_strain == pytest.approx(np.interp(2.0, first["axial_stress_MPa"],
                                                     first["axial_strain"]), rel=0.01)


def test_packing_friction_search_on_a_monotone_porosity(tmp_path):
    """porosity(mu) rising and flattening like a real packing's: the secant finds mu for
    porosity 0.458 within the tolerance in a few packings."""
    measured = [(0.0, 0.4413), (0.1, 0.4502), (0.2, 0.4534), (0.35, 0.4561), (0.5, 0.4648)]

    def porosity(mu):
        return float(np.interp(mu, *zip(*measured)))

    class PorosityObjective:
        case = Case.load(SMALL_CASE)
        pack_dir = Path("pack-0")
        history = []

        def evaluate_many(self, batch, kind="compression"):
            mu = batch[0]["packing.friction"]
            ev = Evaluation(batch[0], float("nan"), None,
                            FakeResult(None, {"initial_porosity": porosity(mu)}), Path("."),
                            Path(f"pack-{mu}"), True, 0.0, kind)
            self.history.append(ev)
            return [ev]

    obj = PorosityObjective()
    ps = search_packing_friction(obj, 0.4600, tol=0.002, first_porosity=porosity(0.2),
                                 log=lambda *a: None)
    assert abs(ps.porosity - 0.46) <= 0.002
    assert len(obj.history) <= 3
    assert ps.case["packing.friction"] == ps.value

    # another way of packing: every trial carries it, and the first is run, not assumed
    obj.history = []
    other = {"packing.insertion_volume_fraction": 0.15, "packing.seed": 10507}
    ps = search_packing_friction(obj, 0.4600, tol=0.002, first_porosity=porosity(0.2),
                                 values=other, log=lambda *a: None)
    assert abs(ps.porosity - 0.46) <= 0.002
    assert all(e.values.items() >= other.items() for e in obj.history)
    assert ps.case["packing.insertion_volume_fraction"] == 0.15 and ps.case["packing.seed"] == 10507


def test_nelder_mead_on_two_scaled_parameters():
    target = {"particle.friction": 0.42, KEY: 31e9}
    params = [Parameter("particle.friction", 0.1, 1.0), Parameter(KEY, 10e9, 80e9, log=True)]

    class Quadratic:
        calls = 0

        def evaluate_many(self, batch):
            return [self.evaluate(v) for v in batch]

        def evaluate(self, v):
            Quadratic.calls += 1
            err = math.hypot(v["particle.friction"] - 0.42, math.log(v[KEY] / 31e9))
            return Evaluation(dict(v), err, None, None, Path("."), Path("."), True, 0.0)

    res = nelder_mead(Quadratic(), params, {"particle.friction": 0.6, KEY: 25e9},
                      max_runs=60, xtol=0.002, ftol=1e-5, log=lambda *a: None)
    assert res.values["particle.friction"] == pytest.approx(target["particle.friction"], abs=0.01)
    assert res.values[KEY] == pytest.approx(target[KEY], rel=0.02)
    assert Quadratic.calls <= 60


def test_parameters_and_grids():
    case = Case.load(SMALL_CASE)
    p = make_parameter(case, "youngs_modulus")
    assert p.key == KEY and p.log and p.lo == pytest.approx(5e9) and p.hi == pytest.approx(125e9)
    assert p.from_unit(p.to_unit(32e9)) == pytest.approx(32e9)
    key, vals = parse_grid(case, "youngs_modulus=10GPa:40GPa:7")
    assert key == KEY and vals == pytest.approx([10e9, 15e9, 20e9, 25e9, 30e9, 35e9, 40e9])
    assert parse_grid(case, "friction=0.3,0.5")[1] == [0.3, 0.5]
    assert parse_grid(case, "youngs_modulus=10GPa:40GPa:3:log")[1] == pytest.approx(
        [10e9, 20e9, 40e9], rel=1e-3)
    with pytest.raises(ValueError, match="has no unit"):
        parse_grid(case, "youngs_modulus=30")
    with pytest.raises(ValueError, match="not a case key"):
        make_parameter(case, "youngs_modulous")
    assert tidy(3.14159e10) == 3.142e10


def test_shipped_lab_set_has_no_trace_of_its_truth():
    files = sorted(p.name for p in SHIPPED.iterdir())
    assert {"curve.csv", "meta.json"} <= set(files)
    meta = json.loads((SHIPPED / "meta.json").read_text())
    text = json.dumps(meta).lower()
    assert "modulus" not in text and "effect" not in text and "gpa" not in text
    assert "small_0p7mm" not in text
    header = (SHIPPED / "curve.csv").read_text().splitlines()[0]
    assert header == "axial_strain,axial_stress_MPa,bottom_stress_MPa,porosity"
    lab = read_lab(SHIPPED)
    assert [s.label() for s in lab.stages] == [s.label() for s in Case.load(SMALL_CASE).stages]


def test_a_rise_of_the_measured_error_is_said_and_explained():

    def ev(err, toe):
        return NS(error=err, comparison=NS(toe_corrected_error=toe))
    note = rise_note(ev(0.0694, 0.0549), ev(0.1797, 0.0175))
    assert "6.94% -> 17.97%" in note and "5.49% -> 1.75%" in note and "toe" in note
    assert rise_note(ev(0.09, 0.08), ev(0.01, 0.01)) is None


def test_a_modulus_on_its_search_bound_is_reported_as_a_bound():
    """A search that ends on its bound has found no estimate: the report says '>=' and
    gives no per-run scatter that would read as an uncertainty."""
    par = Parameter("particle.youngs_modulus", 5e9, 125e9, True)
    assert bound_side(124e9, par) == "upper" and bound_side(5.1e9, par) == "lower"
    assert bound_side(30e9, par) is None
    ev = NS(comparison=NS(toe_corrected_error=None))
    modulus = NS(key=par.key, estimates=[124e9, 125e9, 125e9])
    cal = Calibration(case=None, parameters={par.key: 125e9}, error_before=0.4,
                      error_after=0.37, before=ev, after=ev, runs=5, packings=1, executed=5,
                      liggghts_wall_s=1.0, wall_s=1.0, modulus=modulus,
                      at_bound={par.key: "upper"})
    text = cal.describe()
    assert "particle.youngs_modulus >= 125 GPa: the upper search bound, a bound" in text
    assert "per-run estimates" not in text and "scatter" not in text
    cal.at_bound = {}
    assert "the packing-to-packing and fabric scatter is not in it" in cal.describe()


def test_calibrate_matches_a_stated_initial_porosity_unless_told_not_to(capsys):
    """What the lab states (its initial porosity) is matched before what it does not (the
    modulus) by default, and the command line says so; --no-packing-friction turns it off."""
    assert match_porosity(NS(initial_porosity=0.391), None) is True
    assert "stated initial porosity 0.3910" in capsys.readouterr().err
    assert match_porosity(NS(initial_porosity=0.391), False) is False
    assert match_porosity(NS(initial_porosity=None), None) is False
    assert match_porosity(NS(initial_porosity=None), True) is True


def test_a_misfit_well_above_the_lab_noise_is_said_in_words(tmp_path):
    """A calibrated error several times the lab's own noise means model and lab disagree
    beyond noise; at the noise it is said nothing."""
    noise = lab_noise(stand_in_lab(tmp_path, noise=0.004, seed=3))[0]
    assert 0.001 < noise < 0.01
    assert beyond_noise_note(1.2 * noise, noise) is None
    note = beyond_noise_note(4.5 * noise, noise)
    assert note and "4.5 x the lab's own noise" in note and "beyond noise" in note
    assert beyond_noise_note(0.05, 0.0) is None


def test_a_valley_the_search_walks_is_reported_as_not_identifiable():
    """A lab that fixes only E x friction-ish (a valley in ln E + 2 mu): the Nelder-Mead
    runs themselves show the flat direction and the correlation; a round bowl shows
    none."""
    params = [Parameter("particle.friction", 0.1, 1.0), Parameter(KEY, 10e9, 80e9, log=True)]

    def search(across, along):
        class Surface:
            def evaluate_many(self, batch):
                return [self.evaluate(v) for v in batch]

            def evaluate(self, v):
                a = math.log(v[KEY] / 31e9) + 2 * (v["particle.friction"] - 0.42)
                b = 2 * (v["particle.friction"] - 0.42) - math.log(v[KEY] / 31e9)
                err = math.sqrt(0.01 ** 2 + across * a * a + along * b * b)
                return Evaluation(dict(v), err, None, None, Path("."), Path("."), True, 0.0)

        res = nelder_mead(Surface(), params, {"particle.friction": 0.6, KEY: 25e9},
                          max_runs=25, log=lambda *a: None)
        return identifiability([e.values for e in res.evaluations],
                               [e.error for e in res.evaluations], params, 0.004)

    valley = search(1.0, 1e-5)
    assert len(valley.flat) == 1
    bowl = search(1.0, 1.0)
    assert bowl.flat == [] and abs(bowl.correlations[0][1]) < 0.5


def test_a_porosity_probe_is_not_refused_by_the_energy_gate_but_a_compression_is(
        monkeypatch, tmp_path):
    """A probe reads only the porosity at the seating point; a fast plate may fail the
    energy gate later in its short stage (seen: KE/W 0.05 at 0.11 MPa on the small case at
    200 mm/s), which must not stop the packing-friction search. A compression is judged."""
    class Invalid:
        summary = {"initial_porosity": 0.41}

        def require_valid(self):
            raise InvalidRunError(["energy: sustained kinetic energy 0.053"], tmp_path)

    class Executor:
        jobs = 1

        def run(self, jobs, priority=0):
            return [SimpleNamespace(pack_dir=str(tmp_path), pack_executed=True,
                                    liggghts_wall_s=0.0, run_dir=str(tmp_path), executed=True)
                    for _ in jobs]

    monkeypatch.setattr(obj_mod, "analyse", lambda case, run_dir, pack_dir: Invalid())
    o = obj_mod.LabObjective(Case.load(SMALL_CASE), None, RunStore(tmp_path / "runs"),
                             executor=Executor(), pack_dir=tmp_path)
    [probe] = o.evaluate_many([{"packing.friction": 0.3}], kind="probe")
    assert probe.result.summary["initial_porosity"] == 0.41
    with pytest.raises(InvalidRunError):
        o.evaluate_many([{"packing.friction": 0.3}])
    # the refused run was made: it counts among the compressions spent, once however
    # often it is asked for again
    assert o.compressions == 2
    with pytest.raises(InvalidRunError):
        o.evaluate({"packing.friction": 0.3})
    assert o.compressions == 2


def test_the_objectives_own_packing_is_made_only_for_a_run_that_needs_it(tmp_path, monkeypatch):
    """Every run of a batch that packs its own (a strength of rolling resistance, a packing
    friction) makes no packing of the objective's case: its one ever made by a diagnosis
    (rolling resistance at its default strength) was a 2,000-sphere packing no run used.
    A run on the objective's packing makes it, once."""
    kinds = []

    class Executor:
        jobs = 2

        def run(self, jobs, priority=0):
            kinds.extend(type(j).__name__ for j in jobs)
            return [SimpleNamespace(pack_dir=str(tmp_path), pack_executed=True,
                                    liggghts_wall_s=0.0, run_dir=str(tmp_path), executed=True)
                    for _ in jobs]

    monkeypatch.setattr(obj_mod, "analyse", lambda case, run_dir, pack_dir: SimpleNamespace(
        summary={"initial_porosity": 0.44}, require_valid=lambda: None))
    case = Case.load(SMALL_CASE).with_effect("rolling_resistance")
    o = obj_mod.LabObjective(case, None, RunStore(tmp_path / "runs"), executor=Executor())
    o.evaluate_many([{"effects.rolling_resistance.coefficient": 0.25},
                     {"packing.friction": 0.3}], kind="probe")
    assert kinds == ["CompressJob", "CompressJob"] and o.pack_dir is None
    o.evaluate_many([{"particle.youngs_modulus": 3e10}, {"particle.youngs_modulus": 4e10}],
                    kind="probe")
    assert kinds[2:] == ["PackJob", "CompressJob", "CompressJob"]
