"""Shared helpers of the test suite: paths, case-file writing, the engine run.

Tests marked ``liggghts`` run the real binary; they are skipped (with the
install hint) when it is not on PATH. The packing and compression of
tests/data/small_case.toml are done once per session in a temporary run store
and shared by every engine test.
"""
from __future__ import annotations

from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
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


@pytest.fixture
def write_case(tmp_path):
    """write_case(dict_or_text, name="case.toml") -> path of a case file in tmp_path."""
    def write(content, name="case.toml") -> Path:
        path = tmp_path / name
        path.write_text(content if isinstance(content, str) else toml_text(content))
        return path
    return write


def liggghts_available() -> bool:
    from liggghts_oedo.core.errors import LiggghtsError
    from liggghts_oedo.engine.runner import Profile
    try:
        Profile().resolve()
        return True
    except LiggghtsError:
        return False


def pytest_collection_modifyitems(config, items):
    if liggghts_available():
        return
    skip = pytest.mark.skip(reason="LIGGGHTS not found: sudo apt-get install -y liggghts")
    for item in items:
        if "liggghts" in item.keywords:
            item.add_marker(skip)


class EngineRun:
    """The small specimen packed and compressed once (see ``engine_run``)."""

    def __init__(self, store, case, pack_dir, test_dir, result):
        self.store, self.case = store, case
        self.pack_dir, self.test_dir, self.result = pack_dir, test_dir, result


@pytest.fixture(scope="session")
def engine_store(tmp_path_factory):
    from liggghts_oedo.engine.runner import RunStore
    return RunStore(tmp_path_factory.mktemp("runs"))


@pytest.fixture(scope="session")
def engine_run(engine_store) -> EngineRun:
    """tests/data/small_case.toml, packed and compressed in a session run store."""
    from liggghts_oedo.case.schema import Case
    from liggghts_oedo.engine.runner import Profile
    from liggghts_oedo.engine.simulation import analyse, compress, pack
    case = Case.load(SMALL_CASE)
    pack_dir = pack(case, engine_store, Profile(), progress=False)
    test_dir = compress(case, engine_store, Profile(), progress=False, pack_dir=pack_dir)
    return EngineRun(engine_store, case, pack_dir, test_dir, analyse(case, test_dir, pack_dir))
