"""Command line: liggghts-oedo run|render|compare|calibrate|sweep|... (see --help)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli import diagnose, options, reproduce
from liggghts_oedo.cli import effects as effects_cli
from liggghts_oedo.cli import lab as cli_lab
from liggghts_oedo.cli import post as cli_post
from liggghts_oedo.cli.common import EPILOG, add_common, profile_from, store_from
from liggghts_oedo.core.errors import OedoError, UsageError
from liggghts_oedo.core.version import __version__
from liggghts_oedo.decks.context import render_pack, render_test
from liggghts_oedo.decks.reference import render_reference_decks
from liggghts_oedo.engine.estimate import confirm_cost, cost_estimate
from liggghts_oedo.engine.results import (
    ResultFolder,
    compression_of,
    write_json,
    write_result,
)
from liggghts_oedo.engine.simulation import accepting_invalid_runs, run_case
from liggghts_oedo.inference.rate_check import rate_check


def cmd_run(args):
    case = Case.load(args.case)
    out = ResultFolder(args.output or Path("results") / case.name, force=args.force)
    profile = profile_from(args)
    confirm_cost(case, profile, args.yes, args.budget_hours)
    res = run_case(case, store_from(args), profile, progress=not args.no_progress and None)
    write_result(res, out, vtk=args.vtk)
    if args.vtk:
        print(f"ParaView: {out.target / 'vtk'}/ (particles.pvd, walls.pvd)")
    print(describe_run(case.name, res.summary))
    print(compression_of(res).describe())
    print(describe_validity(res.summary))
    print(f"results in {out.target}/ (decks and LIGGGHTS logs in decks/, log.*.liggghts)")


def describe_run(name: str, s: dict) -> str:
    """The headline line of a run: particles, porosity, secant modulus, permeability."""
    window = s.get("window", {}).get("initial_porosity", float("nan"))
    lo, hi = s["constrained_modulus"]["range_MPa"]
    return (f"{name}: {s['particle_count']} particles, initial porosity "
            f"{s['initial_porosity']:.4f} (window {window:.4f}), "
            f"constrained modulus {s['constrained_modulus_MPa'] or float('nan'):.1f} MPa "
            f"({lo:g}-{hi:g} MPa secant), "
            f"K {s['initial_permeability_m2']*1e6:.3g} -> {s['final_permeability_m2']*1e6:.3g} mm2 "
            f"(-{s['permeability_reduction_percent']:.1f} %)")


def describe_validity(s: dict) -> str:
    """The printed lines of a run's energy gate, K0 and overlap (summary.json's words)."""
    e, lat, ov = s["energy"], s.get("lateral", {}), s.get("overlap", {})
    lines = [f"VALID: sustained kinetic energy at most {e['kinetic_to_work_sustained_max']:.2g} "
             f"of the plate's work (bound {e['bound']:g}), {e['kinetic_to_affine_max']:.2g} x "
             f"the specimen's own motion; {e['bursts']} transient burst(s) of rearrangement "
             f"(raw peak {e['kinetic_to_work_max']:.2g})"
             if s["valid"] else "; ".join(s["validity"]["reasons"])]
    if lat.get("K0_virgin") is not None:
        lines.append(f"K0 {lat['K0_virgin']:.3f} on first loading "
                     f"({lat['K0_range_MPa'][0]:.3g}-{lat['K0_range_MPa'][1]:.3g} MPa), "
                     f"{lat['K0_at_peak']:.3f} at the peak")
    if ov:
        lines.append(f"contact overlaps up to {ov['max']:.3g} of a radius, 99th percentile "
                     f"{ov['p99']:.3g} (limit {ov['limit']:g})")
    lines += [f"WARNING: {w}" for w in s["validity"]["warnings"]]
    return "\n".join(lines)


def cmd_render(args):
    case = Case.load(args.case)
    folder = ResultFolder(args.output, force=args.force)
    with folder as d:
        render_pack(case).write(d / "pack")
        render_test(case, packing_file="../pack/packed.data").write(d / "test")
    out = folder.target
    print(f"decks written to {out}/pack and {out}/test; run `liggghts -in pack.in` in pack/, "
          "then `liggghts -in oedometer.in` in test/")


def cmd_render_decks(args):
    for path in render_reference_decks(Path(args.decks), check=args.check):
        print(path)
    if args.check:
        print(f"the decks in {args.decks} match the templates")


def cmd_estimate(args):
    case = Case.load(args.case)
    print(cost_estimate(case, profile_from(args)).describe())


def cmd_rate_check(args):
    case = Case.load(args.case)
    folder = ResultFolder(args.output, force=args.force) if args.output else None
    rc = rate_check(case, args.speeds, args.tolerance, args.reference, store_from(args),
                    profile_from(args))
    print(rc.describe())
    if folder is not None:
        with folder as d:
            rc.table.to_csv(d / "rate_check.csv", index=False)
            write_json(d / "rate_check.json", {"recommended_speed_m_s": rc.recommended_speed,
                                               "reference_speed_m_s": rc.reference_speed,
                                               "tolerance": rc.tolerance,
                                               "speeds": rc.table.to_dict("records")})


def _command(sub, name: str, help: str) -> argparse.ArgumentParser:
    return sub.add_parser(name, help=help, epilog=EPILOG,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def _add_run(sub):
    p = _command(sub, "run", "pack, compress and analyse a case; write results/<case>/")
    p.add_argument("case", help="case file (or folder holding case.toml)")
    p.add_argument("-o", "--output", help="result folder (default results/<case name>)")
    options.add_force(p)
    p.add_argument("--yes", action="store_true",
                   help="run even if the cost estimate is over budget")
    p.add_argument("--budget-hours", type=options.positive_float, default=2.0,
                   help="ask for --yes above this many core-hours (default 2)")
    cli_post.add_run_options(p)
    add_common(p)
    p.set_defaults(func=cmd_run)


def _add_render(sub):
    p = _command(sub, "render", "write the decks (pack/ and test/) without running them")
    p.add_argument("case", help="case file (or folder holding case.toml)")
    p.add_argument("-o", "--output", required=True, help="folder to write pack/ and test/ into")
    options.add_force(p)
    p.set_defaults(func=cmd_render)


def _add_render_decks(sub):
    p = _command(sub, "render-decks", "re-render decks/<case>/ of every reference case")
    p.add_argument("--decks", default="decks",
                   help="folder of the reference cases, <case>/case.toml (default decks)")
    p.add_argument("--check", action="store_true", help="fail if a rendered deck drifted")
    p.set_defaults(func=cmd_render_decks)


def _add_estimate(sub):
    p = _command(sub, "estimate", "print the cost estimate of a case")
    p.add_argument("case", help="case file (or folder holding case.toml)")
    add_common(p)
    p.set_defaults(func=cmd_estimate)


def _add_rate_check(sub):
    p = _command(sub, "rate-check", "fastest plate speed whose curve matches a slow one")
    p.add_argument("case", help="case file (or folder holding case.toml)")
    p.add_argument("--speeds", type=options.speeds, default="1000,500,200,100,25",
                   help="comma-separated plate speeds (mm/s unless a unit is given)")
    p.add_argument("--reference", type=options.speed,
                   help="reference speed (mm/s unless a unit is given; default: the slowest)")
    p.add_argument("--tolerance", type=options.positive_float, default=0.01,
                   help="allowed RMS stress misfit / peak stress (default 0.01)")
    p.add_argument("-o", "--output", help="folder for rate_check.csv/json")
    options.add_force(p)
    add_common(p)
    p.set_defaults(func=cmd_rate_check)


def build_parser() -> argparse.ArgumentParser:
    """The whole command line: this module's commands, then each command module's, in the
    order ``--help`` lists them; every subcommand ends with the exit-status epilog."""
    ap = argparse.ArgumentParser(prog="liggghts-oedo", description=__doc__, epilog=EPILOG,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}",
                    help="print the version and exit")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND",
                            help="one of the commands below; COMMAND --help for its options")
    for add in (_add_run, _add_render, _add_render_decks, _add_estimate, _add_rate_check):
        add(sub)
    for module in (cli_lab, cli_post, diagnose, effects_cli, reproduce):
        module.add_commands(sub, add_common)
    for p in sub.choices.values():
        if p.epilog is None:
            p.epilog, p.formatter_class = EPILOG, argparse.RawDescriptionHelpFormatter
    return ap


def main(argv=None):
    """Run one command; exit 1 on bad data or a failed run, 2 on a usage error (see EPILOG)."""
    args = build_parser().parse_args(argv)
    try:
        with accepting_invalid_runs(getattr(args, "accept_invalid", False)):
            args.func(args)
    except UsageError as exc:
        print(f"liggghts-oedo {args.command}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except OedoError as exc:
        print(f"liggghts-oedo: error: {exc}", file=sys.stderr)
        sys.exit(1)
    except OSError as exc:   # a file the system refused (permissions, a full disk)
        print(f"liggghts-oedo: error: {exc}", file=sys.stderr)
        sys.exit(1)
    except KeyboardInterrupt:
        print("liggghts-oedo: interrupted; finished runs are kept and will be reused",
              file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
