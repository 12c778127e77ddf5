"""ParaView export: what is written reads back as the dump's particles and the run's walls. (real LIGGGHTS)"""


from __future__ import annotations

import meshio
import numpy as np
import pytest
from helpers.paraview import pvd_entries  # noqa: F401

from liggghts_oedo.analysis.parse import iter_dump

liggghts = pytest.mark.liggghts


@liggghts
def test_a_real_run_reads_back_with_its_particles_and_walls(engine_run, tmp_path):
    """The small case's run exported by `liggghts-oedo vtk` from its result folder: each
    snapshot has the 500 spheres with the dump's radii and size classes, the top plate at
    the run's plate height, and the ring around them."""
    from liggghts_oedo.cli.main import main
    from liggghts_oedo.engine.results import write_result
    res = engine_run.result
    folder = write_result(res, tmp_path / "result")
    main(["vtk", str(folder), "-o", str(tmp_path / "vtk")])
    entries = pvd_entries(tmp_path / "vtk" / "particles.pvd")
    dumped = list(iter_dump(engine_run.test_dir / "snapshots.dump"))
    assert len(entries) == len(dumped) >= 2
    for (_, f), snap in zip(entries, dumped):
        m = meshio.read(f)
        assert len(m.points) == 500
        assert m.point_data["radius"] == pytest.approx(snap.radius)
        assert m.point_data["radius"] == pytest.approx(0.35e-3)
        assert list(m.point_data["size_class"]) == list(snap.type)
    walls = pvd_entries(tmp_path / "vtk" / "walls.pvd")
    m = meshio.read(walls[-1][1])
    wall, tris = m.cell_data["wall"][0], m.get_cells_type("triangle")
    z_top = m.points[np.unique(tris[wall == 1]), 2]
    last = meshio.read(entries[-1][1])
    assert np.ptp(z_top) == 0 and z_top[0] >= last.points[:, 2].max()
    ring = m.points[np.unique(tris[wall == 2])]
    assert np.hypot(ring[:, 0], ring[:, 1]).min() >= np.hypot(last.points[:, 0],
                                                              last.points[:, 1]).max()


@liggghts
def test_run_with_vtk_writes_the_series_into_the_result_folder(engine_run, tmp_path, capsys):
    from conftest import SMALL_CASE

    from liggghts_oedo.cli.main import main
    out = tmp_path / "small"
    main(["run", str(SMALL_CASE), "--runs", str(engine_run.store.root), "-o", str(out),
          "--vtk", "--no-progress"])
    text = capsys.readouterr().out
    assert "Cc " in text and "Pacheco Silva" in text and "ParaView:" in text
    entries = pvd_entries(out / "vtk" / "particles.pvd")
    assert len(entries) == len(list(iter_dump(engine_run.test_dir / "snapshots.dump")))
    assert (out / "vtk" / "walls.pvd").exists() and (out / "e_log_stress.png").exists()
