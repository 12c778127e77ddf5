"""A compression run as a VTK time series ParaView opens: particles and walls per snapshot.

``particles.pvd`` lists one ``particles_<step>.vtu`` per dump snapshot: a vertex per sphere
with its ``radius`` (m), ``size_class`` (the atom type: one per PSD size class), ``id``, and
every other per-particle column the dump holds; columns named ``<p>x <p>y <p>z`` become one
vector (``vx vy vz`` -> ``velocity`` m/s, ``fx fy fz`` -> ``force`` N, ``omegax...`` ->
``angular_velocity`` rad/s). ``walls.pvd`` lists ``walls_<step>.vtu``: the bottom plate and
the top plate (the run's STL meshes, the top at its height at that step) and the ring (the
deck's analytic cylinder, drawn from the bottom plate to the top plate's highest position),
a ``wall`` cell value telling them apart (0 bottom, 1 top, 2 ring).
Times in the .pvd files are simulation seconds. In ParaView, show the particles with the
Point Gaussian representation scaled by ``radius`` (or a Glyph filter, sphere, scale by
radius, factor 2).
"""
from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import meshio
import numpy as np

from liggghts_oedo.analysis.parse import TEST_COLUMNS, Snapshot, iter_dump, parse_table
from liggghts_oedo.core.errors import OedoError

WALLS = ("bottom", "top", "ring")
RING_SEGMENTS = 96          # facets of the drawn analytic ring (drawing only)
VECTOR_NAMES = {"v": "velocity", "f": "force", "omega": "angular_velocity", "tq": "torque"}


class ExportError(OedoError, ValueError):
    """No run to export (a result folder whose run is gone, a run without snapshots)."""


@dataclass(frozen=True)
class Wall:
    name: str
    points: np.ndarray      # (n, 3), m
    triangles: np.ndarray   # (m, 3) point indices


@dataclass(frozen=True)
class VtkSeries:
    """What was written: the two collections and the number of snapshots."""
    particles: Path
    walls: Path
    snapshots: int


def read_walls(run_dir, ring_height: float) -> list[Wall]:
    """The bottom plate, top plate (at z = 0, as the deck places it before moving it) and
    ring of a run: the plates from its STL files, the ring from its deck's analytic
    ``zcylinder`` as a surface from z = 0 to ``ring_height`` (a run directory holding a
    ring.stl, a mesh ring, gives that mesh instead)."""
    run_dir = Path(run_dir)
    walls = []
    for name in WALLS:
        path = run_dir / f"{name}.stl"
        if name == "ring" and not path.exists():
            walls.append(cylinder("ring", deck_ring_radius(run_dir), ring_height))
            continue
        if not path.exists():
            raise ExportError(f"{path}: no such wall mesh (is {run_dir} a compression run?)")
        with np.errstate(over="ignore"):   # meshio's binary-size probe of an ASCII STL
            mesh = meshio.read(path)
        walls.append(Wall(name, np.asarray(mesh.points, float), mesh.get_cells_type("triangle")))
    return walls


def deck_ring_radius(run_dir) -> float:
    """The radius (m) of the deck's ``zcylinder`` ring wall."""
    deck = Path(run_dir) / "oedometer.in"
    m = re.search(r"zcylinder\s+(\S+)", deck.read_text()) if deck.exists() else None
    if m is None:
        raise ExportError(f"{deck}: no ring (neither ring.stl nor a zcylinder wall in the deck)")
    return float(m.group(1))


def cylinder(name: str, radius: float, height: float, segments: int = RING_SEGMENTS) -> Wall:
    """The side of a cylinder about the z axis, z from 0 to ``height``, in triangles."""
    ang = 2 * np.pi * np.arange(segments) / segments
    ring = np.c_[radius * np.cos(ang), radius * np.sin(ang)]
    pts = np.vstack([np.c_[ring, np.zeros(segments)], np.c_[ring, np.full(segments, height)]])
    i = np.arange(segments)
    j = (i + 1) % segments
    tris = np.vstack([np.c_[i, j, segments + j], np.c_[i, segments + j, segments + i]])
    return Wall(name, pts, tris)


def particle_point_data(snap: Snapshot) -> dict:
    """radius, size_class, id, and the dump's other columns (xyz triples as vectors)."""
    data = {"radius": snap.radius, "size_class": snap.type.astype(np.int32),
            "id": snap.id.astype(np.int64)}
    extra = dict(snap.extra)
    for name in sorted(extra):
        if name.endswith("x") and name in extra:
            p = name[:-1]
            trio = [p + "x", p + "y", p + "z"]
            if p and all(k in extra for k in trio):
                data[VECTOR_NAMES.get(p, p)] = np.c_[tuple(extra.pop(k) for k in trio)]
    data.update(extra)
    return data


def walls_mesh(walls: list[Wall], top_z: float) -> meshio.Mesh:
    """All walls in one mesh, the top plate lifted to ``top_z``."""
    pts, tris, ids, n = [], [], [], 0
    for k, w in enumerate(walls):
        p = w.points.copy()
        if w.name == "top":
            p[:, 2] = top_z
        pts.append(p)
        tris.append(w.triangles + n)
        ids.append(np.full(len(w.triangles), WALLS.index(w.name), np.int32))
        n += len(p)
    return meshio.Mesh(np.vstack(pts), [("triangle", np.vstack(tris))],
                       cell_data={"wall": [np.concatenate(ids)]})


def write_pvd(path, entries: list[tuple[float, str]]) -> Path:
    """A ParaView collection: one dataset per (time, file name relative to the .pvd)."""
    root = ET.Element("VTKFile", type="Collection", version="0.1")
    coll = ET.SubElement(root, "Collection")
    for t, name in entries:
        ET.SubElement(coll, "DataSet", timestep=f"{t:.9g}", group="", part="0", file=name)
    ET.indent(root)
    ET.ElementTree(root).write(path, xml_declaration=True, encoding="utf-8")
    return Path(path)


def write_series(snapshots: Iterable[Snapshot], walls: list[Wall], out_dir,
                 plate_z: Callable[[int], float], time: Callable[[int], float]) -> VtkSeries:
    """Write every snapshot's particles and walls; plate_z and time map a step to the top
    plate height (m) and the simulation time (s)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts, wall_files = [], []
    for snap in snapshots:
        t = float(time(snap.step))
        name = f"particles_{snap.step:09d}.vtu"
        n = len(snap.radius)
        meshio.Mesh(snap.xyz, [("vertex", np.arange(n).reshape(-1, 1))],
                    point_data=particle_point_data(snap)).write(out / name)
        parts.append((t, name))
        wname = f"walls_{snap.step:09d}.vtu"
        walls_mesh(walls, float(plate_z(snap.step))).write(out / wname)
        wall_files.append((t, wname))
    if not parts:
        raise ExportError(f"no snapshots to export into {out}")
    return VtkSeries(write_pvd(out / "particles.pvd", parts), write_pvd(out / "walls.pvd", wall_files),
                     len(parts))


def run_dir_of(path) -> Path:
    """The run directory of a stored run, or of a result folder (its summary's run_dir)."""
    path = Path(path)
    if (path / "snapshots.dump").exists():
        return path
    summary = path / "summary.json"
    if summary.exists():
        run = json.loads(summary.read_text()).get("run_dir")
        if run and (Path(run) / "snapshots.dump").exists():
            return Path(run)
        raise ExportError(f"{path}: its run ({run or 'not recorded'}) is not in the run store "
                          "any more; rerun the case (liggghts-oedo run CASE --vtk) to make it again")
    raise ExportError(f"{path}: neither a compression run (snapshots.dump) nor a result folder "
                      "(summary.json)")


def export_run(path, out_dir) -> VtkSeries:
    """A stored compression run (or a result folder's run) as a VTK time series."""
    run = run_dir_of(path)
    table = parse_table(run / "test_table.txt", TEST_COLUMNS)
    steps = table["step"].to_numpy(float)
    z = table["plate_z_m"].to_numpy()
    walls = read_walls(run, float(z.max()))
    return write_series(iter_dump(run / "snapshots.dump"), walls, out_dir,
                        plate_z=lambda s: np.interp(s, steps, z),
                        time=lambda s: np.interp(s, steps, table["time"].to_numpy()))
