"""Helpers shared by the unit, engine and slow tests of diagnose."""

from __future__ import annotations

from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.lab.format import read_lab
from liggghts_oedo.lab.synth import synth


def synth_lab(store_root, out, case_file, effect=None, params=None, seed=20011, E="30 GPa",
              noise=0.004):
    case = Case.load(case_file).with_values({"packing.seed": seed, "youngs_modulus": E})
    if effect:
        case = case.with_effect(effect, params or {})
    synth(case, out, noise=noise, seed=3, store=RunStore(store_root), progress=False)
    return read_lab(out)
