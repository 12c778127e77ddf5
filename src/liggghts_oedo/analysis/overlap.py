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


K0_TYPICAL = 0.45          # lateral stress ratio of a dense frictional pack (Jaky, phi ~ 33 deg)
COORDINATION_SOLIDS = 3.6  # Z phi: 6 contacts a sphere at a solid fraction of 0.6


def predicted_overlaps(stress: float, diameter: float, effective_modulus: float,
                       hertz: bool = True) -> tuple[float, float]:
    """(mean, 99th percentile) relative overlap of equal spheres in a dense pack under an
    axial stress (Pa), before a run. The mean stress p = sigma (1 + 2 K0)/3 carries a mean
    contact force <f> = pi d^2 p / (Z phi) (Rothenburg and Bathurst's stress-force
    relation); Hertz f = 4/3 E* sqrt(r/2) delta^1.5 or linear f = pi r E*/2 delta
    (this package's k_n) turns it into an overlap. Contact forces have an exponential
    tail, so the 99th-percentile force is ln(100) x the mean."""
    r = diameter / 2
    p = stress * (1 + 2 * K0_TYPICAL) / 3
    f = np.pi * diameter ** 2 * p / COORDINATION_SOLIDS
    tail = np.log(100.0)
    if hertz:
        delta = (3 * f / (4 * effective_modulus * np.sqrt(r / 2))) ** (2 / 3)
        return float(delta / r), float(delta / r * tail ** (2 / 3))
    delta = f / (np.pi * r * effective_modulus / 2)
    return float(delta / r), float(delta / r * tail)
