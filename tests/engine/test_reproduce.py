"""The reproduction of the reference study: plan, Table 3, findings, figures, renders.

The fast tests work on the case files in decks/ and on synthetic inputs; the
engine tests use the session's small packing; the whole ``--quick`` pipeline
is a slow test (several minutes on a shared 2-core machine). (real LIGGGHTS)"""


from __future__ import annotations

import json

import numpy as np
import pytest

from liggghts_oedo.analysis.parse import read_data_file
from liggghts_oedo.decks.render import (
    network_of,
)
from liggghts_oedo.engine.simulation import analyse, compress


@pytest.mark.liggghts
def test_overlap_forces_of_a_real_packing_carry_its_weight(engine_run):
    """The Hertz forces computed from packed.data: the bottom plate carries the pack's
    weight (frictionless ring), as LIGGGHTS's own plate force says."""
    atoms = read_data_file(engine_run.pack_dir / "packed.data")
    net = network_of(engine_run.case, atoms, "pack")
    weight = float(np.sum(4 / 3 * np.pi * atoms.radius ** 3 * atoms.extra["density"]) * 9.81)
    measured = json.loads((engine_run.pack_dir / "done.json").read_text())["bottom_force_N"]
    assert net.bottom_force.sum() == pytest.approx(weight, rel=0.01)
    assert net.bottom_force.sum() == pytest.approx(measured, rel=0.01)
    assert 3.5 < net.coordination_number() < 7


@pytest.mark.liggghts
def test_the_study_linear_model_compresses_a_packing(engine_run):
    """Table 1's linear model (hooke/stiffness, E* = 1.9 GPa, kappa* = 2) on the session's
    packing: the deck runs with mesh walls (wall/gran takes limitForce after its meshes)
    and the plate reaches its target."""
    case = engine_run.case.with_values({"contact.model": "linear", "contact.effective_modulus": 1.9e9,
                                        "contact.stiffness_ratio": 2.0,
                                        "test.stages": ["load to 2 MPa"]})
    tdir = compress(case, engine_run.store, progress=False, pack_dir=engine_run.pack_dir)
    res = analyse(case, tdir, engine_run.pack_dir)
    assert res.summary["max_axial_stress_MPa"] >= 2.0
    assert res.summary["constrained_modulus_MPa"] > 0
