"""What a lab curve can be: the plausibility checks that refuse a unit mistake (naming the
file, row and column, and how to declare the unit) and the warnings for what may be right
but looks wrong (rows out of order, a porosity meta.json contradicts, a record that does
not start at seating). Nothing is converted silently."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.core.columns import LATERAL, STRAIN, STRESS
from liggghts_oedo.core.errors import LabDataError

SIDE_STRESSES = ("bottom_stress_MPa", LATERAL)
# an oedometer strain above this (as a fraction) is percent written as a fraction; a
# stress above this (MPa) is kPa or Pa written as MPa
MAX_PLAUSIBLE_STRAIN = 0.5
MAX_PLAUSIBLE_STRESS_MPA = 2000.0
MIN_PLAUSIBLE_STRAIN = 1e-3   # a largest strain below this is a unit mistake (or no test)
POROSITY_STRAIN_RATIO = (0.7, 1.4)   # strain column / strain from the porosity column
OUTLIER_SIGMAS = 10.0         # robust sigmas off the running median that make an outlier
OUTLIER_RANGE = 0.05          # ... and at least this fraction of the strain range
SIDE_STRESS_RATIO = 10.0      # a bottom or lateral stress this many times the axial is a unit
SIDE_STRESS_NOISE = 0.1       # ... and one below -this x the largest axial stress, no noise
POROSITY_AGREEMENT = 0.01     # meta.json's initial porosity against the column's first
START_RATIO = 5.0             # a first stress this many seating stresses up: not from seating


def where_in(file, row=None, column=None) -> str:
    s = str(file)
    if row is not None:
        s += f", row {row + 1} (line {row + 2})"
    if column is not None:
        s += f", column {column!r}"
    return s


def fail_at(file, msg, row=None, column=None):
    raise LabDataError(f"{where_in(file, row, column)}: {msg}")


def check_seating(seating_Pa: float, stages: list, given: bool, mfile):
    """The seating stress, where the record starts, lies below the first stage's target."""
    first = stages[0].target if stages else None
    if first is not None and seating_Pa >= first:
        where = "--seating-stress" if given else f"{mfile}: [test.seating_stress_kPa]"
        raise LabDataError(f"{where}: the seating stress {seating_Pa / 1e3:g} kPa is not below "
                           f"the first stage's target ({stages[0].label()}): the seating "
                           "stress is where the record starts, before the first loading")


def porosity_warnings(curve: pd.DataFrame, specimen: dict, mfile, file) -> list[str]:
    """meta.json's initial porosity against the porosity column's first row."""
    n0 = specimen.get("initial_porosity")
    if n0 is None or "porosity" not in curve:
        return []
    first = float(curve["porosity"].iloc[0])
    if abs(first - n0) <= POROSITY_AGREEMENT:
        return []
    return [f"{mfile}: [specimen.initial_porosity] {n0:g} but {file}'s porosity column starts "
            f"at {first:.4g}: the specimen's porosity (case-from-lab) is meta.json's, the void "
            "ratios (compression) the column's; make them agree"]


def start_warnings(curve: pd.DataFrame, seating_Pa: float, file) -> list[str]:
    """A record whose first stress lies far above the seating stress does not start at
    seating: a stress history before it (a preload) is likely."""
    first = float(curve[STRESS].iloc[0]) * 1e6
    if seating_Pa <= 0 or first <= START_RATIO * seating_Pa:
        return []
    return [f"{file}: the first stress, {first / 1e6:.4g} MPa, is {first / seating_Pa:.0f} x "
            f"the seating stress ({seating_Pa / 1e3:g} kPa): the record does not start at "
            "seating; if the specimen was loaded before it, its first branch is a reload (the "
            "diagnosis's preloading candidate models such a history)"]


def without_repeats(curve: pd.DataFrame, notes: list) -> pd.DataFrame:
    """The curve with each row that repeats the strain and stress of the row before it
    dropped (a logger's repeated record holds no new point, and counts twice in a fit)."""
    rep = (curve[STRAIN].diff() == 0) & (curve[STRESS].diff() == 0)
    if not rep.any():
        return curve
    notes.append(f"{int(rep.sum())} rows repeat the strain and stress of the row before "
                 "them: kept once")
    return curve[~rep].reset_index(drop=True)


def check_other_columns(curve: pd.DataFrame, csv_path: Path, notes: list):
    """The optional columns, in their units, against what they can be: a porosity is a
    fraction, a void ratio positive, a bottom or lateral stress neither a large negative
    nor many times the axial stress (each names its row and how to declare the unit). A
    void ratio without a porosity gives the porosity, said in ``notes``."""
    hint = "declare its unit in meta.json, e.g. \"columns\": {{\"{c}\": \"{u}\"}}"
    if "porosity" in curve:
        n = curve["porosity"].to_numpy()
        bad = np.nonzero(~((n > 0) & (n < 1)))[0]
        if bad.size:
            i = int(bad[0])
            more = (f"; a porosity in percent? {hint.format(c='porosity', u='%')}"
                    if 1 <= n[i] < 100 else "")
            fail_at(csv_path, f"porosity {n[i]:g} is not a fraction in (0, 1){more}",
                  row=i, column="porosity")
    if "void_ratio" in curve:
        e = curve["void_ratio"].to_numpy()
        bad = np.nonzero(~(e > 0))[0]
        if bad.size:
            fail_at(csv_path, f"void ratio {e[bad[0]]:g} is not positive", row=int(bad[0]),
                  column="void_ratio")
        if "porosity" not in curve:
            curve["porosity"] = e / (1 + e)
            notes.append("porosity from the void_ratio column, n = e / (1 + e)")
    top = float(curve[STRESS].max())
    for col in [c for c in SIDE_STRESSES if c in curve]:
        v = curve[col].to_numpy()
        i = int(np.argmax(v))
        if v[i] > SIDE_STRESS_RATIO * top:
            fail_at(csv_path, f"{col} {v[i]:g} MPa is {v[i] / top:.0f} x the largest axial "
                  f"stress ({top:g} MPa): a column in kPa read as MPa? "
                  + hint.format(c=col, u="kPa"), row=i, column=col)
        j = int(np.argmin(v))
        if v[j] < -SIDE_STRESS_NOISE * top:
            fail_at(csv_path, f"{col} {v[j]:g} MPa is negative beyond noise ({SIDE_STRESS_NOISE:.0%} "
                  f"of the largest axial stress, {top:g} MPa): the plates and the ring are "
                  "pressed, not pulled (a sign convention with tension positive? write "
                  "compression positive)", row=j, column=col)


def check_strain(curve, file, col, n0, declared):
    e = curve[STRAIN].to_numpy()
    i = int(np.argmax(np.abs(e)))
    emax = float(abs(e[i]))
    hint = (f"if the column is in percent, declare it: \"columns\": {{\"{col}\": \"%\"}} in "
            "meta.json, or --strain-unit %")
    if declared in ("%", "percent", "pct"):
        hint = "the column is declared in percent; check the declaration"
    if emax > 1:
        fail_at(file, f"strain {e[i]:g} is above 1: a strain written in percent? {hint}",
              row=i, column=col)
    if emax > MAX_PLAUSIBLE_STRAIN:
        fail_at(file, f"strain {e[i]:g} is implausible for an oedometer (above "
              f"{MAX_PLAUSIBLE_STRAIN:g}): a strain written in percent? {hint}", row=i, column=col)
    if n0 is not None and e[i] > 0:
        n_end = 1 - (1 - n0) / (1 - e[i])
        if n_end < 0.05:
            fail_at(file, f"strain {e[i]:g} would leave a porosity of {n_end:.3f} from the initial "
                  f"{n0:g}: a strain written in percent? {hint}", row=i, column=col)
    if float(e.max()) <= 0:
        fail_at(file, "the strain never becomes positive: compression must be positive", column=col)
    if declared in ("%", "percent", "pct") and emax < MIN_PLAUSIBLE_STRAIN:
        fail_at(file, f"the largest strain is {emax * 100:g} % ({emax:g}), implausibly small for "
              f"an oedometer: the column is declared in percent, are its values fractions? "
              f"Then declare \"columns\": {{\"{col}\": \"1\"}} in meta.json, or --strain-unit 1",
              row=i, column=col)


def strain_warnings(curve, file, col, declared) -> list[str]:
    """What may be right but looks wrong: a strain column the curve's own porosity column
    contradicts, a strain far off its neighbours."""
    out = []
    e = curve[STRAIN].to_numpy()
    n = curve["porosity"].to_numpy() if "porosity" in curve else None
    if n is not None and np.all(n < 1):
        from_n = 1 - (1 - n[0]) / (1 - n)
        de = e - e[0]
        if float(np.dot(from_n, from_n)) > 0:
            k = float(np.dot(de, from_n) / np.dot(from_n, from_n))
            lo, hi = POROSITY_STRAIN_RATIO
            if not lo <= k <= hi:
                unit = f"declared {declared!r}" if declared is not None else "undeclared"
                out.append(f"{where_in(file, column=col)}: the strain ({unit}) is {k:.3g} x the "
                           f"strain the porosity column gives (largest {float(de.max()):.4g} "
                           f"against {float(from_n.max()):.4g}); check the strain unit "
                           "(percent is \"%\" in meta.json columns, or --strain-unit %) and the "
                           "porosity column")
    if len(e) >= 5:
        med = pd.Series(e).rolling(5, center=True, min_periods=3).median().to_numpy()
        d = e - med
        sigma = 1.4826 * float(np.median(np.abs(d)))
        limit = max(OUTLIER_SIGMAS * sigma, OUTLIER_RANGE * float(e.max() - e.min()))
        for i in np.nonzero(np.abs(d) > limit)[0][:3]:
            out.append(f"{where_in(file, int(i), col)}: strain {e[i]:g} is far from its "
                       f"neighbours (running median {med[i]:.4g}): an outlier? It is kept")
    return out


def check_stress(curve, file, col, stages, declared):
    s = curve[STRESS].to_numpy()
    i = int(np.argmax(s))
    smax = float(s[i])
    if smax <= 0:
        fail_at(file, "the stress never becomes positive: compression must be positive", column=col)
    hint = (f"declare the unit: \"columns\": {{\"{col}\": \"kPa\"}} in meta.json, or "
            "--stress-unit kPa")
    if stages:
        tmax = max(st.target for st in stages) / 1e6
        if smax > 100 * tmax:
            ratio = smax / tmax
            unit = "kPa" if ratio < 3e4 else "Pa"
            fail_at(file, f"the largest stress is {smax:g} but the stages load to at most "
                  f"{tmax:g} MPa ({ratio:.0f}x less): the column looks like {unit} read as "
                  f"MPa; {hint.replace('kPa', unit)}", row=i, column=col)
    if smax > MAX_PLAUSIBLE_STRESS_MPA:
        fail_at(file, f"stress {smax:g} MPa is implausible for an oedometer: a stress in kPa "
              f"(or Pa) read as MPa? {hint}", row=i, column=col)
