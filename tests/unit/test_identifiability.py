"""Flat directions and correlations of a multi-parameter fit, on error surfaces whose
answer is known."""
from __future__ import annotations

import math

import numpy as np
import pytest

from liggghts_oedo.inference.calibrate.identifiability import identifiability
from liggghts_oedo.inference.calibrate.parameters import Parameter

E = Parameter("particle.youngs_modulus", 5e9, 100e9, log=True)
MU = Parameter("particle.friction", 0.1, 1.0)
C = np.array([0.45, 0.55])


def runs(err2, n=14, spread=0.15, seed=3):
    """Points scattered about the minimum as a search leaves them, with their errors."""
    rng = np.random.default_rng(seed)
    U = C + rng.uniform(-spread, spread, size=(n, 2))
    U[0] = C
    pts = [{E.key: E.from_unit(u[0]), MU.key: MU.from_unit(u[1])} for u in U]
    return pts, [math.sqrt(err2(u - C)) for u in U]


def test_a_round_bowl_has_no_flat_direction_and_its_ranges_by_hand():
    """error^2 = 0.02^2 + a |du|^2: H = 2a, the error reaches 0.02 + floor at
    |du| = sqrt(((0.02 + f)^2 - 0.02^2) / a) along every axis; no correlation."""
    a, f = 0.05, 0.004
    pts, err = runs(lambda d: 0.02 ** 2 + a * d @ d)
    r = identifiability(pts, err, [E, MU], f)
    assert r.flat == []
    du = math.sqrt(((0.02 + f) ** 2 - 0.02 ** 2) / a)
    lo, hi = r.ranges[MU.key]
    assert lo == pytest.approx(MU.from_unit(C[1] - du), rel=1e-6)
    assert hi == pytest.approx(MU.from_unit(C[1] + du), rel=1e-6)
    assert r.ranges[E.key][1] / r.ranges[E.key][0] == pytest.approx(
        math.exp(2 * du * math.log(100 / 5)), rel=1e-6)
    assert abs(r.correlations[0][1]) < 1e-6


def test_a_valley_is_a_flat_direction_and_a_strong_correlation():
    """A stiffer modulus made up by a lower friction: error^2 rises steeply across the
    valley, (u1 + u2), and hardly along it, (u1 - u2)."""
    pts, err = runs(lambda d: 0.02 ** 2 + 0.2 * (d[0] + d[1]) ** 2 + 1e-4 * (d[0] - d[1]) ** 2)
    r = identifiability(pts, err, [E, MU], 0.004)
    [flat] = r.flat
    w = np.array([flat.weights[E.key], flat.weights[MU.key]])
    assert abs(w @ np.array([1, -1]) / math.sqrt(2)) == pytest.approx(1.0, abs=1e-6)
    assert r.correlations[0][1] == pytest.approx(-1.0, abs=0.01)
    text = "\n".join(r.describe(lambda k, v: f"{v:.3g}"))
    assert "not identifiable" in text and "are correlated (r = -1.00)" in text


def test_too_few_runs_claim_nothing():
    pts, err = runs(lambda d: 0.02 ** 2 + d @ d, n=6)
    assert identifiability(pts, err, [E, MU], 0.004) is None
    assert identifiability(pts[:1], err[:1], [E], 0.004) is None
