"""Case -> LIGGGHTS deck sets (packing deck, oedometer deck) and wall meshes.

One mechanism renders both decks: a context of SI numbers built here, Jinja2
templates in templates/ (StrictUndefined: a missing value is an error), and
fragments shared between them (materials, contact model, walls, stage loops).
Effects from the catalogue edit the context; "off" leaves it untouched.

A context is typed (:class:`PackContext`, :class:`OedometerContext`): the facts
other modules read (cell, timestep, step counts) are fields, and
``template_variables()`` gives what the template renders from.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import meshio
import numpy as np

from liggghts_oedo.case.geometry import (  # geometry: also for callers
    PLATE_SEGMENTS,
    Geometry,
    geometry,
)
from liggghts_oedo.case.schema import Case, Stage
from liggghts_oedo.core.files import atomic_write
from liggghts_oedo.core.format import number
from liggghts_oedo.core.templating import jinja_env
from liggghts_oedo.effects import CATALOGUE, EffectContext
from liggghts_oedo.effects.deck_model import ContactModel, LinearStiffness, Materials

GRAVITY = 9.81
SI = ".10g"     # how a deck writes an SI number (core.format.number spec)


@dataclass
class DeckSet:
    """Filename -> text. ``write`` puts them in a directory, each atomically."""
    files: dict = field(default_factory=dict)
    main: str = ""

    def write(self, directory) -> Path:
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        for name, text in self.files.items():
            atomic_write(directory / name, text)
        return directory / self.main


@dataclass(frozen=True, kw_only=True)
class DeckContext:
    """One deck's typed facts and the variables its template renders from."""
    template: str               # file name in templates/
    geometry: Geometry
    dt: float                   # timestep (s)
    variables: dict = field(repr=False)

    def template_variables(self) -> dict:
        """The template's variables (a new top-level dict: the nested tables are shared)."""
        return dict(self.variables)

    def render(self) -> str:
        return jinja_env().get_template(self.template).render(**self.variables)


@dataclass(frozen=True, kw_only=True)
class PackContext(DeckContext):
    """The packing deck: pour, then settle in chunks until the pack is quiet."""
    max_settle_steps: int       # the settling limit (chunks x chunk length)
    quiet_steps: int            # the steps at the end of settling that count as settled


@dataclass(frozen=True, kw_only=True)
class OedometerContext(DeckContext):
    """The oedometer deck: a seating stage, then the case's stages."""
    steps_estimate: float       # rough number of steps of the whole test (progress, ETAs)
    stage_labels: dict[int, str]   # stage number (0: seating) -> its words


def plate_meshes(geo: Geometry) -> dict:
    """ASCII STL text of the bottom and top plates, via meshio: polygons whose edges lie
    outside the ring, so the plates cover its whole cross-section. The ring itself is an
    analytic cylinder in the deck: a faceted frictionless ring lets a specimen spin up
    about its axis under load (its facets turn normal forces into a torque)."""
    n = PLATE_SEGMENTS
    ang = 2 * np.pi * (np.arange(n) + 0.5) / n
    xy = np.c_[geo.vertex_radius * np.cos(ang), geo.vertex_radius * np.sin(ang)]
    # fans around the centre; both at z = 0 (the top one is moved in the deck)
    pts_d = np.vstack([[0.0, 0.0, 0.0], np.c_[xy, np.zeros(n)]])
    fan = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
    out = {"bottom.stl": (pts_d, fan), "top.stl": (pts_d, fan[:, [0, 2, 1]])}
    texts = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (p, t) in out.items():
            path = Path(tmp) / name
            meshio.write_points_cells(str(path), p, [("triangle", t)], binary=False)
            texts[name] = path.read_text()
    return texts


# ----------------------------------------------------------------------------
# timestep

def rayleigh_time(radius: float, density: float, E: float, nu: float) -> float:
    G = E / (2 * (1 + nu))
    return math.pi * radius * math.sqrt(density / G) / (0.1631 * nu + 0.8766)


def critical_time(case: Case, phase: str, ctx_materials: Materials | None = None) -> float:
    """Critical time of the stiffest, lightest contact (s).

    Hertz: the Rayleigh time of the smallest particle (the check LIGGGHTS
    itself applies). Linear: sqrt(m_eff/k_n), minimum over type pairs.
    Effects that change per-class moduli are honoured through ``ctx_materials``, and so
    is an effect's stiffer branch (``stiff_branch``, or ``hertz_stiffening`` for a law
    stiffer than Hertz by a factor at every overlap) and a smallest radius it allows.
    """
    psd = case.psd
    rho, nu = case["particle.density"], case["particle.poisson_ratio"]
    if phase == "pack":
        return rayleigh_time(psd.d.min() / 2, rho, case["packing.youngs_modulus"], nu)
    # effects that shrink particles (crushing) set the smallest radius they allow,
    # as a fraction of the original; both critical times scale with the radius
    mat = ctx_materials if ctx_materials is not None else materials(case, "test")
    shrink = mat.min_radius_factor
    if mat.linear is not None:
        return shrink * float(np.sqrt(mat.linear.meff / mat.linear.kn).min())
    t = min(rayleigh_time(shrink * d / 2, rho, E, nu)
            for d, E in zip(psd.d, mat.class_moduli)) / math.sqrt(mat.hertz_stiffening)
    if mat.stiff_branch is not None:
        t = min(t, shrink * mat.stiff_branch.critical_time())
    return t


# ----------------------------------------------------------------------------
# materials and contact

def _matrix(m) -> str:
    m = np.asarray(m, float)
    return f"{m.shape[0]} " + " ".join(number(v, SI) for v in m.ravel())


def materials(case: Case, phase: str) -> Materials:
    """Material context: per-type vectors and per-type-pair matrices, in SI.

    Types 1..n are the size classes, type n+1 the walls (ring and plates).
    """
    psd = case.psd
    n = psd.n_classes
    nt = n + 1
    if phase == "pack":
        E = [case["packing.youngs_modulus"]] * nt
        mu_pp = case["packing.friction"]
    else:
        E = [case["particle.youngs_modulus"]] * n + [case.wall_value("youngs_modulus")]
        mu_pp = case["particle.friction"]
    nu = [case["particle.poisson_ratio"]] * n + [case.wall_value("poisson_ratio")]
    mu = np.full((nt, nt), mu_pp)
    mu[n, :] = mu[:, n] = case["wall.friction"]
    e = np.full((nt, nt), case["particle.restitution"])
    return Materials(n_classes=n, youngs_modulus=list(E), poissons_ratio=list(nu),
                     restitution=e, friction=mu)


def linear_stiffness(case: Case) -> LinearStiffness:
    """The study's linear model (eq. 15-16) mapped onto hooke/stiffness.

    k_n = A E*/L with A = pi r_min^2 (3D) and L = r_i + r_j (particle-wall:
    L = r_i); k_s = k_n / kappa*. Damping from the restitution coefficient:
    gamma = 2 zeta sqrt(k_n/m_eff) with zeta = -ln e / sqrt(pi^2 + ln^2 e),
    multiplied by m_eff inside LIGGGHTS (absolute_damping off).
    """
    psd = case.psd
    n = psd.n_classes
    nt = n + 1
    Estar = case["contact.effective_modulus"]
    kappa = case["contact.stiffness_ratio"]
    r = psd.d / 2
    m = case["particle.density"] * 4 / 3 * np.pi * r ** 3
    kn = np.zeros((nt, nt))
    meff = np.zeros((nt, nt))
    for i in range(nt):
        for j in range(nt):
            if i < n and j < n:
                kn[i, j] = np.pi * min(r[i], r[j]) ** 2 * Estar / (r[i] + r[j])
                meff[i, j] = m[i] * m[j] / (m[i] + m[j])
            elif i < n or j < n:
                k = i if i < n else j
                kn[i, j] = np.pi * r[k] * Estar
                meff[i, j] = m[k]
            else:
                kn[i, j], meff[i, j] = 1.0, 1.0   # wall-wall: never used
    e = case["particle.restitution"]
    zeta = -math.log(e) / math.sqrt(math.pi ** 2 + math.log(e) ** 2)
    gamma = 2 * zeta * np.sqrt(kn / meff)
    return LinearStiffness(kn=kn, kt=kn / kappa, gamman=gamma, gammat=gamma, meff=meff)


def property_lines(mat: Materials) -> list[dict]:
    props = [
        ("youngsModulus", "peratomtype", " ".join(number(v, SI) for v in mat.youngs_modulus)),
        ("poissonsRatio", "peratomtype", " ".join(number(v, SI) for v in mat.poissons_ratio)),
        ("coefficientRestitution", "peratomtypepair", _matrix(mat.restitution)),
        ("coefficientFriction", "peratomtypepair", _matrix(mat.friction)),
    ]
    if mat.linear is not None:
        for k, table in mat.linear.tables().items():
            props.append((k, "peratomtypepair", _matrix(table)))
    for name, (style, value) in mat.extra.items():
        props.append((name, style, value if isinstance(value, str) else
                      (_matrix(value) if style == "peratomtypepair" else
                       " ".join(number(v, SI) for v in np.atleast_1d(value)))))
    return [{"id": f"m{i}", "name": nm, "style": st, "vals": v}
            for i, (nm, st, v) in enumerate(props, start=1)]


def contact(case: Case, phase: str, mat: Materials) -> ContactModel:
    """The case's pair style; the linear model's stiffness tables go into ``mat``."""
    if phase == "pack" or case["contact.model"] == "hertz":
        return ContactModel("hertz", "history",
                            "Hertz normal, history (Mindlin, Coulomb-limited) tangential"
                            + ("; soft packing modulus" if phase == "pack" else ""))
    mat.linear = linear_stiffness(case)
    return ContactModel("hooke/stiffness", "history",
                        "linear (hooke/stiffness): k_n = pi r_min^2 E*/L, k_s = k_n/kappa*",
                        keywords="limitForce on")


def model(case: Case, phase: str, geo: Geometry) -> EffectContext:
    """The material and contact tables of a deck, with each effect of the case applied
    (materials, contact model, extra deck lines, lines run after every chunk of a
    stage). An effect acts on the packing only if it declares ``affects_packing``."""
    mat = materials(case, phase)
    ctx = EffectContext(phase=phase, materials=mat, contact=contact(case, phase, mat),
                        lines=[], loop_lines=[], geometry=geo)
    for name, params in case.effects.items():
        eff = CATALOGUE[name]
        if eff.materials is None or (phase == "pack" and not eff.affects_packing):
            continue
        eff.materials(ctx, case, params)
    return ctx


def _model_variables(m: EffectContext) -> dict:
    """The template variables of the materials and the contact model."""
    c, mat = m.contact, m.materials
    return {"materials": {"n_classes": mat.n_classes, "n_types": mat.n_types,
                          "wall_type": mat.wall_type, "properties": property_lines(mat)},
            "contact": {"description": c.description, "keywords": c.keywords,
                        "pair_args": c.pair_args(), "wall_args": c.pair_args(keywords=False)},
            "effect_lines": m.lines}


# ----------------------------------------------------------------------------
# the two decks

def _engine(hard: bool, processors: str, dmin: float) -> dict:
    return {"hard_particles": hard, "skin": number(0.25 * dmin, SI), "processors": processors}


def processor_grid(phase: str, geo: Geometry, specimen_height: float | None = None) -> str:
    """The ``processors`` command's grid for this deck, good for any number of ranks
    (at one rank it is a no-op, so the deck and its run hash do not depend on ``--np``).

    The pour is always split across the cylinder (``* * 1``): the pack settles into
    the lower part of the box, so LIGGGHTS' default split of a flat box along z would
    leave the upper rank nearly empty. The test splits along the axis of a tall
    specimen and across a flat one, whichever cut is the smaller face between the
    ranks: a z cut has area pi D^2/4, a cut along the axis D h, so z wins when
    h > (pi/4) D."""
    if phase == "pack" or specimen_height is None:
        return "* * 1"
    return "1 1 *" if specimen_height > math.pi / 4 * 2 * geo.radius else "* * 1"


def _walls(geo: Geometry, mat: Materials, top_move: str | None) -> dict:
    return {"wall_type": mat.wall_type, "ring_radius": number(geo.radius, SI), "meshes": [
        {"name": "bottom", "file": "bottom.stl", "move": None},
        {"name": "top", "file": "top.stl", "move": top_move},
    ]}


def _seeds(seed: int, k: int) -> list[int]:
    """k distinct primes above 10000 derived from one seed (LIGGGHTS wants primes)."""
    def is_prime(x):
        return x > 1 and all(x % p for p in range(2, int(x ** 0.5) + 1))
    out, x = [], max(10007, int(seed))
    while len(out) < k:
        if is_prime(x):
            out.append(x)
        x += 1
    return out


# ---- packing deck

SETTLE_CHUNK = 2000     # steps between two checks of the settling
PACK_OUTPUT_EVERY = 500


def _pack_box(geo: Geometry, dmax: float) -> dict:
    """The simulation box: the plates' polygons with a margin, above the insertion."""
    top = max(geo.cell_height, geo.insertion_zhi) + 2 * dmax
    return {k: number(v, SI) for k, v in dict(
        xlo=-1.05 * geo.vertex_radius, xhi=1.05 * geo.vertex_radius,
        ylo=-1.05 * geo.vertex_radius, yhi=1.05 * geo.vertex_radius,
        zlo=-dmax, zhi=top).items()}


def _particle_templates(case: Case, geo: Geometry, seeds: list[int]) -> list[dict]:
    """One particle template per size class, with its count and seed."""
    rho = case["particle.density"]
    return [{"type": i + 1, "seed": seeds[i], "density": number(rho, SI),
             "radius": number(d / 2, SI), "count": int(geo.class_counts[i]),
             "number_fraction": number(geo.class_counts[i] / geo.n_particles, SI)}
            for i, d in enumerate(case.psd.d)]


def _settle(case: Case, dt: float) -> dict:
    """When the pour counts as settled: kinetic energy below a ratio of the pack's weight
    times a mean diameter, checked every chunk, up to the packing's settle time."""
    psd = case.psd
    rho = case["particle.density"]
    d_mean = float(np.sum(psd.number_fractions() * psd.d))
    max_time = case["packing.max_settle_time"]
    return {"energy_scale": number(rho * psd.mean_particle_volume() * GRAVITY * d_mean, SI),
            "kinetic_ratio": number(case["packing.settle_kinetic_ratio"], SI),
            "chunk": SETTLE_CHUNK, "max_chunks": max(1, int(max_time / (SETTLE_CHUNK * dt))),
            "max_time": number(max_time, SI), "quiet_steps": 4 * PACK_OUTPUT_EVERY}


def pack_context(case: Case) -> PackContext:
    """Context of the packing deck: insertion by size class, then settling."""
    psd = case.psd
    geo = geometry(case)
    m = model(case, "pack", geo)
    dt = case["timestep.safety_factor"] * critical_time(case, "pack")
    dmax, dmin = psd.d.max(), psd.d.min()
    seeds = _seeds(case["packing.seed"], psd.n_classes + 2)
    settle = _settle(case, dt)
    variables = {
        "case_name": case.name, "n_particles": geo.n_particles,
        "engine": _engine(max(m.materials.youngs_modulus) > 1e9, processor_grid("pack", geo), dmin),
        "box": _pack_box(geo, dmax),
        **_model_variables(m),
        "timestep": number(dt, SI),
        "walls": _walls(geo, m.materials, None),
        "templates": _particle_templates(case, geo, seeds),
        "seed_distribution": seeds[-2], "seed_insert": seeds[-1],
        "insertion": {"radius": number(geo.insertion_radius, SI), "zlo": number(geo.insertion_zlo, SI),
                      "zhi": number(geo.insertion_zhi, SI)},
        "settle": settle,
        "output_every": PACK_OUTPUT_EVERY, "thermo_every": 5000,
    }
    return PackContext(template="pack.in.j2", geometry=geo, dt=dt, variables=variables,
                       max_settle_steps=settle["max_chunks"] * settle["chunk"],
                       quiet_steps=settle["quiet_steps"])


# ---- oedometer deck

def estimated_strain(case: Case, stress: float) -> float:
    """Rough axial strain at a stress, used only to space snapshots and for ETAs.

    Hertz packs: strain ~ (sigma/E)^(2/3), scaled to about 0.03 at 20 MPa for
    E = 25 GPa (the study's reference); linear packs: sigma / (0.25 E*).
    """
    if case["contact.model"] == "linear":
        return stress / (0.25 * case["contact.effective_modulus"])
    return 0.03 * (stress / 20e6) ** (2 / 3) * (case["particle.youngs_modulus"] / 25e9) ** (-2 / 3)


def _test_timestep(case: Case, mat: Materials) -> float:
    """The case's timestep if given, else its safety factor x the critical time."""
    if case["timestep.value"] is not None:
        return case["timestep.value"]
    return case["timestep.safety_factor"] * critical_time(case, "test", mat)


def _stages(case: Case, H: float, chunk: int, max_chunks: int,
            loop_lines: list) -> tuple[list[dict], float]:
    """The deck's stages (seating first) and the plate travel they ask for (m, a rough
    figure from ``estimated_strain``, for the step estimate); ``H`` the fill height."""
    stages = [Stage("load", case["test.seating_stress"], "stress")] + case.run_stages
    out, travel, prev = [], 0.0, 0.0
    for i, s in enumerate(stages):
        if s.kind == "stress":
            var, eps = "sig_top_now", estimated_strain(case, s.target)
        else:
            var, eps = "strain_now", s.target
        op = ">=" if s.direction == "load" else "<="
        travel += abs(eps - prev) * H
        prev = eps
        out.append({
            "index": i, "tag": str(i), "speed_factor": 1,
            "max_strain": None if i == 0 else number(case["test.max_strain"], SI),
            "label": "seating: " + s.label() if i == 0 else s.label(),
            "direction": -1 if s.direction == "load" else 1,
            "condition": f"${{{var}}} {op} {number(s.target, SI)}", "chunk": chunk,
            "max_chunks": max_chunks,
            "report": "stress ${sig_top_now} Pa, strain ${strain_now}",
            "loop_lines": loop_lines,
        })
    return out, travel


def test_context(case: Case, packing_file: str = "packed.data",
                 packed_zmax: float | None = None) -> OedometerContext:
    """Context of the oedometer deck. With ``packed_zmax`` (highest particle centre of
    the packing) the box is shrunk to the pack."""
    psd = case.psd
    geo = geometry(case)
    m = model(case, "test", geo)
    dt = _test_timestep(case, m.materials)
    v = case.plate_speed
    H = geo.fill_height_estimate
    dmax, dmin = psd.d.max(), psd.d.min()
    output_every = max(1, int(round(case["test.output_strain_interval"] * H / (v * dt))))
    # plate travel allowance per stage: max_strain of the specimen plus the seating toe
    max_chunks = int((case["test.max_strain"] * H + 3 * dmax) / (v * dt * output_every)) + 1
    stages, travel = _stages(case, H, output_every, max_chunks, m.loop_lines)
    travel += 0.5 * dmax  # seating toe
    steps_est = travel / (v * dt)
    snapshot_every = max(output_every,
                         int(steps_est / max(1, case["test.snapshots"] - 1) / output_every)
                         * output_every)
    grid = processor_grid("test", geo, H if packed_zmax is None else packed_zmax)
    hard = max(m.materials.youngs_modulus) > 1e9 or m.contact.normal != "hertz"
    plate_gap = 0.02 * dmin
    variables = {
        "case_name": case.name, "engine": _engine(hard, grid, dmin), "packing_file": packing_file,
        **_model_variables(m),
        "timestep": number(dt, SI),
        "dt_check": {"rayleigh": 0.5, "hertz": 0.5},
        "plate_gap": number(plate_gap, SI), "box_zlo": number(-dmax, SI),
        "box_headroom": number(dmax, SI),
        "shrink_box": packed_zmax is not None,
        "plate_offset": number(dmax / 2 + plate_gap, SI),
        "walls": _walls(geo, m.materials, "0 0 ${zplate0}"),
        "plate_speed": number(v, SI), "area": number(geo.area, SI),
        "ring_radius": number(geo.radius, SI),
        "z_strain_ref": "v_zseat", "h_strain_ref": "v_zseat",
        "output_every": output_every, "thermo_every": max(output_every, 10 * output_every),
        "snapshot_every": snapshot_every, "stages": stages,
    }
    return OedometerContext(template="oedometer.in.j2", geometry=geo, dt=dt, variables=variables,
                            steps_estimate=steps_est,
                            stage_labels={s["index"]: s["label"] for s in stages})


def render_pack(case: Case) -> DeckSet:
    ctx = pack_context(case)
    files = {"pack.in": ctx.render()}
    files.update({k: v for k, v in plate_meshes(ctx.geometry).items() if k != "top.stl"})
    return DeckSet(files, "pack.in")


def render_test(case: Case, packing_file: str = "packed.data",
                packed_zmax: float | None = None) -> DeckSet:
    ctx = test_context(case, packing_file, packed_zmax)
    files = {"oedometer.in": ctx.render()}
    files.update(plate_meshes(ctx.geometry))
    return DeckSet(files, "oedometer.in")
