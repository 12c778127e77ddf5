#!/usr/bin/env python
"""The diagnosis on labs it never saw: a confusion matrix, truth x verdict.

    .venv/bin/python bench/bench_confusion.py [--case tests/data/diagnosis_case.toml]
        [--only none,wall_friction:strong,...] [--jobs 2] [--noise 0.4%] [--work DIR]
        [--lateral]

Each lab is made by `synth` from ``--case`` at E = 30 GPa on a packing the diagnosis
never uses (lab.synth.unseen_case: another seed, and in turn the case's own insertion,
a sparse insertion, a cell 1.25 times wider), with 0.4 % noise; with ``--lateral`` each
lab measures the lateral stress too, as a K0 cell does (and the diagnosis uses its K0):

- controls: no effect (three, one per packing variant);
- every catalogue effect a one-size pack shows, at a weak and a strong strength;
- a pair: apparatus compliance with contact plasticity;
- physics outside the catalogue: linear (Hooke) contacts where the diagnosis assumes
  Hertz (the right answer is "unexplained", or none; naming an effect is wrong).

`diagnose` then runs on each lab from the case (25 GPa, the whole catalogue), all labs
sharing one run store (the baseline's packings are the case's, the same for every lab).
A lab whose diagnosis.json is in the work directory is not diagnosed again, unless
``--rejudge``: then its record moves aside (diagnosis.rule-CODE.*, CODE the commit that
made it) and the lab is diagnosed anew by this code, its runs found again in the store;
the new record keeps the first diagnosis' minutes (``first_minutes``). Each record names
the commit that made it (``code``).

Printed, over every lab of the plan whose record is in the work directory (those of
earlier runs too, listed apart): the confusion matrix (rows truth, columns verdict), the false-positive rate on
controls (an effect named where there is none) with the null's p of each control's lowest
IC (how often noise alone falls that far: uniform if the null the rule's threshold comes
from is right, high if it is conservative), the share of labs whose verdict is
right, the verdicts not told apart from another candidate (and whether the truth is
among them), the median error fall of the named verdicts (error before / after), and the
median compressions and minutes per diagnosis.

``--evidence`` measures besides how much of its effect each lab holds: the lab against
its effect-free twin (its own packing, E_TRUE, Hertz, no effect; `evidence`), the best
any diagnosis could do without the effect, in the curve and in the features. A lab its
twin fits within noise in both holds an effect no larger than the noise, where "none" is
a fair answer; the share of right verdicts is also given on each side of that line.
"""
from __future__ import annotations

import argparse
import json
import math
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from scipy.stats import chi2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from liggghts_oedo.case.schema import Case  # noqa: E402
from liggghts_oedo.cli.options import noise as noise_option  # noqa: E402
from liggghts_oedo.core.errors import LiggghtsError  # noqa: E402
from liggghts_oedo.effects import family_of  # noqa: E402
from liggghts_oedo.effects.signatures import FEATURE_SCALES, curve_features  # noqa: E402
from liggghts_oedo.engine.executors import make_executor  # noqa: E402
from liggghts_oedo.engine.runner import Profile, RunStore  # noqa: E402
from liggghts_oedo.inference.calibrate import LabObjective, modulus_exponent  # noqa: E402
from liggghts_oedo.inference.diagnose import (  # noqa: E402
    E_KEY,
    NO_EFFECT,
    PROFILE_LOCAL,
    Profiles,
    diagnose,
    timed_log,
)
from liggghts_oedo.inference.diagnose.verdict import LEVEL, WITHIN, within_floor  # noqa: E402
from liggghts_oedo.lab.format import read_lab  # noqa: E402
from liggghts_oedo.lab.synth import synth, unseen_case  # noqa: E402

E_TRUE = "30 GPa"
# effect -> (weak, strong) parameters, as a user would write them
STRENGTHS = {
    "wall_friction": ({"friction": 0.15}, {"friction": 0.4}),
    "apparatus_compliance": ({"modulus": "1 GPa"}, {"modulus": "300 MPa"}),
    "contact_plasticity": ({"plasticity_ratio": 0.2}, {"plasticity_ratio": 0.5}),
    # on the small case loaded to 10 MPa 30 MPa already misses the baseline by 19 %, and 15
    # MPa collapses past the strain limit: 45 MPa (Weibull m 5: (30 / 45)^5 = 0.13 of the
    # breakage odds) is the weak one
    "particle_crushing": ({"strength": "45 MPa"}, {"strength": "30 MPa"}),
    "rolling_resistance": ({"coefficient": 0.1}, {"coefficient": 0.3}),
    # gaps at the ends of a grain-scale roughness: strong is 1 % of the height, 0.08 d50 on
    # the small case (2e-3 lay within the noise: its effect-free twin fitted it)
    "bedding": ({"strain": 5e-4, "closure_stress": "0.5 MPa"},
                {"strain": 1e-2, "closure_stress": "2 MPa"}),
    "preloading": ({"stress": "3 MPa"}, {"stress": "8 MPa"}),
    # the plasticity family's other law: a lab whose grains do not yield as EEPA's
    "hysteretic_plasticity": ({"plasticity_ratio": 0.2}, {"plasticity_ratio": 0.5}),
}
PAIR = {"apparatus_compliance": {"modulus": "500 MPa"},
        "contact_plasticity": {"plasticity_ratio": 0.4}}
OUTSIDE = "linear_contacts"      # not in the catalogue: Hooke contacts under a Hertz model


def plan() -> list[tuple[str, dict]]:
    """(label, {effect: params}) of every lab, in order; label "effect:strength"."""
    labs = [(f"none:{k}", {}) for k in range(3)]
    for name, (weak, strong) in STRENGTHS.items():
        labs += [(f"{name}:weak", {name: weak}), (f"{name}:strong", {name: strong})]
    labs.append(("apparatus_compliance+contact_plasticity", dict(PAIR)))
    labs.append((f"{OUTSIDE}", {}))
    return labs


def truth_of(label: str) -> str:
    """The verdict a lab should get: its effect(s), "none" for a control, "unexplained"
    (or none) for physics outside the catalogue."""
    name = label.split(":")[0]
    return "outside" if name == OUTSIDE else name


def right(truth: str, verdict: str) -> bool:
    """The verdict names the truth's effect, or another law of its family (the
    contact-plasticity laws), or one effect of a pair."""
    if truth == "outside":
        return verdict in NO_EFFECT
    t, v = ({family_of(n) for n in x.split("+")} for x in (truth, verdict))
    return v == t or ("+" in truth and len(v) == 1 and v <= t)


def twin_case(case: Case, k: int) -> tuple[Case, str]:
    """The k-th lab's effect-free twin and its packing variant: its own packing (variant
    and seed), E_TRUE, Hertz contacts, no effect: the model the diagnosis assumes, on the
    truth's own fabric."""
    return unseen_case(case.with_values({"particle.youngs_modulus": E_TRUE}), k)


def evidence(folder: Path, twin: Case, store: RunStore, executor) -> dict:
    """How far the lab lies from its effect-free twin: the size of its effect (or outside
    physics) against the noise, whatever the diagnosis makes of it, in the rule's two
    kinds of evidence. The curve: the twin at its best modulus at fixed fabric, in each
    view, in units of the diagnosis' noise floor there (run at the truth's modulus and,
    where far from it, at the baseline's). The features the lab shows: (lab -
    twin) over each feature's default packing scatter, and their chi2. The effect is
    beyond the noise where the twin misses by more than WITHIN floors in every view, or
    its features by more than their chi2's 1 - LEVEL quantile; within it, even the
    lab's own packing without the effect fits the lab as well as the rule asks of a
    named effect, and "none" is a fair answer (written to evidence.json)."""
    lab = read_lab(folder / "lab")
    diag = json.loads((folder / "diagnosis.json").read_text())
    floors = {v: x["floor"] for v, x in diag["noise"]["views"].items()}
    # at the truth's modulus and at the baseline's: fixed fabric holds near a run only
    E = float(twin[E_KEY])
    moduli = [E] + [E0 for E0 in [diag["baseline"]["parameters"].get(E_KEY)]
                    if E0 and abs(math.log(E0 / E)) > math.log(PROFILE_LOCAL)]
    evs = LabObjective(twin, lab, store, Profile(), executor).evaluate_many(
        [{E_KEY: x} for x in moduli])
    prof = Profiles(lab, modulus_exponent(twin, E_KEY), (E / 3, E * 3), local=PROFILE_LOCAL)
    views = {}
    for v, floor in floors.items():
        E_best, err = min((prof(ev, v) for ev in evs), key=lambda x: x[1])
        views[v] = {"error": err, "floor": floor, "floors": err / floor, "modulus": E_best}
    ev = evs[0]
    lab_f, twin_f = curve_features(lab.curve), curve_features(ev.result.curve)
    z = {f: (lab_f[f] - twin_f[f]) / FEATURE_SCALES[f] for f in FEATURE_SCALES
         if lab_f.get(f) is not None and twin_f.get(f) is not None}
    chi = float(sum(x * x for x in z.values()))
    features = {"z": z, "chi2": chi,
                "beyond": bool(z) and chi > float(chi2.ppf(1 - LEVEL, len(z)))}
    curve_beyond = not any(within_floor(x["error"], x["floor"]) for x in views.values())
    record = {"views": views, "features": features, "curve_beyond": curve_beyond,
              "beyond_noise": curve_beyond or features["beyond"],
              "runs": [str(x.run_dir) for x in evs]}
    (folder / "evidence.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


def lab_case(case: Case, k: int, label: str, effects: dict) -> tuple[Case, str]:
    """The truth's case: its twin (:func:`twin_case`) with the effects or the outside
    physics."""
    c, variant = twin_case(case, k)
    if label == OUTSIDE:
        # Hooke contacts with the effective modulus that gives the Hertz pack's
        # constrained modulus at mid stress, near enough for a calibration to start from
        c = c.with_values({"contact.model": "linear", "contact.effective_modulus": "1.9 GPa"})
    for name, params in effects.items():
        c = c.with_effect(name, params)
    return c, variant


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "tests/data/diagnosis_case.toml"))
    ap.add_argument("--only", help="comma-separated labels of the plan to run (default all)")
    ap.add_argument("--noise", type=noise_option, default="0.4%")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", help="work directory (default: a fresh temporary one)")
    ap.add_argument("--evidence", action="store_true",
                    help="measure each lab against its effect-free twin too (one compression "
                         "per lab with a DEM effect; module doc)")
    ap.add_argument("--lateral", action="store_true",
                    help="the labs measure the lateral stress too (a K0 cell; module doc)")
    ap.add_argument("--rejudge", action="store_true",
                    help="diagnose again the labs already diagnosed (module doc)")
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_confusion_"))
    work.mkdir(parents=True, exist_ok=True)
    case = Case.load(args.case)
    store = RunStore(work / "store")
    todo = plan()
    if args.only:
        want = set(args.only.split(","))
        unknown = want - {lab for lab, _ in todo}
        if unknown:
            ap.error(f"--only: unknown labels {sorted(unknown)}; the plan has: "
                     + ", ".join(lab for lab, _ in todo))
        todo = [(lab, e) for lab, e in todo if lab in want]
    print(f"$ {' '.join(shlex.quote(a) for a in sys.argv)}")
    print(f"case {case.name} ({args.case}); {len(todo)} labs; noise {args.noise:.2%}; "
          + ("lateral stress measured (K0 cell); " if args.lateral else "")
          + f"work in {work}")
    rows, unmade = [], []
    code = code_commit()    # the code loaded now, whatever the checkout becomes during the run
    for k, (label, effects) in enumerate(plan()):
        if (label, effects) not in todo:
            continue
        folder = lab_folder(work, label)
        out = folder / "diagnosis.json"
        truth_case, variant = lab_case(case, k, label, effects)
        first = set_aside(folder) if args.rejudge and out.exists() else None
        if not out.exists():
            folder.mkdir(parents=True, exist_ok=True)
            lab_dir = folder / "lab"
            if lab_dir.exists() and lateral_of(lab_dir) != args.lateral:
                made = "with" if lateral_of(lab_dir) else "without"
                ap.error(f"{lab_dir} was made {made} the lateral stress: run {made} "
                         "--lateral, or use another --work")
            if not lab_dir.exists():
                try:
                    synth(truth_case, lab_dir, noise=args.noise, seed=3 + k, store=store,
                          progress=False, lateral=args.lateral)
                except LiggghtsError as exc:
                    # the truth itself does not reach the case's stresses (a crushing
                    # strength the specimen collapses under): no lab to diagnose, said
                    why = str(exc).splitlines()[0]
                    unmade.append((label, why))
                    print(f"  {label:<42} {variant:<16} no lab: {why}", flush=True)
                    continue
            executor = make_executor(args.jobs)
            t0 = time.time()
            try:
                with open(folder / "diagnosis.log", "w") as fh:
                    diag = diagnose(read_lab(lab_dir), case, store=store, profile=Profile(),
                                    executor=executor, log=timed_log(fh, t0))
            finally:
                executor.close()
            record = diag.to_json()
            record["variant"] = variant
            record["code"] = code
            record["lateral"] = args.lateral
            record["first_minutes"] = (first.get("first_minutes", first["minutes"]) if first
                                       else record["minutes"])
            out.write_text(json.dumps(record, indent=1, default=float) + "\n")
            (folder / "diagnosis.txt").write_text(diag.describe() + "\n")
        if args.evidence and not (folder / "evidence.json").exists():
            executor = make_executor(args.jobs)
            try:
                evidence(folder, twin_case(case, k)[0], store, executor)
            finally:
                executor.close()
        rows.append(row_of(label, out, variant))
        print_row(rows[-1])
    records = [(label, lab_folder(work, label) / "diagnosis.json")
               for label, effects in plan() if (label, effects) not in todo]
    earlier = [row_of(label, out, "") for label, out in records if out.exists()]
    if earlier:
        print(f"and {len(earlier)} labs diagnosed earlier in {work} (counted below):")
        for r in earlier:
            print_row(r)
    report(rows + earlier)
    if unmade:
        print(f"no lab made ({len(unmade)}): " + "; ".join(f"{lab}: {why}" for lab, why in unmade))
    return 0


def lateral_of(lab_dir: Path) -> bool:
    """Whether a lab folder holds the lateral stress."""
    return "lateral_stress_MPa" in json.loads((lab_dir / "meta.json").read_text())["columns"]


def lab_folder(work: Path, label: str) -> Path:
    """A lab's folder in the work directory ("wall_friction:strong" -> wall_friction_strong)."""
    return work / label.replace(":", "_").replace("+", "_and_")


def row_of(label: str, out: Path, variant: str) -> dict:
    """One lab's row of the matrix, from its diagnosis record."""
    d = json.loads(out.read_text())
    best = d["ranking"][0] if d["ranking"] else None
    fall = (best["error_before"] / best["error_after"]
            if best and d["verdict"] not in NO_EFFECT and best["error_after"] else None)
    ev = out.parent / "evidence.json"
    evid = json.loads(ev.read_text()) if ev.exists() else None
    return {"label": label, "truth": truth_of(label), "verdict": d["verdict"],
            "evidence": evid,
            "variant": d.get("variant", variant), "runs": d["runs"],
            "minutes": d.get("first_minutes", d["minutes"]), "fall": fall,
            "fp_rate": d.get("false_positive_rate"), "code": d.get("code", "unknown"),
            "rivals": [r["effect"] for r in d.get("not_told_apart", [])],
            # how often noise alone falls as far as the lowest IC did (its null's p)
            "p_lowest": min((c["p_noise"] for c in d["ranking"]
                             if c.get("p_noise") is not None and not math.isnan(c["p_noise"])),
                            default=None)}


def print_row(r: dict) -> None:
    e = r["evidence"]
    held = "" if e is None else ("twin " + ", ".join(
        f"{v} {x['floors']:.1f}" for v, x in e["views"].items()) + " floors, features "
        f"chi2 {e['features']['chi2']:.1f} of {len(e['features']['z'])}"
        + ("" if e["beyond_noise"] else ": within noise") + "; ")
    print(f"  {r['label']:<42} {r['variant']:<16} verdict {r['verdict']:<30} "
          f"{'right' if right(r['truth'], r['verdict']) else 'WRONG'}  {held}"
          + (f"(not told apart from {', '.join(r['rivals'])}) " if r["rivals"] else "")
          + f"{r['runs']} compressions, {r['minutes']:.1f} min (code {r['code']})", flush=True)


def code_commit() -> str:
    """The commit of the code a record is made by ("+dirty" with uncommitted changes)."""
    def git(*a):
        return subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True,
                              text=True).stdout.strip()
    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


def set_aside(folder: Path) -> dict:
    """Move a lab's diagnosis record aside (diagnosis.rule-CODE.*, never over another
    file) and return it."""
    record = json.loads((folder / "diagnosis.json").read_text())
    tag = f"rule-{record.get('code', 'unknown')}"
    n = 1
    while any((folder / f"diagnosis.{tag}.{x}").exists() for x in ("json", "txt", "log")):
        n += 1
        tag = f"rule-{record.get('code', 'unknown')}-{n}"
    for x in ("json", "txt", "log"):
        if (folder / f"diagnosis.{x}").exists():
            (folder / f"diagnosis.{x}").rename(folder / f"diagnosis.{tag}.{x}")
    return record


def report(rows: list) -> None:
    """The confusion matrix and the summary figures."""
    if not rows:
        print("no lab diagnosed")
        return
    truths = sorted({r["truth"] for r in rows})
    verdicts = sorted({r["verdict"] for r in rows})
    corner = "truth \\ verdict"
    w = max(len(t) for t in truths + [corner]) + 2
    cw = [max(len(v), 3) + 2 for v in verdicts]
    print("\nconfusion matrix (rows: truth, columns: verdict)")
    print(f"{corner:<{w}}" + "".join(f"{v:>{c}}" for v, c in zip(verdicts, cw)))
    for t in truths:
        print(f"{t:<{w}}" + "".join(
            f"{sum(r['truth'] == t and r['verdict'] == v for r in rows):>{c}}"
            for v, c in zip(verdicts, cw)))
    controls = [r for r in rows if r["truth"] == "none"]
    if controls:
        wrong = sum(r["verdict"] not in NO_EFFECT for r in controls)
        print(f"false positives on controls: {wrong} of {len(controls)} "
              f"(the rule states {statistics.median(r['fp_rate'] or 0 for r in controls):.0%})")
        ps = sorted(r["p_lowest"] for r in controls if r["p_lowest"] is not None)
        if ps:
            # each control's lowest IC under its own null: uniform on 0..1 if the null the
            # rule's threshold comes from is right, high if it is conservative; a false
            # positive is a p below the rule's LEVEL
            print("the null's p of each control's lowest IC: " + ", ".join(f"{p:.2f}" for p in ps)
                  + f" (median {statistics.median(ps):.2f}; uniform on 0..1 if the rule's null "
                  "is right, higher where it is conservative)")
    n_right = sum(right(r["truth"], r["verdict"]) for r in rows)
    print(f"right: {n_right} of {len(rows)}")
    with_effect = [r for r in rows if r["truth"] != "none" and r["evidence"] is not None]
    if with_effect:
        silent = [r for r in with_effect if not r["evidence"]["beyond_noise"]]
        seen = [r for r in with_effect if r["evidence"]["beyond_noise"]]
        wrong = sum(r["verdict"] not in NO_EFFECT and not right(r["truth"], r["verdict"])
                    for r in silent)
        print(f"labs whose effect is within the noise (their effect-free twin, their own "
              f"packing at E {E_TRUE}, fits within {WITHIN:g} floors in some view and in "
              f"its features within their {1 - LEVEL:.0%} chi2): {len(silent)} of "
              f"{len(with_effect)}"
              + (" (" + ", ".join(f"{r['label']}: {r['verdict']}" for r in silent) + ")"
                 if silent else ""))
        print(f"right among the labs whose effect is beyond the noise: "
              f"{sum(right(r['truth'], r['verdict']) for r in seen)} of {len(seen)}; among "
              f"those within it: {sum(right(r['truth'], r['verdict']) for r in silent)} of "
              f"{len(silent)}, a wrong effect named on {wrong}")
    split = [r for r in rows if r["rivals"]]
    if split:
        held = sum(any(right(r["truth"], v) for v in [r["verdict"]] + r["rivals"]) for r in split)
        print(f"verdicts not told apart from another candidate: {len(split)}, the truth among "
              f"them in {held} (the verdict itself right in "
              f"{sum(right(r['truth'], r['verdict']) for r in split)})")
    falls = [r["fall"] for r in rows if r["fall"]]
    if falls:
        print(f"median error fall of the named verdicts: {statistics.median(falls):.2f}-fold")
    print(f"per diagnosis: median {statistics.median(r['runs'] for r in rows):.0f} compressions, "
          f"{statistics.median(r['minutes'] for r in rows):.1f} min")


if __name__ == "__main__":
    sys.exit(main())
