"""docs/outputs.md lists the keys summary.json and compare --json write: no more, no fewer."""
from __future__ import annotations

import json
import re

import pytest

from conftest import ROOT

DOC = ROOT / "docs" / "outputs.md"
liggghts = pytest.mark.liggghts


def documented(section: str) -> list[tuple[str, bool]]:
    """(key pattern, optional) of each table row under '## <section>', braces expanded."""
    text = DOC.read_text()
    body = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in body.splitlines():
        m = re.match(r"\|\s*`([^`]+)`([^|]*)\|", line)
        if not m:
            continue
        key, optional = m.group(1), "optional" in m.group(2)
        brace = re.search(r"\{([^}]+)\}", key)
        alternatives = brace.group(1).split(",") if brace else [None]
        for alt in alternatives:
            rows.append((key if alt is None else key[:brace.start()] + alt + key[brace.end():],
                         optional))
    return rows


def leaves(doc, prefix="") -> list[str]:
    """Dotted paths of the leaves of a JSON document ('[]' for a list of objects)."""
    if isinstance(doc, dict) and doc:
        return [p for k, v in doc.items() for p in leaves(v, f"{prefix}.{k}" if prefix else k)]
    if isinstance(doc, list) and doc and all(isinstance(x, dict) for x in doc):
        return sorted({p for x in doc for p in leaves(x, prefix + "[]")})
    return [prefix]


def _pattern(key: str) -> re.Pattern:
    """A documented key as a regex: '<name>' stands for any one key."""
    parts = re.split(r"(<[^>]+>)", key)
    return re.compile("^" + "".join(r"[^.\[\]]+" if p.startswith("<") else re.escape(p)
                                    for p in parts) + "$")


def _under(path: str, key: str) -> bool:
    """path is key itself, or lies inside it (key is a prefix of path)."""
    return path == key or path.startswith(key + ".") or path.startswith(key + "[]")


def check(doc: dict, section: str):
    rows = [(k, _pattern(k), opt) for k, opt in documented(section)]
    paths = leaves(doc)
    # a written leaf is documented by its own row, or is the parent of documented rows
    # (a null compression.K0, an empty list)
    undocumented = [p for p in paths if not any(rx.match(p) or _under(k, p) for k, rx, _ in rows)]
    assert not undocumented, f"written but not in docs/outputs.md ## {section}: {undocumented}"
    missing = [k for k, rx, opt in rows if not opt and not any(
        rx.match(p) or (_under(p, k) if "<" not in k else False) for p in paths)]
    assert not missing, f"in docs/outputs.md ## {section} but not written: {missing}"


def test_the_doc_parses_and_the_checker_can_fail():
    rows = dict(documented("compare --json"))
    assert "compression.difference.Cc" in rows and "compression.difference.Cc_range_MPa" not in rows
    with pytest.raises(AssertionError, match="not in docs"):
        check({"error": 0.1, "surprise": 1}, "compare --json")
    with pytest.raises(AssertionError, match="not written"):
        check({"error": 0.1}, "compare --json")


def test_compare_json_keys_are_the_documented_ones(tmp_path):
    from liggghts_oedo.lab.compare import compare
    from liggghts_oedo.lab.format import read_lab

    from test_compare import model_from
    from test_lab import META, protocol_curve, write_lab
    e, s = protocol_curve()
    lab = read_lab(write_lab(tmp_path / "lab", meta=META, extra={"lateral_stress_MPa": 0.4 * s}))
    model = model_from(lab).assign(lateral_stress_MPa=0.5 * lab.curve["axial_stress_MPa"])
    check(json.loads(json.dumps(compare(model, lab).to_json())), "compare --json")


@liggghts
def test_summary_json_keys_are_the_documented_ones(engine_run, tmp_path):
    from liggghts_oedo.engine.results import write_result
    folder = write_result(engine_run.result, tmp_path / "result")
    check(json.loads((folder / "summary.json").read_text()), "summary.json")
