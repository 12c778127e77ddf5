"""wall_friction: friction between the particles and the ring and plates.

The particle-wall entries of ``coefficientFriction`` (the row and column of
the wall type, ring and plates alike) are set to the effect's coefficient in
the test deck. The effect overrides the case key ``wall.friction`` there; the
packing keeps ``wall.friction`` (so one packing serves runs with and without
the effect, and the effect describes the test, not the pouring).
"""
from __future__ import annotations

from liggghts_oedo.effects.catalogue import Effect, EffectContext, Param, register


def apply(ctx: EffectContext, case, params: dict) -> None:
    if ctx.phase != "test":
        return
    mat = ctx.materials
    w = mat.wall_type - 1
    mu = mat.friction
    mu[w, :] = params["friction"]
    mu[:, w] = params["friction"]


EFFECT = register(Effect(
    name="wall_friction",
    models="sliding friction between particles and the ring and plates (overrides wall.friction in the test)",
    signature="part of the load goes into the ring: bottom stress below top stress, a stiffer "
              "apparent loading and a wider unload-reload loop",
    parameters={
        "friction": Param("float", 0.3, 0.0, 1.5, off=0.0, doc="particle-wall sliding friction coefficient"),
    },
    materials=apply,
    # loop_width is left out: on another packing of the same case it moved the other way
    signature_features={"bottom_top_ratio": -1},
))
