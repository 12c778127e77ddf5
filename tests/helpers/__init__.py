"""What the tests share: the repository's paths and a small TOML writer for case dicts.

Imported as ``helpers`` (pyproject.toml puts tests/ on the test path); fixtures live in
tests/conftest.py, helpers used by one area's unit and engine tests in helpers/<area>.py.
"""
from __future__ import annotations

from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent
DATA = TESTS / "data"
FIXTURES = TESTS / "fixtures"
SMALL_CASE = DATA / "small_case.toml"


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


def toml_text(data: dict) -> str:
    """A small TOML writer for case dicts: top-level scalars, then one table per section."""
    def table(prefix: str, d: dict) -> list[str]:
        out = [f"{k} = {toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
        for k, v in d.items():
            if isinstance(v, dict):
                name = f"{prefix}.{k}" if prefix else k
                out += [f"\n[{name}]"] + table(name, v)
        return out
    return "\n".join(table("", data)) + "\n"


def base_case() -> dict:
    """A valid case as a dict of TOML values (the small test specimen)."""
    return {
        "name": "unit_case",
        "specimen": {"cell_diameter": "6 mm", "particle_count": 500},
        "psd": {"sizes": ["0.7 mm"], "mass_fractions": [1.0]},
        "particle": {"density": "2023 kg/m^3", "youngs_modulus": "25 GPa",
                     "poisson_ratio": 0.2, "friction": 0.5, "restitution": 0.5},
        "packing": {"friction": 0.2, "youngs_modulus": "100 MPa", "seed": 10007},
        "test": {"seating_stress": "50 kPa", "plate_speed": "200 mm/s",
                 "stages": ["load to 5 MPa", "unload to 1 MPa", "load to 10 MPa"]},
    }
