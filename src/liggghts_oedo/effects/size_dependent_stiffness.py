"""size_dependent_stiffness: smaller particles are stiffer (per-class Young's modulus).

E_i = E (d_i / d_ref)^(-alpha) for size class i, with E the case's particle
modulus and d_ref by default (reference_size = 0) the mass-weighted geometric
mean diameter of the PSD, so E stays the modulus of a typical particle, a
one-size pack is unchanged and the effect is not one more way to scale E.
Walls keep their modulus. The timestep follows the stiffest class through
``class_moduli`` (decks.critical_time). With the linear contact model the
normal stiffness of each pair is scaled by the series combination of the two
class factors (walls: the particle's), and its damping with sqrt(k_n).
"""
from __future__ import annotations

import numpy as np

from liggghts_oedo.effects.catalogue import Effect, EffectContext, Param, register


def reference_diameter(psd, reference_size: float = 0.0) -> float:
    """d_ref (m): ``reference_size`` if given, else the mass-weighted geometric mean diameter."""
    if reference_size > 0:
        return float(reference_size)
    return float(np.exp(np.sum(psd.w * np.log(psd.d))))


def class_factors(psd, alpha: float, reference_size: float = 0.0) -> np.ndarray:
    return (psd.d / reference_diameter(psd, reference_size)) ** (-alpha)


def apply(ctx: EffectContext, case, params: dict) -> None:
    if ctx.phase != "test":
        return
    mat = ctx.materials
    n = mat.n_classes
    d_ref = reference_diameter(case.psd, params.get("reference_size", 0.0))
    f = class_factors(case.psd, params["exponent"], d_ref)
    E = list(mat.youngs_modulus)
    for i in range(n):
        E[i] = E[i] * f[i]
    mat.youngs_modulus = E
    lin = mat.linear
    if lin is not None:
        nt = mat.n_types
        g = np.ones(nt)
        g[:n] = f
        pair = np.empty((nt, nt))
        for i in range(nt):
            for j in range(nt):
                if i < n and j < n:
                    pair[i, j] = 2.0 / (1.0 / g[i] + 1.0 / g[j])
                else:
                    pair[i, j] = g[min(i, j)]
        lin.kn, lin.kt = lin.kn * pair, lin.kt * pair
        lin.gamman, lin.gammat = lin.gamman * np.sqrt(pair), lin.gammat * np.sqrt(pair)
    ctx.contact.description += (f"; size-dependent modulus E_i = E (d_i/"
                                f"{d_ref*1e3:.4g} mm)^-{params['exponent']:g}")


EFFECT = register(Effect(
    name="size_dependent_stiffness",
    models="per-size-class Young's modulus E_i = E (d_i/d_ref)^-alpha (smaller grains stiffer)",
    signature="across specimens of one material: the modulus each calibrates to falls with "
              "its grain size as d^-alpha (across.py); within one curve none beyond the "
              "modulus: with d_ref the typical size no curve-shape feature moved beyond the "
              "scatter of a 500-particle pack, and a one-size pack is a pack of another modulus",
    parameters={
        "exponent": Param("float", 0.5, 0.0, 3.0,
                          doc="alpha in E_i = E (d_i/d_ref)^-alpha"),
        "reference_size": Param("length", 0.0, 0.0, 1.0, unit="mm", fit=False,
                                doc="d_ref, the size whose modulus is E; 0 = the mass-weighted "
                                    "geometric mean diameter of the PSD"),
    },
    materials=apply,
    min_sizes=2,
    signature_features={},
))
