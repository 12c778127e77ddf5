"""The one number formatter: every printed table, summary and README formats through here.

``number`` writes a value or a marker when there is none; ``quantity`` writes a case
parameter in the unit an engineer reads it in (GPa, MPa, mm), chosen by its key, and
``short_name`` its name where the section is plain from the context.
"""
from __future__ import annotations

import math

from liggghts_oedo.core.units import fmt

MISSING = "n/a"


def number(value, spec: str = ".4g", missing: str = MISSING) -> str:
    """``format(value, spec)``, or ``missing`` for None and non-finite floats."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return missing
    return format(value, spec)


def quantity(key: str, value: float, digits: int = 4) -> str:
    """A parameter value in its reading unit: moduli, strengths and stresses in GPa or
    MPa, sizes in mm, anything else as a plain number with ``digits`` significant digits."""
    if key.endswith(("modulus", "strength", "stress")) \
            and abs(value) >= 1e5:
        return fmt(value, "GPa" if abs(value) >= 1e9 else "MPa", digits)
    if key.endswith(("_size", "diameter")) and 0 < abs(value) < 1:
        return fmt(value, "mm", digits)
    return f"{value:.{digits}g}"


def short_name(key: str) -> str:
    """A case key's name in a list of fitted parameters: an effect's parameter and the
    particle's by their own name ("strength", "youngs_modulus"), any other section's with
    it ("packing_friction", never a bare "friction" beside a wall friction)."""
    parts = key.split(".")
    if len(parts) < 2 or parts[0] in ("effects", "particle"):
        return parts[-1]
    return f"{parts[-2]}_{parts[-1]}"
