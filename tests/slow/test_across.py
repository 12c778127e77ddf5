"""Diagnosis across specimens of one material (across.py), with real LIGGGHTS runs.

Both are slow studies (``pytest -m slow tests/slow/test_across.py``; the judgement on
numbers is tested in tests/unit): two small specimens (0.7 and 2 mm, the model's own
packings) with a strong hidden size-dependent modulus, about 7 min on 2 cores; and the
1,200-sphere pair with a moderate one and its control, several hours."""


from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest
from helpers import ROOT, SMALL_CASE

from liggghts_oedo.case.schema import Case
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.engine.executors import make_executor
from liggghts_oedo.engine.runner import Profile, RunStore
from liggghts_oedo.inference.across import (
    ACROSS,
    diagnose_specimens,
    plot_specimens,
)
from liggghts_oedo.inference.diagnose import (
    E_KEY,
    timed_log,
)
from liggghts_oedo.lab.format import read_lab
from liggghts_oedo.lab.synth import synth

MM = 1e-3


COARSE_CASE = ROOT / "tests" / "data" / "diagnosis_case_2mm.toml"


FINE_CASE = ROOT / "tests" / "data" / "diagnosis_case.toml"


def specimen_lab(store_root, out, case, alpha, E=30e9, noise=0.004, reference_size=0.7 * MM):
    """A lab folder of ``case`` with the size-dependent modulus hidden (alpha > 0), its
    reference size fixed for the material (uniform specimens: each is then a pack of
    modulus E (d / d_ref)^-alpha)."""
    case = case.with_values({E_KEY: E})
    if alpha:
        case = case.with_effect(ACROSS, {"exponent": alpha, "reference_size": reference_size})
    synth(case, out, noise=noise, seed=3, store=RunStore(store_root), progress=False)
    return read_lab(out)


@pytest.mark.slow   # two diagnoses at the study's strain rate: about 7 min on 2 cores
@pytest.mark.liggghts
def test_two_small_specimens_name_a_strong_size_dependent_modulus(engine_store, tmp_path):
    """0.7 mm (the small case) and 2 mm (the same specimen scaled by 2/0.7), each lab
    from the model's own packing, E 30 GPa at 0.7 mm and alpha 2 (3.7 GPa at 2 mm),
    0.4 % noise. Each specimen alone fits at its own modulus (size_dependent_stiffness
    is skipped there: one size); across them the moduli's trend is the verdict, with
    alpha near 2 and the error falling 3-fold. Strong, because on 500 spheres a
    calibrated modulus scatters between packings too much for a moderate exponent."""
    fine = Case.load(SMALL_CASE)
    # geometric similarity at one inertial number I = rate d sqrt(rho/p): the coarse
    # specimen loads at 0.7/2 of the fine one's strain rate (the same plate speed)
    coarse = fine.with_values({"psd.sizes": ["2 mm"],
                               "specimen.cell_diameter": f"{6 * 2 / 0.7:.4g} mm",
                               "test.strain_rate": f"{8 * 0.7 / 2:.4g} 1/s"})
    labs = [specimen_lab(engine_store.root, tmp_path / n, c, 2.0)
            for n, c in (("fine", fine), ("coarse", coarse))]
    diag = diagnose_specimens(labs, [fine, coarse], [ACROSS], store=engine_store,
                              profile=Profile(),
                              seeds=1, packing_friction=False, log=lambda *a: None)
    doc = json.loads(json.dumps(diag.to_json(), default=float))
    assert doc["verdict"] == ACROSS, diag.describe()
    best = doc["ranking"][0]
    assert best["error_after"] * 3 <= best["error_before"], diag.describe()
    assert best["parameters"][f"effects.{ACROSS}.exponent"] == pytest.approx(2.0, abs=0.5)
    for spec in doc["specimens"].values():
        [own] = spec["ranking"]
        assert own["skipped"] and own["runs"] == 0
        assert spec["verdict"] == "none"
    assert "add-effect CASE size_dependent_stiffness --set exponent=" in diag.describe()
    paths = plot_specimens(diag, tmp_path)
    assert [p.name for p in paths] == ["diagnosis_fine.png", "diagnosis_coarse.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


@pytest.mark.slow
@pytest.mark.liggghts
@pytest.mark.parametrize("alpha", [0.8, 0.0], ids=["size_dependent_stiffness", "control"])
def test_diagnose_across_specimens_names_the_hidden_size_dependent_modulus(
        alpha, tmp_path_factory):
    """1,200 spheres each: the diagnosis specimen (0.7 mm, 8 mm ring) and the same scaled
    to 2 mm; labs from other packings (seed 20011), E 30 GPa at 0.7 mm, alpha 0.8 (13.2 GPa
    at 2 mm) or 0 (the control: one modulus), 0.4 % noise; every catalogue effect a
    candidate, two compressions at a time. The 0.7 mm lab with the effect is the
    control's 0.7 mm lab (d_ref = 0.7 mm: the same curve, byte for byte), so its
    diagnosis is found again in a kept run store. The size-dependent modulus is named
    and the RMS error over the specimens falls 3-fold, or to twice the floor; the
    control gets "none". Results and minutes are in bench/RESULTS.md."""
    root = Path(os.environ.get("LIGGGHTS_OEDO_RUNS") or
                tmp_path_factory.getbasetemp() / "diagnosis_runs")
    out = tmp_path_factory.mktemp(f"across_{'size' if alpha else 'control'}")
    labs = [specimen_lab(root, out / f"lab_{n}", Case.load(f).with_values(
        {"packing.seed": 20011}), alpha) for n, f in (("0p7mm", FINE_CASE), ("2mm", COARSE_CASE))]
    executor = make_executor(2)
    t0 = time.time()
    with open(out / "diagnosis.log", "w") as fh:
        try:
            diag = diagnose_specimens(labs, None, list(CATALOGUE), store=RunStore(root),
                                      profile=Profile(), executor=executor, seeds=2,
                                      log=timed_log(fh, t0))
        finally:
            executor.close()
    (out / "diagnosis.json").write_text(json.dumps(diag.to_json(), indent=1, default=float))
    (out / "diagnosis.txt").write_text(diag.describe() + "\n")
    if not alpha:
        assert diag.verdict == "none", diag.describe()
        return
    assert diag.verdict == ACROSS, diag.describe()
    best = diag.ranking[0]
    floor = diag.noise["views"][best.view]["floor"]
    assert best.error_after <= max(best.error_before / 3, 2 * floor), diag.describe()
    assert best.parameters[f"effects.{ACROSS}.exponent"] == pytest.approx(alpha, abs=0.3)
