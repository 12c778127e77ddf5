"""What a multi-parameter fit can and cannot tell: flat directions and correlations.

The runs of the general search sample the error around its minimum. A quadratic fitted
to error^2 over the nearest of them, in the search's unit coordinates (log or linear
between the bounds), gives the local curvature H. Along an eigendirection v with
curvature lam the error rises by the noise floor f after a step
du = sqrt(2 ((e + f)^2 - e^2) / lam): a step longer than ``FLAT`` of the search range
means the lab cannot fix that combination of parameters. Each parameter's own range
(the others re-fitted) is the same step along H^-1's diagonal, and H^-1 normalised
gives their correlations.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from liggghts_oedo.core.format import short_name

FLAT = 0.25          # a direction free over a quarter of the search range is flat


@dataclass(frozen=True)
class Direction:
    weights: dict        # key -> component of the unit eigenvector (unit coordinates)
    step: float          # du at which the error rises by the floor (inf: no rise)
    flat: bool


@dataclass(frozen=True)
class Identifiability:
    keys: list
    ranges: dict         # key -> (lo, hi) SI: where the error stays within the floor
    correlations: list   # matrix, rows and columns in ``keys`` order
    directions: list     # Direction per eigenvector, the flattest first
    points: int          # runs the quadratic was fitted to
    floor: float

    @property
    def flat(self) -> list:
        return [d for d in self.directions if d.flat]

    def to_json(self) -> dict:
        return {"keys": self.keys, "ranges": {k: list(v) for k, v in self.ranges.items()},
                "correlations": self.correlations, "points": self.points, "floor": self.floor,
                "flat_directions": [d.weights for d in self.flat],
                "directions": [{"weights": d.weights, "step": d.step, "flat": d.flat}
                               for d in self.directions]}

    def describe(self, fmt) -> list[str]:
        lines = []
        for d in self.flat:
            combo = " ".join(f"{w:+.2f} {short_name(k)}" for k, w in d.weights.items()
                             if abs(w) >= 0.1)
            lines.append(f"not identifiable: along ({combo}) in the search's coordinates the "
                         f"error stays within the noise floor ({self.floor:.2%}) over "
                         + ("the whole search range" if not math.isfinite(d.step) else
                            f"{d.step:.0%} of the search range")
                         + ": the lab cannot tell these values apart")
        for k, (lo, hi) in self.ranges.items():
            lines.append(f"{k}: {fmt(k, lo)} to {fmt(k, hi)} keep the error within the floor "
                         "(the other parameters re-fitted)")
        for (i, a), (j, b) in itertools.combinations(enumerate(self.keys), 2):
            r = self.correlations[i][j]
            if abs(r) >= 0.8:
                lines.append(f"{a} and {b} are correlated (r = {r:+.2f}): a change of one "
                             "is largely made up by the other")
        return lines


def _design(U: np.ndarray) -> np.ndarray:
    """Columns 1, u_i, u_i u_j (i <= j) of a full quadratic."""
    n, k = U.shape
    cols = [np.ones(n)] + [U[:, i] for i in range(k)]
    cols += [U[:, i] * U[:, j] for i in range(k) for j in range(i, k)]
    return np.column_stack(cols)


def _hessian(coef: np.ndarray, k: int) -> np.ndarray:
    H = np.zeros((k, k))
    pos = 1 + k
    for i in range(k):
        for j in range(i, k):
            H[i, j] = H[j, i] = coef[pos] * (2.0 if i == j else 1.0)
            pos += 1
    return H


def identifiability(points: list[dict], errors: list[float], params: list,
                    floor: float) -> Identifiability | None:
    """From runs (values key -> SI, their errors) of a search over ``params``
    (parameters.Parameter), the floor in the errors' units. None when the runs are too
    few or too close together for a quadratic (then nothing is claimed)."""
    k = len(params)
    need = (k + 1) * (k + 2) // 2
    if k < 2 or len(points) < need + 1 or not floor > 0:
        return None
    U = np.array([[p.to_unit(v[p.key]) for p in params] for v in points])
    e = np.asarray(errors, float)
    order = np.argsort(e)[:max(need + 2, min(len(e), 3 * need))]
    U, e = U[order], e[order]
    A = _design(U - U[0])
    if np.linalg.matrix_rank(A) < A.shape[1]:
        return None
    coef, *_ = np.linalg.lstsq(A, e ** 2, rcond=None)
    H = _hessian(coef, k)
    e_best = float(e[0])
    rise = 2 * ((e_best + floor) ** 2 - e_best ** 2)
    lam, vec = np.linalg.eigh(H)
    directions = []
    for i in np.argsort(lam):
        step = math.sqrt(rise / lam[i]) if lam[i] > 0 else math.inf
        directions.append(Direction({p.key: float(vec[j, i]) for j, p in enumerate(params)},
                                    step, step > FLAT))
    keys = [p.key for p in params]
    ranges, corr = {}, [[float("nan")] * k for _ in range(k)]
    if lam.min() > 0:
        C = np.linalg.inv(H)
        for j, p in enumerate(params):
            du = math.sqrt(rise * C[j, j])
            u0 = float(U[0, j])
            ranges[p.key] = (p.from_unit(max(0.0, u0 - du)), p.from_unit(min(1.0, u0 + du)))
        s = np.sqrt(np.diag(C))
        corr = (C / np.outer(s, s)).tolist()
    return Identifiability(keys, ranges, corr, directions, len(e), floor)
