"""preloading: a stress history before the record starts.

Specimens are often loaded before the curve a lab reports begins: consolidation in the
cell, a seating load, an earlier test, storage under weight. The record then starts on
a reload: stiffer up to the stress reached before, then virgin compression beyond it
(an overconsolidated specimen), and denser than it was placed. The deck runs, after seating, a load to the preload
stress and an unload back to the seating stress (``Effect.prelude``); the curve keeps
what follows, its strain zeroed where the record starts (where the lab's gauge was
zeroed), its stages numbered and its branches named as the record's. The packing is
the case's own: what the preload does to it is the effect. K0 is not declared: the
lateral stress an overconsolidated soil keeps (Mayne and Kulhawy's OCR^sin phi') is not
what a pack of elastic frictional spheres does on every packing (bench/RESULTS.md).
"""
from __future__ import annotations

import numpy as np

from liggghts_oedo.core.columns import branch_labels
from liggghts_oedo.core.errors import CaseError
from liggghts_oedo.effects.catalogue import Effect, Param, register


def prelude(case, params: dict) -> list[str]:
    """Load to the preload stress, unload to the seating stress."""
    seat, pre = case["test.seating_stress"], params["stress"]
    if pre <= 2 * seat:
        raise CaseError(case.source, "effects.preloading.stress",
                        f"{pre / 1e6:g} MPa is not above twice the seating stress "
                        f"({seat / 1e6:g} MPa): give a preload the specimen would feel")
    return [f"load to {pre / 1e6:.9g} MPa", f"unload to {seat / 1e6:.9g} MPa"]


def postprocess(curve, case, params):
    """The record alone: the rows from the end of the prelude on, renumbered."""
    n = len(case.prelude_stages)
    stage = curve["stage"].to_numpy()
    before = np.nonzero(stage <= n)[0]
    if not len(before) or not (stage > n).any():
        return curve.iloc[:0].copy()          # the run never reached its record
    out = curve.iloc[before[-1]:].reset_index(drop=True).copy()
    out["stage"] = np.where(out["stage"].to_numpy() > n, out["stage"].to_numpy() - n, 0)
    dirs = {0: "load", **{i: s.direction for i, s in enumerate(case.stages, start=1)}}
    out["branch"] = branch_labels(dirs, out["stage"].to_numpy())
    for col in ("axial_strain", "specimen_axial_strain"):
        if col in out:
            out[col] = out[col] - out[col].iloc[0]
    return out


EFFECT = register(Effect(
    name="preloading",
    models="a load the specimen carried before its record starts (overconsolidation)",
    signature="the record starts on a reload, denser than the pack was placed: stiffer up to "
              "the preload stress, then virgin compression; less of the strain reached kept "
              "after the first unload",
    parameters={
        "stress": Param("pressure", 10e6, 1e5, 2e8, unit="MPa", log_scale=True,
                        lab_bounds=(0.05, 2.0),
                        doc="the largest stress before the record (preloaded, then unloaded "
                            "to the seating stress)"),
    },
    prelude=prelude,
    postprocess=postprocess,
    signature_features={"permanent_strain_ratio": -1, "initial_porosity": -1},
))
