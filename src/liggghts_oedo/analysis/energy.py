"""Energy balance of an oedometer run: is it quasi-static?

In a quasi-static test the plate's work goes into elastic energy and dissipation;
kinetic energy stays of the order of the specimen's own affine motion (M v^2 / 6 for
a uniform strain field under a plate moving at v) and far below the work. The gate:
from the check stress on, the sustained kinetic energy (its running median over
``SUSTAINED_STRAIN`` of axial strain) must stay below ``QUASI_STATIC_FRACTION`` of
the work the plate has moved through the specimen so far (the integral of |F dz|
from the seating point). A run that crosses it is invalid; the first row that does
is reported with its stage, stress and strain. Sustained, because a loose pack also
collapses locally now and then (a stress drop, a burst of kinetic energy that damps
out within a few output rows): that is the physics of a quasi-static granular test
and is reported apart (``bursts``, the raw maximum), while a spin-up or a plate too
fast keeps kinetic energy up for good. The share of the kinetic energy held by a
rigid rotation about the cell axis names the usual cause of a spin-up.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

QUASI_STATIC_FRACTION = 0.01    # sustained kinetic energy / plate work allowed
CHECK_FROM_STRESS = 1e6         # Pa; rows from here on are checked (or from half the peak)
SUSTAINED_STRAIN = 0.0025       # axial strain spanned by the running median


@dataclass(frozen=True)
class EnergyBalance:
    """Work, kinetic energy and the quasi-static verdict of one run (SI units)."""
    plate_work_J: float                 # net work of the plate on the specimen, F (-dz)
    plate_work_throughput_J: float      # integral of |F dz|: work moved through the specimen
    kinetic_energy_max_J: float         # on the checked rows
    kinetic_to_work_max: float          # max of the raw KE / throughput on the checked rows
    kinetic_to_work_sustained_max: float  # the same of the running median: the gate
    bursts: int                         # transient excursions of the raw KE past the bound
    affine_kinetic_energy_J: float      # M v^2 / 6, the plate's own motion
    kinetic_to_affine_max: float
    spin_share_at_peak: float | None    # rigid-rotation share of KE at the worst row
    bound: float
    check_from_MPa: float
    valid: bool
    crossing: dict | None               # first checked row above the bound

    def to_dict(self) -> dict:
        return asdict(self)

    def describe(self) -> str:
        head = (f"energy: sustained kinetic energy at most {self.kinetic_to_work_sustained_max:.2g}"
                f" of the plate's work (bound {self.bound:g}); raw peak "
                f"{self.kinetic_to_work_max:.2g}, {self.kinetic_to_affine_max:.2g} x the "
                f"specimen's affine motion")
        if self.valid:
            return head + ": quasi-static" + (
                f" ({self.bursts} transient burst(s) of rearrangement past the bound)"
                if self.bursts else "")
        c = self.crossing or {}
        where = (f" from stage {c.get('stage')} ({c.get('stage_label', '')}) at "
                 f"{c.get('stress_MPa', float('nan')):.3g} MPa, strain {c.get('strain', float('nan')):.4f}")
        spin = ("" if self.spin_share_at_peak is None else
                f"; {self.spin_share_at_peak:.0%} of it a rigid rotation about the axis")
        return f"INVALID run: {head}; the bound is crossed{where}{spin}"


def plate_work(stress_Pa, plate_z, area: float) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative net work F (-dz) and throughput |F dz| (J) along the rows (trapezoids)."""
    s = np.asarray(stress_Pa, float)
    dz = np.diff(np.asarray(plate_z, float))
    f_mid = 0.5 * (s[1:] + s[:-1]) * area
    net = np.concatenate([[0.0], np.cumsum(-f_mid * dz)])
    through = np.concatenate([[0.0], np.cumsum(np.abs(f_mid * dz))])
    return net, through


def sustained(kinetic, strain, span: float = SUSTAINED_STRAIN) -> np.ndarray:
    """Running median of the kinetic energy over rows spanning ``span`` of axial strain
    (rows are equally spaced in plate travel, so one window length serves)."""
    ke = pd.Series(np.asarray(kinetic, float))
    step = np.median(np.abs(np.diff(np.asarray(strain, float)))) if len(ke) > 1 else 0.0
    rows = max(3, int(round(span / step)) | 1) if step > 0 else 3
    return ke.rolling(rows, center=True, min_periods=1).median().to_numpy()


def energy_balance(curve: pd.DataFrame, *, area: float, specimen_mass: float,
                   plate_speed: float, stage_labels: dict | None = None,
                   bound: float = QUASI_STATIC_FRACTION,
                   check_from: float = CHECK_FROM_STRESS) -> EnergyBalance:
    """The energy balance of a curve (columns axial_stress_MPa, plate_z_m,
    kinetic_energy_J, stage, axial_strain; spin_energy_J when the run wrote it)."""
    s = curve["axial_stress_MPa"].to_numpy() * 1e6
    ke = curve["kinetic_energy_J"].to_numpy()
    ke_sus = sustained(ke, curve["axial_strain"].to_numpy())
    net, through = plate_work(s, curve["plate_z_m"].to_numpy(), area)
    level = min(check_from, 0.5 * float(np.nanmax(s))) if len(s) else check_from
    # rows from the first time the stress reaches the level (unloading rows stay checked)
    reached = np.nonzero(s >= level)[0]
    checked = np.zeros(len(s), bool)
    if reached.size:
        checked[reached[0]:] = True
    checked &= through > 0
    affine = specimen_mass * plate_speed ** 2 / 6
    if not checked.any():
        return EnergyBalance(float(net[-1]) if len(net) else 0.0,
                             float(through[-1]) if len(through) else 0.0,
                             float(np.nanmax(ke)) if len(ke) else 0.0, 0.0, 0.0, 0, affine,
                             0.0, None, bound, level / 1e6, True, None)
    safe = np.where(through > 0, through, np.inf)
    ratio = np.where(checked, ke / safe, 0.0)
    ratio_sus = np.where(checked, ke_sus / safe, 0.0)
    worst = int(np.argmax(ratio_sus))
    spin = None
    if "spin_energy_J" in curve and ke_sus[worst] > 0:
        spin_sus = sustained(curve["spin_energy_J"].to_numpy(), curve["axial_strain"].to_numpy())
        spin = float(spin_sus[worst] / ke_sus[worst])
    over = np.nonzero(ratio_sus > bound)[0]
    raw_over = ratio > bound
    bursts = int(np.sum(raw_over[1:] & ~raw_over[:-1]) + raw_over[0])
    crossing = None
    if over.size:
        i = int(over[0])
        st = int(curve["stage"].to_numpy()[i])
        crossing = {"row": i, "stage": st, "stage_label": (stage_labels or {}).get(st, ""),
                    "stress_MPa": float(s[i] / 1e6),
                    "strain": float(curve["axial_strain"].to_numpy()[i]),
                    "kinetic_to_work": float(ratio_sus[i])}
    return EnergyBalance(
        plate_work_J=float(net[-1]), plate_work_throughput_J=float(through[-1]),
        kinetic_energy_max_J=float(ke[checked].max()),
        kinetic_to_work_max=float(ratio.max()),
        kinetic_to_work_sustained_max=float(ratio_sus.max()), bursts=bursts,
        affine_kinetic_energy_J=float(affine),
        kinetic_to_affine_max=float(ke_sus[checked].max() / affine) if affine > 0 else float("inf"),
        spin_share_at_peak=spin, bound=bound, check_from_MPa=level / 1e6,
        valid=crossing is None, crossing=crossing)
