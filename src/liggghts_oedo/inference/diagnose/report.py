"""A diagnosis as a record: its JSON, its plain-text report and its picture."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from liggghts_oedo.case.effect_table import format_param
from liggghts_oedo.core.format import quantity, short_name
from liggghts_oedo.effects import CATALOGUE, family_of
from liggghts_oedo.inference.diagnose.candidate import PAIR, Candidate, effects_of
from liggghts_oedo.inference.diagnose.verdict import NO_EFFECT, within_floor
from liggghts_oedo.inference.diagnose.views import E_KEY
from liggghts_oedo.lab.compare import Comparison, plot_comparison


def add_effect_command(effect: str, parameters: dict) -> str:
    """The command that writes the verdict, with its fitted parameters, into a case (one
    command per effect of a pair, joined by &&)."""
    commands = []
    for one in effects_of(effect):
        spec = CATALOGUE[one].parameters
        sets = []
        for k, v in parameters.items():
            p = k.rsplit(".", 1)[1]
            if k.startswith(f"effects.{one}.") and p in spec:
                sets.append(f"--set {p}={format_param(spec[p], v)}")   # "26.68 MPa": quoted
        commands.append(" ".join(["liggghts-oedo add-effect CASE", one] + sets))
    return " && ".join(commands)


def error_cell(c: Candidate, view: str, width: int) -> str:
    """A candidate's error in one view, right-aligned in ``width`` ("-" when none)."""
    e = c.error_in(view)
    return f"{e:>{width}.2%}" if e is not None and math.isfinite(e) else f"{'-':>{width}}"


def ranking_line(c: Candidate) -> str:
    """One row of the ranking table."""
    mark = "*" if c.significant else " "
    return (f"{mark}{c.effect:<25}{error_cell(c, 'measured', 9)}{error_cell(c, 'toe', 10)}"
            f"{c.aic:>10.1f}{c.evidence.signature_z:>+13.2f}  "
            + ", ".join(f"{short_name(k)} = {quantity(k, v)}" for k, v in c.parameters.items()))


@dataclass
class Diagnosis:
    """Which effect the model lacks for one lab, with the evidence: the baseline, the
    noise floor, the ranked candidates and the baseline's failures in words."""
    verdict: str                       # effect name, "none" or "unexplained"
    baseline: dict                     # error, parameters
    ranking: list                      # Candidates, best first
    noise: dict
    failures: list                     # plain-words statements about the baseline
    runs: int
    packings: int
    wall_s: float
    baseline_comparison: Comparison | None = None
    notes: list = field(default_factory=list)
    false_positive_rate: float | None = None   # verdict.false_positive_rate on controls like it
    rivals: list = field(default_factory=list)  # verdict.Rival: not told apart from the verdict

    def to_json(self) -> dict:
        return {"verdict": self.verdict, "false_positive_rate": self.false_positive_rate,
                "baseline": self.baseline,
                "not_told_apart": [r.to_json() for r in self.rivals],
                "ranking": [c.to_json() for c in self.ranking], "noise": self.noise,
                "failures": self.failures, "runs": self.runs, "packings": self.packings,
                "minutes": self.wall_s / 60, "notes": self.notes}

    def header_lines(self) -> list[str]:
        """The baseline, its failures and the noise floor."""
        b = self.baseline
        lines = [f"baseline (no effect): error {b['error']:.2%} at its best modulus on its "
                 f"packing (the run itself {b.get('run_error', b['error']):.2%}) with "
                 + ", ".join(f"{k} = {quantity(k, v)}" for k, v in b["parameters"].items())]
        lines += [f"  - {f}" for f in self.failures]
        n = self.noise
        lines.append(f"noise floor {n['floor']:.2%} (lab noise {n['lab']:.2%}, packing scatter "
                     f"{n['packing']:.2%} from {n['seeds']} other packings and "
                     f"{n.get('rerun_pairs', 0)} pairs of reruns)")
        t = n.get("views", {}).get("toe")
        if t:
            lines.append(f"toe view (the model's seating toe mapped onto the lab's): baseline "
                         f"error {t['baseline_error']:.2%}, noise floor {t['floor']:.2%} "
                         f"(packing scatter {t['packing']:.2%})")
        return lines

    def verdict_lines(self) -> list[str]:
        """The verdict, and the command that adds it to a case."""
        if self.verdict in NO_EFFECT:
            return no_effect_lines(self.verdict, self.ranking, self.baseline["error"],
                                   self.noise["floor"], self.failures, self.notes,
                                   self.noise.get("views", {}))
        best = self.ranking[0]
        before, after = best.error_before, best.error_after
        if after <= before:
            lines = [f"verdict: {self.verdict} - the error falls from {before:.2%} to "
                     f"{after:.2%} ({before / after:.1f}-fold, {best.view} view)"]
        else:
            # named by the features it declares while its curve fits worse: say so, and
            # what carried it, rather than call a rise a fall
            lines = [f"verdict: {self.verdict} - its declared features decide, not its curve: "
                     f"the error rises from {before:.2%} to {after:.2%} ({best.view} view)",
                     f"  why: {best.why}"]
        own = own_floor_words(best, self.noise)
        if own:
            lines.append(f"  {own}")
        lines += rival_lines(best, self.rivals)
        m = best.views.get("measured")
        if best.view != "measured" and m:
            f = self.noise.get("views", {}).get("measured", {}).get("floor")
            far = (f"; it leaves {m[1] / f:.1f} x the floor of {f:.2%} there: what it "
                   "leaves is in the seating toe, which the toe view maps away and this "
                   "effect does not explain") if f and \
                not within_floor(m[1], f) else ""
            lines.append(f"  as measured (toe not mapped): {m[0]:.2%} -> {m[1]:.2%}{far}")
        kin = [c for c in self.ranking if c.effect != best.effect and PAIR not in c.effect
               and family_of(c.effect) == family_of(best.effect) and math.isfinite(c.aic)]
        if kin:
            lines.append(f"  the other laws of its family ({family_of(best.effect)}): " + "; ".join(
                f"{c.effect} {c.error_after:.2%} (IC change {c.aic:+.1f})" for c in kin))
        also = [f"{k} = {quantity(k, best.parameters[k])}" for k in (E_KEY, "packing.friction")
                if best.parameters.get(k) is not None]
        lines.append(f"  add it: {add_effect_command(best.effect, best.parameters)}"
                     + (f" (and {', '.join(also)})" if also else ""))
        return lines

    def describe(self) -> str:
        lines = self.header_lines()
        lines.append(f"{'effect':<26}{'measured':>9}{'toe view':>10}{'IC change':>10}"
                     f"{'signature z':>13}  parameters")
        lines += [ranking_line(c) for c in self.ranking]
        lines += self.verdict_lines()
        if self.false_positive_rate is not None:
            lines.append(f"  on controls like this (its own packings' scatter, no effect), "
                         f"this rule names an effect wrongly in "
                         f"{self.false_positive_rate:.1%} of cases")
        lines.append(f"{self.runs} compressions, {self.packings} packings, "
                     f"{self.wall_s / 60:.1f} min")
        return "\n".join(lines)


def own_floor_words(best: Candidate, noise: dict) -> str:
    """Words when the verdict leaves more than twice the baseline's floor and is within
    twice its own model's only (its realisations on the other packings scatter more): the
    user should know the verdict rests on a model that reproduces itself less well."""
    base = noise.get("views", {}).get(best.view, {}).get("floor", noise.get("floor"))
    own = best.evidence.own_floors.get(best.view)
    low = best.evidence.own_floors_low.get(best.view, own)
    after = best.error_after
    if not base or not own or own <= base or within_floor(after, base):
        return ""
    return (f"it leaves {after:.2%}, {after / base:.1f} x the baseline's floor of {base:.2%} "
            f"in the {best.view} view, and is named within twice its own model's floor "
            f"(its fit run on the other packings scatters {own / base:.1f} times as much as "
            f"the baseline's: {own:.2%}, at least {low:.2%}): the verdict rests on that "
            "larger floor")


def rival_lines(best, rivals: list) -> list[str]:
    """The words for the candidates the lab does not tell from the verdict ``best``
    (verdict.Rival each; none, no words)."""
    if not rivals:
        return []
    return ["  not told apart from: " + "; ".join(
        f"{r.effect} (IC change {r.aic:+.1f}, {r.aic - best.aic:.1f} above: two fits "
        f"of one model lie this far apart in {r.p:.0%} of labs)" for r in rivals)
        + ". The lab does not decide between them; the verdict is the lower IC"] + [
        f"    {r.apart}" for r in rivals if r.apart]


def no_effect_lines(verdict: str, ranking: list, error: float, floor: float,
                    failures: list, notes: list = (), views: dict | None = None) -> list[str]:
    """The words of a verdict that names no effect: "none" (the baseline is within its
    noise floor) or "unexplained" (it is not, and no candidate closes the gap: where it
    fails, and the catalogue's nearest candidates); ``views`` the noise record's view ->
    {baseline_error, floor}: a "none" says in which views the baseline misses."""
    if verdict == "none":
        views = views or {}
        fits = [v for v, x in views.items() if within_floor(x["baseline_error"], x["floor"])]
        misses = [v for v in views if v not in fits]
        where = f" in the {' and '.join(fits)} view" if fits and misses else ""
        lines = [f"verdict: none - the baseline is within its noise floor{where} and no "
                 "candidate explains the residual beyond the noise"
                 + (f" ({notes[-1]})" if notes else "")]
        lines += [f"  but in the {v} view it misses by {views[v]['baseline_error']:.2%}, "
                  f"{views[v]['baseline_error'] / views[v]['floor']:.1f} x its floor of "
                  f"{views[v]['floor']:.2%}: what differs is in what the {' and '.join(fits)} "
                  "view maps away" for v in misses if fits]
        return lines
    near = [c for c in ranking if c.error_after is not None and math.isfinite(c.error_after)][:2]
    lines = [f"verdict: unexplained - the baseline misses the lab by {error:.2%}, "
             f"{error / floor:.1f} x its noise floor ({floor:.2%}), and no candidate in the "
             "catalogue closes the gap: the model lacks something it does not offer"]
    lines += [f"  where it fails: {f}" for f in failures]
    if near:
        lines.append("  nearest candidates: " + "; ".join(
            f"{c.effect} ({c.error_before:.2%} -> {c.error_after:.2%}, {c.view} view: "
            f"{c.why})" for c in near))
    return lines


def plot_diagnosis(diag: Diagnosis, path, title: str = ""):
    """Baseline and best candidate against the lab, residuals before and after."""
    cmps = [diag.baseline_comparison]
    if diag.ranking and diag.ranking[0].comparison is not None:
        best = diag.ranking[0]
        best.comparison.label = f"with {best.effect}"
        cmps.append(best.comparison)
    cmps[0].label = "baseline"
    plot_comparison(cmps, path, title or f"diagnosis: {diag.verdict}")
