"""Lab folders and stand-in curves the tests build: a lab-format folder from arrays, a staged
protocol curve, an e-log curve, a stand-in model curve of a given modulus."""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd

from liggghts_oedo.lab.format import LabTest, read_lab

STAGES = [["load", 5], ["unload", 1], ["load", 10]]

META = {
    "specimen": {"diameter_mm": 6.0, "height_mm": 5.8, "initial_porosity": 0.45},
    "particles": {"sizes_mm": [0.7], "fractions": [1.0], "density_kg_m3": 2023,
                  "poisson_ratio": 0.2, "friction": 0.5},
    "test": {"type": "oedometer", "loading_rate_mm_s": 0.01, "seating_stress_kPa": 50,
             "stages": STAGES},
    "columns": {"axial_strain": "1", "axial_stress_MPa": "MPa"},
}


def protocol_curve(n=60, k=1.1e4, unload_stiffness=600.0):
    """(strain, stress MPa) of load to 5 MPa, unload to 1 MPa, reload to 10 MPa."""
    e1 = np.linspace(0, (5 / k) ** (2 / 3), n)
    s1 = k * e1 ** 1.5
    s2 = np.linspace(5, 1, n // 2)[1:]
    e2 = e1[-1] - (5 - s2) / unload_stiffness
    s3 = np.linspace(1, 5, n // 2)[1:]
    e3 = e2[-1] + (s3 - 1) / unload_stiffness
    e_top = (10 / k) ** (2 / 3)
    e4 = np.linspace(e3[-1], e3[-1] + (e_top - e1[-1]), n)[1:]
    s4 = 5 + (10 - 5) * (e4 - e4[0]) / (e4[-1] - e4[0])
    e = np.r_[e1, e2, e3, e4]
    s = np.r_[s1, s2, s3, s4]
    s[0] = 0.05
    return e, s


def write_lab(folder, strain=None, stress=None, meta=None, columns=None, extra=None):
    folder.mkdir(parents=True, exist_ok=True)
    e, s = protocol_curve()
    strain = e if strain is None else strain
    stress = s if stress is None else stress
    cols = columns or ("axial_strain", "axial_stress_MPa")
    df = pd.DataFrame({cols[0]: strain, cols[1]: stress})
    for k, v in (extra or {}).items():
        df[k] = v
    df.to_csv(folder / "curve.csv", index=False)
    (folder / "meta.json").write_text(json.dumps(META if meta is None else meta))
    return folder


def branch(s_from, s_to, n=200):
    return np.logspace(math.log10(s_from), math.log10(s_to), n)


def elog_curve(e0, cc, cs, s0=0.05, s1=5.0, s2=1.0, s3=10.0, n=200, k0=None):
    """Load s0 -> s1 on e = e0 - cc log(s/s0), unload to s2 and reload to s1 on the swelling
    line of slope cs, then on along the virgin line to s3."""
    sa, sb = branch(s0, s1, n), branch(s1, s2, n)[1:]
    sc = branch(s2, s3, n)[1:]
    e1 = e0 - cc * math.log10(s1 / s0)
    ea = e0 - cc * np.log10(sa / s0)
    eb = e1 + cs * np.log10(s1 / sb)
    ec = np.where(sc <= s1, e1 + cs * np.log10(s1 / sc), e1 - cc * np.log10(sc / s1))
    s = np.r_[sa, sb, sc]
    e = np.r_[ea, eb, ec]
    c = pd.DataFrame({"axial_strain": (e0 - e) / (1 + e0), "axial_stress_MPa": s,
                      "void_ratio": e,
                      "stage": np.r_[np.ones(len(sa)), 2 * np.ones(len(sb)), 3 * np.ones(len(sc))].astype(int),
                      "branch": ["load"] * len(sa) + ["unload"] * len(sb) + ["reload"] * len(sc)})
    if k0 is not None:
        c["lateral_stress_MPa"] = k0(s)
    return c


def stand_in_curve(E, plastic=0.0, toe=0.004, E_ref=25e9):
    """Load to 5, unload to 1, reload to 10 MPa: strain = toe (no E) + plastic part
    (no E) + elastic part ~ (sigma/E)^(2/3) on loading, elastic recovery on unloading."""
    k = (E / E_ref) ** (-2 / 3)
    rows = []
    s_load = np.linspace(0.05, 5, 80)

    def virgin(s):
        el = 0.012 * (s / 5) ** (2 / 3) * k
        pl = plastic * 0.012 * (s / 5)
        t = toe * (1 - np.exp(-s / 0.15))
        return t + el + pl

    def elastic(s_from, s):     # recovered strain from s_from to s
        return 0.012 * k * 0.6 * ((s_from / 5) ** (2 / 3) - (s / 5) ** (2 / 3))

    e1 = virgin(s_load)
    rows += [(e, s, 1, "load") for e, s in zip(e1, s_load)]
    s_un = np.linspace(5, 1, 40)[1:]
    e2 = e1[-1] - elastic(5, s_un)
    rows += [(e, s, 2, "unload") for e, s in zip(e2, s_un)]
    s_re = np.linspace(1, 10, 90)[1:]
    e3 = np.where(s_re <= 5, e2[-1] + elastic(5, 1) - elastic(5, s_re),
                  e1[-1] + virgin(s_re) - virgin(np.full_like(s_re, 5.0)))
    rows += [(e, s, 3, "reload") for e, s in zip(e3, s_re)]
    df = pd.DataFrame(rows, columns=["axial_strain", "axial_stress_MPa", "stage", "branch"])
    df["axial_strain"] -= df["axial_strain"].iloc[0]       # strain from the seating point
    df["porosity"] = 0.45
    return df


def stand_in_lab(tmp_path, E_true=32e9, plastic=0.0, noise=0.0, seed=0):
    c = stand_in_curve(E_true, plastic)
    rng = np.random.default_rng(seed)
    e = c["axial_strain"] + rng.normal(0, noise * c["axial_strain"].max(), len(c))
    s = c["axial_stress_MPa"] + rng.normal(0, noise * c["axial_stress_MPa"].max(), len(c))
    return read_lab(write_lab(tmp_path / "lab", strain=e - e.iloc[0], stress=s, meta=META))


def model_from(lab: LabTest, strain=None, stress=None, n0=0.45) -> pd.DataFrame:
    c = lab.curve
    return pd.DataFrame({"axial_strain": c["axial_strain"] if strain is None else strain,
                         "axial_stress_MPa": c["axial_stress_MPa"] if stress is None else stress,
                         "stage": c["stage"], "branch": c["branch"],
                         "porosity": np.full(len(c), n0)})
