"""What changed against an earlier reproduction: per run and per Table-3 row the
earlier value, the new one and the difference, and whether each earlier run passes
this package's energy gate on its own curve (a run that fails it was not quasi-static,
so its numbers are not the physics). The earlier folder is a result folder of
``reproduce paper`` (runs.csv, table3.csv, curves/)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from liggghts_oedo.analysis.energy import energy_balance
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.studies.psd_proppant.tables import curve_file

RUN_QUANTITIES = ("initial_porosity", "initial_porosity_window", "final_porosity",
                  "constrained_modulus_MPa", "max_stress_MPa", "permeability_reduction_pct")
TABLE3_QUANTITIES = ("initial_porosity", "final_porosity", "initial_K_mm2", "final_K_mm2",
                     "reduction_pct")


@dataclass
class Previous:
    """An earlier result folder, read."""
    folder: Path
    runs: pd.DataFrame
    table3: pd.DataFrame

    @property
    def curves(self) -> Path:
        return self.folder / "curves"


@dataclass
class Comparison:
    """The earlier reproduction against this one (long tables: one row per value)."""
    folder: Path
    runs: pd.DataFrame      # item, quantity, earlier, new, difference
    table3: pd.DataFrame    # item (pack, source), quantity, earlier, new, difference
    energy: pd.DataFrame    # per earlier run: key, valid, kinetic_to_work, bound, ..., new_valid


def read_previous(folder) -> Previous:
    """Read an earlier result folder; raises naming what is missing."""
    folder = Path(folder)
    missing = [n for n in ("runs.csv", "table3.csv", "curves") if not (folder / n).exists()]
    if missing:
        raise OedoError(f"{folder} is not an earlier reproduction: no {', '.join(missing)} "
                        "(expected a results/paper folder of `liggghts-oedo reproduce paper`)")
    return Previous(folder, pd.read_csv(folder / "runs.csv"), pd.read_csv(folder / "table3.csv"))


def differences(earlier: pd.DataFrame, new: pd.DataFrame, keys: list, quantities) -> pd.DataFrame:
    """Rows present in both (matched on ``keys``), one output row per quantity both
    have: item, quantity, earlier, new, difference (new - earlier), in ``new``'s order."""
    both = [q for q in quantities if q in earlier and q in new]
    merged = new[keys + both].merge(earlier[keys + both], on=keys, how="inner",
                                    suffixes=("_new", "_earlier"))
    rows = []
    for _, r in merged.iterrows():
        item = " / ".join(str(r[k]) for k in keys)
        for q in both:
            a, b = _float(r[f"{q}_earlier"]), _float(r[f"{q}_new"])
            rows.append({"item": item, "quantity": q, "earlier": a, "new": b,
                         "difference": b - a})
    return pd.DataFrame(rows, columns=["item", "quantity", "earlier", "new", "difference"])


def _float(v) -> float:
    return float("nan") if v is None or pd.isna(v) else float(v)


def earlier_energy(previous: Previous, densities: dict, default_density: float) -> pd.DataFrame:
    """The energy gate (analysis.energy.energy_balance) on every earlier run's curve. The
    specimen's mass, which only scales the affine reference, comes from its initial
    porosity and height and the particle density of the run of the same key here."""
    rows = []
    for _, r in previous.runs.iterrows():
        path = previous.curves / curve_file(r["key"])
        if not path.exists():
            continue
        area = math.pi * (r["cell_diameter_mm"] * 1e-3 / 2) ** 2
        volume = area * r["initial_height_mm"] * 1e-3
        mass = (1 - r["initial_porosity"]) * volume * densities.get(r["key"], default_density)
        e = energy_balance(pd.read_csv(path), area=area, specimen_mass=mass,
                           plate_speed=r["plate_speed_mm_s"] * 1e-3)
        c = e.crossing or {}
        rows.append({"key": r["key"], "valid": bool(e.valid),
                     "kinetic_to_work": e.kinetic_to_work_sustained_max, "bound": e.bound,
                     "crossing_stress_MPa": c.get("stress_MPa"), "spin_share": e.spin_share_at_peak})
    return pd.DataFrame(rows, columns=["key", "valid", "kinetic_to_work", "bound",
                                       "crossing_stress_MPa", "spin_share"])


def compare(previous: Previous, runs: pd.DataFrame, t3: pd.DataFrame, densities: dict,
            new_valid: dict) -> Comparison:
    """``densities``/``new_valid``: run key -> particle density / energy verdict here."""
    ours = t3[t3["source"].str.startswith("ours")]
    old3 = previous.table3[previous.table3["source"].str.startswith("ours")]
    energy = earlier_energy(previous, densities, next(iter(densities.values())))
    energy["new_valid"] = [new_valid.get(k) for k in energy["key"]]
    return Comparison(previous.folder, differences(previous.runs, runs, ["key"], RUN_QUANTITIES),
                      differences(old3, ours, ["pack", "source"], TABLE3_QUANTITIES), energy)
