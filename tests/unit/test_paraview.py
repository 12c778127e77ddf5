"""ParaView export: what is written reads back as the dump's particles and the run's walls."""


from __future__ import annotations

import json

import meshio
import numpy as np
import pytest
from helpers.paraview import pvd_entries  # noqa: F401

from liggghts_oedo.analysis.parse import Snapshot
from liggghts_oedo.report.paraview import (
    ExportError,
    Wall,
    export_run,
    particle_point_data,
    write_series,
)


def square(z=0.0):
    return np.array([[0, 0, z], [1, 0, z], [1, 1, z], [0, 1, z]], float), np.array([[0, 1, 2], [0, 2, 3]])


def test_every_dump_column_is_exported_and_xyz_triples_become_vectors(tmp_path):
    rng = np.random.default_rng(3)
    snaps = []
    for step in (100, 200):
        n = 7
        extra = {"vx": rng.normal(size=n), "vy": rng.normal(size=n), "vz": rng.normal(size=n),
                 "fx": rng.normal(size=n), "fy": rng.normal(size=n), "fz": rng.normal(size=n),
                 "c_stress": rng.normal(size=n)}
        snaps.append(Snapshot(step, np.arange(1, n + 1), np.array([1, 2, 1, 2, 1, 1, 2]),
                              rng.uniform(1e-4, 2e-4, n), rng.uniform(0, 1e-2, (n, 3)), extra))
    walls = [Wall("bottom", *square()), Wall("top", *square()), Wall("ring", *square(0.5))]
    series = write_series(iter(snaps), walls, tmp_path, plate_z=lambda s: s * 1e-5,
                          time=lambda s: s * 1e-7)
    assert series.snapshots == 2
    entries = pvd_entries(series.particles)
    assert [t for t, _ in entries] == pytest.approx([1e-5, 2e-5])
    for (_, f), snap in zip(entries, snaps):
        m = meshio.read(f)
        assert len(m.points) == 7
        assert m.points == pytest.approx(snap.xyz)
        assert m.point_data["radius"] == pytest.approx(snap.radius)
        assert list(m.point_data["size_class"]) == list(snap.type)
        v = np.c_[snap.extra["vx"], snap.extra["vy"], snap.extra["vz"]]
        assert m.point_data["velocity"] == pytest.approx(v)
        assert m.point_data["force"].shape == (7, 3)
        assert m.point_data["c_stress"] == pytest.approx(snap.extra["c_stress"])
        assert not {"vx", "fx"} & set(m.point_data)
    (_, w0), (_, w1) = pvd_entries(series.walls)
    m = meshio.read(w1)
    wall = m.cell_data["wall"][0]
    tris = m.get_cells_type("triangle")
    top = np.unique(tris[wall == 1])
    assert m.points[top, 2] == pytest.approx(200 * 1e-5)     # the top plate at its height
    assert m.points[np.unique(tris[wall == 0]), 2] == pytest.approx(0.0)
    assert set(wall) == {0, 1, 2}


def test_a_dump_without_velocities_exports_what_it_has():
    snap = Snapshot(1, np.arange(3), np.ones(3, int), np.full(3, 1e-4), np.zeros((3, 3)), {})
    assert set(particle_point_data(snap)) == {"radius", "size_class", "id"}


def test_a_result_folder_whose_run_is_gone_says_so(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"run_dir": str(tmp_path / "gone")}))
    with pytest.raises(ExportError, match="not in the run store any more"):
        export_run(tmp_path, tmp_path / "vtk")
    with pytest.raises(ExportError, match="neither a compression run"):
        export_run(tmp_path / "gone", tmp_path / "vtk")
