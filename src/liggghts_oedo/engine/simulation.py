"""Case -> packing run -> compression run -> analysed result.

``pack`` and ``compress`` each produce a run directory in a RunStore; the
packing is keyed by what defines a packing only, so one packing serves every
compression that differs in moduli, friction, contact model or protocol.
``analyse`` turns a finished compression into the curve and the summary.
"""
from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import math
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo import effects
from liggghts_oedo.analysis.compression import analyse_compression
from liggghts_oedo.analysis.curve import constrained_modulus, oedometer_curve
from liggghts_oedo.analysis.energy import energy_balance
from liggghts_oedo.analysis.overlap import (
    OVERLAP_LIMIT,
    overlap_summary,
    relative_overlaps,
)
from liggghts_oedo.analysis.parse import (
    PACK_COLUMNS,
    TEST_COLUMNS,
    iter_dump,
    parse_marker_fields,
    parse_table,
    read_data_file,
)
from liggghts_oedo.analysis.permeability import kozeny_carman, void_ratio
from liggghts_oedo.analysis.porosity import window_porosity
from liggghts_oedo.case.schema import Case, Stage
from liggghts_oedo.core.errors import InvalidRunError, LiggghtsError
from liggghts_oedo.core.templating import templates_dir
from liggghts_oedo.core.version import __version__
from liggghts_oedo.decks.context import (
    geometry,
    model,
    pack_context,
    render_pack,
    render_test,
    test_context,
)
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.engine.runner import Profile, Progress, RunStore, execute

KE_EXPLOSION_FACTOR = 1e4   # kinetic energy above this x (pack weight x d) is an explosion


def templates_version() -> str:
    """Hash of what renders and drives the decks: the templates, and the scripts a deck
    runs mid-run (the crushing step), so an edit of either re-keys the runs."""
    h = hashlib.sha256()
    for p in sorted(templates_dir().rglob("*.j2")) + sorted(effects.ENGINE_SCRIPTS):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def machine_paths() -> dict:
    """Where this install keeps what a deck runs (the Python, the engine scripts) -> a
    token: the same run made from another checkout or venv is the same run (the scripts'
    bytes key it through templates_version)."""
    paths = {str(p): p.name for p in effects.ENGINE_SCRIPTS}
    paths[sys.executable] = "<python>"
    return dict(sorted(paths.items(), key=lambda kv: -len(kv[0])))


def _files_hash(files: dict) -> str:
    """Hash of deck files as LIGGGHTS reads them: comment lines (which name the case)
    do not count, so two cases with one packing share it; nor does the processor grid,
    which like the number of ranks (not in the hash either) changes how the work is
    split, not the run; nor where this install keeps the Python and scripts a deck runs
    (:func:`machine_paths`)."""
    h = hashlib.sha256()
    paths = machine_paths()
    for name in sorted(files):
        text = files[name]
        if isinstance(text, bytes):
            text = text.decode("utf-8", errors="replace")
        for path, token in paths.items():
            text = text.replace(path, token)
        body = "\n".join(l for l in text.splitlines()
                         if not l.lstrip().startswith(("#", "processors ")))
        h.update(name.encode())
        h.update(body.encode())
    return h.hexdigest()[:16]


def pack_definition(case: Case) -> dict:
    """What defines a packing: its case keys, and the decks LIGGGHTS will read (so a
    change in the code that renders them re-keys the run, not only a template edit)."""
    return {"kind": "pack", "case": case.packing_definition(), "templates": templates_version(),
            "decks": _files_hash(render_pack(case).files)}


def test_definition(case: Case, pack_dir: Path) -> dict:
    d = case.definition()
    d["effects"] = {k: v for k, v in d["effects"].items() if CATALOGUE[k].needs_dem}
    done = Path(pack_dir) / "done.json"
    zmax = json.loads(done.read_text())["zmax_m"] if done.exists() else None
    return {"kind": "test", "packing": Path(pack_dir).name, "case": d,
            "templates": templates_version(),
            "decks": _files_hash(render_test(case, packed_zmax=zmax).files)}


def parallel_insertion_band(case: Case, ranks: int) -> float:
    """Fraction of the cross-section LIGGGHTS' insert/pack leaves empty at ``ranks``
    ranks: it rejects a position closer than the particle's radius to a sub-domain
    border (fix_insert_pack.cpp, ``dist_subbox_borders(pos) < rbound``), a band of
    2 r_max on each cut of the ``* * 1`` grid, whose px x py = ranks has the fewest cuts
    (LIGGGHTS picks it for a square box): large in a narrow ring, small in a wide one."""
    px = max(p for p in range(1, int(math.isqrt(ranks)) + 1) if ranks % p == 0)
    cuts = px - 1 + ranks // px - 1
    D = case["specimen.cell_diameter"]
    return min(1.0, cuts * 2 * case.psd.d.max() / 2 * D / (math.pi * D * D / 4))


def pack(case: Case, store: RunStore | None = None, profile: Profile | None = None,
         progress: bool | None = None) -> Path:
    store = store or RunStore()
    ctx = pack_context(case)

    def build(d: Path) -> dict:
        render_pack(case).write(d)
        bar = Progress(f"pack {case.name}", ctx.max_settle_steps / 3, enabled=progress)
        info = execute(d, "pack.in", profile, bar)
        counts = {}
        for text in info.marker("OEDO_INSERTED"):
            f = text.split()   # type T n of N
            counts[int(f[1])] = (int(f[2]), int(f[4]))
        short = {t: c for t, c in counts.items() if c[0] < c[1]}
        if short:
            fraction = case["packing.insertion_volume_fraction"]
            hint = f"lower packing.insertion_volume_fraction (now {fraction:g})"
            ranks = (profile or Profile()).np
            if ranks > 1:
                band = parallel_insertion_band(case, ranks)
                hint += (f": at --np {ranks} each rank inserts only at least a radius away "
                         f"from the cuts between ranks, {band:.0%} of this cell's cross-"
                         f"section, so try {fraction * (1 - band):.2g}, or pack at --np 1 "
                         "(the packing is reused by tests at any --np)")
            raise LiggghtsError(
                "insertion placed fewer particles than asked: " + ", ".join(
                    f"class {t}: {a} of {b}" for t, (a, b) in short.items()) +
                f"; {hint}, or raise specimen.cell_height", d)
        table = parse_table(d / "pack_table.txt", PACK_COLUMNS)
        if not np.all(np.isfinite(table["kinetic_energy_J"])):
            raise LiggghtsError("kinetic energy became non-finite while packing: the packing "
                                "timestep or modulus is wrong", d)
        settled = parse_marker_fields(info.marker("OEDO_SETTLED")[-1])
        quiet = table[table["step"] > settled["step"] - ctx.quiet_steps]
        n = int(settled["particles"])
        if n != sum(c[0] for c in counts.values()):
            raise LiggghtsError(f"particles were lost while packing: {n} left of "
                                f"{sum(c[0] for c in counts.values())}", d)
        return {"particles": n, "class_counts": {str(k): v[0] for k, v in counts.items()},
                "settle_time_s": settled["time"], "settle_steps": int(settled["step"]),
                "kinetic_ratio": settled["ke_ratio"], "zmax_m": settled["zmax_m"],
                "bottom_force_N": float(quiet["bottom_force_N"].mean()),
                "ring_force_N": float(quiet["ring_force_N"].mean()),
                "loop_time_s": info.loop_time_s, "wall_time_s": info.wall_time_s,
                "timestep_s": ctx.dt, "version": __version__}
    return store.run("pack", pack_definition(case), build)


def compress(case: Case, store: RunStore | None = None, profile: Profile | None = None,
             progress: bool | None = None, pack_dir: Path | None = None) -> Path:
    """Run the oedometer test of ``case`` (packing it first if needed)."""
    store = store or RunStore()
    pack_dir = pack_dir or pack(case, store, profile, progress)
    zmax = json.loads((pack_dir / "done.json").read_text())["zmax_m"]
    ctx = test_context(case, packed_zmax=zmax)

    def build(d: Path) -> dict:
        render_test(case, packed_zmax=zmax).write(d)
        shutil.copyfile(pack_dir / "packed.data", d / "packed.data")
        bar = Progress(f"test {case.name}", ctx.steps_estimate, enabled=progress,
                       stage_names=ctx.stage_labels)
        info = execute(d, "oedometer.in", profile, bar)
        table = parse_table(d / "test_table.txt", TEST_COLUMNS)
        check_test_table(table, case, d)
        return {"loop_time_s": info.loop_time_s, "wall_time_s": info.wall_time_s,
                "steps": int(table["step"].iloc[-1]), "timestep_s": ctx.dt,
                "warnings": info.warnings[:20], "packing": pack_dir.name,
                "stages_done": info.marker("OEDO_STAGE_DONE"), "version": __version__}
    return store.run("test", test_definition(case, pack_dir), build)


def check_test_table(table: pd.DataFrame, case: Case, d: Path):
    n0 = int(table["particles"].iloc[0])
    if (table["particles"] < n0).any():
        i = int(np.argmax(table["particles"].to_numpy() < n0))
        raise LiggghtsError(f"particles were lost at step {int(table['step'].iloc[i])}: "
                            f"{int(table['particles'].iloc[i])} of {n0} left "
                            "(timestep too large, or a gap in the walls)", d)
    ke = table["kinetic_energy_J"].to_numpy()
    if not np.all(np.isfinite(ke)):
        raise LiggghtsError("kinetic energy became non-finite: the run blew up", d)
    psd = case.psd
    m = case["particle.density"] * psd.mean_particle_volume()
    scale = n0 * m * 9.81 * psd.d.max()
    work = np.abs(table["top_force_N"].to_numpy()).max() * psd.d.max()
    if ke.max() > KE_EXPLOSION_FACTOR * max(scale, work):
        raise LiggghtsError(f"kinetic energy exploded (max {ke.max():.3g} J against a work "
                            f"scale of {max(scale, work):.3g} J): reduce the timestep", d)


ACCEPT_INVALID: contextvars.ContextVar[bool] = contextvars.ContextVar("accept_invalid",
                                                                    default=False)


@contextlib.contextmanager
def accepting_invalid_runs(accept: bool = True):
    """Within the block, judging or fitting with an invalid run warns instead of
    refusing (a command's ``--accept-invalid``)."""
    token = ACCEPT_INVALID.set(accept)
    try:
        yield
    finally:
        ACCEPT_INVALID.reset(token)


@dataclass
class Result:
    case: Case
    curve: pd.DataFrame
    summary: dict
    snapshots: pd.DataFrame      # window porosity at each particle snapshot
    run_dir: Path | None = None

    @property
    def valid(self) -> bool:
        """Whether the run passed its validity check (the energy gate)."""
        return bool(self.summary.get("valid", True))

    def require_valid(self, accept_invalid: bool | None = None) -> "Result":
        """The result itself when valid, or when invalid runs are accepted (said on
        stderr); else InvalidRunError, which names why and the option that accepts it.
        ``accept_invalid`` None: the command's policy (``accepting_invalid_runs``)."""
        if self.valid:
            return self
        reasons = self.summary["validity"]["reasons"]
        if not (ACCEPT_INVALID.get() if accept_invalid is None else accept_invalid):
            raise InvalidRunError(reasons, self.run_dir)
        print(f"liggghts-oedo: WARNING: using an INVALID run ({self.run_dir}): "
              + "; ".join(reasons), file=sys.stderr)
        return self


def stage_directions(case: Case) -> dict:
    dirs = {0: "load"}
    for i, s in enumerate(case.run_stages, start=1):
        dirs[i] = s.direction
    return dirs


def window_table(case: Case, run_dir: Path, table: pd.DataFrame) -> pd.DataFrame:
    """Porosity inside the central measurement cylinder at each snapshot."""
    geo = geometry(case)
    dmax = case.psd.d.max()
    m = case["analysis.window_margin"] * dmax
    Rw = geo.radius - m
    rows = []
    steps = table["step"].to_numpy()
    z = table["plate_z_m"].to_numpy()
    path = Path(run_dir) / "snapshots.dump"
    if not path.exists():
        return pd.DataFrame(columns=["step", "plate_z_m", "porosity_window"])
    for snap in iter_dump(path):
        zt = float(np.interp(snap.step, steps, z))
        z1, z2 = m, zt - m
        if Rw <= dmax or z2 - z1 < dmax:
            continue
        rows.append({"step": snap.step, "plate_z_m": zt,
                     "porosity_window": window_porosity(snap.xyz, snap.radius, Rw, z1, z2)})
    return pd.DataFrame(rows)


def curve_of_table(case: Case, table: pd.DataFrame, atoms) -> tuple[pd.DataFrame, dict]:
    """(the oedometer curve, the seating facts) of a test table: the case's cell, stages
    and seating stress, the packing's (``atoms``, packed.data) solid volume."""
    geo = geometry(case)
    return oedometer_curve(
        table, area=geo.area, solid_volume=float(np.sum(4 / 3 * np.pi * atoms.radius ** 3)),
        specific_surface=case.psd.specific_surface(),
        seating_stress=case["test.seating_stress"], stage_directions=stage_directions(case),
        kc_constant=case["analysis.kozeny_carman_constant"], ring_radius=geo.radius)


def analyse(case: Case, run_dir: Path, pack_dir: Path | None = None) -> Result:
    run_dir = Path(run_dir)
    done = json.loads((run_dir / "done.json").read_text()) if (run_dir / "done.json").exists() else {}
    if pack_dir is None and done.get("packing"):
        pack_dir = run_dir.parent / done["packing"]
    table = parse_table(run_dir / "test_table.txt", TEST_COLUMNS)
    geo = geometry(case)
    atoms = read_data_file(run_dir / "packed.data")
    S0 = case.psd.specific_surface()
    C = case["analysis.kozeny_carman_constant"]
    curve, seating = curve_of_table(case, table, atoms)
    curve.attrs["run_dir"] = str(run_dir)   # effects' postprocess may read their own outputs
    whole = curve      # the whole run, a prelude included: what the energy gate checks
    for name, params in case.effects.items():
        eff = CATALOGUE[name]
        if eff.postprocess is not None:
            curve = eff.postprocess(curve, case, params)
    win = window_table(case, run_dir, table)
    if len(win) >= 2:
        curve["porosity_window"] = np.interp(curve["step"], win["step"], win["porosity_window"],
                                             left=np.nan, right=np.nan)
        curve["permeability_window_m2"] = kozeny_carman(void_ratio(curve["porosity_window"]), S0, C)
    summary = summarise(case, curve, seating, win, atoms, done, pack_dir)
    energy = energy_balance(whole, area=geo.area, specimen_mass=summary["pack_weight_N"] / 9.81,
                            plate_speed=case.plate_speed, stage_labels=stage_labels(case))
    overlap = stage_end_overlaps(case, run_dir, table)
    summary.update({"energy": energy.to_dict(), "overlap": overlap,
                    "validity": validity(energy, overlap)})
    summary["valid"] = summary["validity"]["valid"]
    return Result(case, curve, summary, win, run_dir)


def quasi_static(case: Case, curve: pd.DataFrame) -> dict:
    """Inertial number and top-bottom balance (the energy gate is ``energy``)."""
    psd = case.psd
    d = float(np.sum(psd.w * psd.d))
    rho = case["particle.density"]
    v = case.plate_speed
    H = curve["plate_z_m"].to_numpy()
    s = np.clip(curve["axial_stress_MPa"].to_numpy() * 1e6, 1.0, None)
    rate = v / H
    inertial = rate * d * np.sqrt(rho / s)
    above = s > 0.1 * s.max()
    top = curve["axial_stress_MPa"].to_numpy()
    bot = curve["bottom_stress_MPa"].to_numpy()
    return {
        "inertial_number_max": float(inertial.max()),
        "inertial_number_at_max_stress": float(inertial[np.argmax(s)]),
        "top_bottom_imbalance_median": (float(np.median(np.abs(top[above] - bot[above]) / top[above]))
                                        if above.any() else None),
    }


def stage_labels(case: Case) -> dict:
    """Stage number -> its words, as the deck numbers them (0 is the seating stage)."""
    return {0: "seating: " + Stage("load", case["test.seating_stress"], "stress").label(),
            **{i: s.label() for i, s in enumerate(case.run_stages, start=1)}}


def stage_end_overlaps(case: Case, run_dir: Path, table: pd.DataFrame) -> dict:
    """The largest relative contact overlap over the stage-end snapshots (the deck
    writes one at each stage's target, so the peak stress is among them)."""
    geo = geometry(case)
    best: dict = {}
    for path in sorted(Path(run_dir).glob("stage_end_*.dump")):
        for snap in iter_dump(path):
            top = float(np.interp(snap.step, table["step"], table["plate_z_m"]))
            s = overlap_summary(relative_overlaps(snap.xyz, snap.radius, geo.radius, top))
            if not best or s["max"] > best["max"]:
                best = {**s, "stage": int(path.stem.rsplit("_", 1)[1])}
    if best:
        best["limit"] = OVERLAP_LIMIT
        best["beyond_contact_model"] = best["p99"] > OVERLAP_LIMIT
    return best


def lateral_summary(curve: pd.DataFrame, k0) -> dict:
    """K0 on the virgin loading branch (the compression analysis's, over the modulus
    range) and at the peak, with the lateral stress there."""
    if "K0" not in curve or k0 is None:
        return {}
    peak = int(np.argmax(curve["axial_stress_MPa"].to_numpy()))
    return {"K0_virgin": k0.virgin_mean, "K0_range_MPa": list(k0.range_MPa),
            "K0_at_peak": float(curve["K0"].iloc[peak]),
            "lateral_stress_at_peak_MPa": float(curve["lateral_stress_MPa"].iloc[peak])}


def validity(energy, overlap: dict) -> dict:
    """The run's verdict: invalid when the energy gate fails; a contact overlap past
    what the contact law represents is a warning (the curve is the model's, but the
    model is outside its range)."""
    warnings = []
    if overlap.get("beyond_contact_model"):
        warnings.append(f"one contact in a hundred overlaps by more than {overlap['p99']:.3f} "
                        f"of a radius (stage {overlap['stage']}), past {OVERLAP_LIMIT:g}: the "
                        "small-overlap contact law no longer represents those grains (they "
                        "would flatten, yield or crush: see the effect catalogue)")
    return {"valid": bool(energy.valid), "reasons": [] if energy.valid else [energy.describe()],
            "warnings": warnings}


def _porosity_facts(curve: pd.DataFrame) -> dict:
    """Porosity, void ratio and permeability at the start and the end of the test."""
    n0, n1 = float(curve["porosity"].iloc[0]), float(curve["porosity"].iloc[-1])
    k0, k1 = float(curve["permeability_m2"].iloc[0]), float(curve["permeability_m2"].iloc[-1])
    return {"initial_porosity": n0, "final_porosity": n1,
            "initial_void_ratio": n0 / (1 - n0), "final_void_ratio": n1 / (1 - n1),
            "initial_permeability_m2": k0, "final_permeability_m2": k1,
            "permeability_reduction_percent": 100 * (1 - k1 / k0)}


def _curve_max(curve: pd.DataFrame, column: str) -> float | None:
    return float(np.nanmax(curve[column])) if column in curve else None


def _timestep_facts(case: Case, curve: pd.DataFrame, done: dict) -> dict:
    """The timestep and its largest fractions of the critical times during the test
    (the Hertz time shortens as overlaps grow: its largest fraction is at the peak).
    LIGGGHTS' check knows only Hertz: for a law stiffer than Hertz at every overlap
    (EEPA's unloading) both fractions grow by the square root of that factor."""
    stiffening = math.sqrt(model(case, "test", geometry(case)).materials.hertz_stiffening)

    def fraction(column):
        v = _curve_max(curve, column)
        return None if v is None else v * stiffening
    return {"timestep_s": done.get("timestep_s"),
            "timestep_rayleigh_fraction": fraction("dt_rayleigh_fraction"),
            "timestep_hertz_fraction_max": fraction("dt_hertz_fraction")}


def _window_facts(case: Case, win: pd.DataFrame) -> dict:
    """Porosity inside the measurement window at the first and the last snapshot."""
    w0, w1 = float(win["porosity_window"].iloc[0]), float(win["porosity_window"].iloc[-1])
    return {"initial_porosity": w0, "final_porosity": w1, "snapshots": int(len(win)),
            "margin_diameters": case["analysis.window_margin"]}


def summarise(case, curve, seating, win, atoms, done, pack_dir) -> dict:
    """The run's summary (summary.json): specimen, porosity, stiffness, timestep, costs."""
    lo, hi = case["analysis.modulus_stress_range"]
    M = constrained_modulus(curve, lo, hi)
    compression = analyse_compression(curve, modulus_range=(lo, hi))
    pack_facts = {}
    if pack_dir is not None and (Path(pack_dir) / "done.json").exists():
        pack_facts = json.loads((Path(pack_dir) / "done.json").read_text())
    weight = float(np.sum(4 / 3 * np.pi * atoms.radius ** 3 * atoms.extra["density"])) * 9.81
    out = {
        "case": case.name,
        "particle_count": int(len(atoms.id)),
        "class_counts": {str(t): int(np.sum(atoms.type == t)) for t in np.unique(atoms.type)},
        "psd": case.psd.metrics(),
        "seating": seating,
        **_porosity_facts(curve),
        "max_axial_stress_MPa": float(curve["axial_stress_MPa"].max()),
        "max_axial_strain": float(curve["axial_strain"].max()),
        "constrained_modulus": M,
        "constrained_modulus_MPa": M["secant_MPa"],
        "quasi_static": quasi_static(case, curve),
        "lateral": lateral_summary(curve, compression.K0),
        **_timestep_facts(case, curve, done),
        "packing": {k: pack_facts.get(k) for k in ("settle_time_s", "settle_steps",
                                                   "bottom_force_N", "loop_time_s")},
        "pack_weight_N": weight,
        "run_time_s": {"packing_loop": pack_facts.get("loop_time_s"),
                       "test_loop": done.get("loop_time_s"),
                       "test_wall": done.get("wall_time_s")},
        "steps": done.get("steps"),
        "compression": compression.to_json(),
    }
    if len(win):
        out["window"] = _window_facts(case, win)
    return out


def run_case(case: Case, store: RunStore | None = None, profile: Profile | None = None,
             progress: bool | None = None) -> Result:
    store = store or RunStore()
    t0 = time.time()
    pack_dir = pack(case, store, profile, progress)
    test_dir = compress(case, store, profile, progress, pack_dir=pack_dir)
    res = analyse(case, test_dir, pack_dir)
    res.summary["run_time_s"]["this_call_wall"] = time.time() - t0
    return res
