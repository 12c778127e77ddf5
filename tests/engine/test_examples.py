"""examples/walkthrough.py, run on the small case (its run is the session's, reused). (real LIGGGHTS)"""


from __future__ import annotations

import importlib.util

import meshio
import pytest
from helpers import ROOT, SMALL_CASE

from liggghts_oedo import compare_with_lab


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
