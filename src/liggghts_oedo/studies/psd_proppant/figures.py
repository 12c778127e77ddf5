"""The reproduction's figures, named like the study's (Figs. 8-17): stress-strain per
study, the size study, the loading rate, permeability along the loading and the
calibrations. Matplotlib through liggghts_oedo.report.plots (headless there)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.lab.compare import plot_comparison
from liggghts_oedo.report.plots import finish, plt, stress_strain
from liggghts_oedo.studies.psd_proppant.paper import (
    MODEL_LABELS,
    PACK_LABELS,
    PACKS,
    UNIFORM,
)
from liggghts_oedo.studies.psd_proppant.tables import scatter


def figure_stress_strain(curves: dict, path, title: str):
    """Figs. 14-17 (and 8): label -> curve DataFrame."""
    stress_strain(curves, path, title=title)
    return Path(path)


def figure_size_study(rows: pd.DataFrame, curves: dict, path, seed_band: dict | None = None):
    """Left: stress-strain at each D/d; right: initial porosity (specimen, window) and
    the constrained modulus against D/d, with the seed scatter as a band."""
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(15, 4.4))
    for label, c in curves.items():
        a1.plot(c["axial_strain"] * 100, c["axial_stress_MPa"], label=label)
    a1.set_xlabel("axial strain (%)")
    a1.set_ylabel("axial stress (MPa)")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    r = rows.sort_values("cell_ratio")
    a2.plot(r["cell_ratio"], r["initial_porosity"], "o-", label="specimen (plate height)")
    if r["initial_porosity_window"].notna().any():
        a2.plot(r["cell_ratio"], r["initial_porosity_window"], "s-", label="central window")
    a3.plot(r["cell_ratio"], r["constrained_modulus_MPa"], "o-", color="C2")
    if seed_band:
        for ax, key, col in ((a2, "initial_porosity", "C0"), (a2, "initial_porosity_window", "C1"),
                             (a3, "constrained_modulus_MPa", "C2")):
            b = seed_band.get(key)
            if b and b.get("mean") is not None and b.get("n", 0) >= 2:
                lo, hi = b["mean"] - b["range"] / 2, b["mean"] + b["range"] / 2
                ax.axhspan(lo, hi, color=col, alpha=0.15,
                           label=f"seed range ({b['n']} packings)" if ax is a3 or key == "initial_porosity" else None)
    a2.set_xlabel("cell diameter / particle diameter")
    a2.set_ylabel("initial porosity (at seating)")
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    a3.set_xlabel("cell diameter / particle diameter")
    a3.set_ylabel("constrained modulus M (MPa)")
    a3.grid(alpha=0.3)
    a3.legend(fontsize=8)
    fig.suptitle("size study: uniform 0.7 mm, Hertz")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)


def figure_rate(curves: dict, table: pd.DataFrame, path, title: str, zoom_strain: float = 0.006):
    """Figs. 9 and 12: stress-strain at each plate speed, and the initial part enlarged
    (the study's inset), labels with the inertial number at 10 % of the peak."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.4))
    speeds = table["plate_speed_mm_s"].to_numpy(float)
    for label, c in curves.items():
        v = float(label.split()[0])
        near = np.isclose(speeds, v, rtol=1e-6)
        I = float(table["inertial_number_10pct"].to_numpy()[near][0]) if near.any() else None
        lab = f"{label}, I = {I:.1e}" if I is not None else label
        for ax in (a1, a2):
            ax.plot(c["axial_strain"] * 100, c["axial_stress_MPa"], label=lab)
    a2.set_xlim(0, zoom_strain * 100)
    top = max(float(c.loc[c["axial_strain"] <= zoom_strain, "axial_stress_MPa"].max())
              for c in curves.values() if (c["axial_strain"] <= zoom_strain).any())
    a2.set_ylim(0, 1.1 * top)
    for ax in (a1, a2):
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel("axial stress (MPa)")
        ax.grid(alpha=0.3)
    a1.legend(fontsize=7)
    a2.set_title(f"first {zoom_strain:.1%} of strain", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)


def figure_permeability(curves: dict, path, title: str):
    """K / K0 (Kozeny-Carman, specimen and window) against axial stress per pack."""
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for i, (label, c) in enumerate(curves.items()):
        load = c[c["branch"] == "load"]
        ax.plot(load["axial_stress_MPa"], load["permeability_m2"] / load["permeability_m2"].iloc[0],
                "-", color=f"C{i}", label=f"{label}, specimen")
        if "permeability_window_m2" in load and load["permeability_window_m2"].notna().sum() > 1:
            w = load[load["permeability_window_m2"].notna()]
            ax.plot(w["axial_stress_MPa"], w["permeability_window_m2"] / w["permeability_window_m2"].iloc[0],
                    "--", color=f"C{i}", label=f"{label}, window")
    return finish(fig, ax, path, "axial stress (MPa)", "K / K at seating (Kozeny-Carman)", title,
                  legend=7)


def figure_calibration(lab, trials: list, path, title: str, key: str):
    """Figs. 10 and 13: the lab-format curve and the model at every modulus the search
    tried (label: value and error), the calibrated one bold."""
    fig, ax = plt.subplots(figsize=(6.8, 4.8))
    lc = lab.curve
    ax.plot(lc["axial_strain"] * 100, lc["axial_stress_MPa"], "k.", ms=2.5, label="lab-format curve")
    best = min(trials, key=lambda t: t[1])
    unit = 1e9
    for i, (v, err, c) in enumerate(sorted(trials, key=lambda t: t[0])):
        load = c[c["branch"] == "load"]
        ax.plot(load["axial_strain"] * 100, load["axial_stress_MPa"], color=f"C{i}",
                lw=2.4 if v == best[0] else 1.1,
                label=f"{key.split('.')[-1]} = {v / unit:.4g} GPa: error {err:.1%}")
    return finish(fig, ax, path, "axial strain (%)", "axial stress (MPa)", title, legend=7.5)



# ---------------------------------------------------------------------------
# The figures of a reproduction: name -> file written in the result folder

def make_figures(records: dict, runs: pd.DataFrame, rates: dict, settings, d: Path) -> dict:
    """Every figure of the studies run (calibration apart: calibration_figures)."""
    def curves(keys_labels):
        return {lab: records[k].result.curve for k, lab in keys_labels if k in records}

    figs = main_figures(curves, d)
    figs.update(seed_figures(curves, settings, d))
    figs.update(size_figure(curves, runs, d))
    figs.update(rate_figures(curves, rates, settings, d))
    return figs


def main_figures(curves, d: Path) -> dict:
    """Figs. 14-17, the two moduli of the 0.7 mm Hertz pack, permeability (Hertz)."""
    figs = {}
    for model, uni, gap in (("linear", "fig14", "fig15"), ("hertz", "fig16", "fig17")):
        name = f"{uni}_{model}_uniform.png"
        figure_stress_strain(curves([(f"main/{model}/{p}", PACK_LABELS[p]) for p in UNIFORM]),
                             d / name,
                             f"{MODEL_LABELS[model]}: uniform packs (like the study's Fig. {uni[3:]})")
        figs[f"{model}_uniform"] = name
        name = f"{gap}_{model}_0p7mm_vs_gap_graded.png"
        figure_stress_strain(curves([(f"main/{model}/0p7mm", "uniform 0.7 mm"),
                                     (f"main/{model}/gap_graded", "gap-graded 50/50 0.5 + 2 mm")]),
                             d / name, f"{MODEL_LABELS[model]}: uniform against gap-graded "
                             f"(like the study's Fig. {gap[3:]})")
        figs[f"{model}_gap"] = name
    name = "fig13_hertz_E25_vs_E32.png"
    figure_stress_strain(curves([("main/hertz/0p7mm", "E = 25 GPa"),
                                 ("main/hertz/0p7mm_E32", "E = 32 GPa")]), d / name,
                         "Hertz, uniform 0.7 mm: E = 25 GPa (Table 2) and 32 GPa (Fig. 13)")
    figs["E32"] = name
    name = "permeability_hertz.png"
    figure_permeability(curves([(f"main/hertz/{p}", PACK_LABELS[p]) for p in PACKS]), d / name,
                        "Hertz: Kozeny-Carman permeability during loading")
    figs["permeability"] = name
    return figs


def seed_figures(curves, settings, d: Path) -> dict:
    figs = {}
    for model in settings.seed_models:
        name = f"fig08_seeds_{model}.png"
        figure_stress_strain(curves([(f"seeds/{model}/{s}", f"seed {s}") for s in settings.seeds]),
                             d / name, f"{MODEL_LABELS[model]}, 0.7 mm: four packings (like Fig. 8)")
        figs[f"seeds_{model}"] = name
    return figs


def size_figure(curves, runs: pd.DataFrame, d: Path) -> dict:
    size = runs[(runs["study"] == "size") & runs["key"].str.startswith("size/hertz/0p7mm")]
    if not len(size):
        return {}
    seeds = runs[(runs["study"] == "seeds") & (runs["model"] == "hertz")]
    band = {k: scatter(seeds[k]) for k in ("initial_porosity", "initial_porosity_window",
                                          "constrained_modulus_MPa")}
    figure_size_study(size, curves([(k, lab) for k, lab in zip(size["key"], size["label"])]),
                      d / "size_study.png", band)
    return {"size": "size_study.png"}


def rate_figures(curves, rates: dict, settings, d: Path) -> dict:
    figs = {}
    for model, r in rates.items():
        fig = "fig12" if model == "hertz" else "fig09"
        name = f"{fig}_rate_{model}.png"
        figure_rate(curves([(f"rate/{model}/{v:g}mm_s", f"{v:g} mm/s")
                            for v in settings.rate_speeds_mm_s]),
                    r.table, d / name, f"{MODEL_LABELS[model]}, 0.7 mm, H0 = {r.height_mm:.2g} mm: "
                    f"plate speed (like Fig. {fig[3:]})")
        figs[f"rate_{model}"] = name
    return figs


def calibration_figures(calib, d: Path) -> dict:
    """Figs. 10 and 13 (every modulus tried) and the before/after comparison, per model
    (``calib``: execute.Calibration)."""
    figs = {}
    for model, fig in (("hertz", "fig13"), ("linear", "fig10")):
        r = calib.models.get(model)
        if r is None:
            continue
        name = f"{fig}_calibration_{model}.png"
        figure_calibration(r.lab, r.trials, d / name,
                           f"{MODEL_LABELS[model]}, 0.7 mm: {r.key.split('.')[-1]} against the "
                           f"lab-format curve (like Fig. {fig[3:]})", r.key)
        figs[f"calibration_{model}"] = name
        name = f"{fig}_calibration_{model}_before_after.png"
        r.before.label, r.after.label = "before (case file)", "calibrated"
        plot_comparison([r.before, r.after], d / name,
                        f"{MODEL_LABELS[model]}: before and after calibration")
        figs[f"calibration_{model}_ba"] = name
    return figs
