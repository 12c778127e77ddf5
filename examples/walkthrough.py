"""A run, its compression quantities, a lab comparison and the ParaView files, by the API.

    .venv/bin/python examples/walkthrough.py [CASE] [--lab LAB] [--runs DIR] [-o DIR]
                                             [--calibrate]

Defaults: the default case against the shipped lab set (its stages differ, so the case is
run on the lab's); the test suite runs it on tests/data/small_case.toml. --calibrate also
fits the particle modulus to the lab (a few more compressions).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import liggghts_oedo as lo

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?", default=str(ROOT / "decks/uniform_0p7mm_hertz/case.toml"))
    ap.add_argument("--lab", default=str(ROOT / "lab/small_e32_noise0p4"))
    ap.add_argument("--runs", default=None, help="run store (default ./runs)")
    ap.add_argument("-o", "--output", default="results/walkthrough")
    ap.add_argument("--calibrate", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.output)

    lab = lo.read_lab(args.lab)
    # the case on the lab's stress path (compare refuses two different paths)
    case = lo.load_case(args.case, **{"test.stages": lab.stage_labels()})
    result = lo.run(case, runs=args.runs, output=out / "result", vtk=True)
    print(f"{case.name}: initial porosity {result.summary['initial_porosity']:.4f}")
    print(lo.compression(result).describe())
    print(f"lab {lab.name}:")
    print(lo.compression(lab).describe())

    cmp = lo.compare_with_lab(result, lab)
    print(cmp.describe())
    series = lo.export_vtk(result, out / "vtk")
    print(f"ParaView: {series.particles} and {series.walls} ({series.snapshots} snapshots)")
    done = {"result": result, "comparison": cmp, "vtk": series}
    if args.calibrate:
        cal = lo.calibrate_to_lab(case, lab, ["youngs_modulus"], runs=args.runs)
        print(cal.describe())
        done["calibration"] = cal
    return done


if __name__ == "__main__":
    main()
