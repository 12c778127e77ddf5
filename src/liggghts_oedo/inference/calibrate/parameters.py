"""What a calibration varies: case keys and effect parameters with their search bounds."""
from __future__ import annotations

import math
from dataclasses import dataclass

from liggghts_oedo.case.schema import PACKING_KEYS, Case, flat_defaults
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.core.format import quantity
from liggghts_oedo.effects import CATALOGUE

MODULUS_EXPONENTS = {   # strain at a given stress ~ modulus ** exponent (fixed fabric)
    ("particle.youngs_modulus", "hertz"): -2.0 / 3.0,
    ("contact.effective_modulus", "linear"): -1.0,
}
LOG_KEYS = ("particle.youngs_modulus", "wall.youngs_modulus", "contact.effective_modulus",
            "packing.youngs_modulus", "test.plate_speed")
DEFAULT_SPAN = {"particle.youngs_modulus": (0.2, 5.0), "contact.effective_modulus": (0.2, 5.0)}
SIGNIFICANT = 4          # proposed values are rounded to 4 significant digits
NOT_NUMBERS = ("str", "choice", "stages", "length_list", "float_list", "pressure_pair")


class CalibrationError(OedoError, ValueError):
    pass


def tidy(value: float) -> float:
    """Round to SIGNIFICANT digits: repeatable proposals hit the run store."""
    if value == 0 or not math.isfinite(value):
        return value
    return float(f"{value:.{SIGNIFICANT}g}")


@dataclass(frozen=True)
class Parameter:
    """A parameter to calibrate: a resolved case key with SI bounds."""
    key: str
    lo: float
    hi: float
    log: bool = False

    def to_unit(self, x: float) -> float:
        if self.log:
            return (math.log(x) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (x - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        u = min(1.0, max(0.0, u))
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)


def make_parameter(case: Case, name: str, lo: float | None = None,
                   hi: float | None = None) -> Parameter:
    """Resolve ``name`` (alias, dotted key or effects.<name>.<param>) with bounds.

    Default bounds: an effect parameter's own; a modulus 0.2-5 x its value;
    any other key 0.25-4 x its value (0-1 for a value of 0), inside the
    schema's bounds.
    """
    key = case.resolve_key(name)
    if key.startswith("effects."):
        d_lo, d_hi, log = _effect_bounds(key)
    else:
        d_lo, d_hi = _key_bounds(case, key)
        log = key in LOG_KEYS
    lo = d_lo if lo is None else lo
    hi = d_hi if hi is None else hi
    if not lo < hi:
        raise CalibrationError(f"[{key}] bounds {lo:g}..{hi:g} are empty")
    if log and lo <= 0:
        log = False
    return Parameter(key, float(lo), float(hi), log)


def _effect_bounds(key: str) -> tuple[float, float, bool]:
    """An effect parameter's own bounds and scale."""
    _, eff, par = key.split(".")
    spec = CATALOGUE[eff].parameters[par]
    return spec.lo, spec.hi, spec.log_scale


def _key_bounds(case: Case, key: str) -> tuple[float, float]:
    """A span around the case's value (DEFAULT_SPAN), inside the schema's bounds."""
    value = case.get(key)
    f = flat_defaults()[key]
    if f.kind in NOT_NUMBERS:
        raise CalibrationError(f"{case.source}: [{key}] is not a number and cannot be "
                               "calibrated")
    if value is None:
        raise CalibrationError(f"{case.source}: [{key}] has no value in the case; set a "
                               "starting value first")
    a, b = DEFAULT_SPAN.get(key, (0.25, 4.0))
    d_lo, d_hi = (value * a, value * b) if value > 0 else (0.0, 1.0)
    s_lo, s_hi = f.bounds
    if s_lo is not None:
        d_lo = max(d_lo, s_lo)
    if s_hi is not None:
        d_hi = min(d_hi, s_hi)
    return d_lo, d_hi


def is_packing_key(case: Case, key: str) -> bool:
    if key.startswith("effects."):
        return CATALOGUE[key.split(".")[1]].affects_packing
    return key.startswith(PACKING_KEYS)


def modulus_exponent(case: Case, key: str) -> float | None:
    return MODULUS_EXPONENTS.get((key, case["contact.model"]))


def plain_kind(key: str) -> bool:
    """True when the key takes a plain number (no unit)."""
    if key.startswith("effects."):
        _, eff, par = key.split(".")
        return CATALOGUE[eff].parameters[par].kind == "float"
    return flat_defaults()[key].kind in ("float", "fraction", "int")


def bound_side(value: float, par: Parameter, rel: float = 0.03) -> str | None:
    """"lower" or "upper" when ``value`` sits within ``rel`` of that search bound of
    ``par``: the search stopped at the bound, so the value is a bound, not an estimate."""
    if value <= par.lo * (1 + rel):
        return "lower"
    if value >= par.hi / (1 + rel):
        return "upper"
    return None


def modulus_at_bound(E: float, par, E_start: float, rel: float = 0.03) -> str | None:
    """A plain-words note when the calibrated modulus sits on its search bound: no
    particle stiffness then gives the lab's curve, which is itself a finding (a frame
    or bedding that gives, or contacts that yield, make the particles look soft)."""
    side = bound_side(E, par, rel)
    if side is None:
        return None
    as_, why = (("soft", ", so the missing compliance lies elsewhere (frame and bedding, "
                 "yielding or breaking contacts)") if side == "lower" else
                ("stiff", " (interlocking, rolling resistance or wall friction would add "
                 "stiffness)"))
    return (f"the calibrated modulus sits on its {side} search bound ({quantity(par.key, E)}, "
            f"{E / E_start:.2g} x the starting {quantity(par.key, E_start)}): no stiffness of the "
            f"particles alone makes the model as {as_} as the lab{why}")
