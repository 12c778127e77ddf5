"""Fixtures of the test suite, and the rule that the folders are the markers.

tests/unit needs no LIGGGHTS; tests/engine runs the real binary (marker ``liggghts``, skipped
with the install hint when it is not on PATH); tests/slow holds the long studies (marker
``slow``, run on purpose with -m slow). The packing and compression of
tests/data/small_case.toml are done once per session in a temporary run store and shared by
every engine test.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from helpers import DATA, FIXTURES, ROOT, SMALL_CASE, TESTS, base_case, toml_text  # noqa: F401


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


FOLDER_MARKERS = {"engine": ("liggghts",), "slow": ("slow",)}


@pytest.hookimpl(tryfirst=True)   # before -m deselects by marker
def pytest_collection_modifyitems(config, items):
    for item in items:
        folder = Path(str(item.path)).relative_to(TESTS).parts[0]
        for name in FOLDER_MARKERS.get(folder, ()):
            item.add_marker(name)
        if folder == "unit" and "liggghts" in item.keywords:
            raise pytest.UsageError(f"{item.nodeid}: runs LIGGGHTS, so it belongs in tests/engine")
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
