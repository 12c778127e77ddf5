"""Kozeny-Carman permeability against Table 3 of the reference study.

K = (1/C) (1/S0^2) e^3/(1+e) with C = 5 and S0 = sum_i w_i 6/d_i. The table
prints porosities to 3 (or 2) decimals and K to 3 significant figures, so a
printed K is reproduced when some porosity within the porosity's rounding
gives a K that rounds to it. K rises monotonically with porosity, so that is
the case exactly when K(n - dn) < K_printed + dK and K(n + dn) >= K_printed - dK.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from liggghts_oedo.analysis.permeability import (
    kozeny_carman,
    porosity_from_void_ratio,
    void_ratio,
)
from liggghts_oedo.core.psd import PSD

MM = 1e-3
M2_TO_MM2 = 1e6

PSDS = {
    "0.5 mm": PSD((0.5 * MM,), (1.0,)),
    "0.7 mm": PSD((0.7 * MM,), (1.0,)),
    "2 mm": PSD((2 * MM,), (1.0,)),
    "50% 0.5 - 50% 2 mm": PSD((0.5 * MM, 2 * MM), (0.5, 0.5)),
}

# Table 3: pack, initial porosity, initial void ratio, final porosity, final void
# ratio, initial K (mm^2), final K (mm^2), reduction (%), as printed (porosities as
# strings, to keep the number of printed decimals)
TABLE3 = [
    ("0.5 mm", "0.407", "0.69", "0.359", "0.56", "2.63e-4", "1.57e-4", "40.3"),
    ("0.7 mm", "0.407", "0.69", "0.362", "0.57", "5.22e-4", "3.17e-4", "39.2"),
    ("2 mm", "0.407", "0.69", "0.364", "0.57", "4.26e-3", "2.66e-3", "37.5"),
    ("50% 0.5 - 50% 2 mm", "0.323", "0.48", "0.27", "0.37", "2.61e-4", "1.35e-4", "48.2"),
]


def half_unit(printed: str) -> float:
    """Half a unit in the last printed digit: '0.407' -> 0.0005, '2.63e-4' -> 0.005e-4."""
    mantissa, _, exponent = printed.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (-decimals) * 10.0 ** (int(exponent) if exponent else 0)


def K_mm2(pack: str, porosity: float) -> float:
    return float(kozeny_carman(void_ratio(porosity), PSDS[pack].specific_surface(), 5.0)) \
        * M2_TO_MM2


NOT_REPRODUCIBLE = {("0.5 mm", "initial")}
XFAIL_REASON = (
    "Table 3 prints K = 2.63e-4 mm^2 for the 0.5 mm pack at porosity 0.407, but "
    "Kozeny-Carman with S0 = 6/d = 12 per mm gives 2.66e-4 mm^2 there and at least "
    "2.65e-4 mm^2 anywhere in 0.4065-0.4075; 2.63e-4 needs porosity 0.406. The same "
    "formula reproduces the other seven K values, so the table's entry is inconsistent "
    "with its own porosity.")


def k_cases():
    for row in TABLE3:
        pack, n0, _, n1, _, k0, k1, _ = row
        for which, n, k in (("initial", n0, k0), ("final", n1, k1)):
            marks = [pytest.mark.xfail(strict=True, reason=XFAIL_REASON)] \
                if (pack, which) in NOT_REPRODUCIBLE else []
            yield pytest.param(pack, n, k, id=f"{pack} {which}", marks=marks)


@pytest.mark.parametrize("pack, porosity, K_printed", list(k_cases()))
def test_kozeny_carman_reproduces_table3(pack, porosity, K_printed):
    n, dn = float(porosity), half_unit(porosity)
    K, dK = float(K_printed), half_unit(K_printed)
    lowest, highest = K_mm2(pack, n - dn), K_mm2(pack, n + dn)
    assert lowest < K + dK and highest >= K - dK, (
        f"{pack}: porosities {n - dn:.4f}..{n + dn:.4f} give K {lowest:.4g}..{highest:.4g} "
        f"mm^2, none rounds to {K_printed}")


def test_the_irreproducible_entry_needs_porosity_0406():
    """The measured fact behind the xfail above: 2.63e-4 mm^2 needs porosity 0.406."""
    assert K_mm2("0.5 mm", 0.407) == pytest.approx(2.66e-4, abs=0.005e-4)
    n = brentq(lambda x: K_mm2("0.5 mm", x) - 2.63e-4, 0.3, 0.5)
    assert round(n, 3) == 0.406


@pytest.mark.parametrize("row", TABLE3, ids=[r[0] for r in TABLE3])
def test_void_ratios_of_table3(row):
    _, n0, e0, n1, e1, *_ = row
    for n, e in ((n0, e0), (n1, e1)):
        assert abs(float(void_ratio(float(n))) - float(e)) <= half_unit(e) + 1e-12, (n, e)


@pytest.mark.parametrize("row", TABLE3, ids=[r[0] for r in TABLE3])
def test_reduction_percent_from_printed_K(row):
    """The printed reduction 100 (1 - K_final/K_initial) follows from the printed K
    values within their rounding (and its own, 0.05 %)."""
    _, *_, k0, k1, reduction = row
    K0, K1, r = float(k0), float(k1), float(reduction)
    d0, d1 = half_unit(k0), half_unit(k1)
    lowest = 100 * (1 - (K1 + d1) / (K0 - d0))
    highest = 100 * (1 - (K1 - d1) / (K0 + d0))
    assert lowest - 0.05 <= r <= highest + 0.05, (lowest, 100 * (1 - K1 / K0), highest)


def test_specific_surfaces_of_the_study_packs():
    assert PSDS["0.5 mm"].specific_surface() == pytest.approx(12_000.0)
    assert PSDS["2 mm"].specific_surface() == pytest.approx(3_000.0)
    assert PSDS["50% 0.5 - 50% 2 mm"].specific_surface() == pytest.approx(7_500.0)


def test_kozeny_carman_formula_and_scaling():
    e, S0 = 0.69, 8571.4
    K = kozeny_carman(e, S0, 5.0)
    assert K == pytest.approx(0.2 / S0 ** 2 * e ** 3 / (1 + e), rel=1e-14)
    assert kozeny_carman(e, S0, 2.5) == pytest.approx(2 * K)       # K ~ 1/C
    assert kozeny_carman(e, 2 * S0, 5.0) == pytest.approx(K / 4)   # K ~ 1/S0^2
    # vectorised over void ratio, rising with it
    Ks = kozeny_carman(np.linspace(0.3, 0.9, 7), S0)
    assert Ks.shape == (7,) and np.all(np.diff(Ks) > 0)


def test_void_ratio_and_porosity_are_inverse():
    n = np.linspace(0.05, 0.6, 12)
    assert porosity_from_void_ratio(void_ratio(n)) == pytest.approx(n, rel=1e-14)
    assert float(void_ratio(0.5)) == 1.0
    assert math.isclose(float(porosity_from_void_ratio(1.0)), 0.5)
