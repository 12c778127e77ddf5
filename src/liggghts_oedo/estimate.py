"""Cost estimate before a run: particles, steps, core-hours."""
from __future__ import annotations

from dataclasses import dataclass

from .case import Case
from .decks import pack_context, test_context
from .errors import OedoError

# Measured on this kind of machine (bench/): particle-steps per second per core.
THROUGHPUT_TEST = 4.0e6
THROUGHPUT_PACK = 5.0e6


@dataclass
class CostEstimate:
    particles: int
    pack_steps: float
    test_steps: float
    np: int

    @property
    def core_hours(self) -> float:
        return (self.particles * (self.pack_steps / THROUGHPUT_PACK +
                                  self.test_steps / THROUGHPUT_TEST)) / 3600

    def describe(self) -> str:
        h = self.core_hours
        return (f"cost estimate: {self.particles:,} particles, ~{self.pack_steps:,.0f} packing "
                f"steps (upper bound) + ~{self.test_steps:,.0f} test steps; about {h:.2f} "
                f"core-hours, {h / max(1, self.np):.2f} h on {self.np} core(s) "
                f"(at {THROUGHPUT_TEST/1e6:g}M particle-steps/s/core)")


def cost_estimate(case: Case, profile=None) -> CostEstimate:
    p = pack_context(case)
    t = test_context(case)
    # settling usually ends well before its limit: count a third of it
    pack_steps = p["settle"]["max_chunks"] * p["settle"]["chunk"] / 3
    return CostEstimate(p["n_particles"], pack_steps, t["_steps_estimate"],
                        getattr(profile, "np", 1) or 1)


def confirm_cost(case: Case, profile, yes: bool, budget_hours: float):
    est = cost_estimate(case, profile)
    print(est.describe())
    if est.core_hours > budget_hours and not yes:
        raise OedoError(f"the estimate ({est.core_hours:.1f} core-hours) is over the budget of "
                        f"{budget_hours:g} core-hours: rerun with --yes (or --budget-hours)")
