"""The stages of a lab test and its branches: the protocol found from the stress reversals
where none is stated, the curve cut at each stage's turning point, and the branch names
(load, unload, reload) the comparison works on."""
from __future__ import annotations

import numpy as np
import pandas as pd

from liggghts_oedo.case.schema import Stage
from liggghts_oedo.core.columns import STRAIN, STRESS
from liggghts_oedo.lab.checks import fail_at

REVERSALS_PER_STAGE = 3       # strain reversals beyond this many a declared stage: disorder
STAGE_TOLERANCE = 0.03   # a stage counts as reached within 3 % of its stress span


def stages_from_reversals(stress: np.ndarray, hysteresis: float = 0.05) -> list:
    """Stages of a curve without a stated protocol: the stress reversals.

    A reversal counts when the stress moves back by more than ``hysteresis``
    of its range, so measurement noise makes none.
    """
    s = np.asarray(stress, float)
    h = hysteresis * (s.max() - s.min())
    stages, direction, extreme = [], "load", s[0]
    for x in s[1:]:
        if direction == "load":
            if x > extreme:
                extreme = x
            elif x < extreme - h:
                stages.append(Stage("load", _round_target(extreme), "stress"))
                direction, extreme = "unload", x
        else:
            if x < extreme:
                extreme = x
            elif x > extreme + h:
                stages.append(Stage("unload", _round_target(extreme), "stress"))
                direction, extreme = "load", x
    stages.append(Stage(direction, _round_target(extreme), "stress"))
    return stages


def _round_target(mpa: float) -> float:
    """MPa -> Pa, rounded to 3 significant digits (a reversal is not a precise target)."""
    if mpa <= 0:
        return 0.0
    return float(f"{mpa:.3g}") * 1e6


def split_stages(stress: np.ndarray, stages: list, file="curve.csv") -> list[tuple[int, int]]:
    """Row ranges [a, b) of each stage: a stage ends at the extreme stress reached
    once the curve is within STAGE_TOLERANCE of the stage span from its target.

    Raises LabDataError naming the stage the curve never reaches.
    """
    s = np.asarray(stress, float) * 1e6
    n = len(s)
    cuts = []
    start = 0
    prev_target = s[0]
    for k, st in enumerate(stages, start=1):
        if start >= n:
            fail_at(file, f"the curve ends before stage {k} ({st.label()}); it has {n} rows")
        tol = STAGE_TOLERANCE * max(abs(st.target - prev_target), 0.05 * st.target, 1.0)
        seg = s[start:]
        if st.direction == "load":
            hit = np.nonzero(seg >= st.target - tol)[0]
        else:
            hit = np.nonzero(seg <= st.target + tol)[0]
        if hit.size == 0:
            best = seg.max() if st.direction == "load" else seg.min()
            fail_at(file, f"the curve never reaches stage {k} ({st.label()}): after row "
                  f"{start + 1} the stress goes {'up' if st.direction == 'load' else 'down'} "
                  f"to {best / 1e6:.4g} MPa only (the stated stages are "
                  f"{', '.join(x.label() for x in stages)})", column=STRESS)
        i = start + int(hit[0])
        # the turning point: the extreme of the run that stays near the target
        j = i
        while j + 1 < n and (s[j + 1] >= st.target - tol if st.direction == "load"
                             else s[j + 1] <= st.target + tol):
            j += 1
        run = s[i:j + 1]
        end = i + int(np.argmax(run) if st.direction == "load" else np.argmin(run)) + 1
        if k == len(stages):
            end = n
        cuts.append((start, end))
        start, prev_target = end, st.target
    return cuts


def branch_names(stages: list, stage_col: np.ndarray) -> np.ndarray:
    """'load' (virgin loading), 'unload', 'reload' (loading after an unload), per row."""
    labels, seen_unload = {0: "load"}, False
    for k, st in enumerate(stages, start=1):
        if st.direction == "unload":
            seen_unload = True
            labels[k] = "unload"
        else:
            labels[k] = "reload" if seen_unload else "load"
    return np.array([labels[int(k)] for k in stage_col], dtype=object)


def order_warnings(curve: pd.DataFrame, file, stages: list, declared: bool) -> list[str]:
    """A strain that reverses many times more often than the declared stages make it:
    rows out of test order, or another protocol than the one declared. (The strain, not
    the stress: a crushing specimen's stress drops again and again while it keeps
    compressing.)"""
    if not declared:
        return []
    found = len(stages_from_reversals(curve[STRAIN].to_numpy()))
    if found <= REVERSALS_PER_STAGE * len(stages):
        return []
    return [f"{file}: the strain reverses by more than 5 % of its range {found - 1} times, "
            f"the {len(stages)} stages declared {len(stages) - 1} times: are the rows in test "
            "order (the package does not sort them), and is the protocol the one declared?"]
