"""examples/walkthrough.py, run on the small case (its run is the session's, reused)."""
from __future__ import annotations

import importlib.util

import meshio
import pytest

from liggghts_oedo import compare_with_lab

from conftest import ROOT, SMALL_CASE


@pytest.mark.liggghts
def test_walkthrough_runs_on_the_small_case(engine_run, tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("walkthrough", ROOT / "examples" / "walkthrough.py")
    walkthrough = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(walkthrough)
    done = walkthrough.main([str(SMALL_CASE), "--runs", str(engine_run.store.root),
                             "-o", str(tmp_path / "w")])
    # the small case already runs on the lab's stages: the session's run is the one used
    assert done["result"].run_dir == engine_run.test_dir
    assert done["comparison"].error == pytest.approx(
        compare_with_lab(engine_run.result, done["comparison"].lab).error)
    text = capsys.readouterr().out
    assert text.count("Cc ") >= 2 and "Pacheco Silva" in text and "error" in text
    for f in ("summary.json", "e_log_stress.png", "vtk/particles.pvd", "vtk/walls.pvd"):
        assert (tmp_path / "w" / "result" / f).exists(), f
    first = sorted((tmp_path / "w" / "vtk").glob("particles_*.vtu"))[0]
    assert len(meshio.read(first).points) == 500


def test_the_api_is_importable_from_the_top_level_and_documented():
    import liggghts_oedo as lo
    from liggghts_oedo.lab import compare
    from liggghts_oedo.inference import diagnose
    for name in lo.API:
        f = getattr(lo, name)
        assert callable(f) and f.__doc__ and len(f.__doc__) > 40, name
    assert hasattr(compare, "Comparison") and hasattr(diagnose, "Diagnosis")
    with pytest.raises(AttributeError):
        lo.no_such_call
