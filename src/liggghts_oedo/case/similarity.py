"""The same test in other units: a case at ``modulus`` x its contact moduli and ``length``
x every length, with stresses and time scaled to match.

Forces at a given relative overlap scale as modulus x length^2, masses as length^3, so
time scales as length / sqrt(modulus): every stress target and stress-valued effect
parameter goes x modulus, every length (sizes, ring, length-valued effect parameters)
x length, the strain rate x sqrt(modulus) / length. Gravity does not scale; the decks'
side of the claim is tests/unit/test_similarity.py.
"""
from __future__ import annotations

import math

from liggghts_oedo.case.schema import Case
from liggghts_oedo.effects import CATALOGUE

MODULI = ("particle.youngs_modulus", "contact.effective_modulus")


def similar_case(case: Case, modulus: float = 1.0, length: float = 1.0) -> Case:
    """``case`` in other units (module doc)."""
    values = {k: f"{modulus * case[k] / 1e9:.12g} GPa" for k in MODULI
              if case[k] is not None}
    values.update({
        "test.strain_rate": f"{math.sqrt(modulus) / length * case['test.strain_rate']:.12g} 1/s",
        "test.seating_stress": f"{modulus * case['test.seating_stress'] / 1e3:.12g} kPa",
        "test.stages": [f"{s['direction']} to {modulus * s['target'] / 1e6:.12g} MPa"
                        if s["kind"] == "stress" else f"{s['direction']} to strain {s['target']:.12g}"
                        for s in case["test.stages"]],
        "psd.sizes": [f"{length * d * 1e3:.12g} mm" for d in case.psd.d],
        "specimen.cell_diameter": f"{length * case['specimen.cell_diameter'] * 1e3:.12g} mm"})
    out = case.with_values(values)
    factor = {"pressure": modulus, "length": length}
    for name, params in case.effects.items():
        out = out.with_effect(name, {p: factor[spec.kind] * params[p]
                                     for p, spec in CATALOGUE[name].parameters.items()
                                     if spec.kind in factor and p in params})
    return out
