"""``liggghts-oedo add-effect CASE EFFECT [--set param=value ...] [--remove]``.

Writes one effect table ([effects.<name>], parameters with their units) into
a case file, leaving the rest of the file (comments, layout) as it was; the
result is validated by loading it before it replaces the file. Parameters not
given keep their value in the file, else the catalogue default.
``write_effect`` is the same thing for code (diagnose writes the calibrated
parameters with it).
"""
from __future__ import annotations

import re
from pathlib import Path

from ..errors import CaseError

TABLE_RE = r"^\[effects\.{name}\][ \t]*(#.*)?$"


def format_param(spec, value: float) -> str:
    from ..case import Field, _fmt_value
    if spec.kind == "float":
        return f"{value:.10g}"
    return _fmt_value(Field(spec.kind), value)


def effect_table(name: str, params: dict) -> str:
    """The TOML table of one effect, values in the catalogue's display units."""
    from . import CATALOGUE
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


def write_effect(path, name: str, params: dict | None = None, remove: bool = False,
                 output=None) -> Path:
    """Put effect ``name`` with ``params`` (SI numbers, or strings with units) into
    the case file at ``path`` (or ``output``), or take it out (``remove``)."""
    from ..case import Case
    from ..decks import atomic_write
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
    out = Path(output) if output else path
    check = out.with_name(f".{out.name}.check")
    try:
        check.write_text(new_text)
        Case.load(check)
    finally:
        if check.exists():
            check.unlink()
    atomic_write(out, new_text)
    return out


def parse_settings(items) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise CaseError("--set", item, 'write parameter=value, e.g. --set strength="50 MPa"')
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def cmd_add_effect(args):
    from . import CATALOGUE
    settings = parse_settings(args.set)
    out = write_effect(args.case, args.effect, settings, remove=args.remove, output=args.output)
    from ..case import Case
    case = Case.load(out)
    if args.remove:
        print(f"{args.effect} removed from {out}")
        return
    eff = CATALOGUE[args.effect]
    shown = ", ".join(f"{p} = {format_param(eff.parameters[p], v)}"
                      for p, v in case.effects[args.effect].items())
    print(f"{args.effect} ({eff.models}) written to {out}: {shown}")


def add_commands(sub, common):
    from . import CATALOGUE
    p = sub.add_parser(
        "add-effect", help="write a physical effect (and its parameters) into a case file",
        description="Effects: " + "; ".join(f"{n}: {e.models}" for n, e in CATALOGUE.items()))
    p.add_argument("case", help="case file (or folder with case.toml)")
    p.add_argument("effect", choices=sorted(CATALOGUE), metavar="EFFECT",
                   help="one of: " + ", ".join(sorted(CATALOGUE)))
    p.add_argument("--set", action="append", metavar="PARAM=VALUE",
                   help='a parameter with its unit, e.g. --set strength="50 MPa" (repeatable)')
    p.add_argument("--remove", action="store_true", help="take the effect out of the case")
    p.add_argument("-o", "--output", help="write to this file instead of the case file")
    p.set_defaults(func=cmd_add_effect)
