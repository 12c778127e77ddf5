"""The cell a case describes: ring radius, plate polygons, particle count per size class,
the insertion region. Pure arithmetic on the case; the decks and the case's own plate speed
read it."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PLATE_SEGMENTS = 96
POROSITY_GUESS = 0.40   # only to turn a fill height into a particle count


@dataclass(frozen=True)
class Geometry:
    radius: float            # inner radius of the ring (an analytic cylinder wall)
    vertex_radius: float     # radius of the plate polygons' vertices (they cover the ring)
    area: float              # cross-section area of the ring, pi R^2
    cell_height: float
    n_particles: int
    class_counts: tuple
    fill_height_estimate: float
    insertion_radius: float
    insertion_zlo: float
    insertion_zhi: float


def geometry(case) -> Geometry:
    """The cell of ``case`` (a :class:`~liggghts_oedo.case.schema.Case`)."""
    psd = case.psd
    R = case["specimen.cell_diameter"] / 2
    vertex_radius = R / math.cos(math.pi / PLATE_SEGMENTS)
    area = math.pi * R * R
    vp = psd.mean_particle_volume()
    if case["specimen.particle_count"] is not None:
        N = int(case["specimen.particle_count"])
        fill = N * vp / ((1 - POROSITY_GUESS) * area)
    else:
        fill = case["specimen.fill_height"]
        N = max(10, int(round(fill * area * (1 - POROSITY_GUESS) / vp)))
    frac = psd.number_fractions()
    counts = np.maximum(np.round(frac * N).astype(int), (psd.w > 0).astype(int))
    counts[np.argmax(counts)] += N - counts.sum()
    dmax = psd.d.max()
    r_ins = R - 0.6 * dmax
    zlo = 0.05 * dmax
    zhi = zlo + N * vp / (case["packing.insertion_volume_fraction"] * math.pi * r_ins ** 2)
    # the box must rise above the insertion cloud
    cell_h = case["specimen.cell_height"] or max(2.5 * fill, zhi + dmax)
    return Geometry(R, vertex_radius, area, cell_h, N, tuple(int(c) for c in counts), fill,
                    r_ins, zlo, zhi)
