"""Pytest support: check a model result against a lab curve.

Loaded by pytest through the ``pytest11`` entry point, so this module imports
nothing heavy at import time (numpy, pandas and the comparison load on first
use). In a test::

    from liggghts_oedo.testing import assert_matches_lab

    def test_reference_case(oedo_lab, oedo_run_store):
        lab = oedo_lab("small_e32_noise0p4")      # a shipped lab set, or a path
        result = run_case(case, oedo_run_store)
        assert_matches_lab(result, lab, rtol=0.02)

``rtol`` bounds the headline error of :func:`liggghts_oedo.compare.compare`
(RMS stress misfit at matched strain over the lab stress range); ``region_rtol``
optionally bounds the error of each region too. The failure message says
where the model misses and by how much.
"""
from __future__ import annotations

from pathlib import Path

import pytest


def shipped_lab_dir() -> Path:
    """The lab/ folder of the repository (lab data sets made by ``liggghts-oedo synth``)."""
    here = Path(__file__).resolve()
    for cand in (here.parents[2] / "lab", here.parent / "_lab"):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("no lab/ folder found beside the package")


def _load_lab(lab):
    from liggghts_oedo.lab.format import (  # lazy: pytest loads this plugin in every session
        LabTest,
        read_lab,
    )
    if isinstance(lab, LabTest):
        return lab
    path = Path(lab)
    if not path.exists():
        try:
            shipped = shipped_lab_dir() / str(lab)
        except FileNotFoundError:
            shipped = None
        if shipped is not None and shipped.exists():
            path = shipped
    return read_lab(path)


def assert_matches_lab(result, lab, rtol: float = 0.02, region_rtol: float | None = None,
                       porosity_atol: float | None = None):
    """Fail unless the model ``result`` matches the ``lab`` curve.

    result: a simulation Result (or a Comparison already made); lab: a LabTest,
    a lab folder, or the name of a shipped set. rtol: largest accepted headline
    error (fraction of the lab stress range); region_rtol: largest accepted
    error of any region; porosity_atol: largest accepted difference of the
    initial porosity. Returns the Comparison when it passes.
    """
    from liggghts_oedo.lab.compare import Comparison, compare  # lazy (see above)
    __tracebackhide__ = True
    cmp = result if isinstance(result, Comparison) else compare(result, _load_lab(lab))
    problems = []
    if not cmp.error <= rtol:
        problems.append(f"headline error {cmp.error:.2%} exceeds rtol {rtol:.2%}")
    if region_rtol is not None:
        for name, err in cmp.regions.items():
            if err is not None and not err <= region_rtol:
                problems.append(f"region {name!r}: error {err:.2%} exceeds {region_rtol:.2%}")
    if porosity_atol is not None:
        dn = cmp.initial_porosity["model"] - cmp.initial_porosity["lab"]
        if not abs(dn) <= porosity_atol:
            problems.append(f"initial porosity: model {cmp.initial_porosity['model']:.4f}, "
                            f"lab {cmp.initial_porosity['lab']:.4f} (off by {dn:+.4f}, "
                            f"allowed {porosity_atol:g})")
    if problems:
        raise AssertionError("model does not match the lab curve: " + "; ".join(problems) +
                             "\n" + cmp.describe())
    return cmp


@pytest.fixture
def oedo_lab():
    """A loader: ``oedo_lab(name_or_path)`` -> LabTest (shipped sets by name)."""
    return _load_lab


@pytest.fixture(scope="session")
def oedo_run_store(tmp_path_factory):
    """A RunStore in a session temporary directory, shared by the tests of one session."""
    from liggghts_oedo.engine.runner import RunStore  # lazy (see above)
    return RunStore(tmp_path_factory.mktemp("oedo_runs"))
