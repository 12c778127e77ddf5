"""The calibrated modulus's interval: the prediction interval of one more packing."""
from __future__ import annotations

import math

import numpy as np
import pytest

from liggghts_oedo.inference.calibrate.interval import (
    PackingEstimate,
    interval_seeds,
    make_interval,
    other_procedure,
)


def estimates(values):
    return [PackingEstimate(10007 + 1000 * i, 0.4, v, 0.01) for i, v in enumerate(values)]


def test_interval_by_hand():
    """ln E = ln 30, ln 32, ln 34 GPa: s = sample sd, t(0.95, 2) = 2.919986,
    half width t s sqrt(1 + 1/3) around the geometric mean."""
    iv = make_interval("particle.youngs_modulus", estimates([30e9, 32e9, 34e9]))
    x = np.log([30e9, 32e9, 34e9])
    s = x.std(ddof=1)
    half = 2.919986 * s * math.sqrt(4 / 3)
    assert iv.centre == pytest.approx(math.exp(x.mean()))
    assert iv.low == pytest.approx(math.exp(x.mean() - half), rel=1e-6)
    assert iv.high == pytest.approx(math.exp(x.mean() + half), rel=1e-6)
    assert iv.scatter == pytest.approx(s) and iv.level == 0.9
    assert iv.to_json()["packings"][1]["seed"] == 11007


def test_interval_covers_one_more_packing_at_its_stated_level():
    """Packings scatter the fitted modulus log-normally; the lab's fabric is one more
    draw. Over many repetitions the 90 % interval from three packings holds the truth in
    90 % of them (sampling error 0.7 % at 2000 repetitions)."""
    rng = np.random.default_rng(7)
    truth, sigma, hits, n = 20e9, 0.09, 0, 2000
    for _ in range(n):
        lab_fabric = rng.normal(0, sigma)
        fits = truth * np.exp(rng.normal(0, sigma, 3) - lab_fabric)
        iv = make_interval("k", estimates(fits))
        hits += iv.low <= truth <= iv.high
    assert hits / n == pytest.approx(0.90, abs=0.025)


def test_other_packings_use_the_diagnosis_seeds():
    class C(dict):
        pass
    assert interval_seeds(C({"packing.seed": 10007}), 3) == [{"packing.seed": 11007},
                                                             {"packing.seed": 12007}]
    assert interval_seeds(C({"packing.seed": 10007}), 1) == []


def test_the_second_procedure_packs_a_sparser_cloud_on_a_seed_of_its_own():
    class C(dict):
        pass
    case = C({"packing.seed": 10007, "packing.insertion_volume_fraction": 0.3})
    other = other_procedure(case)
    assert other["packing.insertion_volume_fraction"] == pytest.approx(0.15)
    assert other["packing.seed"] not in {s["packing.seed"] for s in interval_seeds(case, 9)}
    assert other["packing.seed"] != case["packing.seed"]


def test_an_interval_over_two_procedures_says_so():
    ests = estimates([30e9, 32e9, 34e9])
    ests.append(PackingEstimate(10507, 0.41, 28e9, 0.01, "insertion 0.15"))
    iv = make_interval("particle.youngs_modulus", ests)
    assert iv.procedures == 2
    assert "another packing procedure" in iv.to_json()["holds"]
    assert iv.to_json()["packings"][-1]["procedure"] == "insertion 0.15"
    text = iv.describe(lambda x: f"{x / 1e9:.1f} GPa")
    assert "packed 2 ways" in text and "28.0 GPa (insertion 0.15)" in text
    assert iv.low < make_interval("particle.youngs_modulus", ests[:3]).low
    assert "another" not in make_interval("k", ests[:3]).to_json()["holds"]
