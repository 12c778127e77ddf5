"""Contact overlaps of a snapshot, relative to the smaller radius of each contact.

Hertz and linear contacts are small-overlap laws: the overlap is a stand-in for the
local deformation of two spheres that stay spheres. Where it grows to a sizeable
fraction of a radius the contact model no longer represents the grains (they would
flatten, yield or crush), so a run reports its overlaps and warns when one contact in
a hundred is past ``OVERLAP_LIMIT`` (the 99th percentile: the largest single overlap
is one contact's accident). Particle-particle pairs and contacts with the ring (radius R,
axis z) and the two plates (z = 0 and z = top) are counted.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

OVERLAP_LIMIT = 0.10   # overlap / radius a small-overlap contact law is trusted to


def relative_overlaps(xyz, radius, ring_radius: float | None = None,
                      top: float | None = None) -> np.ndarray:
    """Overlap / smaller radius of every touching pair and wall contact (positive only)."""
    xyz = np.asarray(xyz, float)
    r = np.asarray(radius, float)
    out = []
    if len(r) > 1:
        pairs = cKDTree(xyz).query_pairs(2 * r.max(), output_type="ndarray")
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            gap = np.linalg.norm(xyz[i] - xyz[j], axis=1)
            delta = r[i] + r[j] - gap
            out.append(delta / np.minimum(r[i], r[j]))
    if ring_radius is not None:
        out.append((np.hypot(xyz[:, 0], xyz[:, 1]) + r - ring_radius) / r)
    out.append((r - xyz[:, 2]) / r)
    if top is not None:
        out.append((xyz[:, 2] + r - top) / r)
    rel = np.concatenate(out) if out else np.zeros(0)
    return rel[rel > 0]


def overlap_summary(rel: np.ndarray) -> dict:
    """Largest, 99th-percentile and mean relative overlap of the contacts."""
    if rel.size == 0:
        return {"max": 0.0, "p99": 0.0, "mean": 0.0, "contacts": 0}
    return {"max": float(rel.max()), "p99": float(np.percentile(rel, 99)),
            "mean": float(rel.mean()), "contacts": int(rel.size)}
