"""Quantities with units, parsed by pint: "25 GPa", "0.7 mm", "200 mm/s"."""
from __future__ import annotations

import pint

ureg = pint.UnitRegistry()
ureg.formatter.default_format = "~P"

# Dimension of each kind of quantity the case file takes, as a pint dimensionality.
DIMENSIONS = {
    "length": "[length]",
    "pressure": "[mass] / [length] / [time] ** 2",
    "density": "[mass] / [length] ** 3",
    "velocity": "[length] / [time]",
    "time": "[time]",
    "energy": "[mass] * [length] ** 2 / [time] ** 2",
    "rate": "1 / [time]",
    "stiffness": "[mass] / [time] ** 2",
}
SI_UNIT = {
    "length": "m", "pressure": "Pa", "density": "kg/m^3", "velocity": "m/s",
    "time": "s", "energy": "J", "rate": "1/s", "stiffness": "N/m",
}
EXAMPLE = {
    "length": '"0.7 mm"', "pressure": '"25 GPa"', "density": '"2023 kg/m^3"',
    "velocity": '"200 mm/s"', "time": '"1e-7 s"', "energy": '"1e-12 J"',
    "rate": '"20 1/s"', "stiffness": '"1e5 N/m"',
}


class UnitError(ValueError):
    pass


def to_si(value, kind: str) -> float:
    """Parse ``value`` ("25 GPa", or a pint Quantity) and return its SI magnitude.

    A bare number is refused: the case file always writes units out, so that a
    modulus in MPa can never be read as Pa.
    """
    if isinstance(value, bool) or isinstance(value, (int, float)):
        raise UnitError(
            f"{value!r} has no unit; write it with one, e.g. {EXAMPLE[kind]} "
            f"(a {kind})")
    if isinstance(value, str):
        try:
            q = ureg.Quantity(value.strip())
        except Exception as exc:  # pint raises several kinds
            raise UnitError(f"cannot read {value!r} as a {kind} ({exc}); "
                            f"write e.g. {EXAMPLE[kind]}") from None
    else:
        q = value
    if not isinstance(q, ureg.Quantity) or q.dimensionless:
        raise UnitError(f"{value!r} has no unit; write it with one, e.g. {EXAMPLE[kind]}")
    if q.dimensionality != ureg.parse_expression(SI_UNIT[kind]).dimensionality:
        raise UnitError(f"{value!r} is not a {kind} (it has dimension "
                        f"{q.dimensionality}); write e.g. {EXAMPLE[kind]}")
    return float(q.to(SI_UNIT[kind]).magnitude)


def fmt(value_si: float, unit: str, digits: int = 4) -> str:
    """Format an SI value in a readable unit: fmt(2.5e10, 'GPa') -> '25 GPa'."""
    base = {"GPa": "Pa", "MPa": "Pa", "kPa": "Pa", "Pa": "Pa", "mm": "m", "m": "m",
            "mm/s": "m/s", "m/s": "m/s", "s": "s", "J": "J", "kg/m^3": "kg/m^3",
            "um": "m"}[unit]
    q = ureg.Quantity(value_si, base).to(unit)
    return f"{q.magnitude:.{digits}g} {unit}"
