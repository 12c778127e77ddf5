"""apparatus_compliance: the load frame and bedding deform in series with the specimen.

The lab's displacement gauge measures the specimen plus the frame, the
porous stones and the bedding of the plates. We model them as one linear
spring in series, written as a compliance modulus M_c (Pa): the measured
axial strain is the specimen strain plus (sigma - sigma_seat) / M_c. Strain
is zeroed at the seating stress in the lab as in the model, so the frame's
deformation up to seating is absorbed in the origin. The frame is elastic:
it gives its strain back on unloading. Porosity, void ratio and permeability
stay those of the specimen (the frame's strain is not the specimen's), and
the specimen's own strain is kept as ``specimen_axial_strain``.
No DEM rerun: it acts on the parsed curve.

A displacement form (delta = F / k_frame) converts as M_c = k_frame H0 / A;
the strain form is used because strain is what the comparison sees, and
M_c reads directly against the constrained modulus M (in series:
1/M_measured = 1/M + 1/M_c).
"""
from __future__ import annotations

from liggghts_oedo.effects.catalogue import Effect, Param, register, with_gauge_strain


def frame_strain(stress_Pa, seating_stress_Pa, modulus_Pa):
    """Axial strain the frame adds at a stress (zero at the seating stress)."""
    return (stress_Pa - seating_stress_Pa) / modulus_Pa


def postprocess(curve, case, params):
    return with_gauge_strain(curve, frame_strain(
        curve["axial_stress_MPa"] * 1e6, case["test.seating_stress"], params["modulus"]))


EFFECT = register(Effect(
    name="apparatus_compliance",
    models="deformation of the load frame, porous stones and bedding in series with the specimen",
    signature="extra strain proportional to the stress on every branch: a softer curve at all "
              "stresses, recovered on unloading (less permanent strain as a fraction, unload "
              "less stiff against loading)",
    parameters={
        "modulus": Param("pressure", 2e9, 5e7, 1e12, unit="MPa", log_scale=True, off=1e12,
                         doc="compliance modulus M_c: frame strain = (sigma - sigma_seat) / M_c"),
    },
    needs_dem=False,
    postprocess=postprocess,
    signature_features={"permanent_strain_ratio": -1, "unload_stiffness_ratio": -1,
                        "stiffness_growth": -1},
))
