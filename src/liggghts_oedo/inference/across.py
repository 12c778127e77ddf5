"""One material, several specimens: the diagnosis across them.

Some physics leaves no trace in one curve. A per-size modulus
E_i = E (d_i / d_ref)^-alpha (``size_dependent_stiffness``) makes a one-size
pack a pack of another modulus, which calibrating that specimen's modulus
absorbs entirely (Hertz contacts of one exponent scale together). Its
signature lies across specimens of one material: the moduli calibrated on
packs of different sizes follow d^-alpha, beyond the scatter a calibrated
modulus has from packing to packing.

:func:`diagnose_specimens`:

1. each specimen is diagnosed alone (:func:`diagnose.diagnose`): its own
   baseline modulus, noise floor and candidates (``size_dependent_stiffness``
   among them where a specimen has several sizes);
2. the material's baseline is one modulus for every specimen: the E that
   minimises the RMS over specimens of their errors, each specimen's error at E
   that of its best baseline run scaled to E at fixed fabric (as
   :class:`diagnose.Profiles` does);
3. ``size_dependent_stiffness`` across the specimens: ln E_s = ln E - alpha
   ln(d_s / d_ref) by weighted least squares, E_s each specimen's calibrated
   modulus (its verdict's if it has one, else the geometric mean of its baseline's
   and its other packings' best moduli), d_s its typical size (mass-weighted
   geometric mean diameter, the size at which the effect leaves the modulus of a
   several-size pack at E), d_ref the geometric mean of the d_s, each weighted
   by the scatter of that modulus: one packing's modulus scatter sigma
   (``noise.views.<view>.modulus_scatter``, pooled over the specimens as
   1/sqrt(particles), at least MIN_MODULUS_SCATTER) times sqrt(1 + 1/k), the
   lab's packing against the mean of k model packings. Each view has its own
   trend and fit. Its
   error is the RMS of each specimen's error at E (d_s / d_ref)^-alpha. It is
   judged by the single-specimen rule (:func:`diagnose.judge`) on these RMS
   errors against the RMS of the floors, with the modulus trend as its
   signature feature (its z^2 the feature chi2 it explains): alpha / se(alpha)
   must reach FEATURE_Z, and alpha must
   lie within the effect's bounds (positive: smaller grains stiffer);
4. an effect each specimen's diagnosis fitted is ranked with the RMS over
   specimens of its errors before (each specimen's baseline at its own
   modulus) and after; it counts when it is the verdict of at least one
   specimen and, judged by the same rule on those RMS errors against the RMS
   floors, significant over them all (one specimen's lucky packing is not the
   material's effect);
5. the verdict is the first significant candidate by the single-specimen rule's IC (on
   the RMS errors, nu the specimens' summed), else "none"; another significant candidate
   whose IC lies within noise of it is reported beside it (:func:`diagnose.rivals`, with
   the null model the rule judged by), as for one specimen.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from liggghts_oedo.core.format import quantity, short_name
from liggghts_oedo.effects import CATALOGUE
from liggghts_oedo.effects.size_dependent_stiffness import reference_diameter
from liggghts_oedo.inference.calibrate import tidy
from liggghts_oedo.inference.diagnose import (
    E_KEY,
    FEATURE_Z,
    NO_EFFECT,
    VIEWS,
    BaselineRuns,
    Candidate,
    Diagnosis,
    DiagnosisError,
    Evidence,
    Fit,
    ViewFit,
    add_effect_command,
    curve_null,
    diagnose_with_runs,
    fitted_parameters,
    judge,
    no_effect_lines,
    rival_lines,
    rivals,
    scaled_comparison,
    verdict_of,
    view_error,
)
from liggghts_oedo.lab.compare import plot_comparison
from liggghts_oedo.lab.format import case_from_lab

ACROSS = "size_dependent_stiffness"
MIN_MODULUS_SCATTER = 0.02     # ln E: a calibrated modulus is never known better than 2 %


@dataclass(frozen=True)
class SpecimenDiagnosis:
    """One specimen's own diagnosis and the baseline runs it was made from."""
    diagnosis: Diagnosis
    baseline: BaselineRuns


@dataclass(frozen=True)
class AcrossCandidate(Candidate):
    """The size-dependent modulus fitted across specimens: a candidate with the trend of
    the calibrated moduli (view -> alpha, its standard error, z, the moduli and their
    scatter) and the reference size it is fitted at."""
    trend: dict = field(default_factory=dict)
    reference_size_mm: float = float("nan")


def comparison_at(spec: SpecimenDiagnosis, lab, E: float, view: str = "measured"):
    """The comparison, in ``view``, of the specimen's best baseline run scaled to modulus
    E at fixed fabric."""
    cmps = [scaled_comparison(ev, lab, E, spec.baseline.profiles.exponent, view == "toe")
            for ev in spec.baseline.runs]
    return min(cmps, key=lambda c: view_error(c, view))


def error_at(spec: SpecimenDiagnosis, lab, E: float, view: str) -> float:
    """The specimen's error at modulus E (:func:`comparison_at`)."""
    return view_error(comparison_at(spec, lab, E, view), view)


def rms_error_at(specs, labs, sizes, E_of_size, view: str) -> float:
    """The RMS error over specimens with each at modulus E_of_size(its size)."""
    return rms([error_at(s, lab, E_of_size(d), view) for s, lab, d in zip(specs, labs, sizes)])


def _rms_at_log_modulus(logE, specs, labs, view: str) -> float:
    """The RMS error over specimens, all at modulus exp(logE)."""
    return rms([error_at(d, lab, math.exp(logE), view) for d, lab in zip(specs, labs)])


def shared_modulus(specs, labs, view: str, E_range) -> tuple[float, float]:
    """(E, RMS error over specimens) of one modulus for every specimen."""
    lo, hi = E_range
    res = minimize_scalar(_rms_at_log_modulus, bounds=(math.log(lo), math.log(hi)),
                          args=(specs, labs, view), method="bounded", options={"xatol": 1e-3})
    return float(math.exp(res.x)), float(res.fun)


def modulus_trend(lnd, lnE, sigma) -> tuple[float, float, float]:
    """Weighted least squares of ln E = a - alpha ln d: (alpha, its standard error, a)."""
    lnd, lnE, w = np.asarray(lnd), np.asarray(lnE), 1 / np.square(sigma)
    X = np.column_stack([np.ones_like(lnd), -lnd])
    cov = np.linalg.inv(X.T @ (w[:, None] * X))
    a, alpha = cov @ (X.T @ (w * lnE))
    return float(alpha), float(math.sqrt(cov[1, 1])), float(a)


def specimen_modulus(spec: SpecimenDiagnosis, view: str) -> tuple[float, int]:
    """(the specimen's calibrated modulus in ``view``, the model packings it is the
    geometric mean over): its verdict's (one packing), else the baseline's best run's
    best modulus and each other packing's (the seeds of the noise estimate, at no extra
    run). One model packing against the lab's is a difference of two packings; the
    mean over k model packings leaves sigma^2 (1 + 1/k)."""
    d, runs = spec.diagnosis, spec.baseline
    if d.verdict not in NO_EFFECT and d.ranking:
        best = d.ranking[0]
        fit = best.fit.fits.get(view)
        parameters = fit.parameters if fit else best.parameters
        if E_KEY in parameters:
            return float(parameters[E_KEY]), 1
    best_run = min(runs.runs, key=lambda e: runs.profiles(e, view)[1])
    lnE = [math.log(runs.profiles(e, view)[0]) for e in [best_run] + list(runs.seed_runs)]
    return float(math.exp(np.mean(lnE))), len(lnE)


def pooled_scatter(scatters, counts) -> np.ndarray:
    """Each specimen's modulus scatter (of ln E) from all specimens' estimates pooled,
    scaled as 1/sqrt(particles): a few seeds a specimen make a rough estimate each,
    while the scatter of one model at one particle count is one number. At least
    MIN_MODULUS_SCATTER."""
    s2, n = np.square(np.asarray(scatters, float)), np.asarray(counts, float)
    pool = float(np.mean(s2 * n))
    return np.maximum(np.sqrt(pool / n), MIN_MODULUS_SCATTER)


def rms(xs) -> float:
    return float(math.sqrt(np.mean(np.square(xs))))


def across_candidate(sizes, moduli: dict, scatter: dict, e0s: dict,
                     errors_at) -> AcrossCandidate:
    """The size-dependent modulus fitted across specimens (module doc, step 3), in each
    view on its own.

    sizes (m) per specimen; moduli (Pa) and scatter (of ln E): view -> one a specimen;
    e0s: view -> the RMS error of one modulus for all; errors_at(E_of_size, view) -> the
    RMS error there with each specimen at E_of_size(its size). ``.trend``: view ->
    alpha, its standard error and z = alpha / se; ``.fit.fits``: view -> its parameters."""
    sizes = np.asarray(sizes, float)
    d_ref = float(math.exp(np.mean(np.log(sizes))))
    if float(np.ptp(np.log(sizes))) < 0.05:
        return AcrossCandidate(ACROSS, Fit(e0s["measured"], float("inf"), skipped=(
            "not fitted: the specimens' typical sizes differ by less than 5 %")),
            reference_size_mm=d_ref * 1e3)
    spec = CATALOGUE[ACROSS].parameters["exponent"]
    views, fits, trend = {}, {}, {}
    for v in e0s:
        E_s, sig = np.asarray(moduli[v], float), np.asarray(scatter[v], float)
        alpha, se, _ = modulus_trend(np.log(sizes / d_ref), np.log(E_s), sig)
        fit_alpha = min(max(alpha, spec.lo), spec.hi)
        # the material modulus at the (bounded) exponent: the weighted mean of the
        # specimens' moduli brought to d_ref
        w = 1 / np.square(sig)
        E_mat = float(math.exp(np.sum(w * (np.log(E_s) + fit_alpha * np.log(sizes / d_ref)))
                               / np.sum(w)))
        after = errors_at(lambda d, E=E_mat, a=fit_alpha: E * (d / d_ref) ** -a, v)
        views[v] = (e0s[v], after)
        fits[v] = ViewFit({E_KEY: tidy(E_mat), f"effects.{ACROSS}.exponent": tidy(fit_alpha),
                           f"effects.{ACROSS}.reference_size": tidy(d_ref)})
        trend[v] = {"alpha": alpha, "alpha_se": se, "z": alpha / se,
                    "moduli_GPa": [E / 1e9 for E in E_s], "modulus_scatter": list(map(float, sig))}
    return AcrossCandidate(ACROSS, Fit(e0s["measured"], views["measured"][1],
                                       dict(fits["measured"].parameters), 1, views, fits),
                           trend=trend, reference_size_mm=d_ref * 1e3)


def trend_reasons(t: dict, spec) -> list[str]:
    """Why a modulus trend is no size-dependent modulus (none when it is one)."""
    out = []
    if t["z"] < FEATURE_Z:
        out.append(f"the specimens' moduli follow their sizes by {t['z']:.1f} "
                   f"standard errors, under {FEATURE_Z:g}")
    if not spec.lo <= t["alpha"] <= spec.hi:
        out.append(f"the exponent {t['alpha']:.3g} lies outside the effect's bounds "
                   f"{spec.lo:g}..{spec.hi:g}" + (" (the larger grains are the stiffer)"
                                                  if t["alpha"] < spec.lo else ""))
    return out


def judge_view(c: AcrossCandidate, v: str, e0s, floors, dofs,
               competing=None) -> AcrossCandidate:
    """The across candidate judged in view v alone, its modulus trend the signature; the
    threshold is the rule's over both views and every candidate of the diagnosis
    (``competing``, their added parameters; default this one): choosing the view and the
    candidate after the fact counts against it, as for one specimen."""
    t = c.trend[v]
    one = replace(c, fit=replace(c.fit, views={v: c.fit.views[v]}, fits={v: c.fit.fits[v]}),
                  evidence=Evidence(
                      signature_score=1.0 if t["alpha"] > 0 else -1.0,
                      signature_z=float(t["z"]), feature_evidence=t["z"],
                      feature_note=(f"modulus trend: alpha = {t['alpha']:.3g} +- "
                                    f"{t['alpha_se']:.2g}, {t['z']:.1f} standard errors"),
                      # the trend, in its standard errors, is the chi2 it explains
                      feature_chi2={v: -float(t["z"]) ** 2 if t["alpha"] > 0 else 0.0}))
    one = judge([one], {v: e0s[v]}, {v: floors[v]}, {v: dofs[v]}, curve_null(dofs),
                competing)[1][0]
    j = one.judgement
    extra = trend_reasons(t, CATALOGUE[ACROSS].parameters["exponent"])
    if extra:
        j = replace(j, significant=False, why="; ".join(
            ([] if j.why.startswith("significant") else [j.why]) + extra))
    if f"{v} view" not in j.why:
        j = replace(j, why=f"{v} view: {j.why}")
    return replace(one, judgement=j)


def judge_across(cands, e0s, floors, dofs, competing=None) -> list:
    """Each view on its own: :func:`diagnose.judge` on that view's RMS errors, with the
    modulus trend as the signature feature, which must besides reach FEATURE_Z standard
    errors with an exponent within the effect's bounds; the candidate keeps its best
    view (a significant one first, then by AIC). New candidates, unsorted."""
    dofs = dofs if isinstance(dofs, dict) else {v: dofs for v in e0s}
    competing = fitted_parameters(cands) if competing is None else competing
    out = []
    for c in cands:
        if c.fit.skipped:
            out += judge([c], e0s, floors, dofs)[1]
            continue
        per_view = [judge_view(c, v, e0s, floors, dofs, competing) for v in c.fit.views]
        best = min(per_view, key=lambda x: (not x.significant, x.aic))
        j = replace(best.judgement, views=dict(c.fit.views))
        if not best.significant:
            j = replace(j, why="; ".join(x.why for x in per_view))
        out.append(replace(best, fit=c.fit, judgement=j))
    return out


def joint_candidate(name: str, pairs: list, names: list, floors: dict, dofs: dict,
                    competing=None):
    """One effect the specimens' own diagnoses fitted, judged over them all: pairs of
    (a specimen's Diagnosis, its candidate); ``competing`` as for :func:`judge_view`."""
    views, baseline_views = {}, {}
    for v in VIEWS:
        b = [c.views.get(v, (d.noise["views"][v]["baseline_error"],))[0] for d, c in pairs]
        a = [c.error_in(v) if c.error_in(v) is not None else float("inf") for _, c in pairs]
        baseline_views[v] = rms(b)
        views[v] = (rms(b), rms(a))
    named = [c for d, c in pairs if d.verdict == name]
    fit = Fit(0.0, 0.0, {f"{n}: {k}": v for n, (_, c) in zip(names, pairs)
                         for k, v in c.parameters.items()}, joint_parameters(pairs), views)
    evidence = Evidence(signature_score=float(np.mean([c.evidence.signature_score
                                                       for _, c in pairs])),
                        # independent specimens: their z summed over sqrt(n) stays standard
                        signature_z=float(np.sum([c.evidence.signature_z for _, c in pairs])
                                          / np.sqrt(len(pairs))),
                        feature_evidence=max([c.evidence.feature_evidence for c in named],
                                             default=0.0),
                        feature_note="; ".join(c.evidence.feature_note for c in named
                                               if c.evidence.feature_note),
                        baseline_views=baseline_views)
    [j] = judge([Candidate(name, fit, evidence)], baseline_views, floors, dofs,
                competing=competing)[1]
    # judged on the specimens' RMS errors against their RMS floors, and named alone in
    # at least one of them: one lucky specimen is not the material's effect
    verdict = j.judgement
    if not named:
        verdict = replace(verdict, significant=False)
    return replace(j, judgement=replace(verdict, why=(
        f"the verdict of {len(named)} of {len(pairs)} specimens; RMS over them: " + verdict.why)))


def joint_parameters(pairs: list) -> int:
    """The parameters an effect fitted on every specimen adds: each specimen's own."""
    return sum(c.fit.added_parameters for _, c in pairs)


def joint_fits(diags) -> dict:
    """effect -> [(a specimen's Diagnosis, its candidate)] for each effect every
    specimen's own diagnosis fitted (the size-dependent modulus aside: across the
    specimens it is the across candidate)."""
    own = {}
    for d in diags:
        for c in d.ranking:
            if c.effect != ACROSS:
                own.setdefault(c.effect, []).append((d, c))
    return {name: pairs for name, pairs in own.items()
            if len(pairs) >= len(diags) and not all(c.fit.skipped for _, c in pairs)}


def joint_candidates(diags, names, floors: dict, dofs: dict, competing=None) -> list:
    """The effects the specimens' own diagnoses (Diagnosis each) fitted, over all
    specimens (module doc, step 4): RMS errors before (each specimen's own baseline, as
    its judgement had it) and after, judged against the RMS floors, and counted only
    where at least one specimen named it."""
    return [joint_candidate(name, pairs, names, floors, dofs, competing)
            for name, pairs in joint_fits(diags).items()]


@dataclass
class SpecimensDiagnosis:
    """The diagnosis across specimens: verdict, ranking, the material's baseline, and
    each specimen's own diagnosis."""
    verdict: str
    baseline: dict
    ranking: list
    noise: dict
    specimens: list                 # SpecimenDiagnosis, one a lab
    names: list
    labs: list
    trend: dict
    wall_s: float
    rivals: list = field(default_factory=list)  # verdict.Rival: not told apart from the verdict

    @property
    def runs(self) -> int:
        return sum(s.diagnosis.runs for s in self.specimens)

    @property
    def packings(self) -> int:
        return sum(s.diagnosis.packings for s in self.specimens)

    def to_json(self) -> dict:
        return {"verdict": self.verdict, "baseline": self.baseline,
                "ranking": [c.to_json() for c in self.ranking], "noise": self.noise,
                "modulus_trend": self.trend, "runs": self.runs, "packings": self.packings,
                "minutes": self.wall_s / 60,
                "not_told_apart": [r.to_json() for r in self.rivals],
                "specimens": {n: s.diagnosis.to_json()
                              for n, s in zip(self.names, self.specimens)}}

    def trend_lines(self) -> list[str]:
        """The material's one modulus, and each view's calibrated moduli and their trend."""
        b, t = self.baseline, self.trend
        lines = [f"one modulus for all (E = {b['parameters'][E_KEY] / 1e9:.4g} GPa): RMS "
                 f"error {b['error']:.2%} (toe view {b['error_toe_view']:.2%}); noise floor "
                 f"{self.noise['floor']:.2%}"]
        for v in VIEWS:
            lines.append(f"calibrated moduli, {v} view: " + ", ".join(
                f"{n} (d = {s['typical_size_mm']:.4g} mm) {s[f'modulus_GPa_{v}']:.4g} GPa "
                f"+- {s[f'modulus_scatter_{v}']:.1%}" for n, s in zip(self.names, t["specimens"])))
            tv = t.get("views", {}).get(v)
            if tv:
                lines.append(f"  modulus trend E ~ d^-alpha: alpha = {tv['alpha']:.3g} +- "
                             f"{tv['alpha_se']:.2g} ({tv['z']:.1f} standard errors), d_ref "
                             f"{t['reference_size_mm']:.4g} mm")
        return lines

    def verdict_lines(self) -> list[str]:
        if self.verdict in NO_EFFECT:
            return no_effect_lines(self.verdict, self.ranking, self.baseline["error"],
                                   self.noise["floor"], [])
        best = self.ranking[0]
        lines = [f"verdict: {self.verdict} - the RMS error over the specimens falls from "
                 f"{best.error_before:.2%} to {best.error_after:.2%} "
                 f"({best.error_before / best.error_after:.1f}-fold, {best.view} view); "
                 + ", ".join(f"{short_name(k)} = {quantity(k, v)}"
                             for k, v in best.parameters.items())]
        lines += rival_lines(best, self.rivals)
        if best.effect == ACROSS:
            lines.append(f"  add it: {add_effect_command(ACROSS, best.parameters)} (and "
                         f"particle.youngs_modulus = {quantity(E_KEY, best.parameters[E_KEY])}, "
                         "the modulus at the reference size)")
        return lines

    def describe(self) -> str:
        lines = []
        for n, s in zip(self.names, self.specimens):
            lines += [f"== specimen {n} ==", s.diagnosis.describe(), ""]
        lines.append(f"== across {len(self.specimens)} specimens ==")
        lines += self.trend_lines()
        lines.append(f"{'effect':<26}{'measured':>9}{'toe view':>10}{'AIC':>10}  why")
        for c in self.ranking:
            lines.append(f"{'*' if c.significant else ' '}{c.effect:<25}"
                         f"{error_cell(c, 'measured'):>9}{error_cell(c, 'toe'):>10}"
                         f"{c.aic:>10.1f}  {c.why}")
        lines += self.verdict_lines()
        lines.append(f"{self.runs} compressions, {self.packings} packings, "
                     f"{self.wall_s / 60:.1f} min")
        return "\n".join(lines)


def error_cell(c: Candidate, view: str) -> str:
    e = c.error_in(view)
    return f"{e:.2%}" if e is not None and math.isfinite(e) else "-"


def specimen_cases(labs, case) -> list:
    """One case a lab: ``case`` as a list of them, or each built from its lab folder with
    ``case`` as the template."""
    if isinstance(case, (list, tuple)):
        if len(case) != len(labs):
            raise DiagnosisError(f"{len(case)} cases for {len(labs)} labs: give one case a "
                                 "lab, or one template case for all")
        return list(case)
    return [case_from_lab(lab, case) if case is not None else None for lab in labs]


def modulus_trend_record(specs, sizes, counts, fitted: dict, Es: dict):
    """(each specimen's modulus scatter in each view, the trend record's specimens): a
    calibrated modulus is the lab's packing against the mean of k model packings."""
    scat = {v: pooled_scatter([s.diagnosis.noise["views"][v].get("modulus_scatter", 0.0)
                               for s in specs], counts)
            * np.sqrt([1 + 1 / k for _, k in fitted[v]]) for v in VIEWS}
    trend = {"specimens": [{"typical_size_mm": s * 1e3, "particles": int(n),
                            **{f"modulus_GPa_{v}": float(Es[v][i] / 1e9) for v in VIEWS},
                            **{f"modulus_scatter_{v}": float(scat[v][i]) for v in VIEWS}}
                           for i, (s, n) in enumerate(zip(sizes, counts))]}
    return scat, trend


def material_baseline(shared: dict, names, specs, labs) -> dict:
    """The material's baseline record: one modulus for all, view -> (E, RMS error)."""
    E_shared = shared["measured"][0]
    return {"error": shared["measured"][1], "error_toe_view": shared["toe"][1],
            "parameters": {E_KEY: tidy(E_shared)},
            "parameters_toe_view": {E_KEY: tidy(shared["toe"][0])},
            "specimen_errors": {n: error_at(s, lab, E_shared, "measured")
                                for n, s, lab in zip(names, specs, labs)}}


def diagnose_specimens(labs, case=None, effects=None, *, log=print,
                       **kwargs) -> SpecimensDiagnosis:
    """Diagnose specimens of one material together (module doc). ``labs``: LabTests;
    ``case``: the material (each specimen's case is built from its lab folder with it as
    template), or a list of cases, one a lab, used as they are; other keywords go to
    :func:`diagnose.diagnose`."""
    t0 = time.time()
    labs = list(labs)
    if len(labs) < 2:
        raise DiagnosisError("a diagnosis across specimens needs at least two labs "
                             f"(got {len(labs)}); diagnose one lab alone instead")
    names = [lab.name for lab in labs]
    if len(set(names)) < len(names):
        names = [f"{n}#{i + 1}" for i, n in enumerate(names)]
    specs = []
    for n, lab, c in zip(names, labs, specimen_cases(labs, case)):
        log(f"=== specimen {n}")
        specs.append(SpecimenDiagnosis(*diagnose_with_runs(lab, c, effects, log=log, **kwargs)))
    diags = [s.diagnosis for s in specs]
    cases = [s.baseline.case for s in specs]
    floors = {v: rms([d.noise["views"][v]["floor"] for d in diags]) for v in VIEWS}
    n_eff = float(sum(d.noise["n_eff"] for d in diags))
    # the degrees of freedom of the RMS errors: the specimens' summed (verdict.per_view)
    dofs = {v: float(sum(d.noise.get("dof", {}).get(v, d.noise["n_eff"]) for d in diags))
            for v in VIEWS}

    # 2. the material's baseline: one modulus
    fitted = {v: [specimen_modulus(s, v) for s in specs] for v in VIEWS}
    Es = {v: np.array([E for E, _ in fitted[v]]) for v in VIEWS}
    E_all = np.concatenate(list(Es.values()))
    E_range = (E_all.min() / 1.5, E_all.max() * 1.5)
    shared = {v: shared_modulus(specs, labs, v, E_range) for v in VIEWS}
    e0s = {v: shared[v][1] for v in VIEWS}

    # 3. the modulus trend across sizes
    sizes = np.array([reference_diameter(c.psd) for c in cases])
    counts = [c["specimen.particle_count"] for c in cases]
    scat, trend = modulus_trend_record(specs, sizes, counts, fitted, Es)
    cands = []
    if ACROSS in (effects or CATALOGUE):
        c = across_candidate(sizes, Es, scat, e0s, partial(rms_error_at, specs, labs, sizes))
        trend["views"] = c.trend
        trend["reference_size_mm"] = c.reference_size_mm
        cands.append(c)

    # 4. the specimens' own candidates; 5. the verdict
    # every candidate competes for the verdict: the threshold is the lowest fall noise
    # alone gives over all of them, whichever is judged
    competing = fitted_parameters(cands) + [joint_parameters(p)
                                            for p in joint_fits(diags).values()]
    joint = joint_candidates(diags, names, floors, dofs, competing)
    ranking = sorted(judge_across(cands, e0s, floors, dofs, competing) + joint,
                     key=lambda c: (not c.significant, c.aic))
    verdict = verdict_of(ranking, e0s, floors)
    # judged without the specimens' features (judge's own null): so are the rivals
    told_apart = rivals(ranking, curve_null(dofs))
    E_shared = shared["measured"][0]
    baseline = material_baseline(shared, names, specs, labs)
    noise = {"floor": floors["measured"], "views": {v: {"floor": floors[v]} for v in VIEWS},
             "n_eff": n_eff, "dof": dofs}
    log(f"across {len(diags)} specimens: one modulus {E_shared / 1e9:.4g} GPa, RMS error "
        f"{e0s['measured']:.2%}; verdict {verdict}")
    return SpecimensDiagnosis(verdict, baseline, ranking, noise, specs, names, labs, trend,
                              time.time() - t0, told_apart)


def plot_specimens(diag: SpecimensDiagnosis, folder) -> list:
    """One picture a specimen: the lab, the material's one modulus and, where the
    verdict is the size-dependent modulus, the specimen's modulus under it."""
    paths = []
    best = diag.ranking[0] if diag.ranking else None
    view = best.view if best is not None else "measured"
    one = diag.baseline["parameters" if view == "measured" else "parameters_toe_view"][E_KEY]
    for n, s, lab, spec in zip(diag.names, diag.specimens, diag.labs, diag.trend["specimens"]):
        c0 = comparison_at(s, lab, one, view)
        c0.label = f"one modulus {one / 1e9:.3g} GPa ({view} view)"
        cmps = [c0]
        if best is not None and best.effect == ACROSS and best.parameters:
            p = best.parameters
            E_s = p[E_KEY] * (spec["typical_size_mm"] / 1e3 / p[f"effects.{ACROSS}.reference_size"]
                              ) ** -p[f"effects.{ACROSS}.exponent"]
            c1 = comparison_at(s, lab, E_s, view)
            c1.label = f"{ACROSS}: {E_s / 1e9:.3g} GPa at this size"
            cmps.append(c1)
        path = Path(folder) / f"diagnosis_{n}.png"
        plot_comparison(cmps, path, f"{n}: verdict across specimens {diag.verdict}")
        paths.append(path)
    return paths
