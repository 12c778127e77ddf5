"""The packing friction (the study's mu_CA) to the lab's initial porosity.

The porosity at seating rises monotonically with the packing friction, but a small
packing scatters from seed to seed and friction to friction: secant steps on
porosity(mu) until the target is bracketed, then interpolation inside the bracket.
Each trial is one packing plus a short probe compression to just past seating, where
the initial porosity is taken.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from liggghts_oedo.case.schema import Case
from liggghts_oedo.inference.calibrate.objective import LabObjective
from liggghts_oedo.inference.calibrate.parameters import tidy

KEY = "packing.friction"
POROSITY_SLOPE = 0.05          # d porosity / d packing friction, first guess
POROSITY_SLOPE_RANGE = (0.02, 0.2)
MAX_FRICTION_STEP = 0.3


class PackingTrial(NamedTuple):
    """One packing friction tried and the initial porosity its specimen has."""
    packing_friction: float
    porosity: float
    pack_dir: Path


@dataclass
class PackingSearch:
    value: float
    porosity: float
    target: float
    trials: list[PackingTrial]
    case: Case
    pack_dir: Path


def search_packing_friction(objective: LabObjective, target: float, tol: float = 0.003,
                            max_packings: int = 4, first_porosity: float | None = None,
                            bounds=(0.0, 1.5), values: dict | None = None,
                            start: float | None = None, slope: float | None = None,
                            log=print) -> PackingSearch:
    """Packing friction whose specimen has the lab's initial porosity ``target``.

    ``values``: held in every trial (another way of packing the grains, e.g. another
    insertion cloud); ``first_porosity`` then does not apply. ``start``: the first
    friction tried instead of the case's, and ``slope``: the first guess of d porosity / d
    friction instead of POROSITY_SLOPE, both where earlier searches predict them (another
    strength of an effect that loosens the pour); ``first_porosity``, the porosity at the
    case's friction, does not apply with ``start``.

    Once the target is bracketed, linear interpolation between the two bracketing
    trials nearest it; before that, a step from the trial nearest the target with the
    slope fitted over the trials (first guess POROSITY_SLOPE), kept in
    POROSITY_SLOPE_RANGE, and the step kept below MAX_FRICTION_STEP. Each trial is a
    packing plus a probe compression to just past seating. Returns the trial nearest
    the target.
    """
    values = dict(values or {})
    base = objective.case.with_values(values) if values else objective.case
    mu0 = base[KEY]
    if values or start is not None:
        first_porosity = None
    if start is not None:
        mu0 = tidy(min(max(start, bounds[0]), bounds[1]))
    trials: list[PackingTrial] = []
    cases: list[Case] = []       # the case of each trial

    def trial(mu):
        mu = tidy(min(max(mu, bounds[0]), bounds[1]))
        ev = objective.evaluate_many([{**values, KEY: mu}], kind="probe")[0]
        n = float(ev.result.summary["initial_porosity"])
        trials.append(PackingTrial(mu, n, ev.pack_dir))
        cases.append(base.with_values({KEY: mu}))
        log(f"  packing friction {mu:.4g}: initial porosity {n:.4f} (lab {target:.4f})")

    if first_porosity is not None:
        trials.append(PackingTrial(mu0, first_porosity, objective.pack_dir))
        cases.append(base)
        log(f"  packing friction {mu0:.4g}: initial porosity {first_porosity:.4f} "
            f"(lab {target:.4f})")
    else:
        trial(mu0)
    while min(abs(t.porosity - target) for t in trials) > tol and len(trials) < max_packings:
        nxt = tidy(min(max(_next_friction(trials, target, slope), bounds[0]), bounds[1]))
        if any(math.isclose(nxt, t.packing_friction, abs_tol=1e-3) for t in trials):
            break
        trial(nxt)
    i = min(range(len(trials)), key=lambda j: abs(trials[j].porosity - target))
    best = trials[i]
    return PackingSearch(best.packing_friction, best.porosity, target, trials, cases[i],
                         Path(best.pack_dir))


def trial_slope(trials: list[PackingTrial]) -> float | None:
    """d porosity / d friction fitted over the trials, where their frictions spread over
    more than 0.05 (None otherwise), kept in POROSITY_SLOPE_RANGE."""
    mus = np.array([t.packing_friction for t in trials])
    if len(trials) < 2 or np.ptp(mus) <= 0.05:
        return None
    slope = float(np.polyfit(mus, [t.porosity for t in trials], 1)[0])
    return min(max(slope, POROSITY_SLOPE_RANGE[0]), POROSITY_SLOPE_RANGE[1])


def _next_friction(trials: list[PackingTrial], target: float,
                   first_slope: float | None = None) -> float:
    """Interpolation inside the bracket, else a slope step from the nearest trial (the
    trials' slope, else ``first_slope``, else POROSITY_SLOPE)."""
    below = [t for t in trials if t.porosity < target]
    above = [t for t in trials if t.porosity >= target]
    if below and above:
        m1, n1 = max(below, key=lambda t: t.porosity)[:2]
        m2, n2 = min(above, key=lambda t: t.porosity)[:2]
        return m1 + (target - n1) * (m2 - m1) / (n2 - n1) if n2 != n1 else 0.5 * (m1 + m2)
    slope = trial_slope(trials) or first_slope or POROSITY_SLOPE
    slope = min(max(slope, POROSITY_SLOPE_RANGE[0]), POROSITY_SLOPE_RANGE[1])
    mu_n, n_n = min(trials, key=lambda t: abs(t.porosity - target))[:2]
    step = (target - n_n) / slope
    return mu_n + max(-MAX_FRICTION_STEP, min(MAX_FRICTION_STEP, step))
