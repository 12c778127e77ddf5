#!/usr/bin/env python
"""The diagnosis on labs it never saw: a confusion matrix, truth x verdict.

    .venv/bin/python bench/bench_confusion.py [--case tests/data/diagnosis_case.toml]
        [--only none,wall_friction:strong,...] [--jobs 2] [--noise 0.4%] [--work DIR]

Each lab is made by `synth` from ``--case`` at E = 30 GPa on a packing the diagnosis
never uses (lab.synth.unseen_case: another seed, and in turn the case's own insertion,
a sparse insertion, a cell 1.25 times wider), with 0.4 % noise:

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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from liggghts_oedo.case.schema import Case  # noqa: E402
from liggghts_oedo.cli.options import noise as noise_option  # noqa: E402
from liggghts_oedo.core.errors import LiggghtsError  # noqa: E402
from liggghts_oedo.effects import family_of  # noqa: E402
from liggghts_oedo.engine.executors import make_executor  # noqa: E402
from liggghts_oedo.engine.runner import Profile, RunStore  # noqa: E402
from liggghts_oedo.inference.diagnose import NO_EFFECT, diagnose, timed_log  # noqa: E402
from liggghts_oedo.lab.format import read_lab  # noqa: E402
from liggghts_oedo.lab.synth import synth, unseen_case  # noqa: E402

E_TRUE = "30 GPa"
# effect -> (weak, strong) parameters, as a user would write them
STRENGTHS = {
    "wall_friction": ({"friction": 0.15}, {"friction": 0.4}),
    "apparatus_compliance": ({"modulus": "1 GPa"}, {"modulus": "300 MPa"}),
    "contact_plasticity": ({"plasticity_ratio": 0.2}, {"plasticity_ratio": 0.5}),
    "particle_crushing": ({"strength": "30 MPa"}, {"strength": "15 MPa"}),
    "rolling_resistance": ({"coefficient": 0.1}, {"coefficient": 0.3}),
    "bedding": ({"strain": 5e-4, "closure_stress": "0.5 MPa"},
                {"strain": 2e-3, "closure_stress": "2 MPa"}),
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


def lab_case(case: Case, k: int, label: str, effects: dict) -> tuple[Case, str]:
    """The truth's case: an unseen packing (k-th), E_TRUE, the effects or the outside
    physics."""
    c, variant = unseen_case(case.with_values({"particle.youngs_modulus": E_TRUE}), k)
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
          f"work in {work}")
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
            if not lab_dir.exists():
                try:
                    synth(truth_case, lab_dir, noise=args.noise, seed=3 + k, store=store,
                          progress=False)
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
            record["first_minutes"] = (first.get("first_minutes", first["minutes"]) if first
                                       else record["minutes"])
            out.write_text(json.dumps(record, indent=1, default=float) + "\n")
            (folder / "diagnosis.txt").write_text(diag.describe() + "\n")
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


def lab_folder(work: Path, label: str) -> Path:
    """A lab's folder in the work directory ("wall_friction:strong" -> wall_friction_strong)."""
    return work / label.replace(":", "_").replace("+", "_and_")


def row_of(label: str, out: Path, variant: str) -> dict:
    """One lab's row of the matrix, from its diagnosis record."""
    d = json.loads(out.read_text())
    best = d["ranking"][0] if d["ranking"] else None
    fall = (best["error_before"] / best["error_after"]
            if best and d["verdict"] not in NO_EFFECT and best["error_after"] else None)
    return {"label": label, "truth": truth_of(label), "verdict": d["verdict"],
            "variant": d.get("variant", variant), "runs": d["runs"],
            "minutes": d.get("first_minutes", d["minutes"]), "fall": fall,
            "fp_rate": d.get("false_positive_rate"), "code": d.get("code", "unknown"),
            "rivals": [r["effect"] for r in d.get("not_told_apart", [])],
            # how often noise alone falls as far as the lowest IC did (its null's p)
            "p_lowest": min((c["p_noise"] for c in d["ranking"]
                             if c.get("p_noise") is not None and not math.isnan(c["p_noise"])),
                            default=None)}


def print_row(r: dict) -> None:
    print(f"  {r['label']:<42} {r['variant']:<16} verdict {r['verdict']:<30} "
          f"{'right' if right(r['truth'], r['verdict']) else 'WRONG'}  "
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
