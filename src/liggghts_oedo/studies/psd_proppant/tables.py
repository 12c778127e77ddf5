"""The reproduction's tables: one row per run (runs.csv), Table 3 ours beside the
study's, the study's findings judged on our numbers, and the size study's conclusion.
Each is computed from the runs; the README only lays them out."""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd

from liggghts_oedo.analysis.permeability import kozeny_carman, void_ratio
from liggghts_oedo.core.format import number
from liggghts_oedo.core.psd import PSD
from liggghts_oedo.studies.psd_proppant.execute import RunRecord
from liggghts_oedo.studies.psd_proppant.paper import (
    MM,
    MODEL_LABELS,
    MODELS,
    PACK_LABELS,
    PACKS,
    STUDY_CLAIMS,
    STUDY_TABLE3,
    UNIFORM,
)
from liggghts_oedo.studies.psd_proppant.plan import cell_ratio

STUDY_PSD = {"0p5mm": PSD((0.5 * MM,), (1.0,)), "0p7mm": PSD((0.7 * MM,), (1.0,)),
             "2mm": PSD((2 * MM,), (1.0,)), "gap_graded": PSD((0.5 * MM, 2 * MM), (0.5, 0.5))}


@dataclass
class PackState:
    """Initial and final state of a pack (porosity of the specimen and of the central
    window) and its specific surface, for Table 3."""
    label: str
    specific_surface: float                    # S0, 1/m
    porosity: tuple                            # specimen (initial, final)
    porosity_window: tuple | None = None       # central window (initial, final at the peak)
    final_stress_MPa: float | None = None
    window_last_snapshot: tuple | None = None  # (stress MPa, window porosity) of the last dump


def window_at_peak(n_last: float, z_last: float, z_peak: float) -> float:
    """Window porosity carried from the last particle snapshot (plate at z_last) to the
    peak (plate at z_peak) at the specimen's strain: an affine uniaxial compression scales
    the solid fraction everywhere by z_last / z_peak."""
    return 1.0 - (1.0 - n_last) * z_last / z_peak


def pack_state(result, label: str) -> PackState:
    s, c = result.summary, result.curve
    win = last = None
    if "window" in s and len(result.snapshots):
        snaps = result.snapshots
        n0w, n_last = s["window"]["initial_porosity"], s["window"]["final_porosity"]
        z_last = float(snaps["plate_z_m"].iloc[-1])
        stress_last = float(np.interp(snaps["step"].iloc[-1], c["step"], c["axial_stress_MPa"]))
        win = (n0w, window_at_peak(n_last, z_last, float(c["plate_z_m"].iloc[-1])))
        last = (stress_last, n_last)
    return PackState(label, result.case.psd.specific_surface(),
                     (s["initial_porosity"], s["final_porosity"]), win,
                     float(c["axial_stress_MPa"].iloc[-1]), last)


def _kc_mm2(n, S0, C):
    return float(kozeny_carman(void_ratio(n), S0, C)) * 1e6


def _row(pack, source, n0, n1, S0, C, stress=None):
    k0, k1 = _kc_mm2(n0, S0, C), _kc_mm2(n1, S0, C)
    return {"pack": PACK_LABELS.get(pack, pack), "source": source,
            "initial_porosity": n0, "initial_void_ratio": float(void_ratio(n0)),
            "final_porosity": n1, "final_void_ratio": float(void_ratio(n1)),
            "initial_K_mm2": k0, "final_K_mm2": k1, "reduction_pct": 100 * (1 - k1 / k0),
            "final_stress_MPa": stress}


def table3(states: dict, kc_constant: float = 5.0) -> pd.DataFrame:
    """Table 3 ours beside theirs. ``states``: pack key ("0p5mm", ...) -> PackState.

    Per pack four rows: the study as printed; Kozeny-Carman (our code) on the
    study's own porosities; ours from the specimen height; ours in the central
    window (sphere-clipped, ``analysis.window_margin`` from ring and plates).
    """
    rows = []
    for pack in PACKS:
        if pack not in states and pack not in STUDY_TABLE3:
            continue
        p = STUDY_TABLE3[pack]
        rows.append({"pack": PACK_LABELS[pack], "source": "study (Table 3, as printed)",
                     "initial_porosity": float(p[0]), "initial_void_ratio": float(p[1]),
                     "final_porosity": float(p[2]), "final_void_ratio": float(p[3]),
                     "initial_K_mm2": float(p[4]), "final_K_mm2": float(p[5]),
                     "reduction_pct": float(p[6]), "final_stress_MPa": None})
        S0 = STUDY_PSD[pack].specific_surface()
        rows.append(_row(pack, "K-C (our code) of the study's porosities", float(p[0]),
                         float(p[2]), S0, kc_constant))
        st = states.get(pack)
        if st is None:
            continue
        rows.append(_row(pack, "ours: specimen (plate height)", *st.porosity,
                         st.specific_surface, kc_constant, st.final_stress_MPa))
        if st.porosity_window is not None:
            rows.append(_row(pack, "ours: central window", *st.porosity_window,
                             st.specific_surface, kc_constant, st.final_stress_MPa))
    return pd.DataFrame(rows)


def significant(x, digits: int = 3) -> str:
    """A permeability as Table 3 prints it: ``digits`` significant digits, small values
    in exponent form without the exponent's leading zero (2.63e-4)."""
    if x is None or abs(x) >= 1e-2 or not np.isfinite(x):
        return number(x, f".{digits}g", missing="-")
    return number(x, f".{digits - 1}e").replace("e-0", "e-")


def table3_markdown(df: pd.DataFrame) -> str:
    head = ("| pack | source | initial porosity | initial void ratio | final porosity | "
            "final void ratio | initial K (mm²) | final K (mm²) | reduction (%) | at (MPa) |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in df.itertuples():
        stress = None if r.final_stress_MPa is None or pd.isna(r.final_stress_MPa) \
            else r.final_stress_MPa
        lines.append(f"| {r.pack} | {r.source} | {r.initial_porosity:.3f} | "
                     f"{r.initial_void_ratio:.2f} | {r.final_porosity:.3f} | "
                     f"{r.final_void_ratio:.2f} | {significant(r.initial_K_mm2)} | "
                     f"{significant(r.final_K_mm2)} | {r.reduction_pct:.1f} | "
                     f"{number(stress, '.3g', missing='-')} |")
    return head + "\n".join(lines) + "\n"


def study_k_mismatches(kc_constant: float = 5.0) -> list[dict]:
    """The study's printed K values that Kozeny-Carman (our code) does not give from its
    printed porosity within half a unit of that porosity's last digit: pack, which
    (initial/final), porosity, K-C's K, the printed K and the porosity the printed K needs."""
    out = []
    for pack, p in STUDY_TABLE3.items():
        S0 = STUDY_PSD[pack].specific_surface()
        for which, n_txt, k_txt in (("initial", p[0], p[4]), ("final", p[2], p[5])):
            n, printed = float(n_txt), float(k_txt)
            half = 0.5 * 10.0 ** -len(n_txt.split(".")[1])
            lo, hi = (_kc_mm2(n + h, S0, kc_constant) for h in (-half, half))
            if lo <= printed <= hi:
                continue
            out.append({"pack": PACK_LABELS[pack], "which": which, "porosity": n,
                        "K_mm2": _kc_mm2(n, S0, kc_constant), "printed_K_mm2": printed,
                        "porosity_needed": _porosity_for_k(printed, S0, kc_constant)})
    return out


def _porosity_for_k(k_mm2: float, S0: float, C: float) -> float:
    """The porosity at which Kozeny-Carman gives ``k_mm2`` (K grows with porosity)."""
    lo, hi = 0.05, 0.95
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _kc_mm2(mid, S0, C) < k_mm2 else (lo, mid)
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------------------
# Numbers behind the findings

def run_row(rec: RunRecord) -> dict:
    """One line of runs.csv: what a run was and what it gave."""
    r, c = rec.result, rec.spec.case
    s = r.summary
    win = s.get("window", {})
    energy = s.get("energy") or {}
    pack_done = json.loads((rec.pack_dir / "done.json").read_text())
    test_done = json.loads((rec.test_dir / "done.json").read_text())
    return {"key": rec.spec.key, "study": rec.spec.study, "label": rec.spec.label,
            "model": c["contact.model"], "psd": "+".join(f"{d*1e3:g}" for d in c.psd.d),
            "youngs_modulus_GPa": c["particle.youngs_modulus"] / 1e9,
            "effective_modulus_GPa": (c["contact.effective_modulus"] or float("nan")) / 1e9,
            "seed": c["packing.seed"], "plate_speed_mm_s": c.plate_speed * 1e3,
            "cell_diameter_mm": c["specimen.cell_diameter"] * 1e3,
            "cell_ratio": cell_ratio(c), "initial_height_mm": s["seating"]["initial_height_m"] * 1e3,
            "particles": s["particle_count"],
            "initial_porosity": s["initial_porosity"], "final_porosity": s["final_porosity"],
            "initial_porosity_window": win.get("initial_porosity"),
            "final_porosity_window": win.get("final_porosity"),
            "constrained_modulus_MPa": s.get("constrained_modulus_MPa"),
            "max_stress_MPa": s["max_axial_stress_MPa"], "max_strain": s["max_axial_strain"],
            "permeability_reduction_pct": s["permeability_reduction_percent"],
            "inertial_number_at_max_stress": s["quasi_static"]["inertial_number_at_max_stress"],
            "K0_virgin": (s.get("lateral") or {}).get("K0_virgin"),
            "energy_valid": energy.get("valid"),
            "kinetic_to_work_sustained_max": energy.get("kinetic_to_work_sustained_max"),
            "kinetic_to_work_max": energy.get("kinetic_to_work_max"),
            "pack_loop_s": pack_done.get("loop_time_s"), "test_loop_s": test_done.get("loop_time_s"),
            "pack_dir": rec.pack_dir.name, "test_dir": rec.test_dir.name}


def scatter(values) -> dict:
    v = np.asarray([x for x in values if x is not None], float)
    if v.size == 0:
        return {"mean": None, "std": None, "range": None, "rel_range_pct": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "range": float(np.ptp(v)), "rel_range_pct": float(100 * np.ptp(v) / v.mean()),
            "n": int(v.size)}


def findings(runs: pd.DataFrame) -> list[dict]:
    """Each of the study's claims against our numbers: holds True/False (None: not
    measured), with the evidence. A difference in constrained modulus counts as an
    effect when it exceeds the range of the seed packings of the same model (0.7 mm)."""
    main = runs[runs["study"] == "main"].set_index("key")
    out = []
    for model in MODELS:
        out += stiffness_findings(runs, main, model)
    for model in MODELS:
        out += porosity_findings(main, model)
    return out


def _main_value(main: pd.DataFrame, model: str, pack: str, col: str):
    k = f"main/{model}/{pack}"
    return main.loc[k, col] if k in main.index else None


def stiffness_findings(runs: pd.DataFrame, main: pd.DataFrame, model: str) -> list[dict]:
    """The two stiffness claims of one model (uniform packs; gap-graded against 0.7 mm)."""
    seeds = runs[(runs["study"] == "seeds") & (runs["model"] == model)]
    sc = scatter(seeds["constrained_modulus_MPa"]) if len(seeds) else scatter([])
    noise = sc["range"] if sc["range"] is not None and sc["n"] >= 2 else None
    Ms = {p: _main_value(main, model, p, "constrained_modulus_MPa") for p in PACKS}
    if any(v is None or not np.isfinite(v) for v in Ms.values()):
        return []
    uni = [Ms[p] for p in UNIFORM]
    spread = max(uni) - min(uni)
    softest = min(UNIFORM, key=lambda p: Ms[p])
    gap_diff = Ms["gap_graded"] - Ms["0p7mm"]
    uni_effect = None if noise is None else spread > noise
    gap_effect = None if noise is None else abs(gap_diff) > noise
    ev_noise = (f"seed range {noise:.0f} MPa over {sc['n']} packings" if noise is not None
                else "no seed scatter measured")
    uni_text = (f"M (secant, first loading) 0.5 / 0.7 / 2 mm = {Ms['0p5mm']:.0f} / "
                f"{Ms['0p7mm']:.0f} / {Ms['2mm']:.0f} MPa: spread {spread:.0f} MPa, "
                f"{ev_noise}; softest: {PACK_LABELS[softest]}")
    gap_text = (f"M gap-graded {Ms['gap_graded']:.0f} MPa against 0.7 mm {Ms['0p7mm']:.0f} MPa "
                f"({100 * gap_diff / Ms['0p7mm']:+.0f} %), {ev_noise}")
    if model == "hertz":    # the study: an effect, in a given direction
        holds_u = None if uni_effect is None else bool(uni_effect and softest == "2mm")
        holds_g = None if gap_effect is None else bool(gap_effect and gap_diff > 0)
    else:                   # the study: no effect
        holds_u = None if uni_effect is None else (not uni_effect)
        holds_g = None if gap_effect is None else (not gap_effect)
    return [{"claim": STUDY_CLAIMS[f"{model}_uniform"], "holds": holds_u, "evidence": uni_text},
            {"claim": STUDY_CLAIMS[f"{model}_gap"], "holds": holds_g, "evidence": gap_text}]


def porosity_findings(main: pd.DataFrame, model: str) -> list[dict]:
    """The density and permeability-loss claims on one model's packings."""
    keys = {p: f"main/{model}/{p}" for p in PACKS}
    if not all(k in main.index for k in keys.values()):
        return []
    n0 = {p: main.loc[k, "initial_porosity"] for p, k in keys.items()}
    nw = {p: main.loc[k, "initial_porosity_window"] for p, k in keys.items()}
    red = {p: main.loc[k, "permeability_reduction_pct"] for p, k in keys.items()}
    dense = n0["gap_graded"] < min(n0[p] for p in UNIFORM)
    win_ok = all(v is not None and np.isfinite(v) for v in nw.values())
    if win_ok:
        dense = dense and nw["gap_graded"] < min(nw[p] for p in UNIFORM)
    porosities = ", ".join(f"{PACK_LABELS[p]} {n0[p]:.3f}" + (f" / {nw[p]:.3f}" if win_ok else "")
                           for p in PACKS)
    return [{"claim": f"{MODEL_LABELS[model]} packing: " + STUDY_CLAIMS["denser"],
             "holds": bool(dense),
             "evidence": "initial porosity (specimen" + (" / window" if win_ok else "") + ") "
                         + porosities},
            {"claim": f"{MODEL_LABELS[model]}: " + STUDY_CLAIMS["permeability"],
             "holds": bool(red["gap_graded"] > max(red[p] for p in UNIFORM)),
             "evidence": "K-C reduction (specimen) " + ", ".join(
                 f"{PACK_LABELS[p]} {red[p]:.1f} %" for p in PACKS)}]


def size_conclusion(rows: pd.DataFrame, seed_band: dict) -> dict:
    """The smallest D/d from which every larger cell agrees with it (initial window
    porosity and modulus) within the seed range; None if no such cell was run."""
    r = rows.sort_values("cell_ratio").reset_index(drop=True)
    tol = {k: (seed_band.get(k) or {}).get("range") for k in
           ("initial_porosity_window", "constrained_modulus_MPa")}
    if any(v is None for v in tol.values()) or len(r) < 2:
        return {"plateau_from": None, "tolerances": tol}
    for i in range(len(r) - 1):
        ok = True
        for k, t in tol.items():
            ref = r.loc[i, k]
            later = r.loc[i + 1:, k]
            if ref is None or not np.isfinite(ref) or (np.abs(later - ref) > t).any():
                ok = False
        if ok:
            return {"plateau_from": float(r.loc[i, "cell_ratio"]), "tolerances": tol}
    return {"plateau_from": None, "tolerances": tol}



RUN_COLUMN_NAMES = {
    "label": "run", "cell_ratio": "D/d", "cell_diameter_mm": "D (mm)",
    "initial_height_mm": "H0 (mm)", "particles": "particles", "initial_porosity": "n0 specimen",
    "initial_porosity_window": "n0 window", "final_porosity": "n specimen at peak",
    "constrained_modulus_MPa": "M (MPa)", "max_strain": "strain at peak",
    "pack_loop_s": "pack (s)", "test_loop_s": "test (s)", "seed": "seed"}
RUN_COLUMN_FORMATS = {
    "cell_ratio": ".3g", "cell_diameter_mm": ".3g", "initial_height_mm": ".3g", "particles": "d",
    "initial_porosity": ".4f", "initial_porosity_window": ".4f", "final_porosity": ".4f",
    "constrained_modulus_MPa": ".0f", "max_strain": ".4f", "pack_loop_s": ".0f",
    "test_loop_s": ".0f", "seed": "d"}


def runs_markdown(df: pd.DataFrame, cols: list) -> str:
    """Rows of runs.csv as a markdown table of ``cols``."""
    out = ["| " + " | ".join(RUN_COLUMN_NAMES.get(c, c) for c in cols) + " |",
           "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v, spec = r[c], RUN_COLUMN_FORMATS.get(c)
            if v is None or v != v:
                cells.append("-")
            elif spec is None:
                cells.append(str(v))
            else:
                cells.append(number(int(v) if spec == "d" else float(v), spec, missing="-"))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


CURVE_COLUMNS = ["axial_strain", "axial_stress_MPa", "bottom_stress_MPa", "porosity",
                 "void_ratio", "permeability_m2", "porosity_window", "permeability_window_m2",
                 "lateral_stress_MPa", "K0", "stage", "branch", "step", "plate_z_m",
                 "kinetic_energy_J"]


def by_energy_gate(runs: pd.DataFrame, accept_invalid: bool = False) -> dict:
    """{"curves": (runs.csv, rows), "invalid_curves": (invalid_runs.csv, rows)}: the runs
    that pass the energy gate and those that fail it (every run in the first with
    ``accept_invalid``). A run without an energy balance counts as failing."""
    valid = runs["energy_valid"].eq(True).to_numpy() | accept_invalid
    return {"curves": ("runs.csv", runs[valid]),
            "invalid_curves": ("invalid_runs.csv", runs[~valid])}


def curve_file(key: str) -> str:
    """The name of a run's curve in the result folder's curves/ (key with / as __)."""
    return key.replace("/", "__") + ".csv"
