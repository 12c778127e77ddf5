"""docs/outputs.md lists the keys summary.json and compare --json write: no more, no fewer. (real LIGGGHTS)"""


from __future__ import annotations

import json

import pytest
from helpers import ROOT
from helpers.outputs import _pattern, _under, check, documented, leaves  # noqa: F401

DOC = ROOT / "docs" / "outputs.md"


liggghts = pytest.mark.liggghts


@liggghts
def test_summary_json_keys_are_the_documented_ones(engine_run, tmp_path):
    from liggghts_oedo.engine.results import write_result
    folder = write_result(engine_run.result, tmp_path / "result")
    check(json.loads((folder / "summary.json").read_text()), "summary.json")
