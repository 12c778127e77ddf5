"""rolling_resistance: a rolling-friction torque (epsd2) standing for particle angularity.

Spheres roll too easily; angular grains interlock. LIGGGHTS' ``rolling_friction
epsd2`` (elastic-plastic spring-dashpot, rolling stiffness from the tangential
one, torque capped at mu_r R F_n) adds the resistance with one coefficient,
``coefficientRollingFriction``, for every type pair (walls included: an
angular grain resists rolling on a plate too). It acts in the packing as well
(``affects_packing``): angular grains pour looser, so the packing is redone. Grains that
do not roll carry a larger friction angle, and a K0 cell reads less lateral stress (Jaky's
K0 = 1 - sin phi').
"""
from __future__ import annotations

from liggghts_oedo.effects.catalogue import Effect, EffectContext, Param, register


def apply(ctx: EffectContext, case, params: dict) -> None:
    mat, c = ctx.materials, ctx.contact
    c.rolling = "epsd2"
    c.description += f"; rolling resistance epsd2 (mu_r = {params['coefficient']:g})"
    mat.extra["coefficientRollingFriction"] = ("peratomtypepair",
                                               mat.pair_table(params["coefficient"]))


EFFECT = register(Effect(
    name="rolling_resistance",
    models="resistance of angular grains to rolling, as an epsd2 rolling-friction torque",
    signature="looser packing (higher initial porosity), softer overall, a modulus that "
              "grows faster with stress, and a lower K0",
    parameters={
        "coefficient": Param("float", 0.1, 0.0, 0.5, off=0.0,
                             doc="rolling friction coefficient mu_r (torque <= mu_r R F_n)"),
    },
    affects_packing=True,
    materials=apply,
    signature_features={"initial_porosity": +1, "stiffness_growth": +1, "K0": -1},
))
