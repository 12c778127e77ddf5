"""Command line: liggghts-oedo run|render|compare|calibrate|sweep|... (see --help)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import OedoError
from .simulation import accepting_invalid_runs


def _profile(args):
    from .runner import Profile
    p = Profile()
    if getattr(args, "liggghts", None):
        p.binary = args.liggghts
    if getattr(args, "np", None):
        p.np = args.np
    return p


def _store(args):
    from .runner import RunStore
    return RunStore(getattr(args, "runs", None))


def _common(p: argparse.ArgumentParser):
    p.add_argument("--liggghts", help="LIGGGHTS binary (default: $LIGGGHTS_OEDO_BINARY or 'liggghts')")
    p.add_argument("--np", type=int, help="MPI ranks per LIGGGHTS run (default 1)")
    p.add_argument("--runs", help="run store directory (default: $LIGGGHTS_OEDO_RUNS or ./runs)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--accept-invalid", action="store_true",
                   help="judge and fit with runs that fail the energy gate (loudly): by "
                        "default such a run is refused")


def cmd_run(args):
    from .case import Case
    from .estimate import confirm_cost
    from .results import write_result
    from .simulation import run_case
    case = Case.load(args.case)
    confirm_cost(case, _profile(args), args.yes, args.budget_hours)
    res = run_case(case, _store(args), _profile(args), progress=not args.no_progress and None)
    out = Path(args.output or Path("results") / case.name)
    write_result(res, out)
    if args.vtk:
        from .paraview import export_run
        series = export_run(res.run_dir, out / "vtk")
        print(f"ParaView: {series.snapshots} snapshots in {out / 'vtk'}/ (particles.pvd, walls.pvd)")
    s = res.summary
    print(f"{case.name}: {s['particle_count']} particles, initial porosity "
          f"{s['initial_porosity']:.4f} (window {s.get('window', {}).get('initial_porosity', float('nan')):.4f}), "
          f"constrained modulus {s['constrained_modulus_MPa'] or float('nan'):.1f} MPa "
          f"({s['constrained_modulus']['range_MPa'][0]:g}-{s['constrained_modulus']['range_MPa'][1]:g} MPa secant), "
          f"K {s['initial_permeability_m2']*1e6:.3g} -> {s['final_permeability_m2']*1e6:.3g} mm2 "
          f"(-{s['permeability_reduction_percent']:.1f} %)")
    from .results import compression_of
    print(compression_of(res).describe())
    print(describe_validity(s))
    print(f"results in {out}/")


def describe_validity(s: dict) -> str:
    """The printed lines of a run's energy gate, K0 and overlap (summary.json's words)."""
    e, lat, ov = s["energy"], s.get("lateral", {}), s.get("overlap", {})
    lines = [f"VALID: kinetic energy at most {e['kinetic_to_work_max']:.2g} of the plate's work "
             f"(bound {e['bound']:g}), {e['kinetic_to_affine_max']:.2g} x the specimen's own motion"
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
    from .case import Case
    from .decks import render_pack, render_test
    case = Case.load(args.case)
    out = Path(args.output)
    render_pack(case).write(out / "pack")
    render_test(case, packing_file="../pack/packed.data").write(out / "test")
    print(f"decks written to {out}/pack and {out}/test; run `liggghts -in pack.in` in pack/, "
          "then `liggghts -in oedometer.in` in test/")


def cmd_render_decks(args):
    from .reference import render_reference_decks
    for path in render_reference_decks(Path(args.decks), check=args.check):
        print(path)


def cmd_estimate(args):
    from .case import Case
    from .estimate import cost_estimate
    case = Case.load(args.case)
    print(cost_estimate(case, _profile(args)).describe())


def cmd_rate_check(args):
    from .case import Case
    from .rate_check import rate_check
    from .results import ResultFolder, write_json
    from .units import to_si
    case = Case.load(args.case)
    speeds = [to_si(s if any(c.isalpha() for c in s) else f"{s} mm/s", "velocity")
              for s in args.speeds.split(",")]
    ref = to_si(args.reference, "velocity") if args.reference else None
    rc = rate_check(case, speeds, args.tolerance, ref, _store(args), _profile(args))
    print(rc.describe())
    if args.output:
        with ResultFolder(args.output) as d:
            rc.table.to_csv(d / "rate_check.csv", index=False)
            write_json(d / "rate_check.json", {"recommended_speed_m_s": rc.recommended_speed,
                                               "reference_speed_m_s": rc.reference_speed,
                                               "tolerance": rc.tolerance,
                                               "speeds": rc.table.to_dict("records")})


def build_parser() -> argparse.ArgumentParser:
    from . import cli_post
    ap = argparse.ArgumentParser(prog="liggghts-oedo", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="pack, compress and analyse a case; write results/<case>/")
    p.add_argument("case")
    p.add_argument("-o", "--output", help="result folder (default results/<case name>)")
    p.add_argument("--yes", action="store_true", help="run even if the cost estimate is over budget")
    p.add_argument("--budget-hours", type=float, default=2.0,
                   help="ask for --yes above this many core-hours (default 2)")
    cli_post.add_run_options(p)
    _common(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("render", help="write the decks (pack/ and test/) without running them")
    p.add_argument("case")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("render-decks", help="re-render decks/<case>/ of every reference case")
    p.add_argument("--decks", default="decks")
    p.add_argument("--check", action="store_true", help="fail if a rendered deck drifted")
    p.set_defaults(func=cmd_render_decks)

    p = sub.add_parser("estimate", help="print the cost estimate of a case")
    p.add_argument("case")
    _common(p)
    p.set_defaults(func=cmd_estimate)

    p = sub.add_parser("rate-check", help="fastest plate speed whose curve matches a slow one")
    p.add_argument("case")
    p.add_argument("--speeds", default="1000,500,200,100,25",
                   help="comma-separated plate speeds (mm/s unless a unit is given)")
    p.add_argument("--reference", help="reference speed (default: the slowest)")
    p.add_argument("--tolerance", type=float, default=0.01,
                   help="allowed RMS stress misfit / peak stress (default 0.01)")
    p.add_argument("-o", "--output", help="folder for rate_check.csv/json")
    _common(p)
    p.set_defaults(func=cmd_rate_check)

    from . import cli_lab, diagnose
    from .effects import cli as effects_cli
    cli_lab.add_commands(sub, _common)
    cli_post.add_commands(sub, _common)
    diagnose.add_commands(sub, _common)
    effects_cli.add_commands(sub, _common)
    from . import reproduce
    reproduce.add_commands(sub, _common)
    return ap


def main(argv=None):
    args = build_parser().parse_args(argv)
    args._profile = _profile
    args._store = _store
    try:
        with accepting_invalid_runs(getattr(args, "accept_invalid", False)):
            args.func(args)
    except OedoError as exc:
        print(f"liggghts-oedo: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("liggghts-oedo: interrupted; finished runs are kept and will be reused",
              file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
