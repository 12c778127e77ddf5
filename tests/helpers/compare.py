"""Helpers shared by the unit, engine and slow tests of compare."""

from __future__ import annotations

import pytest

from helpers.labs import write_lab
from liggghts_oedo.lab.format import read_lab


@pytest.fixture
def lab(tmp_path):
    return read_lab(write_lab(tmp_path / "lab"))
