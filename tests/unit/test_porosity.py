"""Exact sphere clipping against the measurement cylinder {r <= Rw, z1 <= z <= z2}.

Checked three ways: closed forms (sphere inside, a cap cut by one plane, a
hemisphere, a sphere pierced by the cylinder), a Monte-Carlo estimate written
here independently of the package (within 4 standard errors, sphere by
sphere, on spheres that straddle the ring and both planes), and lattices whose
porosity is known.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from liggghts_oedo.analysis.porosity import (
    cap_clipped_volume,
    lens_area,
    solid_volume_in_cylinder,
    window_porosity,
)

RW, Z1, Z2 = 3.0, 1.0, 5.0          # the window of most tests (arbitrary length units)


def clipped(center, R, Rw=RW, z1=Z1, z2=Z2) -> float:
    return solid_volume_in_cylinder(np.array([center], float), np.array([R], float), Rw, z1, z2)


def sphere(R) -> float:
    return 4 / 3 * math.pi * R ** 3


# ---- closed forms -------------------------------------------------------------

def test_sphere_wholly_inside():
    assert clipped([0.5, -0.7, 3.0], 0.8) == pytest.approx(sphere(0.8), rel=1e-12)


def test_sphere_wholly_outside():
    assert clipped([RW + 1.0, 0.0, 3.0], 0.8) == 0.0
    assert clipped([0.0, 0.0, Z2 + 0.9], 0.8) == 0.0
    assert clipped([0.0, 0.0, Z1 - 0.9], 0.8) == 0.0


@pytest.mark.parametrize("t", [-0.6, -0.2, 0.3, 0.75])
def test_cap_cut_by_the_bottom_plane(t):
    """Centre t above the plane z1: the part below is a cap of height R - t."""
    R = 0.8
    h = R - t
    below = math.pi * h ** 2 * (3 * R - h) / 3
    assert clipped([0.4, 0.2, Z1 + t], R) == pytest.approx(sphere(R) - below, rel=1e-12)


@pytest.mark.parametrize("t", [-0.5, 0.1, 0.7])
def test_cap_cut_by_the_top_plane(t):
    """Centre t below the plane z2: the part above is a cap of height R - t."""
    R = 0.8
    h = R - t
    above = math.pi * h ** 2 * (3 * R - h) / 3
    assert clipped([-1.0, 0.5, Z2 - t], R) == pytest.approx(sphere(R) - above, rel=1e-12)


def test_hemisphere_on_each_plane():
    assert clipped([0.0, 1.0, Z1], 0.9) == pytest.approx(sphere(0.9) / 2, rel=1e-12)
    assert clipped([0.0, 1.0, Z2], 0.9) == pytest.approx(sphere(0.9) / 2, rel=1e-12)


def test_sphere_cut_by_both_planes():
    """A slab of a sphere: pi (R^2 (b-a) - (b^3 - a^3)/3) between heights a, b from its centre."""
    R, zc = 3.0, 2.5
    a, b = Z1 - zc, Z2 - zc
    expect = math.pi * (R * R * (b - a) - (b ** 3 - a ** 3) / 3)
    assert clipped([0.0, 0.0, zc], R, Rw=10.0) == pytest.approx(expect, rel=1e-12)


def test_sphere_pierced_by_the_cylinder():
    """Sphere centred on the axis, radius R > Rw, planes beyond it: the sphere minus
    its 'napkin ring', 4/3 pi (R^3 - (R^2 - Rw^2)^(3/2))."""
    R, Rw = 1.5, 1.0
    expect = 4 / 3 * math.pi * (R ** 3 - (R * R - Rw * Rw) ** 1.5)
    assert clipped([0.0, 0.0, 0.0], R, Rw=Rw, z1=-2, z2=2) == pytest.approx(expect, rel=1e-10)


def test_sphere_filling_the_whole_window():
    Rw, z1, z2 = 1.0, 0.0, 1.0
    got = clipped([0.0, 0.0, 0.5], 2.0, Rw=Rw, z1=z1, z2=z2)
    assert got == pytest.approx(math.pi * Rw ** 2 * (z2 - z1), rel=1e-10)
    assert window_porosity(np.array([[0.0, 0.0, 0.5]]), np.array([2.0]), Rw, z1, z2) \
        == pytest.approx(0.0, abs=1e-10)


def test_sphere_centred_on_a_wide_wall_is_about_half_inside():
    """On a wall of radius 1000 R the wall is nearly a plane: half inside, to O(R/Rw)."""
    R, Rw = 1.0, 1000.0
    got = clipped([Rw, 0.0, 0.0], R, Rw=Rw, z1=-5, z2=5)
    assert got == pytest.approx(sphere(R) / 2, rel=2e-3)
    assert got < sphere(R) / 2          # a convex wall keeps less than the half-space would


def test_cap_clipped_volume_is_vectorised():
    R = np.array([1.0, 1.0, 1.0])
    zc = np.array([0.0, 1.0, 5.0])
    v = cap_clipped_volume(R, zc, 0.0, 2.0)
    assert v == pytest.approx([sphere(1) / 2, sphere(1), 0.0], abs=1e-12)


def test_lens_area_closed_forms():
    r = 1.0
    # two equal circles at distance d: 2 r^2 acos(d/2r) - (d/2) sqrt(4 r^2 - d^2)
    for d in (0.1, 0.7, 1.3, 1.99):
        expect = 2 * r * r * math.acos(d / (2 * r)) - d / 2 * math.sqrt(4 * r * r - d * d)
        assert lens_area(r, r, d) == pytest.approx(expect, rel=1e-12)
    assert lens_area(0.5, 2.0, 1.0) == pytest.approx(math.pi * 0.25)    # slice inside the disk
    assert lens_area(3.0, 2.0, 0.5) == pytest.approx(math.pi * 4.0)     # disk inside the slice
    assert lens_area(0.5, 2.0, 3.0) == 0.0                               # apart


def test_volume_is_additive_over_stacked_windows():
    rng = np.random.default_rng(3)
    xyz = np.c_[rng.uniform(-3, 3, (60, 2)), rng.uniform(-1, 7, 60)]
    r = rng.uniform(0.3, 1.0, 60)
    whole = solid_volume_in_cylinder(xyz, r, RW, Z1, Z2)
    parts = solid_volume_in_cylinder(xyz, r, RW, Z1, 2.7) + solid_volume_in_cylinder(xyz, r, RW, 2.7, Z2)
    assert parts == pytest.approx(whole, rel=1e-8)


def test_clipping_matches_adaptive_quadrature():
    """Against scipy's adaptive quadrature of the slice-disk overlap area over z.
    Where a slice starts to touch the ring the lens area grows like a 3/2 power,
    which bounds the fixed Gauss-Legendre rule at about 1e-7 relative."""
    from scipy.integrate import quad
    rng = np.random.default_rng(11)
    for center, R in straddling_spheres(rng, 24):
        s = math.hypot(center[0], center[1])
        zc = center[2]
        lo, hi = max(zc - R, Z1), min(zc + R, Z2)

        def area(z):
            return float(lens_area(math.sqrt(max(R * R - (z - zc) ** 2, 0.0)), RW, s))
        breaks = [zc + sign * math.sqrt(R * R - b * b) for b in (abs(RW - s), RW + s)
                  if b < R for sign in (-1, 1)]
        breaks = [z for z in breaks if lo < z < hi]
        ref = quad(area, lo, hi, points=breaks or None, epsabs=0, epsrel=1e-12, limit=400)[0]
        assert clipped(center, R) == pytest.approx(ref, rel=1e-6), (center, R)


def test_empty_window_is_refused():
    with pytest.raises(ValueError, match="empty measurement window"):
        window_porosity(np.zeros((1, 3)), np.ones(1), 1.0, 2.0, 1.0)
    with pytest.raises(ValueError, match="empty measurement window"):
        window_porosity(np.zeros((1, 3)), np.ones(1), 0.0, 0.0, 1.0)


# ---- against Monte Carlo --------------------------------------------------------

def monte_carlo(center, R, Rw, z1, z2, n, rng):
    """Fraction of uniform points in the sphere's bounding cube that lie in both the
    sphere and the window, times the cube volume: (estimate, standard error)."""
    c = np.asarray(center, float)
    p = c + rng.uniform(-R, R, size=(n, 3))
    hit = (np.sum((p - c) ** 2, axis=1) <= R * R) & (np.hypot(p[:, 0], p[:, 1]) <= Rw) \
        & (p[:, 2] >= z1) & (p[:, 2] <= z2)
    f = hit.mean()
    box = (2 * R) ** 3
    return f * box, math.sqrt(f * (1 - f) / n) * box


def straddling_spheres(rng, k):
    """Spheres cut by the ring, by the bottom plane, by the top plane, and by a
    ring and a plane at once (the window's corners)."""
    out = []
    for i in range(k):
        R = rng.uniform(0.3, 1.2)
        kind = i % 4
        s = RW + rng.uniform(-0.9, 0.9) * R if kind in (0, 3) else rng.uniform(0, RW - R)
        if kind == 1:
            z = Z1 + rng.uniform(-0.9, 0.9) * R
        elif kind == 2:
            z = Z2 + rng.uniform(-0.9, 0.9) * R
        elif kind == 3:
            z = (Z1 if rng.random() < 0.5 else Z2) + rng.uniform(-0.9, 0.9) * R
        else:
            z = rng.uniform(Z1 + R, Z2 - R)
        phi = rng.uniform(0, 2 * np.pi)
        out.append(([s * math.cos(phi), s * math.sin(phi), z], R))
    # a sphere wider than the window cut by the ring and both planes
    out.append(([0.3, -0.2, 0.5 * (Z1 + Z2)], 3.4))
    return out


def test_clipping_matches_monte_carlo_sphere_by_sphere():
    rng = np.random.default_rng(20240611)
    exact_total = mc_total = var_total = 0.0
    for center, R in straddling_spheres(rng, 32):
        exact = clipped(center, R)
        est, se = monte_carlo(center, R, RW, Z1, Z2, 100_000, rng)
        assert 0 < exact < sphere(R), (center, R)          # it really straddles
        assert abs(exact - est) <= 4 * se, (center, R, exact, est, se)
        exact_total += exact
        mc_total += est
        var_total += se * se
    assert abs(exact_total - mc_total) <= 4 * math.sqrt(var_total)
    # and the vectorised call over all of them gives the sum of the single ones
    spheres = straddling_spheres(np.random.default_rng(20240611), 32)
    xyz = np.array([c for c, _ in spheres])
    r = np.array([R for _, R in spheres])
    assert solid_volume_in_cylinder(xyz, r, RW, Z1, Z2) == pytest.approx(exact_total, rel=1e-12)


# ---- lattices of known porosity ---------------------------------------------------

@pytest.mark.parametrize("phase", [0.0, 0.37, 0.81])
def test_column_of_touching_spheres(phase):
    """A column of touching spheres on the axis: over a whole number of periods the
    solid volume is exact whatever the planes cut, so the porosity is
    1 - (2/3) R^2 / Rw^2."""
    R, Rw, periods = 0.5, 0.8, 4
    a = 2 * R
    z1 = phase * a
    z = np.arange(-2, periods + 3) * a
    xyz = np.c_[np.zeros_like(z), np.zeros_like(z), z]
    got = window_porosity(xyz, np.full(len(z), R), Rw, z1, z1 + periods * a)
    assert got == pytest.approx(1 - 2 / 3 * R * R / (Rw * Rw), rel=1e-12)


def test_simple_cubic_lattice_porosity():
    """Simple cubic packing of touching spheres has porosity 1 - pi/6. A cylinder
    window placed at random on the lattice measures it without bias: the mean
    over placements is within 4 standard errors of 1 - pi/6."""
    R, a = 1.0, 2.0
    Rw, H = 6.3, 5.3 * a
    rng = np.random.default_rng(7)
    k = np.arange(-6, 7)
    kz = np.arange(-2, 10)
    X, Y, Z = np.meshgrid(k * a, k * a, kz * a, indexing="ij")
    base = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    radius = np.full(len(base), R)
    values = []
    for _ in range(40):
        shift = rng.uniform(0, a, 3)
        values.append(window_porosity(base + shift, radius, Rw, 0.0, H))
    values = np.array(values)
    se = values.std(ddof=1) / math.sqrt(len(values))
    assert abs(values.mean() - (1 - math.pi / 6)) <= 4 * se
    assert values.std() < 0.02     # every single placement is already close
