"""Particle size distributions: discrete size classes with mass fractions.

Each size class becomes its own LIGGGHTS atom type (1..n), so per-class
properties (size-dependent stiffness, strength) are possible.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PSD:
    diameters_m: tuple[float, ...]       # one per size class, ascending
    mass_fractions: tuple[float, ...]    # sum to 1

    def __post_init__(self):
        d = np.asarray(self.diameters_m, float)
        w = np.asarray(self.mass_fractions, float)
        if d.ndim != 1 or d.size == 0 or d.size != w.size:
            raise ValueError("sizes and mass fractions must be equal-length, non-empty lists")
        if np.any(~np.isfinite(d)) or np.any(d <= 0):
            raise ValueError(f"sizes must be positive, got {list(d)}")
        if np.any(~np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"mass fractions must be >= 0, got {list(w)}")
        if abs(w.sum() - 1.0) > 1e-6:
            raise ValueError(f"mass fractions must sum to 1, they sum to {w.sum():.6g}")
        if np.any(np.diff(d) <= 0):
            raise ValueError("sizes must be distinct and in ascending order")

    @property
    def n_classes(self) -> int:
        return len(self.diameters_m)

    @property
    def d(self) -> np.ndarray:
        return np.asarray(self.diameters_m, float)

    @property
    def w(self) -> np.ndarray:
        return np.asarray(self.mass_fractions, float)

    def number_fractions(self) -> np.ndarray:
        """Number fraction of each class (equal density: n_i ~ w_i / d_i^3)."""
        n = self.w / self.d ** 3
        return n / n.sum()

    def specific_surface(self) -> float:
        """Volumetric specific surface S0 of the solids (m^-1): sum w_i * 6/d_i.

        Surface per unit solid volume; with one density, mass and volume
        fractions are equal.
        """
        return float(np.sum(self.w * 6.0 / self.d))

    def mean_particle_volume(self) -> float:
        """Solid volume per particle, averaged over the number distribution (m^3)."""
        return float(np.sum(self.number_fractions() * np.pi / 6 * self.d ** 3))

    def percentile_diameter(self, p: float) -> float:
        """d_p: the size that p % of the mass is finer than (m).

        The cumulative mass curve of a discrete PSD is a staircase; like a
        sieve analysis we interpolate linearly in log(d) between class sizes,
        with each class's mass placed at its size (uniform packs give d).
        """
        if not 0 < p < 100:
            raise ValueError("percentile must be in (0, 100)")
        if self.n_classes == 1:
            return float(self.d[0])
        cum = np.cumsum(self.w) * 100.0
        logd = np.log(self.d)
        if p <= cum[0]:
            return float(self.d[0])
        return float(np.exp(np.interp(p, cum, logd)))

    def metrics(self) -> dict:
        d10, d30, d60 = (self.percentile_diameter(p) for p in (10, 30, 60))
        return {
            "d10_mm": d10 * 1e3, "d30_mm": d30 * 1e3, "d60_mm": d60 * 1e3,
            "Cu": d60 / d10, "Cc": d30 ** 2 / (d60 * d10),
            "specific_surface_per_m": self.specific_surface(),
        }
