"""Helpers shared by the unit, engine and slow tests of outputs."""

from __future__ import annotations

import re

from helpers import ROOT

DOC = ROOT / "docs" / "outputs.md"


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
