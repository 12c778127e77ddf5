"""Off-screen pyvista pictures of specimens: spheres coloured by size, contact force networks.

The contact forces are computed here from the overlaps of a particle file
(``packed.data`` or a test snapshot), not dumped by LIGGGHTS: a data file
stores the exact positions and radii, the normal force law of each contact
model is known in closed form, and no template has to change (a template edit
would re-key every stored run). Only normal forces are recovered: the
tangential history is not in a data file, and force-chain pictures show normal
forces. Laws (SI):

* Hertz (LIGGGHTS ``model hertz``): F = 4/3 Y* sqrt(R*) delta^(3/2) with
  1/Y* = (1-nu_i^2)/Y_i + (1-nu_j^2)/Y_j and R* = r_i r_j/(r_i + r_j); a flat
  wall has R* = r_i. Every packing is made with Hertz and the soft packing
  modulus (decks.materials), so that is the law "after packing".
* linear (``hooke/stiffness``): F = k_n delta with k_n of decks.linear_stiffness.

Rendering without a display: VTK first tries X11 ("bad X server connection"),
then falls back to an EGL surfaceless context on Mesa's software renderer.
Setting ``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` before VTK loads (done
below when no DISPLAY is set) goes to EGL directly, without the warning; no X
server, xvfb or OSMesa is needed.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from scipy.spatial import cKDTree

from liggghts_oedo.decks.context import linear_stiffness, materials

GRAVITY = 9.81


def _pyvista():
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv  # lazy: optional ([render]) and heavy, and VTK reads the variable above on load
    pv.OFF_SCREEN = True
    return pv


# ----------------------------------------------------------------------------
# contacts and forces (pure numpy/scipy: testable without rendering)

@dataclass
class ContactNetwork:
    """Particle-particle and particle-wall normal contacts of one configuration."""
    xyz: np.ndarray            # (n, 3) particle centres, m
    radius: np.ndarray         # (n,) m
    pairs: np.ndarray          # (m, 2) particle indices of particle-particle contacts
    overlap: np.ndarray        # (m,) m
    force: np.ndarray          # (m,) N, normal force magnitude
    bottom_force: np.ndarray   # (n,) N, normal force of the bottom plate on each particle

    def coordination_number(self) -> float:
        """Mean particle-particle contacts per particle (2 m / n)."""
        return 2.0 * len(self.pairs) / max(1, len(self.radius))


def effective_modulus(E_i, nu_i, E_j, nu_j):
    """Y* of two bodies, the Hertz contact modulus (Pa)."""
    return 1.0 / ((1 - nu_i ** 2) / E_i + (1 - nu_j ** 2) / E_j)


def particle_pairs(xyz, radius):
    """Index pairs (i < j) of overlapping spheres and their overlaps (m)."""
    xyz = np.asarray(xyz, float)
    radius = np.asarray(radius, float)
    tree = cKDTree(xyz)
    cand = tree.query_pairs(2 * radius.max(), output_type="ndarray")
    if len(cand) == 0:
        return np.zeros((0, 2), int), np.zeros(0)
    dist = np.linalg.norm(xyz[cand[:, 0]] - xyz[cand[:, 1]], axis=1)
    overlap = radius[cand[:, 0]] + radius[cand[:, 1]] - dist
    keep = overlap > 0
    return cand[keep], overlap[keep]


def hertz_network(xyz, radius, youngs_modulus, poisson_ratio, wall_modulus=None,
                  wall_poisson=None, bottom_z: float = 0.0) -> ContactNetwork:
    """Contacts and Hertz normal forces of equal-material spheres on a bottom plate at z."""
    xyz, radius = np.asarray(xyz, float), np.asarray(radius, float)
    E, nu = float(youngs_modulus), float(poisson_ratio)
    Ew = E if wall_modulus is None else float(wall_modulus)
    nuw = nu if wall_poisson is None else float(wall_poisson)
    pairs, overlap = particle_pairs(xyz, radius)
    ri, rj = radius[pairs[:, 0]], radius[pairs[:, 1]]
    Rstar = ri * rj / (ri + rj)
    force = 4 / 3 * effective_modulus(E, nu, E, nu) * np.sqrt(Rstar) * overlap ** 1.5
    d_wall = np.clip(radius - (xyz[:, 2] - bottom_z), 0, None)
    bottom = 4 / 3 * effective_modulus(E, nu, Ew, nuw) * np.sqrt(radius) * d_wall ** 1.5
    return ContactNetwork(xyz, radius, pairs, overlap, force, bottom)


def linear_network(xyz, radius, types, kn, bottom_z: float = 0.0) -> ContactNetwork:
    """Contacts and linear normal forces F = k_n delta; ``kn`` the type-pair matrix of
    decks.linear_stiffness (types 1..n, wall type n+1)."""
    xyz, radius = np.asarray(xyz, float), np.asarray(radius, float)
    t = np.asarray(types, int) - 1
    kn = np.asarray(kn, float)
    pairs, overlap = particle_pairs(xyz, radius)
    force = kn[t[pairs[:, 0]], t[pairs[:, 1]]] * overlap
    d_wall = np.clip(radius - (xyz[:, 2] - bottom_z), 0, None)
    bottom = kn[t, kn.shape[0] - 1] * d_wall
    return ContactNetwork(xyz, radius, pairs, overlap, force, bottom)


def network_of(case, atoms, phase: str) -> ContactNetwork:
    """The network of a packing (``phase="pack"``: Hertz, packing modulus) or of a test
    snapshot (``phase="test"``: the case's own contact model and moduli)."""
    if phase == "test" and case["contact.model"] == "linear":
        return linear_network(atoms.xyz, atoms.radius, atoms.type, linear_stiffness(case).kn)
    mat = materials(case, phase)
    E, nu = mat.youngs_modulus, mat.poissons_ratio
    return hertz_network(atoms.xyz, atoms.radius, E[0], nu[0], E[-1], nu[-1])


# ----------------------------------------------------------------------------
# pictures

def _plotter(pv, shape=(1, 2), size=(1600, 800)):
    p = pv.Plotter(off_screen=True, shape=shape, window_size=list(size), border=False)
    p.set_background("white")
    return p


def _oblique(p, xyz_mm):
    """Camera from the side and a little above, the whole specimen in view."""
    c = xyz_mm.mean(axis=0)
    L = 4 * float(np.ptp(xyz_mm, axis=0).max())
    az = np.radians(30)
    p.camera_position = [(c[0] + L * np.sin(az), c[1] - L * np.cos(az), c[2] + 0.35 * L),
                         tuple(c), (0, 0, 1)]
    p.reset_camera()


def _from_minus_y(p, xyz_mm):
    """Camera on the -y side looking at the plane y = 0 (the cut face of the half y > 0)."""
    c = xyz_mm.mean(axis=0)
    L = 4 * float(np.ptp(xyz_mm, axis=0).max())
    p.camera_position = [(c[0], c[1] - L, c[2]), (c[0], 0.0, c[2]), (0, 0, 1)]
    p.reset_camera()


def _size_colours(diameters_mm):
    """A colour per size class: the viridis ends for two classes, a ramp otherwise."""
    sizes = np.unique(np.round(diameters_mm, 6))
    cmap = matplotlib.colormaps["viridis"]
    pos = np.linspace(0.15, 0.85, len(sizes)) if len(sizes) > 1 else np.array([0.55])
    return {float(s): cmap(float(x))[:3] for s, x in zip(sizes, pos)}


def render_packing(xyz, radius, path, title: str = "", resolution: int = 14) -> Path:
    """Spheres coloured by diameter: the whole specimen (left) and its half y > 0
    seen from the cut face (right), so the inside of the pack shows."""
    pv = _pyvista()
    xyz = np.asarray(xyz, float) * 1e3
    d = 2 * np.asarray(radius, float) * 1e3
    colours = _size_colours(d)
    sphere = pv.Sphere(radius=0.5, theta_resolution=resolution, phi_resolution=resolution)
    p = _plotter(pv)
    legend = []
    for col, keep in ((0, np.ones(len(d), bool)), (1, xyz[:, 1] > 0)):
        p.subplot(0, col)
        for size, rgb in colours.items():
            sel = keep & np.isclose(d, size)
            if not sel.any():
                continue
            cloud = pv.PolyData(xyz[sel])
            cloud["diameter_mm"] = d[sel]
            glyphs = cloud.glyph(scale="diameter_mm", geom=sphere, orient=False)
            p.add_mesh(glyphs, color=rgb, smooth_shading=True)
            if col == 0:
                legend.append([f"{size:g} mm: {int(sel.sum())} spheres", rgb])
        if col == 0:
            _oblique(p, xyz)
            p.add_text(title, font_size=10, color="black")
            for i, (text, rgb) in enumerate(legend):   # one line per size, in its colour
                p.add_text(text, position=(20, 20 + 28 * i), font_size=11, color=rgb)
        else:
            _from_minus_y(p, xyz)
            p.add_text("cut at y = 0, seen from -y", font_size=9, color="black")
    path = Path(path)
    p.screenshot(str(path))
    p.close()
    return path


def render_force_network(net: ContactNetwork, path, title: str = "",
                         min_fraction: float = 0.02) -> Path:
    """Contact force network: one tube per particle-particle contact from centre to
    centre, radius and colour scaled by the normal force (contacts below
    ``min_fraction`` of the largest force are left out, to keep the picture legible).
    Left: the whole specimen; right: a slab |y| < one largest diameter."""
    pv = _pyvista()
    f = net.force
    if len(f) == 0:
        raise ValueError("no contacts to draw")
    keep = f >= min_fraction * f.max()
    pairs, f = net.pairs[keep], f[keep]
    xyz = net.xyz * 1e3
    a, b = xyz[pairs[:, 0]], xyz[pairs[:, 1]]
    r_tube = 0.12 * 2 * net.radius.min() * 1e3  # thickest tube ~ a quarter of the smallest diameter
    slab = 2 * net.radius.max() * 1e3        # half-width: one largest diameter
    p = _plotter(pv)
    for col, sel in ((0, np.ones(len(f), bool)),
                     (1, (np.abs(a[:, 1]) < slab) & (np.abs(b[:, 1]) < slab))):
        p.subplot(0, col)
        n = int(sel.sum())
        if n == 0:
            continue
        pts = np.empty((2 * n, 3))
        pts[0::2], pts[1::2] = a[sel], b[sel]
        lines = np.c_[np.full(n, 2), np.arange(0, 2 * n, 2), np.arange(1, 2 * n, 2)].ravel()
        mesh = pv.PolyData(pts, lines=lines)
        mesh["force_N"] = np.repeat(f[sel], 2)
        tubes = mesh.tube(radius=r_tube * 0.08, scalars="force_N", radius_factor=12.5,
                          n_sides=8, capping=False)
        p.add_mesh(tubes, scalars="force_N", cmap="inferno_r", clim=[0, float(f.max())],
                   show_scalar_bar=col == 1,
                   scalar_bar_args={"title": "normal force (N)", "color": "black",
                                    "fmt": "%.2g", "vertical": True, "position_x": 0.84,
                                    "position_y": 0.15, "width": 0.07, "height": 0.7,
                                    "title_font_size": 14, "label_font_size": 12})
        if col == 0:
            _oblique(p, xyz)
            p.add_text(title, font_size=10, color="black")
        else:
            _from_minus_y(p, xyz)
            p.add_text(f"slab |y| < {slab:.3g} mm, seen from -y", font_size=9, color="black")
    path = Path(path)
    p.screenshot(str(path))
    p.close()
    return path
