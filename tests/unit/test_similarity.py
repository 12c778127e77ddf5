"""Similarity of the test deck in the particle modulus, checked on the rendered text.

A deck whose contact stiffnesses and stress targets are all doubled, loaded sqrt(2) times
faster, is the same computation in other units: forces at a given overlap double, time
scales as E^-1/2 (timestep, plate speed, damping coefficients follow), so every stress at
a given strain doubles (Hertz with Coulomb friction and linear springs alike). That is
what lets the calibration and the diagnosis scale a run to another modulus. Gravity is the
one term that does not scale (the pack's weight, about 60 Pa here, against a 50 kPa
seating stress). The same pair of runs in LIGGGHTS is bench/bench_similarity.py.
"""
from __future__ import annotations

import math
import re

import pytest
from helpers import SMALL_CASE

from liggghts_oedo.case.schema import Case
from liggghts_oedo.decks.context import render_test
from liggghts_oedo.effects import CATALOGUE

NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])")
ROOT2 = math.sqrt(2.0)
# what each deck line holds, and how it scales when the modulus doubles
FACTORS = ((r"youngsModulus", 2.0), (r" kn ", 2.0), (r" kt ", 2.0),     # stiffness
           (r" LoadingStiffness ", 2.0),
           (r"gamman", ROOT2), (r"gammat", ROOT2),                         # damping, N s/m
           (r"^timestep\s", 1 / ROOT2), (r"^variable\s+vz\s", ROOT2),     # time, plate speed
           (r"sig_top_now", 2.0))                                         # stage targets, Pa


def doubled(case: Case, keys: list[str]) -> Case:
    """The case at twice its moduli, every stress target doubled, sqrt(2) times faster."""
    return case.with_values({
        **{k: f"{2 * case[k] / 1e9:.12g} GPa" for k in keys},
        "test.strain_rate": f"{ROOT2 * case['test.strain_rate']:.12g} 1/s",
        "test.seating_stress": f"{2 * case['test.seating_stress'] / 1e3:.12g} kPa",
        "test.stages": [f"{s['direction']} to {2 * s['target'] / 1e6:.12g} MPa"
                        for s in case["test.stages"]]})


def acted(line: str) -> str:
    """What of a LIGGGHTS line sets quantities: an ``if`` line's condition (its message
    is text; a ``shell`` command it runs is read by :func:`shell_options`), any other line
    without its comment."""
    return line.split('"')[1] if line.startswith("if ") else line.split("#")[0]


def shell_options(line: str) -> dict[str, float]:
    """The numeric ``--option value`` pairs of the shell command a line runs (an effect's
    script, e.g. the crushing step)."""
    cmd = next((q for q in line.split('"') if q.startswith("shell ")), "")
    words = cmd.split()
    return {w: float(v) for w, v in zip(words, words[1:])
            if w.startswith("--") and NUMBER.fullmatch(v)}


def numbers(line: str) -> list[float]:
    """The quantities a line sets; a type-pair table's without its size and its
    wall-wall entry, which no contact uses."""
    vals = [float(x) for x in NUMBER.findall(acted(line))]
    if "peratomtypepair" in line:
        vals = vals[1:-1]
    return vals


def factors(a: str, b: str) -> dict[str, list[float]]:
    """{line of a: b's quantities over a's, one a quantity} over every line that sets one
    (comments and printed text left out)."""
    la, lb = a.splitlines(), b.splitlines()
    assert len(la) == len(lb)
    out = {}
    for x, y in zip(la, lb):
        if x.lstrip().startswith(("#", "print")):
            continue
        nx, ny = numbers(x), numbers(y)
        assert NUMBER.sub("N", x) == NUMBER.sub("N", y), (x, y)
        if nx:
            out[x] = [v / u if u else (1.0 if v == u else math.inf) for u, v in zip(nx, ny)]
    return out


DEM_EFFECTS = sorted(n for n, e in CATALOGUE.items() if e.needs_dem)


@pytest.mark.parametrize("model", ["hertz", "linear"] + DEM_EFFECTS)
def test_the_deck_at_twice_the_modulus_is_the_same_deck_in_other_units(model):
    """The plain decks, and every effect that runs in LIGGGHTS at its default strength:
    its stress-valued parameters double with the modulus, the others stay."""
    case = Case.load(SMALL_CASE)
    keys = ["particle.youngs_modulus"]     # the linear springs' is the effective modulus
    if model == "linear":
        keys.append("contact.effective_modulus")
        case = case.with_values({"contact.model": "linear", keys[-1]: "1.9 GPa",
                                 "contact.stiffness_ratio": 2.0})
    two = doubled(case, keys)
    stresses = set()
    if model in CATALOGUE:
        eff = CATALOGUE[model]
        stresses = {p for p, spec in eff.parameters.items() if spec.kind == "pressure"}
        case = case.with_effect(model)
        two = two.with_effect(model, {p: 2 * eff.parameters[p].default for p in stresses})
    da = render_test(case, packed_zmax=0.006).files
    db = render_test(two, packed_zmax=0.006).files
    assert {k: v for k, v in da.items() if k != "oedometer.in"} == \
        {k: v for k, v in db.items() if k != "oedometer.in"}       # the meshes: lengths
    ratios = factors(da["oedometer.in"], db["oedometer.in"])
    for line, rs in ratios.items():
        # a stiffness, time or target scales by its own factor, every other quantity
        # (lengths, friction, restitution, step counts) stays
        want = next((f for pattern, f in FACTORS if re.search(pattern, acted(line))), 1.0)
        assert rs == pytest.approx([want] * len(rs), rel=1e-8), line
    # every kind is in the deck: stiffness, time, plate speed and the targets
    found = {p for p, _ in FACTORS for line in ratios if re.search(p, acted(line))}
    assert {r"^timestep\s", r"^variable\s+vz\s", r"sig_top_now", r"youngsModulus"} <= found
    assert model != "linear" or {r" kn ", r"gamman"} <= found
    # an effect's script: its stress-valued options double, the others stay
    for x, y in zip(da["oedometer.in"].splitlines(), db["oedometer.in"].splitlines()):
        ox, oy = shell_options(x), shell_options(y)
        assert ox.keys() == oy.keys()
        for opt in ox:
            want = 2.0 if opt[2:].replace("-", "_") in stresses else 1.0
            assert oy[opt] == pytest.approx(want * ox[opt], rel=1e-8), (opt, x)
    gravity = [l for l in da["oedometer.in"].splitlines() if "gravity" in l and "fix" in l]
    assert gravity and gravity[0] in db["oedometer.in"]     # the one term left unscaled
