"""Write one effect table ([effects.<name>], parameters in their display units) into a
case file, leaving the rest of the file (comments, layout) as it was; the result is
validated by loading it before it replaces the file. Parameters not given keep their
value in the file, else the catalogue default."""
from __future__ import annotations

import re
from pathlib import Path

from liggghts_oedo.case.schema import Case, Field, _fmt_value
from liggghts_oedo.core.errors import CaseError
from liggghts_oedo.core.files import atomic_write
from liggghts_oedo.effects import CATALOGUE

TABLE_RE = r"^\[effects\.{name}\][ \t]*(#.*)?$"


def format_param(spec, value: float) -> str:
    if spec.kind == "float":
        return f"{value:.10g}"
    return _fmt_value(Field(spec.kind), value)


def effect_table(name: str, params: dict) -> str:
    """The TOML table of one effect, values in the catalogue's display units."""
    eff = CATALOGUE[name]
    lines = [f"[effects.{name}]", f"# {eff.models}"]
    for p, spec in eff.parameters.items():
        lines.append(f"{p} = {format_param(spec, params[p])}")
    return "\n".join(lines) + "\n"


def _split_table(text: str, name: str):
    """(before, table, after) around the [effects.<name>] table ('' if absent)."""
    m = re.search(TABLE_RE.format(name=re.escape(name)), text, re.M)
    if not m:
        return text, "", ""
    nxt = re.search(r"^\[", text[m.end():], re.M)
    end = m.end() + nxt.start() if nxt else len(text)
    return text[:m.start()], text[m.start():end], text[end:]


def write_effect(path, name: str, params: dict | None = None, remove: bool = False) -> Path:
    """Put effect ``name`` with ``params`` (SI numbers, or strings with units) into
    the case file at ``path`` in place (its other lines kept as written), or take it
    out (``remove``)."""
    path, text = effect_text(path, name, params, remove)
    atomic_write(path, text)
    return path


def effect_text(path, name: str, params: dict | None = None,
                remove: bool = False) -> tuple[Path, str]:
    """(the case file, its text with effect ``name`` put in or taken out), checked to load
    as a case; nothing is written."""
    path = Path(path)
    if path.is_dir():
        path = path / "case.toml"
    case = Case.load(path)
    text = path.read_text()
    before, table, after = _split_table(text, name)
    if remove:
        if name not in case.effects:
            raise CaseError(path, f"effects.{name}", "is not in the case; nothing to remove")
        new_text = before.rstrip("\n") + "\n" + (("\n" + after.lstrip("\n")) if after else "")
    else:
        merged = case.with_effect(name, params or {}).effects[name]
        block = effect_table(name, merged)
        if table:
            new_text = before + block + ("\n" + after.lstrip("\n") if after else "")
        else:
            new_text = text.rstrip("\n") + "\n\n" + block
    check = path.with_name(f".{path.name}.check")
    try:
        check.write_text(new_text)
        Case.load(check)
    finally:
        if check.exists():
            check.unlink()
    return path, new_text
