"""Where a candidate's runs go: its strength grid, the next strength predicted from the
runs so far, and the limits its runs stop at."""
from __future__ import annotations

import math

import numpy as np

from liggghts_oedo.case.schema import Case
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.inference.calibrate import make_parameter, tidy
from liggghts_oedo.inference.calibrate.packing import MAX_FRICTION_STEP, trial_slope
from liggghts_oedo.inference.diagnose.views import PROFILE_LOCAL
from liggghts_oedo.lab.format import STRAIN, STRESS, LabTest

GRID = (1 / 6, 1 / 2, 5 / 6)             # strengths tried, in [0, 1] scaled coordinates
STRAIN_LIMIT = 2.0                       # a candidate run stops at this x the lab's largest
MIN_STRAIN_LIMIT = 0.05                  # strain (but not below this): it missed the lab anyway


def _extrapolated(x, xs, ys):
    """Piecewise-linear interpolation through (xs, ys), continued beyond the ends along
    the end segments (constant with one point)."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    y = np.interp(x, xs, ys)
    if len(xs) >= 2:
        lo, hi = x < xs[0], x > xs[-1]
        y = np.where(lo, ys[0] + (x - xs[0]) * (ys[1] - ys[0]) / (xs[1] - xs[0]), y)
        y = np.where(hi, ys[-1] + (x - xs[-1]) * (ys[-1] - ys[-2]) / (xs[-1] - xs[-2]), y)
    return y


def _predicted_error2(us, e2, grid):
    """The squared curve error predicted on ``grid``: a least-squares parabola through
    the runs' (linear interpolation when it opens downward), at least a quarter of the
    smallest run's."""
    e2_hat = np.interp(grid, us, e2)
    if len(us) >= 3:
        a, b, c = np.polyfit(us, e2, 2)
        if a > 0:
            e2_hat = a * grid ** 2 + b * grid + c
    return np.maximum(e2_hat, 0.25 * e2.min())


def _predicted_feature_misses(rows, grid):
    """(the sum of the squared feature misses predicted on ``grid``, the number of
    features), each feature's miss interpolated linearly in strength (None when the runs
    show no feature)."""
    feats = sorted({k for r in rows for k in r[3]})
    if not feats:
        return None
    z2 = np.zeros_like(grid)
    for k in feats:
        at = {}
        for u, _, _, z in rows:
            if k in z and math.isfinite(z[k]):
                at.setdefault(u, []).append(z[k])
        uk = sorted(at)
        z2 += _extrapolated(grid, uk, [np.mean(at[u]) for u in uk]) ** 2
    return z2, len(feats)


def next_strength(rows, weight: float, spacing: float, min_move: float = 0.05,
                  points: int = 401, failed=(), min_gain: float = 0.0) -> list:
    """Where a candidate's next run goes, from its runs in one view: rows of (unit
    strength, error at the profiled modulus, the modulus the run was made at, {feature:
    miss in packing scatters}) -> [(unit strength, modulus)], or [] when the best lies on
    a run.

    The objective a candidate is chosen by, error^2 + weight x the mean squared feature
    miss, is predicted between and up to ``spacing`` beyond the runs from its parts, each
    where it is smooth: every feature miss interpolated linearly in strength (a feature
    an effect moves changes steadily with its strength, while reruns at one strength
    scatter in curve error) and the squared error by a least-squares parabola. The
    predicted minimum is run at the modulus the best run of the nearest strength was made
    at, unless it lies within ``min_move`` x ``spacing`` of a run: that run is the fit.
    The modulus moves no further here: each run's error is its profile's, and a profile's
    best modulus is no place to rerun where the effect's strain is not elastic.

    ``failed``: the unit strengths of runs that failed (a collapse short of the lab's
    stresses). A failure has no error to fit, and none is made up for it: it owns the
    strengths nearer to it than to any run that finished, and no run is asked there.

    ``min_gain``: the run is asked only where it promises to lower the objective (as an
    error, the square root of the prediction) by more than this below its prediction at
    the best of the runs' strengths: a smaller promise is a lottery ticket, whose outcome one
    run's scatter decides, not the strength."""
    rows = [r for r in rows if math.isfinite(r[1])]
    if not rows:
        return []
    best = {}                      # one error and modulus per strength: its best run's
    for u, err, E, _ in rows:
        if u not in best or err < best[u][0]:
            best[u] = (err, E)
    us = np.array(sorted(best))
    e2 = np.array([best[u][0] ** 2 for u in us])
    grid = np.linspace(max(0.0, us[0] - spacing), min(1.0, us[-1] + spacing), points)
    y = _predicted_error2(us, e2, grid)
    for uf in failed:
        y = np.where(np.abs(grid - uf) < np.min(np.abs(grid[:, None] - us[None, :]), axis=1),
                     np.inf, y)
    misses = _predicted_feature_misses(rows, grid)
    if misses is not None:
        z2, n = misses
        y = y + weight * z2 / n
    # a flat stretch (one run, or beyond the ends with no feature to extrapolate) says
    # nothing: of equal predictions, the one nearest the best run
    u_best = min(best, key=lambda v: best[v][0])
    top = float(np.max(y[np.isfinite(y)]))
    u = float(grid[int(np.argmin(y + 1e-12 * top * np.abs(grid - u_best)))])
    nearest = float(us[int(np.argmin(np.abs(us - u)))])
    if abs(nearest - u) <= min_move * spacing:
        return []
    at_runs = float(min(y[int(np.argmin(np.abs(grid - r)))] for r in us))
    if min_gain > 0 and math.sqrt(at_runs) - math.sqrt(float(np.min(y))) <= min_gain:
        return []
    return [(u, float(best[nearest][1]))]


def friction_guess(u: float, matched: dict, target: float) -> tuple[float | None, float | None]:
    """(the first packing friction to try at unit strength ``u``, the first guess of
    d porosity / d friction there) from the strengths already matched, ``matched``: unit
    strength -> its search's trials (:class:`.calibrate.packing.PackingTrial`); (None,
    None) with none.

    Each matched strength's friction for the ``target`` porosity is its trial nearest the
    target, moved along its trials' slope where they have one; friction and slope are
    interpolated linearly in strength, continued along the end segments, the friction no
    further than MAX_FRICTION_STEP from the nearest strength's: the friction that gives a
    porosity changes steadily with the strength of an effect that loosens the pour, so a
    round's strength between two matched ones starts near its answer instead of at the
    baseline's friction."""
    us, mus, sus, slopes = [], [], [], []
    for v in sorted(matched):
        trials = matched[v]
        if not trials:
            continue
        near = min(trials, key=lambda t: abs(t.porosity - target))
        s = trial_slope(trials)
        step = 0.0 if s is None else (target - near.porosity) / s
        us.append(v)
        mus.append(near.packing_friction + max(-MAX_FRICTION_STEP, min(MAX_FRICTION_STEP, step)))
        if s is not None:
            sus.append(v)
            slopes.append(s)
    if not us:
        return None, None
    mu = float(_extrapolated(u, us, mus))
    nearest = mus[int(np.argmin(np.abs(np.asarray(us) - u)))]
    mu = min(max(mu, nearest - MAX_FRICTION_STEP), nearest + MAX_FRICTION_STEP)
    slope = float(_extrapolated(u, sus, slopes)) if sus else None
    return mu, slope


def merged(pairs, within: float = 0.05, local: float = PROFILE_LOCAL) -> list:
    """[(unit strength, modulus)] with runs closer than ``within`` in unit strength and
    ``local`` in modulus merged into one (mean strength, geometric-mean modulus, within
    a profile's reach of both): the two views often ask for nearly the same run, and one
    realisation there serves both. Runs asked at moduli further apart stay two (one run
    between would serve neither)."""
    out = []
    for u, E in sorted(pairs):
        if out and u - out[-1][0][-1] < within and \
                max(E, *out[-1][1]) / min(E, *out[-1][1]) <= local:
            out[-1][0].append(u)
            out[-1][1].append(E)
        else:
            out.append(([u], [E]))
    return [(tidy(float(np.mean(us))), tidy(float(np.exp(np.mean(np.log(Es))))))
            for us, Es in out]


def with_strain_limit(case: Case, lab: LabTest) -> Case:
    """The case whose runs stop at STRAIN_LIMIT x the lab's largest strain (at least
    MIN_STRAIN_LIMIT), if that is below its own limit: a run that needs more strain to
    reach the lab's stresses misses it beyond any judging (and a collapse running on
    costs many plain runs) and is left out as a failure."""
    limit = tidy(max(MIN_STRAIN_LIMIT, STRAIN_LIMIT * float(lab.curve[STRAIN].max())))
    return case.with_values({"test.max_strain": limit}) if limit < case["test.max_strain"] \
        else case


def strength_parameter(name: str, base_case: Case, lab: LabTest):
    """(the case with the effect on, the key of its strength, the strength searched): a
    strength that scales with the load is searched where the lab's stresses can reveal
    it (Param.lab_bounds), not where the specimen collapses or nothing happens."""
    eff = CATALOGUE[name]
    pname = next(iter(eff.parameters))
    key = f"effects.{name}.{pname}"
    case = base_case.with_effect(name)
    peak = 1e6 * float(lab.curve[STRESS].max())
    return case, key, make_parameter(case, key, *eff.parameters[pname].bounds_for(peak))


def grid_values(par, key) -> list[dict]:
    """The strengths a candidate's grid runs (GRID, in the parameter's unit scale)."""
    return [{key: tidy(par.from_unit(u))} for u in GRID]
