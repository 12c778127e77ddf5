"""contact_plasticity: yielding contacts that keep a permanent indentation.

LIGGGHTS ``model edinburgh`` (EEPA, Thakur et al. 2014, without adhesion) with
the Hertz exponent: contacts load along the Hertz curve F = k1 delta^1.5
(k1 = 4/3 E* sqrt(R*), the baseline's), and unload along a stiffer curve
F = k2 (delta^1.5 - delta_p^1.5), so a contact unloaded from a peak overlap
delta_max keeps a plastic overlap delta_p = lambda_p^(2/3) delta_max, where
the plasticity ratio lambda_p = 1 - k1/k2 is the effect's parameter.
lambda_p = 0 is the elastic Hertz baseline (nested). No adhesion: pullOffForce,
coefficientAdhesionStiffness and surfaceEnergy are zero.

Why not thornton_ning (elastic-perfectly-plastic Hertz): in LIGGGHTS 3.8 it
has no normal damping and integrates the force incrementally, so its plate
stress is jagged (even with a yield pressure no contact reaches, and at a
smaller timestep or with a background drag); EEPA's is as smooth as Hertz's.

Timestep: the unloading branch is k2/k1 times as stiff as the Hertz loading at the same
overlap, so the critical time is the baseline's divided by sqrt(k2/k1)
(``Materials.hertz_stiffening``).

Damping: EEPA computes its normal damping from ln(e) and k1 (units N/m^1.5),
not from the overlap-dependent Hertz stiffness, so the case's restitution
would damp far harder than Hertz does. The effect sets the
restitution seen by EEPA so that its damping equals the Hertz damping of the
case at a reference contact (the mean contact force sigma_ref d^2 at
sigma_ref = geometric mean of seating and peak stress); see
``matched_restitution``. The reference follows the test, unlike hysteretic_plasticity's
k1: Hertz's own damping grows as delta^(1/4), so the material's restitution damps a pack
loaded to 70 MPa harder than one loaded to 10 MPa, and EEPA's constant damping is closest
to it at the test's own overlaps. Under the modulus similarity (2E, targets x 2) the
overlap and the damping are unchanged.
"""
from __future__ import annotations

import math

import numpy as np

from liggghts_oedo.core.errors import CaseError
from liggghts_oedo.effects.catalogue import Effect, EffectContext, Param, register
from liggghts_oedo.effects.deck_model import Materials

OVERLAP_EXPONENT = 1.5      # Hertz: loading is the baseline's curve


def typical_diameter(case) -> float:
    """The diameter (m) of a typical particle: the PSD's weighted geometric mean."""
    psd = case.psd
    return float(np.exp(np.sum(psd.w * np.log(psd.d))))


def reference_force(case) -> tuple[float, float]:
    """(the mean contact force (N) of the test, at sigma_ref = the geometric mean of the
    seating and the peak stress: sigma_ref d^2, the diameter d (m) of a typical particle)."""
    d = typical_diameter(case)
    peak = max([s.target for s in case.stages if s.kind == "stress"] or [10e6])
    sigma = math.sqrt(max(case["test.seating_stress"], 1e3) * peak)
    return sigma * d * d, d


def reference_overlap(case) -> float:
    """Hertz overlap (m) of two typical particles at the mean contact force of the test."""
    force, d = reference_force(case)
    E, nu = case["particle.youngs_modulus"], case["particle.poisson_ratio"]
    e_star = E / (2 * (1 - nu ** 2))
    r_star = d / 4
    return (3 * force / (4 * e_star * math.sqrt(r_star))) ** (2 / 3)


def matched_restitution(case) -> float:
    """Restitution that gives EEPA's damping the Hertz damping of the case at
    the reference overlap: |beta'| = |beta| sqrt(5/4) delta_ref^(1/4), with
    beta = ln e / sqrt(ln^2 e + pi^2) (LIGGGHTS' Hertz damping law) and
    EEPA's gamma_n = 2 |beta'| sqrt(m* k1)."""
    e = case["particle.restitution"]
    beta = abs(math.log(e)) / math.sqrt(math.log(e) ** 2 + math.pi ** 2)
    b2 = min(beta * math.sqrt(1.25) * reference_overlap(case) ** 0.25, 0.999)
    return math.exp(-math.pi * b2 / math.sqrt(1 - b2 * b2))


def unloading_stiffness_ratio(plasticity_ratio: float) -> float:
    """k2/k1 from lambda_p = 1 - k1/k2."""
    return 1.0 / (1.0 - plasticity_ratio)


def unloading_law(mat: Materials, ratio: float, exponent: float) -> None:
    """The properties every edinburgh law of the family needs: unloading k2/k1 =
    ``ratio``, the overlap exponent, and no adhesion (its stiffness, pull-off force and
    surface energy zero)."""
    zero = mat.pair_table(0.0)
    mat.extra["UnloadingStiffness"] = ("peratomtypepair", mat.pair_table(ratio))
    mat.extra["coefficientAdhesionStiffness"] = ("peratomtypepair", zero)
    mat.extra["pullOffForce"] = ("peratomtypepair", zero)
    mat.extra["surfaceEnergy"] = ("peratomtypepair", zero)
    mat.extra["overlapExponent"] = ("scalar", f"{exponent:g}")
    mat.extra["adhesionExponent"] = ("scalar", f"{exponent:g}")


def apply(ctx: EffectContext, case, params: dict) -> None:
    if ctx.phase != "test":
        return
    if case["contact.model"] != "hertz":
        raise CaseError(case.source, "effects.contact_plasticity",
                        'needs contact.model = "hertz" (EEPA loads along the Hertz curve); '
                        f'the case uses "{case["contact.model"]}"')
    mat, c = ctx.materials, ctx.contact
    lam = params["plasticity_ratio"]
    e_matched = matched_restitution(case)
    c.normal = "edinburgh"
    c.description = (f"EEPA elasto-plastic Hertz normal (edinburgh, plasticity ratio "
                     f"{lam:g}, k2/k1 = {unloading_stiffness_ratio(lam):.4g}; restitution "
                     f"{e_matched:.4g} gives the Hertz damping), history tangential")
    mat.restitution = mat.pair_table(e_matched)
    unloading_law(mat, unloading_stiffness_ratio(lam), OVERLAP_EXPONENT)
    # the unloading tangent 1.5 k2 delta^0.5 is k2/k1 times Hertz's at every overlap: the
    # timestep keeps the baseline's margin on that branch too
    mat.hertz_stiffening = unloading_stiffness_ratio(lam)


EFFECT = register(Effect(
    name="contact_plasticity",
    models="yielding contacts that keep a permanent indentation (EEPA: Hertz loading, stiffer unloading)",
    signature="more permanent strain after unloading, an unload much stiffer than the loading, "
              "a wider unload-reload loop, slightly softer virgin loading",
    parameters={
        "plasticity_ratio": Param("float", 0.5, 0.0, 0.95, off=0.0,
                                  doc="lambda_p = 1 - k1/k2 (0: elastic Hertz); a contact keeps "
                                      "lambda_p^(2/3) of its peak overlap when unloaded"),
    },
    materials=apply,
    # loop_width is left out: on another packing of the same case it moved the other way
    signature_features={"permanent_strain_ratio": +1, "unload_stiffness_ratio": +1},
    family="contact_plasticity",     # its other law: hysteretic_plasticity
))
