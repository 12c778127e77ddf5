"""``liggghts-oedo add-effect CASE EFFECT [--set param=value ...] [--remove]``: writes one
effect table into a case file (``liggghts_oedo.case.effect_table``)."""
from __future__ import annotations

from liggghts_oedo.case.effect_table import effect_text, format_param, write_effect
from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli import options
from liggghts_oedo.core.errors import CaseError
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.engine.results import OutputFile


def parse_settings(items) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise CaseError("--set", item, 'write parameter=value, e.g. --set strength="50 MPa"')
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def cmd_add_effect(args):
    settings = parse_settings(args.set)
    if args.output:   # a new file: never over one that exists (unless --force moves it aside)
        target = OutputFile(args.output, force=args.force)
        out = target.write(effect_text(args.case, args.effect, settings, args.remove)[1])
    else:             # the case file itself, edited in place: what the command is for
        out = write_effect(args.case, args.effect, settings, remove=args.remove)
    case = Case.load(out)
    if args.remove:
        print(f"{args.effect} removed from {out}")
        return
    eff = CATALOGUE[args.effect]
    shown = ", ".join(f"{p} = {format_param(eff.parameters[p], v)}"
                      for p, v in case.effects[args.effect].items())
    print(f"{args.effect} ({eff.models}) written to {out}: {shown}")


def add_commands(sub, common):
    p = sub.add_parser(
        "add-effect", help="write a physical effect (and its parameters) into a case file",
        description="Effects: " + "; ".join(f"{n}: {e.models}" for n, e in CATALOGUE.items()))
    p.add_argument("case", help="case file (or folder with case.toml)")
    p.add_argument("effect", choices=sorted(CATALOGUE), metavar="EFFECT",
                   help="one of: " + ", ".join(sorted(CATALOGUE)))
    p.add_argument("--set", action="append", metavar="PARAM=VALUE",
                   help='a parameter with its unit, e.g. --set strength="50 MPa" (repeatable)')
    p.add_argument("--remove", action="store_true", help="take the effect out of the case")
    p.add_argument("-o", "--output", help="write to this new file instead of editing the case "
                                          "file in place")
    options.add_force(p)
    p.set_defaults(func=cmd_add_effect)
