"""Names of the columns every curve table shares (model and lab), and its branches."""
from __future__ import annotations

import numpy as np

STRAIN = "axial_strain"
STRESS = "axial_stress_MPa"
LATERAL = "lateral_stress_MPa"


def branch_ranges(stage_col, branch_col) -> list[tuple[int, int, str]]:
    """Contiguous runs of one stage (stage 0, the seating, joins the first load)."""
    st = np.asarray(stage_col).astype(int).copy()
    st[st == 0] = 1
    cuts = np.r_[0, np.nonzero(st[1:] != st[:-1])[0] + 1, len(st)]
    return [(int(a), int(b), str(branch_col[a])) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def branch_labels(stage_dirs: dict, stages) -> np.ndarray:
    """'load' for virgin loading, 'unload', and 'reload' for loading after an unload."""
    out = []
    seen_unload = False
    labels = {}
    for s in sorted(stage_dirs):
        d = stage_dirs[s]
        if d == "unload":
            seen_unload = True
            labels[s] = "unload"
        else:
            labels[s] = "reload" if seen_unload else "load"
    for s in stages:
        out.append(labels.get(int(s), "load"))
    return np.array(out, dtype=object)
