"""The effect catalogue: what each effect renders, "off" renders nothing, effects
compose, bounds errors name the key, the crushing decision, the signature
features, add-effect; and real small runs (marker liggghts) in which each DEM
effect leaves its declared signature against the baseline on the same packing. (slow studies)"""


from __future__ import annotations

import pytest
from helpers.effects import case, run, two_sizes  # noqa: F401

from liggghts_oedo.decks.context import test_context as oedometer_context  # not a test
from liggghts_oedo.engine.runner import Profile
from liggghts_oedo.engine.simulation import (
    pack,
)

MM = 1e-3


@pytest.mark.liggghts
@pytest.mark.slow      # its own packing and two runs at a reduced timestep: about 1.5 min
def test_size_dependent_stiffness_stiffens_a_two_size_pack(engine_run, two_sizes):
    """Small grains stiffer than the large ones (d_ref = the large size): the pack
    unloads stiffer (the elastic part of the curve; the loading of this 500-particle
    two-size pack is dominated by rearrangements and moved either way). Both runs at
    the same timestep: this small pack is sensitive to it (measured: a 14 % smaller
    timestep moved the strain at 2 MPa by 30 %)."""
    case = two_sizes.with_values({"test.stages": ["load to 5 MPa", "unload to 1 MPa"]})
    on_case = case.with_effect("size_dependent_stiffness", {"exponent": 2.0,
                                                            "reference_size": 0.9 * MM})
    dt = oedometer_context(on_case).dt
    base_case = case.with_values({"timestep.value": dt})
    on_case = on_case.with_values({"timestep.value": dt})
    pack_dir = pack(case, engine_run.store, Profile(), progress=False)
    base, on = run(engine_run, base_case, pack_dir), run(engine_run, on_case, pack_dir)

    def unload_secant(curve):
        top = curve.loc[curve["axial_stress_MPa"].idxmax()]
        end = curve[curve["branch"] == "unload"].iloc[-1]
        return (top["axial_stress_MPa"] - end["axial_stress_MPa"]) / (top["axial_strain"] - end["axial_strain"])
    m_on, m_base = unload_secant(on.curve), unload_secant(base.curve)
    assert m_on > 1.15 * m_base, (m_on, m_base)
