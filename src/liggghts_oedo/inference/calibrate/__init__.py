"""Calibration against a lab curve: searches apart from the solver call.

- :mod:`.objective`: :class:`LabObjective`, the only part that runs LIGGGHTS, gives an
  :class:`Evaluation` (the error, the comparison, the run) for parameter values;
- :mod:`.modulus`: :func:`search_modulus`, the particle Young's modulus (or the linear
  model's E*) by the fixed-fabric physics of the contact model;
- :mod:`.packing`: :func:`search_packing_friction`, the packing friction to the lab's
  initial porosity;
- :mod:`.general`: :func:`nelder_mead`, any numeric case keys and effect parameters;
- :mod:`.calibration`: :func:`calibrate` combines them and returns a
  :class:`Calibration` (:mod:`.report`): errors before and after, the values, their
  sensitivity, the numbers of compressions and packings;
- :mod:`.sweeps`: :func:`sweep` runs explicit grids.

On a small specimen the curve is chaotic in the modulus on one packing (different
rearrangement events), so the per-run estimates scatter; the report states that scatter.
"""
from liggghts_oedo.inference.calibrate.calibration import (
    calibrate,
    matches_porosity,
    rise_note,
)
from liggghts_oedo.inference.calibrate.general import NMResult, nelder_mead
from liggghts_oedo.inference.calibrate.modulus import (
    Prediction,
    SearchResult,
    Step,
    Surrogate,
    realisations,
    scaled_curve,
    search_modulus,
)
from liggghts_oedo.inference.calibrate.objective import (
    PACK_AHEAD_PRIORITY,
    Evaluation,
    LabObjective,
    probe_case,
)
from liggghts_oedo.inference.calibrate.packing import (
    PackingSearch,
    PackingTrial,
    search_packing_friction,
)
from liggghts_oedo.inference.calibrate.parameters import (
    CalibrationError,
    Parameter,
    is_packing_key,
    make_parameter,
    modulus_exponent,
    tidy,
)
from liggghts_oedo.inference.calibrate.report import Calibration, Sensitivity
from liggghts_oedo.inference.calibrate.sweeps import parse_grid, plot_sweep, sweep

__all__ = [
    "PACK_AHEAD_PRIORITY", "Calibration", "CalibrationError", "Evaluation", "LabObjective",
    "NMResult", "PackingSearch", "PackingTrial", "Parameter", "Prediction", "SearchResult",
    "Sensitivity", "Step", "Surrogate", "calibrate", "is_packing_key", "make_parameter",
    "modulus_exponent", "nelder_mead", "parse_grid", "plot_sweep", "probe_case", "rise_note", "matches_porosity",
    "realisations", "scaled_curve", "search_modulus", "search_packing_friction", "sweep", "tidy",
]
