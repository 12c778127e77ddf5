"""Commands that read what is already there: compression (a lab or result folder's
Cc, Cs, yield stresses, modulus and K0) and vtk (a run as a ParaView time series)."""
from __future__ import annotations

import argparse
from pathlib import Path

from liggghts_oedo.analysis.compression import with_void_ratio
from liggghts_oedo.api import compression
from liggghts_oedo.cli import options
from liggghts_oedo.cli.common import (
    add_accept_invalid,
    add_lab_options,
    lab_from,
    lab_options_given,
    print_lab_notes,
)
from liggghts_oedo.core.errors import UsageError
from liggghts_oedo.engine.results import (
    ResultFolder,
    compression_of,
    is_result_folder,
    output_file,
    read_result,
    write_json,
)
from liggghts_oedo.report.paraview import export_run
from liggghts_oedo.report.plots import e_log_stress


def mpa_range(text: str) -> tuple[float, float]:
    """'2:10' (MPa) -> (2e6, 1e7) Pa, for argparse."""
    try:
        lo, hi = (float(v) * 1e6 for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: write LO:HI in MPa, e.g. 2:10") from None
    if not 0 <= lo < hi:
        raise argparse.ArgumentTypeError(f"{text!r}: LO must be below HI")
    return lo, hi


def compression_of_path(path, args, modulus_range=None):
    """(label, curve to plot, CompressionCurve, the LabTest or None) of a result folder
    (curve.csv, over its case.toml's modulus range) or of a lab folder or CSV (read with
    the lab options of ``args``, which a result folder refuses: its units are the
    package's own)."""
    path = Path(path)
    if is_result_folder(path):
        given = lab_options_given(args)
        if given:
            raise UsageError(f"{path} is a result folder, written in the package's own units "
                             f"and stages: {', '.join(given)} applies to lab data only")
        res = read_result(path).require_valid()   # its Cc is no test's unless the run is
        return path.name, res.curve, compression_of(res, modulus_range), None
    lab = lab_from(args, path)
    n0 = lab.initial_porosity
    curve = with_void_ratio(lab.curve, None if n0 is None else n0 / (1 - n0))
    return lab.name, curve, compression(lab, modulus_range), lab


def cmd_compression(args):
    folder = ResultFolder(args.output, force=args.force) if args.output else None
    json_out = output_file(args.json, args.force, "--json")
    name, curve, comp, lab = compression_of_path(args.path, args, args.modulus_range)
    if lab is not None:
        print_lab_notes(lab)
    print(f"{name}:")
    print(comp.describe())
    if json_out:
        json_out.write_json(comp.to_json())
    if folder is not None:
        with folder as d:
            write_json(d / "compression.json", comp.to_json())
            e_log_stress({name: (curve, comp)}, d / "e_log_stress.png", title=name)
        print(f"compression in {args.output}/ (compression.json, e_log_stress.png)")


def cmd_vtk(args):
    with ResultFolder(args.output, force=args.force) as d:
        series = export_run(args.path, d)
    print(f"{series.snapshots} snapshots in {args.output}/: open {series.particles.name} and "
          f"{series.walls.name} in ParaView")


def add_commands(sub, common):
    p = sub.add_parser("compression", help="Cc, Cs, yield stresses, tangent modulus and K0 of "
                       "a lab curve or a result folder")
    p.add_argument("path", help="lab folder (curve.csv + meta.json) or CSV, or a result folder")
    p.add_argument("--modulus-range", metavar="LO:HI", type=mpa_range,
                   help="stress range of the modulus and K0 in MPa (default: the result's case, "
                   "else 2:10)")
    p.add_argument("--json", metavar="FILE", help="write the compression section as JSON")
    p.add_argument("-o", "--output", help="folder for compression.json and e_log_stress.png")
    options.add_force(p)
    add_accept_invalid(p)
    add_lab_options(p)
    p.set_defaults(func=cmd_compression)

    p = sub.add_parser("vtk", help="a stored run or a result folder's run as a ParaView time "
                       "series (.pvd + .vtu)")
    p.add_argument("path", help="run directory (runs/test-...) or result folder")
    p.add_argument("-o", "--output", required=True, help="folder to write")
    options.add_force(p)
    p.set_defaults(func=cmd_vtk)


def add_run_options(p: argparse.ArgumentParser):
    p.add_argument("--vtk", action="store_true",
                   help="also write the particles and walls as a ParaView time series into "
                   "<result folder>/vtk/")
