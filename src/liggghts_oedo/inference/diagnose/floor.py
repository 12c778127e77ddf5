"""The noise floor: what no model can be asked to beat.

Two sources, both in the units of the headline error (RMS stress misfit at matched
strain over the lab stress range), each measured in both views:

- lab measurement noise ``sigma_lab``: the lab curve against its own smoothed self
  (Savitzky-Golay per branch), the error a perfect model would leave;
- packing scatter ``sigma_pack``: the calibrated baseline on other packings (other
  seeds), each given its own best modulus at fixed fabric (the calibration absorbs a
  stiffer or softer packing), pooled with the baseline's own reruns at nearby moduli (a
  rerun at another modulus rearranges otherwise: another realisation, at no extra
  cost); the misfit left between two realisations' curves is sqrt(2) sigma_pack.

The floor is ``sqrt(sigma_lab^2 + sigma_pack^2)``. The same packings give the scatter
of each curve feature, the scale a signature residual is measured in, and the spread of
the pair misfits gives the degrees of freedom a curve error holds (:func:`misfit_dof`).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from liggghts_oedo.effects.signatures import FEATURE_SCALES, curve_features
from liggghts_oedo.inference.diagnose.views import (
    E_KEY,
    PROFILE_LOCAL,
    VIEWS,
    curve_as_lab,
    profile_run,
)
from liggghts_oedo.lab.format import LabTest
from liggghts_oedo.lab.noise import lab_as_model, lab_noise  # noqa: F401


def realisation_scatter(evs, lab, exponent, pairs_within: float = 1.25) -> dict:
    """Profiled misfits between reruns of one packing at nearby moduli (within a
    factor ``pairs_within``), each run posing as the lab for the other: view ->
    list of misfits. A rerun at another modulus rearranges otherwise, and this is
    scatter a calibration meets even on the lab's own packing."""
    out = {v: [] for v in VIEWS}
    if exponent is None:
        return out
    for i, a in enumerate(evs):
        for b in evs[i + 1:]:
            Ea, Eb = a.values.get(E_KEY), b.values.get(E_KEY)
            if not Ea or not Eb or Ea == Eb or max(Ea, Eb) / min(Ea, Eb) > pairs_within \
                    or str(a.pack_dir) != str(b.pack_dir):
                continue
            for x, y in ((a, b), (b, a)):
                ref = curve_as_lab(x.result.curve, lab, "rerun")
                Ey = y.values[E_KEY]
                for v in VIEWS:
                    out[v].append(profile_run(y, ref, exponent, Ey, toe=(v == "toe"),
                                              span=(Ey / PROFILE_LOCAL, Ey * PROFILE_LOCAL))[1])
    return out


def against_run(runs: list, best_run, lab, exponent, E: float, label: str) -> dict:
    """view -> [(modulus, misfit)] of each of ``runs`` (other packings) profiled within
    PROFILE_LOCAL of E against ``best_run`` posing as the lab: how far another
    realisation of the same model lies from it."""
    ref = curve_as_lab(best_run.result.curve, lab, label)
    return {v: [profile_run(e, ref, exponent, E, toe=(v == "toe"),
                            span=(E / PROFILE_LOCAL, E * PROFILE_LOCAL)) for e in runs]
            for v in VIEWS}


def pair_rms(misfits) -> float:
    """The scatter of one realisation from misfits between pairs of them (0 for none)."""
    return float(np.sqrt(np.mean(np.square(misfits))) / math.sqrt(2)) if misfits else 0.0


def realisation_shapes(misfits, n_eff: float) -> float:
    """m: the independent shapes a realisation's misfit takes. A realisation misfit
    squared is sigma_pack^2 chi2_m / m, so m = 2 mean(d^2)^2 / var(d^2) over the pair
    misfits d; 1 with fewer than three, at most n_eff (the lab's independent points)."""
    d2 = np.square(np.asarray(misfits, dtype=float))
    m = 1.0
    if len(d2) >= 3 and np.var(d2, ddof=1) > 0:
        m = 2 * float(np.mean(d2)) ** 2 / float(np.var(d2, ddof=1))
    return float(min(max(m, 1.0), n_eff))


def misfit_dof(shapes: float, packing: float, lab: float, n_eff: float) -> float:
    """nu: the pieces of independent evidence a curve error holds, nu = floor^2 / s^2 with
    s^2 = sigma_pack^2 / m + sigma_lab^2 / n_eff, the variance of one piece: the packing's
    part of the misfit comes in m shapes, the lab noise's in n_eff points. The change of
    nu (error / floor)^2 between two models is then the change of a chi2."""
    s2 = packing ** 2 / shapes + lab ** 2 / n_eff
    return float((packing ** 2 + lab ** 2) / s2) if s2 > 0 else float(n_eff)


def feature_scales(curves) -> dict:
    """{feature: its scatter between the packings' curves}, at least half its default
    scale (the default alone with fewer than two curves showing it)."""
    feats = [curve_features(c) for c in curves]
    scales = {}
    for f, default in FEATURE_SCALES.items():
        vals = [x.get(f) for x in feats if x.get(f) is not None]
        spread = float(np.std(vals, ddof=1)) if len(vals) >= 2 else default
        scales[f] = max(spread, 0.5 * default)
    return scales


@dataclass(frozen=True)
class NullModel:
    """What noise alone does to the information criterion of a model without the effect:
    in each view the curve term nu (error / floor)^2 of two realisations differs by
    w (X - X'), X ~ chi2_m (m realisation shapes, w their share of the evidence), a
    fit's k extra parameters absorb (1 - w) chi2_k of lab noise, and the feature term
    of each realisation is chi2 with one degree per feature shown."""
    shapes: dict                # view -> m
    weight: dict                # view -> w = (sigma_pack^2 / m) / s^2, in [0, 1]
    n_features: int = 0

    def falls(self, added: list, draws: int = 20000, seed: int = 0) -> np.ndarray:
        """The lowest IC change against the baseline over candidates adding ``added``
        parameters each and over the views, in ``draws`` controls (each view drawn on
        its own: the view chosen after the fact counts against the rule)."""
        views = tuple((float(self.shapes[v]), float(self.weight[v])) for v in self.shapes)
        return null_falls(views, int(self.n_features), tuple(added), draws, seed)

    def separations(self, view: str, added: tuple, draws: int = 20000,
                    seed: int = 1) -> np.ndarray:
        """IC(A) - IC(B) of two fits, adding ``added`` = (k_A, k_B) parameters, that are
        realisations of one model scored in ``view``: how far apart noise alone puts two
        candidates that explain the lab equally well (the baseline's terms cancel)."""
        return null_separations(float(self.shapes[view]), float(self.weight[view]),
                                int(self.n_features), tuple(added), draws, seed)


def ic_difference(rng, m: float, w: float, nf: int, ka, kb, shape_a, shape_b) -> np.ndarray:
    """IC(A) - IC(B) of two independent realisations under the null (:class:`NullModel`):
    the curve terms w (X_A - X_B), X ~ chi2_m, the feature terms chi2_nf each, the lab
    noise each fit's k parameters absorb, (1 - w) chi2_k, and 2 (k_A - k_B); a side with
    k = 0 (the baseline) absorbs none. ``shape_a``/``shape_b`` broadcast (several
    candidates against one baseline)."""
    curve = w * (rng.chisquare(m, shape_a) - rng.chisquare(m, shape_b))
    feats = rng.chisquare(nf, shape_a) - rng.chisquare(nf, shape_b) if nf else 0.0

    def gain(k, shape):
        return (1 - w) * rng.chisquare(k, shape) if np.all(np.asarray(k) > 0) else 0.0
    return curve + feats - (gain(ka, shape_a) - gain(kb, shape_b)) + 2 * (ka - kb)


@functools.lru_cache(maxsize=64)
def null_separations(m: float, w: float, nf: int, added: tuple, draws: int,
                     seed: int) -> np.ndarray:
    """:meth:`NullModel.separations` (cached)."""
    ka, kb = (float(k) for k in added)
    out = ic_difference(np.random.default_rng(seed), m, w, nf, ka, kb, draws, draws)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=64)
def null_falls(views: tuple, nf: int, added: tuple, draws: int, seed: int) -> np.ndarray:
    """:meth:`NullModel.falls` for views ((m, w), ...) (cached: a diagnosis and its
    report ask for the same draws)."""
    rng = np.random.default_rng(seed)
    k = np.asarray(added, dtype=float)
    best = np.full(draws, np.inf)
    if len(k):
        for m, w in views:
            falls = ic_difference(rng, m, w, nf, k, 0.0, (draws, len(k)), (draws, 1))
            best = np.minimum(best, falls.min(axis=1))
    best.setflags(write=False)
    return best


@dataclass(frozen=True)
class NoiseFloor:
    """The noise floor in each view, with its parts (view -> number each)."""
    lab: float                  # sigma_lab
    autocorrelation: float      # lag-1 autocorrelation of the lab's residual
    packing: dict               # sigma_pack: other packings and reruns pooled
    floors: dict                # sqrt(sigma_lab^2 + sigma_pack^2)
    other_packings: dict        # the other packings' part
    reruns: dict                # the baseline's reruns' part
    modulus_scatter: dict       # scatter of ln E another packing calibrates to
    rerun_pairs: int
    seeds: int
    n_eff: float                # lab points, reduced for the noise's autocorrelation
    scales: dict                # feature -> its packing scatter
    shapes: dict                # m: a realisation's independent shapes (realisation_shapes)
    dof: dict                   # nu: the evidence a curve error holds (misfit_dof)

    def null(self, n_features: int) -> NullModel:
        """The null model of this floor, with ``n_features`` curve features shown."""
        weight = {v: min(1.0, (self.packing[v] ** 2 / self.shapes[v]) * self.dof[v]
                         / max(self.floors[v] ** 2, 1e-30)) for v in self.dof}
        return NullModel(dict(self.shapes), weight, n_features)

    def of_model(self, misfits: dict, low: float | None = None) -> dict:
        """view -> the floor of a model whose runs on the other packings miss its own
        best run by ``misfits`` (view -> list): lab noise with the larger of its packing
        scatter and the baseline's (a model is never asked to beat the baseline's).

        With ``low`` (a probability), the scatter is its lower confidence bound at that
        level: n misfits of m shapes each hold n m degrees of freedom (chi2), and a few
        packings show a scatter at least this large in all but ``low`` of cases."""
        def scatter(v, d):
            s = pair_rms(d)
            if low is not None:
                dof = len(d) * float(self.shapes.get(v, 1.0))
                s *= math.sqrt(dof / float(chi2.ppf(1 - low, dof)))
            return s
        return {v: math.hypot(self.lab, max(self.packing[v], scatter(v, d)))
                for v, d in misfits.items() if d}

    def to_json(self, baseline_errors: dict, baseline_run_error: float,
                seed_errors: list) -> dict:
        """The ``noise`` record of a diagnosis (its JSON keys)."""
        return {"lab": self.lab, "packing": self.packing["measured"],
                "floor": self.floors["measured"], "seeds": self.seeds,
                "views": {v: {"baseline_error": baseline_errors[v], "packing": self.packing[v],
                              "floor": self.floors[v], "other_packings": self.other_packings[v],
                              "reruns": self.reruns[v],
                              "modulus_scatter": self.modulus_scatter[v]}
                          for v in VIEWS},
                "rerun_pairs": self.rerun_pairs, "baseline_run_error": baseline_run_error,
                "seed_errors": seed_errors, "n_eff": self.n_eff, "dof": self.dof,
                "realisation_shapes": self.shapes,
                "lab_noise_autocorrelation": self.autocorrelation}


def noise_floor(lab: LabTest, best_run, baseline_runs: list, seed_runs: list, exponent,
                E0: float) -> NoiseFloor:
    """The noise floor of a baseline calibrated to modulus E0 (module doc).

    Each other packing gets its own modulus (at fixed fabric, no extra run), as the
    calibration would give it: the scatter calibration cannot absorb is the noise; the
    baseline's own reruns at nearby moduli are pooled with them."""
    sigma_lab, rho = lab_noise(lab)
    seed_fits = against_run(seed_runs, best_run, lab, exponent, E0, "baseline packing")
    reruns = realisation_scatter([e for e in baseline_runs if e.result is not None], lab,
                                 exponent)
    packs, floors, seeds, rerun, lnE, pairs = {}, {}, {}, {}, {}, {}
    for v in VIEWS:
        fits = seed_fits[v]
        d = [err for _, err in fits]
        seeds[v], rerun[v] = pair_rms(d), pair_rms(reruns[v])
        # the modulus another packing calibrates to, against the baseline packing's: the
        # scatter of a calibrated modulus (what specimens of one material are compared by)
        lnE[v] = pair_rms([math.log(E / E0) for E, _ in fits]) if exponent else 0.0
        packs[v] = pair_rms(d + reruns[v])
        pairs[v] = d + reruns[v]
        floors[v] = math.hypot(sigma_lab, packs[v])
    n = len(lab.curve)
    n_eff = max(10.0, n * (1 - max(rho, 0.0)) / (1 + max(rho, 0.0)))
    scales = feature_scales([e.result.curve for e in [best_run] + list(seed_runs)])
    shapes = {v: realisation_shapes(pairs[v], n_eff) for v in VIEWS}
    dof = {v: misfit_dof(shapes[v], packs[v], sigma_lab, n_eff) for v in VIEWS}
    return NoiseFloor(sigma_lab, rho, packs, floors, seeds, rerun, lnE,
                      len(reruns["measured"]) // 2, len(seed_runs), n_eff, scales, shapes, dof)
