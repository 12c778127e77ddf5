"""Solid volume of spheres inside a measurement cylinder, by exact clipping.

The window is the cylinder r <= Rw, z1 <= z <= z2. A sphere's volume inside
it is the integral over z of the area where its circular slice (radius
rho(z) = sqrt(R^2 - (z-zc)^2), centre at distance s from the axis) overlaps
the disk of radius Rw: a circle-circle lens area, known in closed form. The
integrand is smooth between the heights where the slice starts or stops
touching the cylinder (rho = |Rw - s|, rho = Rw + s), so splitting the z range
there and using Gauss-Legendre on each piece integrates it to about 1e-7
relative or better (where a slice starts to touch the cylinder the lens area
grows like a 3/2 power, which bounds the fixed rule; tests/unit/test_porosity.py).
Spheres wholly inside (radially) use the closed-form spherical-cap formula.
"""
from __future__ import annotations

import numpy as np

_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)


def cap_clipped_volume(R, zc, z1, z2):
    """Volume of spheres (radius R, centre height zc) between planes z1 < z2."""
    R, zc = np.asarray(R, float), np.asarray(zc, float)
    a = np.clip(z1 - zc, -R, R)
    b = np.clip(z2 - zc, -R, R)
    # integral of pi (R^2 - u^2) du from a to b
    return np.pi * (R * R * (b - a) - (b ** 3 - a ** 3) / 3.0)


def lens_area(rho, Rw, s):
    """Area of the intersection of a circle (radius rho, centre at distance s)
    with the disk of radius Rw at the origin. Vectorised."""
    rho, s = np.broadcast_arrays(np.asarray(rho, float), np.asarray(s, float))
    out = np.zeros_like(rho)
    inside = s + rho <= Rw                      # slice wholly inside the disk
    out[inside] = np.pi * rho[inside] ** 2
    covers = rho >= s + Rw                      # disk wholly inside the slice
    out[covers & ~inside] = np.pi * Rw ** 2
    part = ~inside & ~covers & (s < rho + Rw) & (rho > 0)
    r, d = rho[part], s[part]
    c1 = np.clip((d * d + r * r - Rw * Rw) / (2 * d * r), -1, 1)
    c2 = np.clip((d * d + Rw * Rw - r * r) / (2 * d * Rw), -1, 1)
    k = (-d + r + Rw) * (d + r - Rw) * (d - r + Rw) * (d + r + Rw)
    out[part] = r * r * np.arccos(c1) + Rw * Rw * np.arccos(c2) - 0.5 * np.sqrt(np.clip(k, 0, None))
    return out


def solid_volume_in_cylinder(xyz, radius, Rw, z1, z2):
    """Total solid volume of the spheres inside {r <= Rw, z1 <= z <= z2} (m^3)."""
    xyz = np.asarray(xyz, float)
    R = np.asarray(radius, float)
    s = np.hypot(xyz[:, 0], xyz[:, 1])
    zc = xyz[:, 2]
    keep = (zc + R > z1) & (zc - R < z2) & (s - R < Rw)
    s, zc, R = s[keep], zc[keep], R[keep]
    radial_inside = s + R <= Rw
    total = float(np.sum(cap_clipped_volume(R[radial_inside], zc[radial_inside], z1, z2)))
    s, zc, R = s[~radial_inside], zc[~radial_inside], R[~radial_inside]
    if s.size == 0:
        return total
    lo = np.maximum(zc - R, z1)
    hi = np.minimum(zc + R, z2)
    # breakpoints in u = z - zc where rho(u) = |Rw - s| or Rw + s
    pts = [lo - zc, hi - zc]
    for rho_b in (np.abs(Rw - s), Rw + s):
        u = np.sqrt(np.clip(R * R - rho_b ** 2, 0, None))
        pts += [-u, u]
    P = np.sort(np.column_stack(pts), axis=1)
    P = np.clip(P, (lo - zc)[:, None], (hi - zc)[:, None])
    for j in range(P.shape[1] - 1):
        a, b = P[:, j], P[:, j + 1]
        h = (b - a) / 2
        m = (b + a) / 2
        mask = h > 0
        if not np.any(mask):
            continue
        u = m[mask, None] + h[mask, None] * _GL_X[None, :]
        rho = np.sqrt(np.clip(R[mask, None] ** 2 - u * u, 0, None))
        area = lens_area(rho, Rw, np.broadcast_to(s[mask, None], rho.shape))
        total += float(np.sum(h[mask] * (area @ _GL_W)))
    return total


def monte_carlo_solid_volume(xyz, radius, Rw, z1, z2, n=200_000, seed=0):
    """Monte-Carlo estimate of the same volume (for tests): (estimate, std error)."""
    rng = np.random.default_rng(seed)
    xyz = np.asarray(xyz, float)
    R = np.asarray(radius, float)
    total, var = 0.0, 0.0
    for c, r in zip(xyz, R):
        p = rng.uniform(-r, r, size=(n, 3)) + c
        in_sphere = np.sum((p - c) ** 2, axis=1) <= r * r
        in_window = (np.hypot(p[:, 0], p[:, 1]) <= Rw) & (p[:, 2] >= z1) & (p[:, 2] <= z2)
        f = np.mean(in_sphere & in_window)
        box = (2 * r) ** 3
        total += f * box
        var += f * (1 - f) / n * box * box
    return total, float(np.sqrt(var))


def window_porosity(xyz, radius, Rw, z1, z2) -> float:
    if z2 <= z1 or Rw <= 0:
        raise ValueError(f"empty measurement window: Rw={Rw}, z1={z1}, z2={z2}")
    vol = np.pi * Rw * Rw * (z2 - z1)
    return 1.0 - solid_volume_in_cylinder(xyz, radius, Rw, z1, z2) / vol
