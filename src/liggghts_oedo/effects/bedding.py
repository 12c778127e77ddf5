"""bedding: gaps at the plates that close under the first loading and stay closed.

A specimen's ends are never flat on the scale of the grains, and porous stones, filter
paper or a loosely placed top layer add to it: the first loading closes these gaps
before the specimen itself carries the load. The lab's gauge reads the closure as axial
strain. We model it as extra strain that grows with the largest stress reached so far,
eps_b = eps_bed (1 - exp(-(sigma_max - sigma_seat) / sigma_c)), zero at the seating
stress (where strain is zeroed) and kept on unloading and reloading (a closed gap does
not reopen). The test's own effect, not the grains': porosity, void ratio and
permeability stay the specimen's, and its own strain is kept as
``specimen_axial_strain``. No DEM rerun: it acts on the parsed curve.

Against apparatus_compliance (a spring in series, recovered on unloading), bedding is
irreversible and saturates: a soft start, then the specimen's own stiffness, and more
permanent strain after an unload.
"""
from __future__ import annotations

import numpy as np

from liggghts_oedo.effects.catalogue import Effect, Param, register, with_gauge_strain


def closure_strain(stress_Pa, seating_stress_Pa, strain, closure_stress_Pa):
    """Bedding strain along a stress history (the largest stress so far closes it)."""
    peak = np.maximum.accumulate(np.asarray(stress_Pa, dtype=float))
    reached = np.clip(peak - seating_stress_Pa, 0.0, None)
    return strain * (1.0 - np.exp(-reached / closure_stress_Pa))


def postprocess(curve, case, params):
    return with_gauge_strain(curve, closure_strain(
        curve["axial_stress_MPa"].to_numpy() * 1e6, case["test.seating_stress"],
        params["strain"], params["closure_stress"]))


EFFECT = register(Effect(
    name="bedding",
    models="gaps at the plates (uneven specimen ends, porous stones) closed by the first "
           "loading and not reopened",
    signature="a soft start on first loading that the specimen's own stiffness takes over "
              "from within a few closure stresses; the strain it adds is kept on unloading "
              "(more permanent strain) and absent from reloading",
    parameters={
        "strain": Param("float", 1e-3, 1e-5, 0.05, log_scale=True, off=1e-5,
                        doc="eps_bed: the axial strain the gaps add once closed"),
        "closure_stress": Param("pressure", 1e6, 1e4, 1e8, unit="MPa", log_scale=True,
                                fit=False,
                                doc="sigma_c: the stress over which they close (a 1/e scale)"),
    },
    needs_dem=False,
    postprocess=postprocess,
    signature_features={"permanent_strain_ratio": +1, "stiffness_growth": +1},
))
