"""Similarity of the test deck, checked on the rendered text.

In the modulus: a deck whose contact stiffnesses and stress targets are all doubled,
loaded sqrt(2) times faster, is the same computation in other units: forces at a given
overlap double, time scales as E^-1/2 (timestep, plate speed, damping rates follow), so
every stress at a given strain doubles (Hertz with Coulomb friction and linear springs
alike). That is what lets the calibration and the diagnosis scale a run to another
modulus. In size: a specimen s times larger in every length, loaded at 1/s of the strain
rate (one plate speed, one inertial number), is the same computation with lengths and
time x s and every stress the same: the pack's curve is size-free. Gravity is the one term
that scales in neither (the pack's weight, about 60 Pa here, against a 50 kPa seating
stress). The modulus pair in LIGGGHTS is bench/bench_similarity.py.
"""
from __future__ import annotations

import math
import re

import pytest
from helpers import SMALL_CASE

from liggghts_oedo.case.schema import Case
from liggghts_oedo.case.similarity import similar_case
from liggghts_oedo.decks.context import render_test
from liggghts_oedo.effects import CATALOGUE

NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])")
DEM_EFFECTS = sorted(n for n, e in CATALOGUE.items() if e.needs_dem)
ZMAX = 0.006   # m, the packed height the decks are rendered for


def modulus_factors(f: float) -> tuple:
    """(pattern of a deck line, factor of its quantities) at f x the modulus."""
    return ((r"youngsModulus", f), (r" kn ", f), (r" kt ", f),           # stiffness
            (r" LoadingStiffness ", f),
            (r"gamman", f ** 0.5), (r"gammat", f ** 0.5),                  # damping rates, 1/s
            (r"^timestep\s", f ** -0.5), (r"^variable\s+vz\s", f ** 0.5),  # time, plate speed
            (r"sig_top_now", f))                                           # stage targets, Pa


def size_factors(s: float) -> tuple:
    """(pattern, factor) at s x every length."""
    return ((r"^neighbor\s|^variable\s+(zplate0|zbox)\s|^change_box\s|zcylinder", s),  # lengths
            (r" kn ", s), (r" kt ", s), (r" LoadingStiffness ", s),        # stiffness, N/m
            (r"gamman", 1 / s), (r"gammat", 1 / s),                        # damping rates, 1/s
            (r"^timestep\s", s),
            (r"^variable\s+sig_\w+\s+equal\s+v_f_", s ** 2))   # the area a force is over


def acted(line: str) -> str:
    """What of a LIGGGHTS line sets quantities: an ``if`` line's condition (its message
    is text; a ``shell`` command it runs is read by :func:`shell_options`), any other line
    without its comment."""
    return line.split('"')[1] if line.startswith("if ") else line.split("#")[0]


def numbers(line: str) -> list[float]:
    """The quantities a line sets: not the atom types it names, and a type-pair table's
    without its size and its wall-wall entry, which no contact uses."""
    vals = [float(x) for x in NUMBER.findall(re.sub(r"\btype \d+", "", acted(line)))]
    if "peratomtypepair" in line:
        vals = vals[1:-1]
    return vals


def shell_options(line: str) -> dict[str, float]:
    """The numeric ``--option value`` pairs of the shell command a line runs (an effect's
    script, e.g. the crushing step)."""
    cmd = next((q for q in line.split('"') if q.startswith("shell ")), "")
    words = cmd.split()
    return {w: float(v) for w, v in zip(words, words[1:])
            if w.startswith("--") and NUMBER.fullmatch(v)}


def eepa_damping(e: float) -> float:
    """|beta'| of a restitution: EEPA's gamma_n = 2 |beta'| sqrt(m* k1) (LIGGGHTS 3.8)."""
    return abs(math.log(e)) / math.sqrt(math.log(e) ** 2 + math.pi ** 2)


def check_scaled(a: Case, b: Case, factors: tuple, option_factors: dict, s: float = 1.0):
    """b's decks are a's in other units: each line's quantities x its pattern's factor,
    every other quantity (friction, restitution, step counts, gravity) the same; the
    meshes' coordinates x s; an effect script's options x ``option_factors`` (else 1)."""
    da, db = render_test(a, packed_zmax=ZMAX).files, render_test(b, packed_zmax=ZMAX * s).files
    assert da.keys() == db.keys()
    for name in set(da) - {"oedometer.in"}:         # the plates' meshes: their vertices
        xa, xb = ([float(v) for l in d[name].splitlines() if l.strip().startswith("vertex")
                   for v in l.split()[1:]] for d in (da, db))
        assert xa and NUMBER.sub("N", da[name]) == NUMBER.sub("N", db[name])
        assert xb == pytest.approx([s * x for x in xa], rel=1e-9, abs=1e-15), name
    la, lb = da["oedometer.in"].splitlines(), db["oedometer.in"].splitlines()
    assert len(la) == len(lb)
    seen = set()
    eepa = "model edinburgh " in da["oedometer.in"]
    for x, y in zip(la, lb):
        if x.lstrip().startswith(("#", "print")):
            continue
        assert NUMBER.sub("N", x) == NUMBER.sub("N", y), (x, y)
        nx, ny = numbers(x), numbers(y)
        want = next((f for p, f in factors if re.search(p, acted(x))), 1.0)
        seen |= {p for p, _ in factors if re.search(p, acted(x))}
        if eepa and "coefficientRestitution" in x:
            # EEPA damps with sqrt(m* k1), k1 in N/m^1.5: matched to Hertz's damping, its
            # beta' carries the overlap's (1/4) power, so it moves as s^(1/4) in size
            nx, ny = [eepa_damping(v) for v in nx], [eepa_damping(v) for v in ny]
            want = s ** 0.25
        assert ny == pytest.approx([want * v for v in nx], rel=1e-8), x
        ox, oy = shell_options(x), shell_options(y)
        assert ox.keys() == oy.keys()
        for opt, v in ox.items():
            assert oy[opt] == pytest.approx(option_factors.get(opt, 1.0) * v, rel=1e-8), (opt, x)
    return seen


def with_model(model: str) -> Case:
    """The small case as ``model`` (hertz, linear or an effect at its default strength)."""
    case = Case.load(SMALL_CASE)
    if model == "linear":
        return case.with_values({"contact.model": "linear",
                                 "contact.effective_modulus": "1.9 GPa",
                                 "contact.stiffness_ratio": 2.0})
    return case.with_effect(model) if model in CATALOGUE else case


def effect_params(model: str, kind: str) -> dict[str, float]:
    """An effect's parameters of unit kind ``kind`` with their values in the case."""
    if model not in CATALOGUE:
        return {}
    case = Case.load(SMALL_CASE).with_effect(model)
    return {p: case.effects[model][p] for p, spec in CATALOGUE[model].parameters.items()
            if spec.kind == kind}


def option(param: str) -> str:
    return "--" + param.replace("_", "-")


@pytest.mark.parametrize("model", ["hertz", "linear"] + DEM_EFFECTS)
def test_the_deck_at_twice_the_modulus_is_the_same_deck_in_other_units(model):
    """The plain decks, and every effect that runs in LIGGGHTS at its default strength:
    its stress-valued parameters double with the modulus, the others stay."""
    case = with_model(model)
    stresses = effect_params(model, "pressure")
    two = similar_case(case, modulus=2.0)
    seen = check_scaled(case, two, modulus_factors(2.0),
                        {option(p): 2.0 for p in stresses})
    # every kind is in the deck: stiffness, time, plate speed and the targets
    assert {r"^timestep\s", r"^variable\s+vz\s", r"sig_top_now", r"youngsModulus"} <= seen
    assert model != "linear" or {r" kn ", r"gamman"} <= seen


# a modulus that depends on the size is what breaks size similarity, by design
@pytest.mark.parametrize("model", ["hertz", "linear"] + [
    m for m in DEM_EFFECTS if m != "size_dependent_stiffness"])
def test_the_deck_of_a_specimen_twice_the_size_is_the_same_deck_in_other_units(model):
    """Every length x 2 (sizes, ring, packed height, length-valued effect parameters), the
    strain rate / 2: lengths, time and stiffnesses in N/m x 2, stresses the same."""
    case = with_model(model)
    lengths = effect_params(model, "length")
    big = similar_case(case, length=2.0)
    seen = check_scaled(case, big, size_factors(2.0), {option(p): 2.0 for p in lengths}, s=2.0)
    assert {r"^timestep\s", size_factors(2.0)[0][0]} <= seen
    assert model != "linear" or {r" kn ", r"gamman"} <= seen
