"""Estimate before a run: particles, steps, core-hours, and the contact overlaps its
peak stress asks of the contact law."""
from __future__ import annotations

from dataclasses import dataclass

from liggghts_oedo.analysis.overlap import OVERLAP_LIMIT, predicted_overlaps
from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.decks.context import pack_context, test_context

# Particle-steps per second per core (the figures behind them: bench/RESULTS.md).
THROUGHPUT_TEST = 4.0e6
THROUGHPUT_PACK = 5.0e6


@dataclass
class CostEstimate:
    particles: int
    pack_steps: float
    test_steps: float
    np: int
    peak_stress: float = 0.0            # Pa, the largest stress target
    overlap_p99: float | None = None    # predicted 99th-percentile overlap / radius there

    @property
    def core_hours(self) -> float:
        return (self.particles * (self.pack_steps / THROUGHPUT_PACK +
                                  self.test_steps / THROUGHPUT_TEST)) / 3600

    def describe(self) -> str:
        h = self.core_hours
        return (f"cost estimate: {self.particles:,} particles, ~{self.pack_steps:,.0f} packing "
                f"steps (upper bound) + ~{self.test_steps:,.0f} test steps; about {h:.2f} "
                f"core-hours, {h / max(1, self.np):.2f} h on {self.np} core(s) "
                f"(at {THROUGHPUT_TEST/1e6:g}M particle-steps/s/core)") + self.overlap_note()

    def overlap_note(self) -> str:
        """A warning line when the peak stress asks more of the contact law than it holds."""
        if self.overlap_p99 is None or self.overlap_p99 <= OVERLAP_LIMIT:
            return ""
        return (f"\nWARNING: at {self.peak_stress / 1e6:g} MPa one contact in a hundred is "
                f"predicted to overlap by about {self.overlap_p99:.2f} of a radius, past "
                f"{OVERLAP_LIMIT:g}: the small-overlap contact law will not represent those "
                "grains (real ones flatten, yield or crush; see contact_plasticity and "
                "particle_crushing); the run goes ahead and reports the overlaps it reached")


def cost_estimate(case: Case, profile=None) -> CostEstimate:
    p = pack_context(case)
    t = test_context(case)
    # settling usually ends well before its limit: count a third of it
    pack_steps = p.max_settle_steps / 3
    peak = max([s.target for s in case.run_stages if s.kind == "stress"], default=0.0)
    return CostEstimate(p.geometry.n_particles, pack_steps, t.steps_estimate,
                        getattr(profile, "np", 1) or 1, peak, predicted_p99(case, peak))


def predicted_p99(case: Case, stress: float) -> float | None:
    """The predicted 99th-percentile overlap of the smallest class at ``stress``."""
    if stress <= 0:
        return None
    d = float(case.psd.d.min())
    if case["contact.model"] == "linear":
        return predicted_overlaps(stress, d, case["contact.effective_modulus"], hertz=False)[1]
    E, nu = case["particle.youngs_modulus"], case["particle.poisson_ratio"]
    return predicted_overlaps(stress, d, E / (2 * (1 - nu ** 2)))[1]


def confirm_cost(case: Case, profile, yes: bool, budget_hours: float):
    est = cost_estimate(case, profile)
    print(est.describe())
    if est.core_hours > budget_hours and not yes:
        raise OedoError(f"the estimate ({est.core_hours:.1f} core-hours) is over the budget of "
                        f"{budget_hours:g} core-hours: rerun with --yes (or --budget-hours)")
