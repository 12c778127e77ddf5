"""The general search: Nelder-Mead over any numeric case keys and effect parameters.

The coordinates are scaled to [0, 1] between the bounds (log-scaled for moduli and
log-scale effect parameters), so one simplex step means as much along every axis.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from liggghts_oedo.inference.calibrate.objective import Evaluation, LabObjective
from liggghts_oedo.inference.calibrate.parameters import Parameter, tidy


@dataclass
class NMResult:
    values: dict
    error: float
    evaluations: list
    iterations: int


class _Errors:
    """The objective in scaled coordinates, each point run once, the runs counted."""

    def __init__(self, objective: LabObjective, params: list[Parameter], log):
        self.objective, self.params, self.log = objective, params, log
        self.seen: dict[tuple, Evaluation] = {}
        self.runs = 0

    def values(self, u) -> dict:
        return {p.key: tidy(p.from_unit(float(x))) for p, x in zip(self.params, u)}

    def first(self, simplex) -> list[float]:
        """The first simplex, evaluated as one parallel batch."""
        evs = self.objective.evaluate_many([self.values(u) for u in simplex])
        self.runs = len({_point(e.values) for e in evs})
        self.seen = {_point(e.values): e for e in evs}
        return [e.error for e in evs]

    def __call__(self, u) -> float:
        v = self.values(np.clip(u, 0, 1))
        k = _point(v)
        if k not in self.seen:
            self.seen[k] = self.objective.evaluate(v)
            self.runs += 1
            self.log("  " + ", ".join(f"{a} = {b:.4g}" for a, b in v.items()) +
                     f": error {self.seen[k].error:.2%}")
        return self.seen[k].error

    def at(self, u) -> Evaluation:
        return self.seen[_point(self.values(np.clip(u, 0, 1)))]


def _point(values: dict) -> tuple:
    return tuple(sorted(values.items()))


def nelder_mead(objective: LabObjective, params: list[Parameter], start: dict,
                max_runs: int = 30, xtol: float = 0.01, ftol: float = 0.002,
                step: float = 0.1, log=print) -> NMResult:
    """Nelder-Mead on u in [0, 1]^n (u = scaled log or linear coordinate).

    The first simplex (n + 1 points) is evaluated as one parallel batch; after
    that each iteration proposes one or two points. Stops when the simplex is
    smaller than xtol in u, the errors differ by less than ftol (absolute), or
    after max_runs compressions.
    """
    u0 = np.array([p.to_unit(start[p.key]) for p in params])
    simplex = [u0]
    for i in range(len(params)):
        u = u0.copy()
        u[i] = u[i] + step if u[i] + step <= 1 else u[i] - step
        simplex.append(u)
    F = _Errors(objective, params, log)
    f = F.first(simplex)
    it = 0
    while F.runs < max_runs:
        it += 1
        order = np.argsort(f)
        simplex = [simplex[i] for i in order]
        f = [f[i] for i in order]
        size = max(np.max(np.abs(s - simplex[0])) for s in simplex[1:])
        if size < xtol or f[-1] - f[0] < ftol:
            break
        _iterate(simplex, f, F, max_runs)
    best = F.at(simplex[int(np.argmin(f))])
    return NMResult(dict(best.values), best.error, list(F.seen.values()), it)


def _iterate(simplex: list, f: list, F: _Errors, max_runs: int):
    """One Nelder-Mead move of the worst point (simplex sorted by error), in place:
    reflection, expansion, contraction or a shrink towards the best."""
    centroid = np.mean(simplex[:-1], axis=0)
    xr = np.clip(centroid + (centroid - simplex[-1]), 0, 1)
    fr = F(xr)
    if fr < f[0]:
        xe = np.clip(centroid + 2 * (centroid - simplex[-1]), 0, 1)
        fe = F(xe) if F.runs < max_runs else np.inf
        simplex[-1], f[-1] = (xe, fe) if fe < fr else (xr, fr)
    elif fr < f[-2]:
        simplex[-1], f[-1] = xr, fr
    else:
        xc = np.clip(centroid + 0.5 * (simplex[-1] - centroid), 0, 1)
        fc = F(xc) if F.runs < max_runs else np.inf
        if fc < f[-1]:
            simplex[-1], f[-1] = xc, fc
        else:
            for i in range(1, len(simplex)):
                if F.runs >= max_runs:
                    break
                simplex[i] = simplex[0] + 0.5 * (simplex[i] - simplex[0])
                f[i] = F(simplex[i])
