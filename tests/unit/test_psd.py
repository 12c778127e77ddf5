"""Particle size distributions: specific surface, number fractions, d10/d30/d60, Cu, Cc.

Convention under test (psd.PSD.percentile_diameter): the cumulative mass curve
of a discrete PSD places each class's mass at its size, d_p is read from it by
linear interpolation in log(d) between class sizes, and any p at or below the
finest class's mass fraction gives the finest size (a uniform PSD gives d).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from liggghts_oedo.core.psd import PSD

MM = 1e-3


def test_specific_surface_uniform():
    # S0 = 6/d for one size: 0.7 mm -> 8571.4 per m
    assert PSD((0.7 * MM,), (1.0,)).specific_surface() == pytest.approx(6 / 0.7e-3, rel=1e-12)


def test_specific_surface_gap_graded():
    # 50 % 0.5 mm + 50 % 2 mm: 0.5 x 12/mm + 0.5 x 3/mm = 7.5 per mm
    psd = PSD((0.5 * MM, 2 * MM), (0.5, 0.5))
    assert psd.specific_surface() == pytest.approx(7500.0, rel=1e-12)


def test_specific_surface_equals_surface_over_volume_of_the_particles():
    psd = PSD((0.5 * MM, 1 * MM, 2 * MM), (0.2, 0.3, 0.5))
    n = psd.number_fractions()
    surface = np.sum(n * np.pi * psd.d ** 2)
    volume = np.sum(n * np.pi / 6 * psd.d ** 3)
    assert psd.specific_surface() == pytest.approx(surface / volume, rel=1e-12)


def test_number_fractions_gap_graded():
    # equal masses of 0.5 and 2 mm spheres: 64 small spheres per large one
    n = PSD((0.5 * MM, 2 * MM), (0.5, 0.5)).number_fractions()
    assert n == pytest.approx([64 / 65, 1 / 65], rel=1e-12)
    assert n.sum() == pytest.approx(1.0)


def test_mean_particle_volume_uniform():
    d = 0.7 * MM
    assert PSD((d,), (1.0,)).mean_particle_volume() == pytest.approx(math.pi / 6 * d ** 3)


def test_uniform_metrics():
    m = PSD((0.7 * MM,), (1.0,)).metrics()
    assert m["d10_mm"] == m["d30_mm"] == m["d60_mm"] == pytest.approx(0.7)
    assert m["Cu"] == pytest.approx(1.0) and m["Cc"] == pytest.approx(1.0)


def test_gap_graded_metrics():
    # cumulative mass 50 % at 0.5 mm, 100 % at 2 mm: d10 = d30 = 0.5 mm (at or below
    # the finest class), d60 = 0.5 x 4^(10/50) mm (log-interpolated)
    m = PSD((0.5 * MM, 2 * MM), (0.5, 0.5)).metrics()
    d60 = 0.5 * 4 ** 0.2
    assert m["d10_mm"] == pytest.approx(0.5)
    assert m["d30_mm"] == pytest.approx(0.5)
    assert m["d60_mm"] == pytest.approx(d60, rel=1e-12)
    assert m["Cu"] == pytest.approx(d60 / 0.5, rel=1e-12)
    assert m["Cc"] == pytest.approx(0.5 ** 2 / (d60 * 0.5), rel=1e-12)
    assert m["specific_surface_per_m"] == pytest.approx(7500.0)


def test_three_class_metrics():
    # cumulative 20 % at 0.5 mm, 50 % at 1 mm, 100 % at 2 mm
    m = PSD((0.5 * MM, 1 * MM, 2 * MM), (0.2, 0.3, 0.5)).metrics()
    d10, d30, d60 = 0.5, 0.5 * 2 ** (10 / 30), 1.0 * 2 ** (10 / 50)
    assert (m["d10_mm"], m["d30_mm"], m["d60_mm"]) == pytest.approx((d10, d30, d60), rel=1e-12)
    assert m["Cu"] == pytest.approx(d60 / d10) and m["Cc"] == pytest.approx(d30 ** 2 / (d60 * d10))


def test_percentile_is_monotonic_and_bounded():
    psd = PSD((0.3 * MM, 0.6 * MM, 1.2 * MM, 2.4 * MM), (0.1, 0.4, 0.3, 0.2))
    p = np.linspace(0.5, 99.5, 199)
    d = np.array([psd.percentile_diameter(x) for x in p])
    assert np.all(np.diff(d) >= 0)
    assert d[0] == pytest.approx(0.3 * MM) and d[-1] <= 2.4 * MM
    # at a class's cumulative fraction the curve passes through its size
    assert psd.percentile_diameter(50.0) == pytest.approx(0.6 * MM)
    assert psd.percentile_diameter(80.0) == pytest.approx(1.2 * MM)


@pytest.mark.parametrize("p", [0, 100, -5, 150])
def test_percentile_outside_zero_to_hundred(p):
    with pytest.raises(ValueError, match="percentile"):
        PSD((0.7 * MM,), (1.0,)).percentile_diameter(p)


@pytest.mark.parametrize("d, w, fragment", [
    ((0.5 * MM, 2 * MM), (0.5, 0.6), "sum to 1"),
    ((-0.5 * MM, 2 * MM), (0.5, 0.5), "positive"),
    ((0.5 * MM, 2 * MM), (1.0,), "equal-length"),
    ((2 * MM, 0.5 * MM), (0.5, 0.5), "ascending"),
    ((0.5 * MM, float("nan")), (0.5, 0.5), "positive"),
    ((), (), "non-empty"),
])
def test_invalid_psd(d, w, fragment):
    with pytest.raises(ValueError, match=fragment):
        PSD(d, w)
