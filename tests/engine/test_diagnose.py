"""Diagnosis of the missing physics on real LIGGGHTS runs, the default subset: one
diagnosis of a strong hidden apparatus compliance on the small specimen's own packing.
The pieces are tested without LIGGGHTS in tests/unit/test_diagnose.py, the hidden-effect
sets (1,200 spheres, other packings) in tests/slow/test_diagnose.py."""


from __future__ import annotations

import pytest
from helpers import SMALL_CASE
from helpers.diagnose import synth_lab  # noqa: F401

from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.runner import Profile
from liggghts_oedo.inference.diagnose import (
    diagnose,
)


@pytest.mark.liggghts
def test_diagnose_on_the_models_own_packing_names_the_compliance(engine_store, tmp_path):
    """The fast real subset: the lab is the small case's own packing (no packing scatter
    between lab and model) at another modulus, with a frame of 150 MPa and 0.4 % noise.
    The whole chain runs (baseline calibration, a second packing for the scatter, the
    fit, the verdict) and the compliance must be named, its modulus found and the error
    fall 3-fold."""
    seed = Case.load(SMALL_CASE)["packing.seed"]
    lab = synth_lab(engine_store.root, tmp_path / "lab", SMALL_CASE, "apparatus_compliance",
                    {"modulus": 150e6}, seed=seed)
    diag = diagnose(lab, Case.load(SMALL_CASE), ["apparatus_compliance"], store=engine_store,
                    profile=Profile(), seeds=1, packing_friction=False, log=lambda *a: None)
    doc = diag.to_json()
    assert doc["verdict"] == "apparatus_compliance", diag.describe()
    best = doc["ranking"][0]
    assert best["error_after"] * 3 <= best["error_before"], diag.describe()
    assert best["parameters"]["effects.apparatus_compliance.modulus"] == pytest.approx(
        150e6, rel=0.3), diag.describe()
    assert set(doc["noise"]["views"]) == {"measured", "toe"}
    assert doc["runs"] >= 3 and doc["packings"] == 2
