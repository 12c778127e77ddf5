"""The calls behind the commands, for a script or a notebook.

    import liggghts_oedo as lo
    case = lo.load_case("decks/uniform_0p7mm_hertz/case.toml", youngs_modulus="30 GPa")
    result = lo.run(case, output="results/mine")    # result.curve, result.summary
    lab = lo.read_lab("lab/small_e32_noise0p4")
    cmp = lo.compare_with_lab(result, lab)           # cmp.error, cmp.describe(), cmp.to_json()
    print(lo.compression(lab).describe())           # Cc, Cs, yield stresses, M, K0

Every run is kept in the run store (``runs=``, default ./runs or $LIGGGHTS_OEDO_RUNS) and
found again by its hash, so calling these twice does not run LIGGGHTS twice. The names
(compare_with_lab, calibrate_to_lab, diagnose_lab) are not those of the modules whose
functions they call (lab.compare, inference.calibrate, inference.diagnose), so a script can
import both.
"""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from liggghts_oedo.analysis.compression import CompressionCurve, analyse_compression
from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.results import compression_of, write_result
from liggghts_oedo.engine.runner import Profile, RunStore
from liggghts_oedo.engine.simulation import Result, run_case
from liggghts_oedo.inference import calibrate as _calibrate
from liggghts_oedo.inference import diagnose as _diagnose
from liggghts_oedo.lab import compare as _compare
from liggghts_oedo.lab.format import LabTest
from liggghts_oedo.lab.format import read_lab as _read_lab
from liggghts_oedo.report.paraview import VtkSeries, export_run


def _store(runs) -> RunStore:
    return runs if isinstance(runs, RunStore) else RunStore(runs)


def _profile(np: int | None, liggghts: str | None) -> Profile:
    p = Profile()
    if np:
        p.np = np
    if liggghts:
        p.binary = liggghts
    return p


def load_case(path, **changes) -> Case:
    """A case file, with values changed by key or alias (``youngs_modulus="30 GPa"``,
    ``**{"test.plate_speed": "100 mm/s"}``); quantities with units, as in the file."""
    case = Case.load(path)
    return case.with_values(changes) if changes else case


def run(case, *, runs=None, np: int | None = None, liggghts: str | None = None,
        progress: bool = False, output=None, vtk: bool = False) -> Result:
    """Pack (or reuse the packing), compress and analyse ``case`` (a Case or a case file).

    output: also write the result folder there (curve.csv, summary.json, plots), and with
    vtk=True the ParaView series into its vtk/ folder. np: MPI ranks per LIGGGHTS run.
    """
    case = case if isinstance(case, Case) else Case.load(case)
    res = run_case(case, _store(runs), _profile(np, liggghts), progress=progress)
    if output is not None:
        write_result(res, output, vtk=vtk)
    return res


def read_lab(path, **options) -> LabTest:
    """A lab folder (curve.csv + meta.json) or a plain CSV, validated; options as the
    command line's: strain_column, stress_column, strain_unit, stress_unit, stages,
    seating_stress_kPa (README, Lab data)."""
    return _read_lab(path, **options)


def compare_with_lab(model, lab: LabTest, *, runs=None, np: int | None = None,
                     liggghts: str | None = None) -> _compare.Comparison:
    """Model against lab, branch by branch: a Result, a curve DataFrame, or a Case (run
    first). The Comparison has the headline ``error``, the errors by region, the
    compression quantities side by side (``compression()``) and ``describe()``."""
    if isinstance(model, (str, Path)):
        model = Case.load(model)
    if isinstance(model, Case):
        model = run(model, runs=runs, np=np, liggghts=liggghts)
    return _compare.compare(model, lab)


def calibrate_to_lab(case, lab: LabTest, params=("youngs_modulus",), *, runs=None,
                     np: int | None = None, liggghts: str | None = None,
                     packing_friction: bool | None = None, log=print,
                     **options) -> _calibrate.Calibration:
    """Fit ``params`` of ``case`` to ``lab`` (the modulus by its physics search, others by
    Nelder-Mead); ``.case`` is the calibrated case, ``.describe()`` the report. The lab's
    stated initial porosity is matched first by the packing friction unless
    ``packing_friction=False``. Other options as calibrate.calibrate (max_runs, bounds,
    porosity_tol, executor...)."""
    case = case if isinstance(case, Case) else Case.load(case)
    return _calibrate.calibrate(case, lab, list(params), store=_store(runs),
                                profile=_profile(np, liggghts),
                                packing_friction=_calibrate.matches_porosity(lab, packing_friction),
                                log=log, **options)


def diagnose_lab(lab: LabTest, case=None, effects=None, *, runs=None, np: int | None = None,
                 liggghts: str | None = None, log=print, **options) -> _diagnose.Diagnosis:
    """Which effect of the catalogue explains what the calibrated baseline misses in
    ``lab`` (or "none"); ``case`` defaults to case-from-lab. ``.verdict``, ``.describe()``.
    Other options as diagnose.diagnose (seeds, packing_friction, executor...)."""
    if case is not None and not isinstance(case, Case):
        case = Case.load(case)
    return _diagnose.diagnose(lab, case, effects, store=_store(runs),
                              profile=_profile(np, liggghts), log=log, **options)


def compression(source, modulus_range=None) -> CompressionCurve:
    """Cc, Cs, yield stresses, tangent modulus and K0 of a Result, a LabTest or a curve
    DataFrame; modulus_range (Pa) defaults to the result's case's, else 2-10 MPa."""
    if isinstance(source, Result):
        return compression_of(source, modulus_range)
    if isinstance(source, LabTest):
        n0 = source.initial_porosity
        return analyse_compression(source.curve, modulus_range=modulus_range or (2e6, 10e6),
                                   initial_void_ratio=None if n0 is None else n0 / (1 - n0))
    if isinstance(source, pd.DataFrame):
        return analyse_compression(source, modulus_range=modulus_range or (2e6, 10e6))
    raise TypeError(f"compression() takes a Result, a LabTest or a DataFrame, not "
                    f"{type(source).__name__}")


def export_vtk(source, out_dir) -> VtkSeries:
    """A Result's run, a run directory or a result folder as a ParaView time series."""
    return export_run(source.run_dir if isinstance(source, Result) else source, out_dir)


__all__ = ["load_case", "run", "read_lab", "compare_with_lab", "calibrate_to_lab", "diagnose_lab",
           "compression", "export_vtk"]
