"""Calibration: the searches on stand-in objectives (no LIGGGHTS: the search loop is apart
from the solver call), then the real thing on the shipped lab set, the CLI and its JSON.

Stand-in model (exact where the search's physics holds): a toe of rearrangement that does
not depend on the modulus, then Hertz-like strain gained beyond it that scales as
E^(-2/3), plus optionally a plastic part that does not scale (the search's fixed-fabric
prediction is then too short and it must iterate). (slow studies)"""


from __future__ import annotations

import pytest
from helpers import ROOT, SMALL_CASE

from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.inference.calibrate import (
    calibrate,
)
from liggghts_oedo.lab.format import read_lab
from liggghts_oedo.lab.synth import synth, unseen_case

KEY = "particle.youngs_modulus"


@pytest.mark.slow
@pytest.mark.liggghts
def test_calibrate_recovers_the_modulus_of_the_default_specimen(tmp_path):
    """2,000 spheres (decks/uniform_0p7mm_hertz): far less chaotic in E than the small
    specimen; the modulus of a synthetic 32 GPa specimen comes back within 6 %."""
    case = Case.load(ROOT / "decks" / "uniform_0p7mm_hertz" / "case.toml")
    store = RunStore(tmp_path / "runs")
    lab = read_lab(synth(case.with_values({KEY: "32 GPa"}), tmp_path / "lab", noise=0.004,
                         seed=1, store=store, progress=False))
    cal = calibrate(case, lab, ["youngs_modulus"], store=store, packings=1, log=print)
    print(cal.describe())
    assert cal.parameters[KEY] == pytest.approx(32e9, rel=0.06)
    assert cal.runs <= 5 and cal.packings == 1
    assert cal.error_after < 0.5 * cal.error_before


@pytest.mark.slow
@pytest.mark.liggghts
def test_packing_friction_then_modulus_against_a_looser_specimen(tmp_path):
    """A specimen packed with friction 0.5 (looser than at the case's 0.2): the packing
    friction is found from the initial porosity in a few packings, then E (not checked
    here: on another packing of this small specimen E scatters)."""
    case = Case.load(SMALL_CASE)
    store = RunStore(tmp_path / "runs")
    truth = case.with_values({"packing.friction": 0.5, KEY: "30 GPa"})
    lab = read_lab(synth(truth, tmp_path / "lab", noise=0.004, seed=1, store=store,
                         progress=False))
    cal = calibrate(case, lab, ["youngs_modulus"], store=store, packing_friction=True,
                    porosity_tol=0.003, packings=1, log=print)
    print(cal.describe())
    assert abs(cal.packing.porosity - lab.initial_porosity) <= 0.003
    assert len(cal.packing.trials) <= 4
    assert cal.parameters["packing.friction"] == pytest.approx(0.5, abs=0.25)
    assert cal.packings <= 4
    assert KEY in cal.parameters and cal.runs <= 5 + 3


@pytest.mark.slow
@pytest.mark.liggghts
def test_the_interval_holds_the_truth_on_packings_the_calibration_never_saw(tmp_path):
    """Six labs of the small specimen at moduli from 18 to 40 GPa, each on an unseen
    packing (another seed; another insertion; a wider cell), calibrated from 25 GPa with
    three packings. At a true coverage of 90 % five or six of six are inside with
    probability 0.89, four or more 0.98: fewer than four is a failed interval, not bad
    luck. (bench/bench_coverage.py measures the coverage on more labs.)"""
    case = Case.load(SMALL_CASE)
    store = RunStore(tmp_path / "runs")
    hits = []
    for k, E in enumerate((18e9, 22e9, 26e9, 30e9, 35e9, 40e9)):
        truth, variant = unseen_case(case.with_values({KEY: E}), k)
        lab = read_lab(synth(truth, tmp_path / f"lab{k}", noise=0.004, seed=k + 1,
                             store=store, progress=False))
        cal = calibrate(case, lab, ["youngs_modulus"], store=store, packing_friction=True,
                        log=lambda *a: None)
        iv = cal.intervals.get(KEY)
        hits.append(iv is not None and iv.low <= E <= iv.high)
        print(f"{variant}: truth {E / 1e9:g} GPa, " + (f"{iv.low / 1e9:.1f}-{iv.high / 1e9:.1f}"
                                                       if iv else "no interval"))
    assert sum(hits) >= 4, hits
