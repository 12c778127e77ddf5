"""particle_crushing: particles break when their stress exceeds a size-dependent strength.

Weibull statistics: a particle of diameter d survives a mean stress sigma
with probability exp(-(d/d0)^3 (sigma/sigma0)^m), so larger particles are
weaker (characteristic strength ~ d^(-3/m)). After every stage chunk the
test deck dumps each particle's stress (``compute stress/atom``: stress x
volume; the mean stress is -(s_xx+s_yy+s_zz)/(3 V)), and crushing_step.py
(run by ``shell`` with this Python, standard library only) draws each
particle's strength from a hash of (seed, id, generation), so a run is
reproducible, and writes ``set atom ID diameter D`` lines that the deck
``include``s.

What a crushing event does (size loss with conserved mass): the particle
keeps its centre and shrinks to size_ratio x d, never below
min_size_ratio x its original size; the volume it loses becomes fragments
(diameter fragment_ratio x d) that are not simulated: they fall into the pores
and carry no load, which is what makes crushing soften the skeleton. They
stay in the solid: the porosity from the plate height still counts them
(mass conserved, so ``porosity`` and ``void_ratio`` are those of the whole
specimen), and the size distribution includes them, so fines fraction, Cu and
the specific surface evolve, and with it the Kozeny-Carman permeability
(``permeability_m2`` is rescaled by (S0_initial / S0_now)^2). The window
porosity from the particle snapshots sees only the simulated skeleton.

Limitations, stated: the stress of a particle touching the ring or a plate
misses its wall contacts (walls are not atoms), so those crush less; a
decision is taken once per output interval (test.output_strain_interval);
the timestep is set for the smallest size a particle can shrink to.

Post-processing adds to the curve: crushed_particles, fines_fraction, Cu,
d10_m, specific_surface_per_m (step-wise, from crushing_log.txt).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.core.templating import jinja_env
from liggghts_oedo.effects.catalogue import Effect, EffectContext, Param, register

SCRIPT = Path(__file__).with_name("crushing_step.py")
LOG_FILE = "crushing_log.txt"


def _fragment():
    return jinja_env().get_template("fragments/effects/particle_crushing.j2").module


def deck_parameters(params) -> dict:
    """The shell command line that runs crushing_step.py with the effect's parameters."""
    args = [sys.executable, "-I", str(SCRIPT), "crush.dump", "crush_cmds.txt",
            "--strength", f"{params['strength']:.10g}",
            "--reference-size", f"{params['reference_size']:.10g}",
            "--weibull-modulus", f"{params['weibull_modulus']:.10g}",
            "--size-ratio", f"{params['size_ratio']:.10g}",
            "--min-size-ratio", f"{params['min_size_ratio']:.10g}",
            "--fragment-ratio", f"{params['fragment_ratio']:.10g}",
            "--seed", str(int(params["seed"]))]
    return {"command": " ".join(args)}


def apply(ctx: EffectContext, case, params: dict) -> None:
    if ctx.phase != "test":
        return
    frag, p = _fragment(), deck_parameters(params)
    ctx.lines.extend(str(frag.setup(p)).splitlines())
    ctx.loop_lines.extend(str(frag.check(p)).splitlines())
    mat = ctx.materials
    mat.min_radius_factor = min(mat.min_radius_factor, params["min_size_ratio"])


LOG_COLUMNS = ("step", "crushed_total", "fines_fraction", "Cu", "d10_m", "specific_surface_per_m")


def read_log(path) -> pd.DataFrame:
    """The crushing step's own log (crushing_step.py): a header of names, then numbers."""
    log = pd.read_csv(path, sep=r"\s+")
    missing = [c for c in LOG_COLUMNS if c not in log]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}; found {list(log.columns)}")
    return log


def postprocess(curve, case, params):
    run_dir = curve.attrs.get("run_dir")
    path = Path(run_dir) / LOG_FILE if run_dir else None
    if path is None or not path.exists():
        return curve
    log = read_log(path)
    curve = curve.copy()
    steps = curve["step"].to_numpy()
    # the state after the last decision taken at or before each row
    idx = np.searchsorted(log["step"].to_numpy(), steps, side="right") - 1
    first = log.iloc[0]
    def column(name, before):
        v = log[name].to_numpy(float)[np.clip(idx, 0, None)]
        return np.where(idx >= 0, v, before)
    curve["crushed_particles"] = column("crushed_total", 0.0).astype(int)
    curve["fines_fraction"] = column("fines_fraction", 0.0)
    curve["Cu"] = column("Cu", first["Cu"])
    curve["d10_m"] = column("d10_m", first["d10_m"])
    s0 = column("specific_surface_per_m", first["specific_surface_per_m"])
    curve["specific_surface_per_m"] = s0
    curve["permeability_m2"] = curve["permeability_m2"] * (first["specific_surface_per_m"] / s0) ** 2
    return curve


EFFECT = register(Effect(
    name="particle_crushing",
    models="particle breakage at a size-dependent Weibull strength, as size loss with the "
           "fragments kept as unsimulated fines in the pores",
    signature="softening at high stress (stiffness grows less or falls with stress), more "
              "permanent strain and a stiff unload; fines rise, Cu grows, permeability falls "
              "faster than porosity alone explains",
    parameters={
        "strength": Param("pressure", 100e6, 1e6, 5e9, unit="MPa", log_scale=True, off=5e9,
                          lab_bounds=(1.0, 10.0),
                          doc="characteristic particle strength sigma0 at the reference size "
                              "(mean particle stress with 1/e survival); fitted against a "
                              "lab within 1-10 x its peak stress"),
        "weibull_modulus": Param("float", 5.0, 1.0, 30.0,
                                 doc="Weibull modulus m (scatter of strengths; size effect d^(-3/m))"),
        "reference_size": Param("length", 1e-3, 1e-6, 1.0, unit="mm", fit=False,
                                doc="size d0 at which sigma0 applies"),
        "size_ratio": Param("float", 0.8, 0.3, 0.98, fit=False,
                            doc="diameter after a crushing event over the diameter before"),
        "min_size_ratio": Param("float", 0.5, 0.1, 0.98, fit=False,
                                doc="comminution limit: smallest diameter over the original"),
        "fragment_ratio": Param("float", 0.1, 0.005, 0.9, fit=False,
                                doc="fragment diameter over the parent diameter (PSD, fines)"),
        "seed": Param("float", 1.0, 0.0, 2.0 ** 31, fit=False,
                      doc="seed of the per-particle strengths (whole number)"),
    },
    materials=apply,
    postprocess=postprocess,
    engine_scripts=(SCRIPT,),
    signature_features={"stiffness_growth": -1, "permanent_strain_ratio": +1,
                        "unload_stiffness_ratio": +1, "loop_width": +1},
))
