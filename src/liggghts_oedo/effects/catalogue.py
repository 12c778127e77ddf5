"""The effect catalogue: each physical effect is one unit.

An effect has parameters (units, bounds, default), a one-line statement of
what it models, the signature it leaves in an oedometer curve, and a way to
act: deck lines (rendered into the test deck), material changes, or a
post-processing step on the parsed curve. Absent from the case = off, and
"off" renders nothing.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable


@dataclass(frozen=True)
class Param:
    kind: str            # unit kind (units.py) or "float"
    default: float       # SI
    lo: float            # SI bounds used by calibration
    hi: float
    unit: str = ""       # display unit
    log_scale: bool = False
    doc: str = ""


@dataclass(frozen=True)
class Effect:
    name: str
    models: str                     # one line: what it models
    signature: str                  # what it leaves in a stress-strain curve
    parameters: dict = field(default_factory=dict)   # name -> Param
    needs_dem: bool = True          # False: acts on the parsed curve only
    affects_packing: bool = False   # True: the packing must be redone
    # hooks, filled by the effect modules
    materials: Callable | None = None   # (ctx, case, params) -> None, edits deck context
    postprocess: Callable | None = None  # (curve, case, params) -> curve


CATALOGUE: dict[str, Effect] = {}


def register(effect: Effect) -> Effect:
    CATALOGUE[effect.name] = effect
    return effect


def packing_relevant(effects: dict) -> dict:
    return {k: v for k, v in sorted(effects.items())
            if k in CATALOGUE and CATALOGUE[k].affects_packing}
