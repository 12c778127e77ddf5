"""Matplotlib figures of oedometer results, written as PNG files.

The one place the package picks matplotlib's backend: Agg, so figures are drawn without a
display (on a cluster node, in CI)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from liggghts_oedo.analysis.compression import void_ratio  # noqa: E402
from liggghts_oedo.analysis.energy import plate_work, sustained  # noqa: E402
from liggghts_oedo.core.format import MISSING, number  # noqa: E402

BRANCH_STYLE = {"load": "-", "unload": "--", "reload": "-."}
LAB_MARKER = {"load": ".", "unload": "x", "reload": "+"}


def _branches(ax, curve, x, y, label, color=None, **kw):
    first = True
    b = curve["branch"].to_numpy()
    cuts = np.r_[0, np.nonzero(b[1:] != b[:-1])[0] + 1, len(b)]
    line = None
    for a, e in zip(cuts[:-1], cuts[1:]):
        seg = curve.iloc[max(0, a - 1):e]
        line, = ax.plot(seg[x], seg[y], BRANCH_STYLE.get(b[a], "-"),
                        color=color if line is None else line.get_color(),
                        label=label if first else None, **kw)
        first = False
    return line


def mark_invalid(fig, why: str | None):
    """Stamp a figure of an invalid run across its face, so it cannot pass for physics."""
    if why:
        fig.text(0.5, 0.5, "INVALID RUN", color="red", alpha=0.35, fontsize=40,
                 ha="center", va="center", rotation=25, weight="bold")
        fig.text(0.5, 0.01, why, color="red", fontsize=7, ha="center", va="bottom", wrap=True)


def finish(fig, ax, path, xlabel: str, ylabel: str, title: str = "", legend: float = 8,
           invalid: str | None = None):
    """Label one set of axes (grid, legend) and write the figure as a PNG."""
    mark_invalid(fig, invalid)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=legend)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)


def stress_strain(curves: dict, path, title="", lab=None, invalid: str | None = None):
    """curves: label -> curve DataFrame. Optional lab curve (DataFrame) overlaid;
    ``invalid``: why the run failed its validity check (stamped on the figure)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for label, c in curves.items():
        _branches(ax, c.assign(axial_strain_pct=c["axial_strain"] * 100),
                  "axial_strain_pct", "axial_stress_MPa", label)
    if lab is not None:
        ax.plot(lab["axial_strain"] * 100, lab["axial_stress_MPa"], "k.", ms=3, label="lab")
    finish(fig, ax, path, "axial strain (%)", "axial stress (MPa)", title, invalid=invalid)


def porosity_permeability(curve, path, title="", invalid: str | None = None):
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    mark_invalid(fig, invalid)
    _branches(a1, curve, "axial_stress_MPa", "porosity", "specimen (plate height)")
    if "porosity_window" in curve:
        _branches(a1, curve, "axial_stress_MPa", "porosity_window", "central window", color="C1")
    a1.set_xlabel("axial stress (MPa)")
    a1.set_ylabel("porosity")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    c2 = curve.assign(K_mm2=curve["permeability_m2"] * 1e6)
    _branches(a2, c2, "axial_stress_MPa", "K_mm2", "Kozeny-Carman, specimen")
    if "permeability_window_m2" in curve:
        _branches(a2, curve.assign(Kw=curve["permeability_window_m2"] * 1e6),
                  "axial_stress_MPa", "Kw", "Kozeny-Carman, window", color="C1")
    a2.set_xlabel("axial stress (MPa)")
    a2.set_ylabel("permeability K (mm$^2$)")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def e_log_stress(curves: dict, path, title: str = "", invalid: str | None = None):
    """Void ratio against log vertical stress (left), the tangent constrained modulus
    M(sigma) (middle) and K0 (right, when a curve has it), each curve's branches in their
    line styles, its Casagrande (v) and Pacheco Silva (s) yield stresses marked on it.
    curves: label -> (curve DataFrame, CompressionCurve of it); a curve without void ratio
    or porosity (see compression.with_void_ratio) shows its modulus only. The label "lab"
    is drawn in black. ``invalid``: why the run failed its validity check (stamped)."""
    with_k0 = any(comp.K0 is not None for _, comp in curves.values())
    fig, axes = plt.subplots(1, 3 if with_k0 else 2, figsize=(16 if with_k0 else 11, 4.4))
    mark_invalid(fig, invalid)
    for i, (label, (curve, comp)) in enumerate(curves.items()):
        colour = "k" if label == "lab" else f"C{i}"
        _void_ratio_lines(axes[0], label, curve, comp, colour)
        for mc in comp.modulus_curves:
            M = np.array([np.nan if v is None else v for v in mc.values], float)
            axes[1].plot(np.array(mc.stress_MPa, float), M, BRANCH_STYLE.get(mc.label, "-"),
                         color=colour, label=f"{label} ({mc.label})")
        if comp.K0 is not None:
            _k0_lines(axes[2], label, comp, colour)
    _log_axes(axes[0], "void ratio e")
    finite = np.concatenate([l.get_ydata()[np.isfinite(l.get_ydata())]
                             for l in axes[1].get_lines()] or [np.zeros(1)])
    if finite.size:    # the smoothed slope of a noisy toe can run away: keep the scale readable
        axes[1].set_ylim(0, 1.3 * float(np.percentile(finite, 95)) or 1)
    _log_axes(axes[1], "tangent constrained modulus M (MPa)", ncol=2)
    if with_k0:
        _log_axes(axes[2], "K0 = lateral / vertical stress")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)


def _void_ratio_lines(ax, label, curve, comp, colour):
    """One curve on the e-log(stress) axes: its branches (a lab's as markers), Cc and Cs in
    the legend, its two yield stresses marked on the first loading."""
    e, _ = void_ratio(curve)
    if e is None:
        return
    c = curve.assign(_e=e)
    c = c[c["axial_stress_MPa"] > 0]
    text = (f"{label}: Cc {number(comp.Cc, '.3f')}, "
            f"Cs {', '.join(number(s.Cs, '.3f') for s in comp.swelling) or MISSING}")
    if label == "lab":    # measured points, a marker per branch
        for j, (name, part) in enumerate(c.groupby("branch", sort=False)):
            ax.plot(part["axial_stress_MPa"], part["_e"], LAB_MARKER.get(name, "."),
                    color=colour, ms=3, label=f"{text} ({name})" if j == 0 else f"lab ({name})")
    else:
        _branches(ax, c, "axial_stress_MPa", "_e", text, color=colour, lw=1.4)
    s = c["axial_stress_MPa"].to_numpy()
    for value, marker, name in ((comp.yield_casagrande_MPa, "v", "Casagrande"),
                                (comp.yield_pacheco_silva_MPa, "s", "Pacheco Silva")):
        if value is not None and s.min() <= value <= s.max():
            first = c[c["branch"] == "load"]
            ey = np.interp(np.log10(value), np.log10(first["axial_stress_MPa"]), first["_e"])
            ax.plot([value], [ey], marker, color=colour, ms=7, mfc="none",
                    label=f"{label}: {name} {value:.3g} MPa")


def _k0_lines(ax, label, comp, colour):
    """K0 along each branch; the first loading's legend entry carries its mean over the
    modulus range."""
    lo, hi = comp.modulus_range_MPa
    for kc in comp.K0.branches:
        k0 = np.array([np.nan if v is None else v for v in kc.values], float)
        mean = (f": {comp.K0.virgin_mean:.3f} over {lo:g}-{hi:.3g} MPa"
                if kc.branch == 1 and comp.K0.virgin_mean is not None else "")
        ax.plot(kc.stress_MPa, k0, BRANCH_STYLE.get(kc.label, "-"), color=colour,
                label=f"{label} ({kc.label}){mean}")


def _log_axes(ax, ylabel: str, **legend):
    ax.set_xscale("log")
    ax.set_xlabel("vertical stress (MPa)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, **legend)


def energy(curve, energy_summary: dict, area: float, path, title: str = ""):
    """Kinetic energy against the quasi-static bound (a fraction of the plate's work so
    far) and the specimen's affine motion, along the test: the energy gate drawn."""
    s = curve["axial_stress_MPa"].to_numpy()
    _, through = plate_work(s * 1e6, curve["plate_z_m"].to_numpy(), area)
    step = np.arange(len(s))
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ax.semilogy(step, curve["kinetic_energy_J"], lw=0.8, label="kinetic energy")
    ax.semilogy(step, sustained(curve["kinetic_energy_J"], curve["axial_strain"]),
                label="sustained (running median): gated")
    if "spin_energy_J" in curve:
        ax.semilogy(step, np.clip(curve["spin_energy_J"], 1e-300, None), lw=0.8,
                    label="rigid rotation about the axis")
    bound = energy_summary["bound"] * through
    checked = s >= energy_summary["check_from_MPa"]
    first = int(np.argmax(checked)) if checked.any() else len(s)
    ax.semilogy(step[first:], bound[first:], "r--",
                label=f"bound: {energy_summary['bound']:g} x plate work")
    ax.axhline(energy_summary["affine_kinetic_energy_J"], color="k", lw=0.8, ls=":",
               label="affine motion M v$^2$/6")
    invalid = None if energy_summary["valid"] else "kinetic energy crosses the quasi-static bound"
    finish(fig, ax, path, "output row (seating at 0)", "energy (J)", title, invalid=invalid)
