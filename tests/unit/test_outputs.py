"""docs/outputs.md lists the keys summary.json and compare --json write: no more, no fewer."""


from __future__ import annotations

import json

import pytest
from helpers import ROOT
from helpers.outputs import _pattern, _under, check, documented, leaves  # noqa: F401

DOC = ROOT / "docs" / "outputs.md"


def test_the_doc_parses_and_the_checker_can_fail():
    rows = dict(documented("compare --json"))
    assert "compression.difference.Cc" in rows and "compression.difference.Cc_range_MPa" not in rows
    with pytest.raises(AssertionError, match="not in docs"):
        check({"error": 0.1, "surprise": 1}, "compare --json")
    with pytest.raises(AssertionError, match="not written"):
        check({"error": 0.1}, "compare --json")


def test_compare_json_keys_are_the_documented_ones(tmp_path):
    from helpers.labs import META, model_from, protocol_curve, write_lab

    from liggghts_oedo.lab.compare import compare
    from liggghts_oedo.lab.format import read_lab
    e, s = protocol_curve()
    lab = read_lab(write_lab(tmp_path / "lab", meta=META, extra={"lateral_stress_MPa": 0.4 * s}))
    model = model_from(lab).assign(lateral_stress_MPa=0.5 * lab.curve["axial_stress_MPa"])
    check(json.loads(json.dumps(compare(model, lab).to_json())), "compare --json")
