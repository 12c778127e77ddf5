"""Helpers shared by the unit, engine and slow tests of effects."""

from __future__ import annotations

import pytest

from helpers import SMALL_CASE
from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.runner import Profile
from liggghts_oedo.engine.simulation import (
    analyse,
    compress,
)


@pytest.fixture(scope="module")
def case() -> Case:
    return Case.load(SMALL_CASE)



@pytest.fixture(scope="module")
def two_sizes(case) -> Case:
    return case.with_values({"psd.sizes": ["0.5 mm", "0.9 mm"], "psd.mass_fractions": [0.5, 0.5],
                             "case.name": "small_two_sizes"})



def run(engine_run, case, pack_dir=None):
    pack_dir = pack_dir or engine_run.pack_dir
    d = compress(case, engine_run.store, Profile(), progress=False, pack_dir=pack_dir)
    return analyse(case, d, pack_dir)
