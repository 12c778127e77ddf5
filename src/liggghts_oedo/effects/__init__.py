"""Physical effects that can be switched on in a case (catalogue in catalogue.py).

Importing this package imports every module of it that defines ``EFFECT``
(catalogue.EffectModule), which registers that effect in ``CATALOGUE``: an effect
is added by writing its module, nothing else.
"""
from __future__ import annotations

import importlib
import pkgutil

from liggghts_oedo.effects.catalogue import (  # noqa: F401
    CATALOGUE,
    DeckHook,
    Effect,
    EffectContext,
    EffectModule,
    Param,
    family_members,
    family_of,
    packing_relevant,
    register,
    signature_z,
)
from liggghts_oedo.effects.signatures import FEATURES, curve_features, residual_features  # noqa: F401


def effect_modules() -> dict:
    """Module name -> module, for every module on this package's path that defines
    ``EFFECT`` (importing a module registers its effect)."""
    found = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "EFFECT"):
            found[info.name] = module
    return found


def engine_scripts(modules: dict) -> tuple:
    """The scripts the effects of ``modules`` declare (Effect.engine_scripts), sorted."""
    return tuple(sorted({s for m in modules.values() for s in m.EFFECT.engine_scripts}))


EFFECT_MODULES = effect_modules()

# Python scripts a rendered deck runs mid-run (``shell``); their code is part of a run's
# definition as much as the templates are (engine.simulation.templates_version hashes them)
ENGINE_SCRIPTS = engine_scripts(EFFECT_MODULES)
