"""Commands that work against lab data: case-from-lab, compare, calibrate, sweep, synth."""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli import options
from liggghts_oedo.cli.common import (
    add_lab_options,
    lab_from,
    print_lab_notes,
    profile_from,
    store_from,
)
from liggghts_oedo.core.errors import OedoError, UsageError
from liggghts_oedo.engine.executors import make_executor
from liggghts_oedo.engine.results import (
    OutputFile,
    ResultFolder,
    command_line,
    is_result_folder,
    output_file,
    read_result,
    write_json,
)
from liggghts_oedo.engine.simulation import run_case
from liggghts_oedo.inference.calibrate import (
    calibrate,
    make_parameter,
    matches_porosity,
    parse_grid,
    plot_sweep,
    sweep,
)
from liggghts_oedo.lab.compare import (
    compare,
    plot_comparison,
    plot_compression,
    same_stress_path,
)
from liggghts_oedo.lab.format import case_from_lab
from liggghts_oedo.lab.synth import KNOWN_CHOICES, synth


def _executor_options(p: argparse.ArgumentParser):
    p.add_argument("--jobs", type=options.positive_int, default=1,
                   help="compressions run at once on this machine (default 1)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler (tcp://host:8786) to run compressions on a cluster; "
                   "the run store (--runs) must be on a shared file system")


def _executor(args):
    return make_executor(args.jobs, args.scheduler)


def _set_values(case, items):
    """--set key=value (single values) applied to the case."""
    changes = {}
    for item in items or []:
        key, vals = parse_grid(case, item)
        if len(vals) != 1:
            raise UsageError(f"--set {item!r} gives {len(vals)} values; only sweep takes grids")
        changes[key] = vals[0]
    return case.with_values(changes) if changes else case


# ---------------------------------------------------------------------------

def cmd_case_from_lab(args):
    out = OutputFile(args.output, force=args.force)
    lab = lab_from(args)
    print_lab_notes(lab)
    template = Case.load(args.template) if args.template else None
    notes = []
    case = case_from_lab(lab, template, max_particles=args.max_particles, name=args.name,
                         notes=notes)
    for n in notes:
        print(f"note: {n}")
    out = out.write(case.to_toml())
    g = case["specimen.cell_diameter"] * 1e3
    print(f"{out}: {case['specimen.particle_count']} particles in a {g:.4g} mm cell, "
          f"stages {', '.join(s.label() for s in case.stages)}")


def _lab_and_case(args):
    """The lab of --lab and the case of CASE with --set, on the lab's stages with
    --use-lab-stages."""
    lab = lab_from(args)
    print_lab_notes(lab)
    case = _set_values(Case.load(args.case), args.set)
    if args.use_lab_stages:
        case = case.with_values({"test.stages": lab.stage_labels(),
                                 "test.seating_stress": f"{lab.seating_stress / 1e3:g} kPa"})
    return lab, case


def cmd_compare(args):
    lab, case = _lab_and_case(args)
    from_folder = is_result_folder(args.case)
    if not args.use_lab_stages and not same_stress_path(case, lab):
        rerun = ("; the result folder's curve was run on its case's stages, and "
                 "--use-lab-stages runs that case again on the lab's" if from_folder else "")
        raise OedoError(
            f"{case.source}: the case's stages "
            f"({', '.join(s.label() for s in case.stages)}) are not the lab's "
            f"({', '.join(lab.stage_labels())}): add --use-lab-stages, or build the case with "
            f"case-from-lab{rerun}")
    folder = ResultFolder(args.output or Path("results") / f"{case.name}-vs-{lab.name}",
                          force=args.force)
    json_out = output_file(args.json, args.force, "--json")
    if from_folder and not (args.set or args.use_lab_stages):
        res = read_result(args.case)    # what run wrote: compared as it is, nothing run
        print(f"note: {args.case} is a result folder: its curve is compared as written "
              "(--set or --use-lab-stages runs its case instead)")
    else:
        res = run_case(case, store_from(args), profile_from(args),
                       progress=False if args.no_progress else None)
    cmp = compare(res, lab)
    print(cmp.describe())
    out = folder.target
    with folder as d:
        plot_comparison(cmp, d / "comparison.png")
        plot_compression(cmp, d / "e_log_stress.png")
        write_json(d / "comparison.json", {**cmp.to_json(), "strain_error": cmp.strain_error,
                                           "toe_corrected_error": cmp.toe_corrected_error,
                                           "toe": cmp.toe,
                                           "strain_regions": cmp.strain_regions,
                                           "bias": cmp.bias, "branches": cmp.branches,
                                           "normalisation": cmp.normalisation,
                                           "modulus_range_MPa": list(cmp.modulus_range_MPa),
                                           "worst": cmp.worst(), "warnings": cmp.warnings,
                                           "run_dir": None if res.run_dir is None
                                           else str(res.run_dir)})
        cmp.points.to_csv(d / "residuals.csv", index=False, float_format="%.7g")
        (d / "case.toml").write_text(case.to_toml())
    if json_out:
        json_out.write_json(cmp.to_json())
    print(f"comparison in {out}/ (comparison.png, e_log_stress.png, comparison.json, "
          "residuals.csv)")


def cmd_calibrate(args):
    lab, case = _lab_and_case(args)
    params = args.param or ["youngs_modulus"]
    bounds = {}
    for b in args.bounds or []:
        name, _, rng = b.partition("=")
        lo_hi = rng.split(":")
        if len(lo_hi) != 2:
            raise UsageError(f"--bounds {b!r}: write key=lo:hi, e.g. youngs_modulus=5GPa:100GPa")
        key, (lo,) = parse_grid(case, f"{name}={lo_hi[0]}")
        _, (hi,) = parse_grid(case, f"{name}={lo_hi[1]}")
        bounds[key] = (lo, hi)
    for p in params:   # fail early on a bad name
        make_parameter(case, p, *(bounds.get(case.resolve_key(p)) or (None, None)))
    folder = ResultFolder(args.output or Path("results") / f"{case.name}-calibrated-{lab.name}",
                          force=args.force)
    json_out = output_file(args.json, args.force, "--json")
    case_out = output_file(args.write_case, args.force, "--write-case")
    with _executor(args) as ex:
        cal = calibrate(case, lab, params, store=store_from(args), profile=profile_from(args),
                        executor=ex, packing_friction=match_porosity(lab, args.packing_friction),
                        porosity_tol=args.porosity_tol, max_runs=args.max_runs,
                        bounds=bounds, sensitivity_runs=args.sensitivity_runs,
                        packings=args.packings, procedures=args.other_procedure)
    print(cal.describe())
    out = folder.target
    with folder as d:
        write_json(d / "calibration.json", cal.report())
        (d / "case.toml").write_text(cal.case.to_toml())
        plot_comparison([_labelled(cal.before.comparison, "before"),
                         _labelled(cal.after.comparison, "calibrated")], d / "calibration.png",
                        title=f"{case.name}: calibration against lab {lab.name}")
    if json_out:
        json_out.write_json(cal.to_json())
    if case_out:
        case_out.write(cal.case.to_toml())
        print(f"calibrated case written to {case_out.target}")
    print(f"calibration in {out}/ (calibration.json, case.toml, calibration.png)")


def _labelled(cmp, label):
    return replace(cmp, label=label)


def cmd_sweep(args):
    case = Case.load(args.case)
    grid, fixed = {}, {}
    for item in args.set:
        key, vals = parse_grid(case, item)
        (grid if len(vals) > 1 else fixed)[key] = vals if len(vals) > 1 else vals[0]
    if fixed:
        case = case.with_values(fixed)
    if not grid:
        raise UsageError("sweep needs at least one --set key=lo:hi:n (or key=a,b,c)")
    lab = lab_from(args) if args.lab else None
    if lab is not None:
        print_lab_notes(lab)
    keys = list(grid)
    folder = ResultFolder(args.output or Path("results") /
                          f"{case.name}-sweep-{'-'.join(k.split('.')[-1] for k in keys)}",
                          force=args.force)
    with _executor(args) as ex:
        table = sweep(case, grid, lab, store=store_from(args), profile=profile_from(args),
                      executor=ex)
    cols = keys + [c for c in ("error", "initial_porosity", "constrained_modulus_MPa",
                               "max_axial_strain", "executed") if c in table]
    print(table[cols].to_string(index=False, float_format=lambda v: f"{v:.5g}"))
    n_exec = int(table["executed"].sum())
    print(f"{len(table)} compressions: {n_exec} run by LIGGGHTS, {len(table) - n_exec} found in "
          f"the run store; {table.attrs['packings']} packing(s) "
          f"({table.attrs['packings_executed']} run)")
    out = folder.target
    with folder as d:
        table.to_csv(d / "sweep.csv", index=False, float_format="%.7g")
        plot_sweep(table, keys, d / "sweep.png", lab.name if lab else None)
    print(f"sweep in {out}/ (sweep.csv, sweep.png)")


def cmd_synth(args):
    case = Case.load(args.case)
    for name in [e.strip() for e in (args.effect or "").split(",") if e.strip()]:
        case = case.with_effect(name)
    case = _set_values(case, args.set)
    known = [k.strip() for k in (args.known or "").split(",") if k.strip()]
    for k in known:
        if k not in KNOWN_CHOICES:
            raise UsageError(f"--known {k!r}: choose from {', '.join(KNOWN_CHOICES)}")
    out = synth(case, args.output, noise=args.noise, seed=args.seed, force=args.force,
                store=store_from(args), profile=profile_from(args),
                progress=False if args.no_progress else None, truth=args.truth, known=known,
                command=command_line(), record_command=args.record_command,
                lateral=args.lateral)
    print(f"lab data in {out}/ (curve.csv, meta.json)" +
          (f"; truth in {args.truth}" if args.truth else "; the truth is not written "
           "(use --truth FILE)"))


# ---------------------------------------------------------------------------

def add_commands(sub, common):
    for add in (_add_case_from_lab, _add_compare, _add_calibrate, _add_sweep, _add_synth):
        add(sub, common)


def _add_case_from_lab(sub, common):
    p = sub.add_parser("case-from-lab", help="build the case matching a lab test")
    p.add_argument("lab", help="lab folder (curve.csv + meta.json) or CSV file")
    p.add_argument("-o", "--output", required=True, help="case file to write (a new file)")
    options.add_force(p)
    p.add_argument("--template", help="case whose other settings (modulus, packing, timestep, "
                   "plate speed...) are kept")
    p.add_argument("--max-particles", type=options.positive_int, default=3000,
                   help="scale the cell down above this many particles (default 3000)")
    p.add_argument("--name", help="case name (default lab_<lab folder>)")
    add_lab_options(p)
    p.set_defaults(func=cmd_case_from_lab)


def _add_compare(sub, common):
    p = sub.add_parser("compare", help="run a case (if needed) and compare it with a lab curve")
    p.add_argument("case", help="case file (or folder holding case.toml); a result folder "
                   "(what run wrote) is compared as written, without a run")
    p.add_argument("--lab", required=True, help="lab folder (curve.csv + meta.json) or CSV file")
    p.add_argument("-o", "--output", help="folder (default results/<case>-vs-<lab>)")
    options.add_force(p)
    p.add_argument("--json", metavar="FILE", help="write {error, regions, initial_porosity, "
                   "constrained_modulus_MPa}")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a case value")
    p.add_argument("--use-lab-stages", action="store_true",
                   help="run the case with the lab's stages and seating stress")
    add_lab_options(p)
    common(p)
    p.set_defaults(func=cmd_compare)


def _add_calibrate(sub, common):
    p = sub.add_parser("calibrate", help="fit parameters of a case to a lab curve")
    p.add_argument("case", help="case file (or folder holding case.toml)")
    p.add_argument("--lab", required=True, help="lab folder (curve.csv + meta.json) or CSV file")
    p.add_argument("--param", action="append", metavar="NAME",
                   help="parameter to calibrate (repeatable): youngs_modulus (default), friction, "
                   "packing_friction, any numeric case key, effects.<name>.<param>")
    p.add_argument("--bounds", action="append", metavar="KEY=LO:HI",
                   help="search bounds, e.g. youngs_modulus=5GPa:100GPa")
    p.add_argument("--packing-friction", action=argparse.BooleanOptionalAction, default=None,
                   help="first match the lab's initial porosity with the packing friction "
                        "(default: when the lab's meta.json states one)")
    p.add_argument("--porosity-tol", type=options.positive_float, default=0.003,
                   help="accepted initial porosity difference (default 0.003)")
    p.add_argument("--max-runs", type=options.positive_int, default=5,
                   help="compression budget of the modulus search (default 5)")
    p.add_argument("--sensitivity-runs", action="store_true",
                   help="measure the error at +-5 %% with two more runs per parameter")
    p.add_argument("--packings", type=options.positive_int, default=3,
                   help="packings (seeds) the calibrated modulus is run on for its 90 %% "
                        "interval, the first included (default 3; 1: no interval)")
    p.add_argument("--no-other-procedure", dest="other_procedure", action="store_false",
                   help="leave out of the interval the packing made another way (an "
                        "insertion cloud half as dense, the lab's porosity matched again)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a case value first")
    p.add_argument("--use-lab-stages", action="store_true",
                   help="run the case with the lab's stages and seating stress")
    p.add_argument("-o", "--output", help="folder (default results/<case>-calibrated-<lab>)")
    options.add_force(p)
    p.add_argument("--json", metavar="FILE", help="write {parameters, intervals, error_before, "
                   "error_after, noise_floor, runs, packings}")
    p.add_argument("--write-case", metavar="FILE", help="write the calibrated case file")
    _executor_options(p)
    add_lab_options(p)
    common(p)
    p.set_defaults(func=cmd_calibrate)


def _add_sweep(sub, common):
    p = sub.add_parser("sweep", help="run a grid of parameter values (error against a lab "
                       "curve with --lab)")
    p.add_argument("case", help="case file (or folder holding case.toml)")
    p.add_argument("--set", action="append", required=True, metavar="KEY=LO:HI:N",
                   help="grid (key=lo:hi:n[:log] or key=a,b,c) or fixed value (key=value)")
    p.add_argument("--lab", help="lab folder or CSV file: add each run's error against it")
    p.add_argument("-o", "--output", help="folder (default results/<case>-sweep-<keys>)")
    options.add_force(p)
    _executor_options(p)
    add_lab_options(p)
    common(p)
    p.set_defaults(func=cmd_sweep)


def _add_synth(sub, common):
    p = sub.add_parser("synth", help="make lab-format data from a truth case (with noise)")
    p.add_argument("case", help="the truth: case file (or folder holding case.toml)")
    p.add_argument("-o", "--output", required=True, help="lab folder to write")
    options.add_force(p)
    p.add_argument("--effect", help="effects to switch on, comma separated (their defaults; "
                   "set parameters with --set effects.<name>.<param>=...)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a case value")
    p.add_argument("--noise", type=options.noise, default="0.4%",
                   help="measurement noise, fraction of each channel's full scale (default 0.4%%)")
    p.add_argument("--seed", type=options.non_negative_int, default=1,
                   help="seed of the noise, >= 0 (default 1)")
    p.add_argument("--truth", metavar="FILE", help="write the truth (case, effects, noise) here")
    p.add_argument("--known", help="particle properties the lab states in meta.json: "
                   "poisson_ratio, friction (default none)")
    p.add_argument("--record-command", action="store_true",
                   help="write COMMAND.txt into the lab folder (it shows the truth)")
    p.add_argument("--lateral", action="store_true",
                   help="the lab measured the lateral stress too (a K0 cell): write "
                   "lateral_stress_MPa, with the same noise")
    common(p)
    p.set_defaults(func=cmd_synth)


def match_porosity(lab, asked: bool | None) -> bool:
    """``calibrate.matches_porosity``, said on stderr when it is the default that chose to."""
    match = matches_porosity(lab, asked)
    if match and asked is None:
        print(f"liggghts-oedo: matching the lab's stated initial porosity "
              f"{lab.initial_porosity:.4f} first with the packing friction "
              "(--no-packing-friction turns this off)", file=sys.stderr)
    return match
