"""The lab curve's own noise: its misfit against itself smoothed per branch. A model that
misses the lab by several times this disagrees with it beyond noise."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.signal import savgol_filter

from liggghts_oedo.lab.compare import compare
from liggghts_oedo.lab.format import STRAIN, STRESS, LabTest


def lab_as_model(lab: LabTest, smooth: bool = True) -> pd.DataFrame:
    """The lab curve in the model's columns, smoothed per branch (Savitzky-Golay)."""
    c = lab.curve.copy()
    if smooth:
        for a, b, _ in lab.branches():
            n = b - a
            w = min(n - (1 - n % 2), max(7, (n // 8) | 1))
            if w >= 5:
                for col in (STRAIN, STRESS):
                    c.loc[c.index[a:b], col] = savgol_filter(c[col].to_numpy()[a:b], w, 2)
    return c


def lab_noise(lab: LabTest) -> tuple[float, float]:
    """(error of the smoothed lab against the lab, lag-1 autocorrelation of its residual)."""
    smooth = lab_as_model(lab)
    cmp = compare(smooth, lab)
    r = (lab.curve[STRESS] - smooth[STRESS]).to_numpy()
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if len(r) > 3 and np.std(r) > 0 else 0.0
    return float(cmp.error), (0.0 if not math.isfinite(rho) else rho)
