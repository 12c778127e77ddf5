"""The interval of a calibrated modulus: how far another packing of the same grains would
put it.

The lab's specimen is one more packing of the grains: its fabric is unknown, and a modulus
fitted on any one model packing carries that packing's stiffness. So the calibrated value
is rerun on other packings, each given its own best modulus at fixed fabric from that one
run (the search's single-run estimate). The packings are other seeds, with the lab's
porosity matched as on the first, and the grains packed another way
(:func:`other_procedure`, the porosity matched again by the pour's friction): the lab's
specimen was made by neither, so the spread between procedures belongs in the
interval as much as the spread between seeds. With n packings and their spread s in
ln E, the truth lies in ln E_bar +- t(n-1) s sqrt(1 + 1/n) at the stated level: the
prediction interval of one more draw, as the lab's fabric is one more draw. It holds
fabric scatter only: a model that misses the lab beyond its noise is biased by more
than any scatter shows.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

from liggghts_oedo.core.errors import InvalidRunError
from liggghts_oedo.inference.calibrate.modulus import Surrogate
from liggghts_oedo.inference.calibrate.objective import Evaluation, LabObjective

LEVEL = 0.90
SEED_STEP = 1000     # the other packings' seeds: seed + 1000 k, the diagnosis's own


def other_procedure(case) -> dict:
    """The second way of packing the grains: an insertion cloud half as dense as the
    case's, so the grains fall from about twice as high (a denser cloud than the case's
    leaves particles uninserted near the random-insertion limit), with a seed of its own."""
    return {"packing.insertion_volume_fraction":
            round(case["packing.insertion_volume_fraction"] / 2, 4),
            "packing.seed": case["packing.seed"] + SEED_STEP // 2}


def interval_seeds(case, packings: int) -> list[dict]:
    """Values of the packings beyond the first (the diagnosis uses the same seeds, so the
    run store holds them for both)."""
    s0 = case["packing.seed"]
    return [{"packing.seed": s0 + SEED_STEP * (k + 1)} for k in range(packings - 1)]


@dataclass(frozen=True)
class PackingEstimate:
    seed: int
    initial_porosity: float
    estimate: float        # this packing's best modulus at fixed fabric (SI)
    error: float           # the error of its run at the calibrated value
    procedure: str = "the case's"   # how it was packed: the case's, or other_procedure's


@dataclass(frozen=True)
class Interval:
    key: str
    level: float
    low: float
    high: float
    centre: float          # geometric mean of the packings' estimates
    scatter: float         # standard deviation of ln E over the packings
    packings: list         # PackingEstimate per packing, the calibrated one first

    def to_json(self) -> dict:
        return {"level": self.level, "low": self.low, "high": self.high, "centre": self.centre,
                "ln_scatter": self.scatter, "packings": [asdict(p) for p in self.packings],
                "holds": "packing-to-packing scatter (other seeds"
                         + (", another packing procedure" if self.procedures > 1 else "")
                         + "); not model error"}

    @property
    def procedures(self) -> int:
        return len({p.procedure for p in self.packings})

    def describe(self, fmt) -> str:
        how = (f", packed {self.procedures} ways" if self.procedures > 1 else "")
        return (f"{self.level:.0%} interval {fmt(self.low)} to {fmt(self.high)} over "
                f"{len(self.packings)} packings{how} (their estimates "
                + ", ".join(fmt(p.estimate) + ("" if p.procedure == "the case's"
                                               else f" ({p.procedure})")
                            for p in self.packings)
                + f"; scatter {self.scatter:.1%}): where another packing of these grains, "
                "the lab's among them, puts the value")


def modulus_interval(objective: LabObjective, key: str, answer: Evaluation, exponent: float,
                     bounds: tuple, packings: int, procedures: dict | None = None,
                     level: float = LEVEL) -> Interval | None:
    """Rerun the calibrated value on ``packings - 1`` other seeds and on each of
    ``procedures`` ({label: the values that pack the grains that way}) and make the
    interval (None with one packing: a single fabric says nothing about the next one)."""
    procedures = procedures or {}
    if packings < 2 and not procedures:
        return None
    value = answer.values[key]
    batch = [("the case's", s) for s in interval_seeds(objective.case, packings)]
    batch += list(procedures.items())
    # None where a run failed the energy gate: no estimate from it
    others = objective.evaluate_each([{**answer.values, **v} for _, v in batch],
                                     failures=(InvalidRunError,))
    lo, hi = bounds
    ests = []
    for (how, _), ev in [(("the case's", {}), answer), *zip(batch, others)]:
        if ev is None:
            continue
        sur = Surrogate([ev.with_value(key, value)], key, exponent, objective.lab,
                        objective.modulus_range)
        est = value if ev is answer else sur.minimum(lo, hi, points=25)[0]
        ests.append(PackingEstimate(int(ev.result.case["packing.seed"]),
                                    float(ev.result.summary["initial_porosity"]), est, ev.error,
                                    how))
    return make_interval(key, ests, level) if len(ests) >= 2 else None


def make_interval(key: str, ests: list[PackingEstimate], level: float = LEVEL) -> Interval:
    """The prediction interval of one more packing from the packings' estimates."""
    x = np.log([p.estimate for p in ests])
    n = len(x)
    s = float(np.std(x, ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * s * math.sqrt(1 + 1 / n)
    m = float(x.mean())
    return Interval(key, level, math.exp(m - half), math.exp(m + half), math.exp(m), s, ests)
