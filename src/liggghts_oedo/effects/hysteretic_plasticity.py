"""hysteretic_plasticity: fully yielded contacts, the Walton-Braun linear hysteretic law.

A contact pressed far beyond its yield point loads nearly linearly in its overlap
(Thornton's elastic-perfectly-plastic contact once the plastic zone spans it:
F ~ pi p_y R* delta) and unloads elastically along a stiffer line. This is Walton and
Braun's law, the second member of the contact-plasticity family beside EEPA's Hertz
loading (contact_plasticity). LIGGGHTS 3.8: ``model edinburgh/stiffness`` with overlap
exponent 1 and no adhesion. Loading is F = k1 delta, unloading F = k2 (delta - delta_p),
so a contact unloaded from delta_max keeps delta_p = lambda_p delta_max. The parameter
is lambda_p = 1 - k1/k2, as in contact_plasticity. At lambda_p = 0 nothing yields, but
the contacts are then linear springs, not the Hertz baseline.

k1 of each pair of types is the Hertz tangent stiffness 2 E* sqrt(R* delta) of particles of
the reference modulus E_REF at the mean contact force sigma_ref d^2 of the reference
pressure SIGMA_REF (d the PSD's typical diameter), scaled in proportion to the case's
modulus. The springs are the material's, not the test's: a case loaded to 70 MPa keeps
the k1 fitted on a lab loaded to 10 MPa, and at twice the modulus every k1 doubles, so the
pack's stress stays proportional to the particle modulus (the calibration's fixed-fabric
scaling, tests/unit/test_similarity.py). The reference is a unit, not a physical claim:
any fixed one gives the same family of laws, the fitted modulus absorbing it (SIGMA_REF is
the mean stress of a test seated at 50 kPa and loaded to 10 MPa, where the law meets Hertz
at E_REF). edinburgh/stiffness takes kt = kn (Mindlin's 8 G* a against Hertz's 2 E* a is
0.86 at nu = 0.25). Its damping is the linear spring's for the case's restitution. The
timestep is set from the stiffest branch, k2 (Materials.stiff_branch, decks.critical_time).
"""
from __future__ import annotations

import numpy as np

from liggghts_oedo.core.errors import CaseError
from liggghts_oedo.effects.catalogue import Effect, EffectContext, Param, register
from liggghts_oedo.effects.contact_plasticity import (
    typical_diameter,
    unloading_law,
    unloading_stiffness_ratio,
)
from liggghts_oedo.effects.deck_model import Materials, StiffBranch

E_REF = 25e9            # Pa: the particle modulus at which k1 meets Hertz at the mean force
SIGMA_REF = (50e3 * 10e6) ** 0.5   # Pa: the reference pressure of that force (module doc)


def pair_tables(case, mat: Materials) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E*, R*, m*) of every pair of types (types 1..n the size classes, n+1 the walls:
    a particle-wall pair has R* = r and m* = m; the wall-wall entry is never used)."""
    r = case.psd.d / 2
    n, nt = len(r), mat.n_types
    E = np.asarray(mat.youngs_modulus, float)
    nu = np.asarray(mat.poissons_ratio, float)
    c = (1 - nu ** 2) / E
    e_star = 1 / (c[:, None] + c[None, :])
    m = case["particle.density"] * 4 / 3 * np.pi * r ** 3
    rr, mm = np.ones((nt, nt)), np.ones((nt, nt))
    for i in range(nt):
        for j in range(nt):
            if i < n and j < n:
                rr[i, j] = r[i] * r[j] / (r[i] + r[j])
                mm[i, j] = m[i] * m[j] / (m[i] + m[j])
            elif i < n or j < n:
                k = min(i, j)
                rr[i, j], mm[i, j] = r[k], m[k]
    return e_star, rr, mm


def reference_force(case) -> float:
    """The force (N) at which k1 meets Hertz at E_REF: SIGMA_REF d^2 (module doc)."""
    return SIGMA_REF * typical_diameter(case) ** 2


def loading_stiffness(case, e_star: np.ndarray, rr: np.ndarray) -> np.ndarray:
    """k1 (N/m) of every pair of types (their E* and R*, :func:`pair_tables`): the Hertz
    tangent stiffness at the reference force for particles of E_REF, in proportion to the
    case's modulus (module doc)."""
    force = reference_force(case)
    scale = E_REF / case["particle.youngs_modulus"]
    delta = (3 * force / (4 * e_star * scale * np.sqrt(rr))) ** (2 / 3)
    return 2 * e_star * np.sqrt(rr * delta)


def apply(ctx: EffectContext, case, params: dict) -> None:
    if ctx.phase != "test":
        return
    if case["contact.model"] != "hertz":
        raise CaseError(case.source, "effects.hysteretic_plasticity",
                        'needs contact.model = "hertz" (its loading stiffness is the Hertz '
                        f'one at a reference force); the case uses "{case["contact.model"]}"')
    mat, c = ctx.materials, ctx.contact
    lam = params["plasticity_ratio"]
    e_star, rr, meff = pair_tables(case, mat)
    k1 = loading_stiffness(case, e_star, rr)
    ratio = unloading_stiffness_ratio(lam)
    c.normal = "edinburgh/stiffness"
    c.description = (f"Walton-Braun linear hysteretic normal (edinburgh/stiffness, exponent 1, "
                     f"plasticity ratio {lam:g}, k2/k1 = {ratio:.4g}; k1 the Hertz stiffness "
                     "at the reference force), history tangential")
    mat.extra["LoadingStiffness"] = ("peratomtypepair", k1)
    unloading_law(mat, ratio, 1.0)
    mat.stiff_branch = StiffBranch(kn=k1 * ratio, meff=meff)


EFFECT = register(Effect(
    name="hysteretic_plasticity",
    models="fully yielded contacts (Walton-Braun: loading linear in the overlap, a stiffer "
           "linear unloading)",
    signature="more permanent strain after unloading, an unload much stiffer than the loading, "
              "a virgin loading that stiffens less with stress than Hertz contacts do",
    parameters={
        "plasticity_ratio": Param("float", 0.5, 0.0, 0.95, off=0.0,
                                  doc="lambda_p = 1 - k1/k2; a contact keeps lambda_p of its "
                                      "peak overlap when unloaded (0: linear elastic springs)"),
    },
    materials=apply,
    signature_features={"permanent_strain_ratio": +1, "unload_stiffness_ratio": +1},
    family="contact_plasticity",
))
