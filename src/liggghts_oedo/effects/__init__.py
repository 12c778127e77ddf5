"""Physical effects that can be switched on in a case (catalogue in catalogue.py).

Importing this package registers every effect in ``CATALOGUE``:
contact_plasticity, particle_crushing, wall_friction, rolling_resistance,
apparatus_compliance, size_dependent_stiffness (one module each).
"""
from liggghts_oedo.effects import (  # noqa: F401
               apparatus_compliance,
               contact_plasticity,
               particle_crushing,
               rolling_resistance,
               size_dependent_stiffness,
               wall_friction,
)
from liggghts_oedo.effects.catalogue import (  # noqa: F401
               CATALOGUE,
               Effect,
               Param,
               packing_relevant,
               register,
)
from liggghts_oedo.effects.signatures import FEATURES, curve_features, residual_features  # noqa: F401

# Python scripts a rendered deck runs mid-run (``shell``); their code is part of a run's
# definition as much as the templates are (simulation.templates_version hashes them)
ENGINE_SCRIPTS = (particle_crushing.SCRIPT,)
