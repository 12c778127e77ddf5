"""A calibration's outcome: the calibrated case, the errors, how the searches went."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.format import quantity
from liggghts_oedo.inference.calibrate.general import NMResult
from liggghts_oedo.inference.calibrate.modulus import SearchResult
from liggghts_oedo.inference.calibrate.objective import Evaluation
from liggghts_oedo.inference.calibrate.packing import PackingSearch


@dataclass(frozen=True)
class Sensitivity:
    """The error at -5 % and +5 % of a calibrated value (and at the value when
    predicted), and how it was found."""
    minus: float
    plus: float
    how: str
    at: float | None = None

    def to_json(self) -> dict:
        if self.at is None:
            return {"-5%": self.minus, "+5%": self.plus, "how": self.how}
        return {"-5%": self.minus, "0%": self.at, "+5%": self.plus, "how": self.how}

    def describe(self) -> str:
        return (f"; error at -5 %: {self.minus:.2%}, at +5 %: {self.plus:.2%}" +
                (f" (at the value {self.at:.2%})" if self.at is not None else "") +
                f" ({self.how})")


@dataclass
class Calibration:
    case: Case                       # calibrated case
    parameters: dict                 # key -> SI value (calibrated)
    error_before: float
    error_after: float
    before: Evaluation
    after: Evaluation
    runs: int                        # compressions (probes included)
    packings: int
    executed: int                    # of which LIGGGHTS actually ran (rest: run store)
    liggghts_wall_s: float
    wall_s: float
    sensitivity: dict[str, Sensitivity] = field(default_factory=dict)
    modulus: SearchResult | None = None
    packing: PackingSearch | None = None
    general: NMResult | None = None
    notes: list = field(default_factory=list)
    at_bound: dict = field(default_factory=dict)   # key -> "lower" | "upper": a bound
    lab_noise: float | None = None   # the lab's misfit against itself smoothed (lab.noise)
    intervals: dict = field(default_factory=dict)  # key -> interval.Interval
    identifiability: object = None   # identifiability.Identifiability (two or more searched)


    def to_json(self) -> dict:
        """The --json document: parameters (SI), intervals, error_before, error_after,
        noise_floor (the lab's own noise), runs, packings."""
        return {"parameters": {k: float(v) for k, v in self.parameters.items()},
                "intervals": {k: iv.to_json() for k, iv in self.intervals.items()},
                "error_before": float(self.error_before), "error_after": float(self.error_after),
                "noise_floor": self.lab_noise,
                "runs": int(self.runs), "packings": int(self.packings)}

    def report(self) -> dict:
        """The --json document with the runs, the searches' steps and the comparisons."""
        d = self.to_json()
        d.update({
            "compressions_executed": self.executed, "liggghts_wall_s": self.liggghts_wall_s,
            "wall_s": self.wall_s,
            "sensitivity": {k: s.to_json() for k, s in self.sensitivity.items()},
            "notes": self.notes, "at_bound": dict(self.at_bound), "lab_noise": self.lab_noise,
            "identifiability": (self.identifiability.to_json() if self.identifiability
                                else None),
            "before": _run_json(self.before),
            "after": _run_json(self.after)})
        if self.modulus:
            d["modulus_search"] = _modulus_json(self.modulus)
        if self.packing:
            p = self.packing
            d["packing_friction_search"] = {"value": p.value, "porosity": p.porosity,
                                            "target": p.target,
                                            "trials": [{"packing_friction": t.packing_friction,
                                                        "porosity": t.porosity}
                                                       for t in p.trials]}
        return d

    def describe(self) -> str:
        lines = [(f"error before {self.error_before:.2%}, after {self.error_after:.2%} "
                  "(fraction of the lab stress range; see compare)")]
        tb, ta = self.before.comparison.toe_corrected_error, self.after.comparison.toe_corrected_error
        if tb is not None and ta is not None:
            lines.append(f"  toe-corrected (the model's seating toe mapped onto the lab's): "
                         f"before {tb:.2%}, after {ta:.2%}")
        for k, v in self.parameters.items():
            side = self.at_bound.get(k)
            if side is not None:   # the search stopped there: no estimate, no uncertainty
                lines.append(f"  {k} {'<=' if side == 'lower' else '>='} "
                             f"{quantity(k, v, digits=5)}: the {side} search bound, a bound "
                             "and not an estimate")
                continue
            s = self.sensitivity.get(k)
            lines.append(f"  {k} = {quantity(k, v, digits=5)}" + (s.describe() if s else ""))
            if k in self.intervals:
                lines.append("    " + self.intervals[k].describe(
                    lambda x, k=k: quantity(k, x, digits=3)))
        if self.modulus and len(self.modulus.estimates) > 1 and self.modulus.key not in self.at_bound:
            key, est = self.modulus.key, np.array(self.modulus.estimates)
            lines.append(f"  per-run estimates of {key}: "
                         + ", ".join(quantity(key, x, digits=5) for x in est) +
                         f" (scatter {np.std(est, ddof=1) / est.mean():.1%} between runs on "
                         "its one packing: "
                         + ("the interval above holds the packings' scatter)"
                            if key in self.intervals else
                            "the packing-to-packing and fabric scatter is not in it)"))
        if self.identifiability is not None:
            lines += ["  " + x for x in self.identifiability.describe(
                lambda k, v: quantity(k, v, digits=3))]
        if self.packing:
            p = self.packing
            lines.append(f"  initial porosity {p.porosity:.4f} (lab {p.target:.4f}) with packing "
                         f"friction {p.value:.4g} after {len(p.trials)} trial(s)")
        lines.append(f"  {self.runs} compressions ({self.executed} run by LIGGGHTS, the rest found "
                     f"in the run store), {self.packings} packing(s); LIGGGHTS wall time "
                     f"{self.liggghts_wall_s:.0f} s, total {self.wall_s:.0f} s")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _run_json(ev: Evaluation) -> dict:
    return {"values": ev.values, "run_dir": str(ev.run_dir),
            "comparison": ev.comparison.to_json(),
            "toe_corrected_error": ev.comparison.toe_corrected_error}


def _modulus_json(m: SearchResult) -> dict:
    scatter = (float(np.std(m.estimates, ddof=1) / np.mean(m.estimates))
               if len(m.estimates) > 1 else None)
    return {"key": m.key, "value": m.value, "converged": m.converged,
            "surrogate_minimum": m.surrogate_value, "surrogate_error": m.surrogate_error,
            "per_run_estimates": m.estimates,
            "per_run_estimate_errors": m.estimate_errors,
            "per_run_estimate_scatter": scatter,
            "runs": [{"value": e.values[m.key], "error": e.error, "executed": e.executed}
                     for e in m.evaluations],
            "steps": [{"value": s.value, "why": s.why} for s in m.steps]}
