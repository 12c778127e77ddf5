"""Diagnose the missing physics: which effect of the catalogue the model lacks.

The baseline (no effect) is calibrated to the lab, its noise floor measured (lab noise
and packing scatter, :mod:`.floor`), each effect of the catalogue fitted together with
the modulus (:mod:`.fit`), pairs tried where no single one is enough (:mod:`.pairs`),
and the candidates ranked and judged by one rule (:mod:`.verdict`); every error is a run's error at its best modulus at fixed fabric, in
two views of the curve (:mod:`.views`). :func:`diagnose` runs it all (:mod:`.run`).
"""
from liggghts_oedo.inference.calibrate.parameters import modulus_at_bound
from liggghts_oedo.inference.diagnose.candidate import (
    Candidate,
    Evidence,
    Fit,
    Judgement,
    ViewFit,
)
from liggghts_oedo.inference.diagnose.features import (
    failures_in_words,
    feature_chi2,
    feature_evidence,
    feature_misfit,
    feature_misses,
    feature_z,
    porosity_unmatched,
)
from liggghts_oedo.inference.diagnose.fit import (
    FIT_ROUNDS,
    FeatureTarget,
    Runner,
    fit_effect,
)
from liggghts_oedo.inference.diagnose.floor import (
    NoiseFloor,
    NullModel,
    misfit_dof,
    realisation_shapes,
)
from liggghts_oedo.inference.diagnose.report import (
    Diagnosis,
    add_effect_command,
    no_effect_lines,
    plot_diagnosis,
    rival_lines,
)
from liggghts_oedo.inference.diagnose.run import (
    BaselineRuns,
    DiagnosisError,
    diagnose,
    diagnose_with_runs,
    timed_log,
)
from liggghts_oedo.inference.diagnose.strength import (
    GRID,
    grid_values,
    merged,
    next_strength,
    strength_parameter,
    with_strain_limit,
)
from liggghts_oedo.inference.diagnose.verdict import (
    FEATURE_Z,
    LEVEL,
    NO_EFFECT,
    SIGNATURE_VETO,
    Rival,
    curve_null,
    false_positive_rate,
    fitted_parameters,
    judge,
    rivals,
    verdict_of,
)
from liggghts_oedo.inference.diagnose.views import (
    E_KEY,
    E_SPAN,
    PROFILE_LOCAL,
    VIEWS,
    Profiles,
    curve_as_lab,
    profile_run,
    scaled_comparison,
    view_error,
)
from liggghts_oedo.lab.noise import lab_as_model, lab_noise

__all__ = [
    "E_KEY",
    "E_SPAN",
    "FEATURE_Z",
    "FIT_ROUNDS",
    "GRID",
    "PROFILE_LOCAL",
    "SIGNATURE_VETO",
    "LEVEL",
    "NullModel",
    "VIEWS",
    "BaselineRuns",
    "Candidate",
    "Diagnosis",
    "DiagnosisError",
    "Evidence",
    "FeatureTarget",
    "Fit",
    "Judgement",
    "NoiseFloor",
    "Profiles",
    "Rival",
    "Runner",
    "ViewFit",
    "add_effect_command",
    "curve_as_lab",
    "diagnose",
    "diagnose_with_runs",
    "failures_in_words",
    "feature_chi2",
    "feature_evidence",
    "feature_misfit",
    "feature_misses",
    "false_positive_rate",
    "feature_z",
    "fit_effect",
    "grid_values",
    "judge",
    "rivals",
    "rival_lines",
    "curve_null",
    "fitted_parameters",
    "no_effect_lines",
    "verdict_of",
    "NO_EFFECT",
    "lab_as_model",
    "lab_noise",
    "merged",
    "misfit_dof",
    "realisation_shapes",
    "modulus_at_bound",
    "next_strength",
    "plot_diagnosis",
    "porosity_unmatched",
    "profile_run",
    "scaled_comparison",
    "strength_parameter",
    "timed_log",
    "view_error",
    "with_strain_limit",
]
