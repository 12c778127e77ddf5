"""Diagnosis of the missing physics, the slow studies: the hidden-effect data sets
(1,200 spheres, a lab from another packing, one set per catalogue effect that acts within
one curve, plus a control), ``pytest -m slow tests/slow/test_diagnose.py``. The
size-dependent modulus, which shows only across specimens, has its sets in
tests/slow/test_across.py; the default real subset is tests/engine/test_diagnose.py."""


from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import pytest
from helpers import ROOT, SMALL_CASE
from helpers.diagnose import synth_lab  # noqa: F401

from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.executors import make_executor
from liggghts_oedo.engine.runner import Profile, RunStore
from liggghts_oedo.inference.calibrate import (
    LabObjective,
    modulus_exponent,
)
from liggghts_oedo.inference.diagnose import (
    E_KEY,
    PROFILE_LOCAL,
    Profiles,
    diagnose,
    timed_log,
)
from liggghts_oedo.lab.format import case_from_lab

DIAGNOSIS_CASE = ROOT / "tests" / "data" / "diagnosis_case.toml"


HIDDEN = [
    ("wall_friction", {"friction": 0.3}),
    ("apparatus_compliance", {"modulus": 300e6}),
    ("contact_plasticity", {"plasticity_ratio": 0.6}),
    ("particle_crushing", {"strength": 30e6}),
    ("rolling_resistance", {"coefficient": 0.3}),
]


def truth_on_the_diagnosis_packing(lab, effect, params, root, view) -> dict:
    """The error, at its best modulus near the truth's (diagnose.Profiles), of the truth
    model (the hidden effect at its strength, E 30 GPa, the truth's packing friction) run
    on the packing the diagnosis uses (another seed than the lab's): no calibration on
    that packing can be expected to beat it: a crushing cascade differs from packing to
    packing far more than an elastic pack does."""
    E = 30e9
    case = case_from_lab(lab).with_values({
        "packing.friction": Case.load(DIAGNOSIS_CASE)["packing.friction"]})
    case = case.with_effect(effect, params)
    ev = LabObjective(case, lab, RunStore(root), Profile()).evaluate({E_KEY: E})
    prof = Profiles(lab, modulus_exponent(case, E_KEY), (E / 3, E * 3), local=PROFILE_LOCAL)
    E_best, err = prof(ev, view)
    return {"effect": effect, "parameters": params, "view": view, "error": err,
            "modulus": E_best, "run_error": float(ev.error), "run": str(ev.run_dir)}


@pytest.mark.slow
@pytest.mark.liggghts
def test_diagnose_finds_a_strong_hidden_apparatus_compliance(engine_store, tmp_path):
    """Small specimen, another packing than the model's, 0.4 % noise, frame modulus 150 MPa
    (about half the pack's): the compliance is named and the error falls 3-fold. The
    baseline bends its modulus down to mimic the frame, so the fit must search the
    modulus around the case's starting one too (frame and modulus trade off on 500
    spheres: the frame is asked within 50 %)."""
    lab = synth_lab(engine_store.root, tmp_path / "lab", SMALL_CASE, "apparatus_compliance",
                    {"modulus": 150e6})
    assert "effect" not in (tmp_path / "lab" / "meta.json").read_text()
    diag = diagnose(lab, Case.load(SMALL_CASE), ["apparatus_compliance", "contact_plasticity"],
                    store=engine_store, profile=Profile(), seeds=1, packing_friction=False,
                    log=lambda *a: None)
    doc = diag.to_json()
    assert doc["verdict"] == "apparatus_compliance", diag.describe()
    best = doc["ranking"][0]
    assert best["effect"] == "apparatus_compliance"
    assert best["error_after"] * 3 <= best["error_before"], diag.describe()
    assert set(doc) >= {"verdict", "ranking", "baseline"}
    assert set(best) >= {"effect", "error_before", "error_after", "parameters"}
    assert best["parameters"]["effects.apparatus_compliance.modulus"] == pytest.approx(
        150e6, rel=0.5)


@pytest.mark.slow
@pytest.mark.liggghts
@pytest.mark.parametrize("effect,params", HIDDEN + [(None, None)],
                         ids=[h[0] for h in HIDDEN] + ["control"])
def test_diagnose_names_the_hidden_effect(effect, params, tmp_path_factory):
    """1,200 spheres; lab from another packing (seed 20011), E = 30 GPa, 0.4 % noise;
    two compressions at a time, as `liggghts-oedo diagnose` runs by default. With
    ``--basetemp DIR`` each set's lab, diagnosis.json and diagnosis.txt stay in DIR;
    with $LIGGGHTS_OEDO_RUNS the runs go to that store, so an interrupted set resumes
    (every finished run is found again by its hash).

    The fall asked: 3-fold, or to the noise floor where the baseline was within three
    floors, or to the truth model's own error on the diagnosis's packing (within the floor):
    no calibration on that packing can beat the truth (`truth.json` beside each set).
    Results and minutes of each set are in bench/RESULTS.md."""
    root = Path(os.environ.get("LIGGGHTS_OEDO_RUNS") or
                tmp_path_factory.getbasetemp() / "diagnosis_runs")
    out = tmp_path_factory.mktemp(f"set_{effect or 'control'}")
    lab = synth_lab(root, out / "lab", DIAGNOSIS_CASE, effect, params)
    executor = make_executor(2)
    t0 = time.time()
    with open(out / "diagnosis.log", "w") as fh:
        log = timed_log(fh, t0)
        try:
            diag = diagnose(lab, None, [h[0] for h in HIDDEN], store=RunStore(root),
                            profile=Profile(), executor=executor, seeds=2, log=log)
        finally:
            executor.close()
    (out / "diagnosis.json").write_text(json.dumps(diag.to_json(), indent=1, default=float))
    (out / "diagnosis.txt").write_text(diag.describe() + "\n")
    if effect is None:
        assert diag.verdict == "none", diag.describe()
        return
    assert diag.verdict == effect, diag.describe()
    best = diag.ranking[0]
    # the error falls 3-fold, or to the noise floor itself where the baseline was within
    # three floors of the lab: no model falls below the floor
    floor = diag.noise["views"][best.view]["floor"]
    truth = truth_on_the_diagnosis_packing(lab, effect, params, root, best.view)
    (out / "truth.json").write_text(json.dumps(truth, indent=1))
    # ... or to the truth model's own error on the diagnosis's packing, within the floor
    # (added in quadrature, as the floor's parts are): the fit is then as good as the truth
    reach = max(best.error_before / 3, math.hypot(truth["error"], floor))
    assert best.error_after <= reach, (
        diag.describe() + f"\ntruth model on the diagnosis's packing: {truth}")
