"""Explicit grids: every combination of some values, one compression each, and their plot."""
from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import OedoError, UsageError
from liggghts_oedo.core.format import quantity
from liggghts_oedo.engine.executors import CompressJob, PackJob, SerialExecutor
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.engine.simulation import analyse, pack_definition
from liggghts_oedo.inference.calibrate.parameters import (
    CalibrationError,
    plain_kind,
    tidy,
)
from liggghts_oedo.lab.compare import compare, same_stress_path
from liggghts_oedo.report.plots import plt  # pyplot on the headless backend plots chose


def parse_grid(case: Case, text: str) -> tuple[str, list[float]]:
    """"youngs_modulus=10GPa:40GPa:7[:log]", "friction=0.3,0.5,0.7" or "key=value"
    -> (resolved key, SI values)."""
    if "=" not in text:
        raise UsageError(f"--set {text!r}: write key=value, key=lo:hi:n or key=a,b,c")
    name, spec = text.split("=", 1)
    key = case.resolve_key(name.strip())

    def si(v: str) -> float:
        v = v.strip()
        try:
            value = float(v) if plain_kind(key) else v
            return float(case.with_values({key: value}).get(key))
        except (OedoError, ValueError) as exc:
            raise CalibrationError(f"--set {text!r}: {exc}") from None

    parts = spec.split(":")
    if len(parts) not in (3, 4):
        return key, [si(v) for v in spec.split(",")]
    lo, hi = si(parts[0]), si(parts[1])
    try:
        n = int(parts[2])
    except ValueError:
        raise UsageError(f"--set {text!r}: the point count {parts[2]!r} must be "
                         "a whole number") from None
    if n < 1:
        raise UsageError(f"--set {text!r}: at least one point")
    if len(parts) == 4 and parts[3] != "log":
        raise UsageError(f"--set {text!r}: the 4th field can only be 'log'")
    if n == 1:
        vals = [lo]
    elif len(parts) == 4:
        vals = list(np.exp(np.linspace(math.log(lo), math.log(hi), n)))
    else:
        vals = list(np.linspace(lo, hi, n))
    return key, [tidy(float(v)) for v in vals]


def sweep(case: Case, grid: dict, lab=None, *, store=None, profile=None, executor=None,
          log=print):
    """Every combination of the grid values (key -> list of SI values): one
    compression each, packings shared where the packing keys agree, in
    parallel through the executor. Returns a DataFrame (one row per point)."""
    store = store or RunStore()
    executor = executor or SerialExecutor()
    if lab is not None and not same_stress_path(case, lab):
        raise CalibrationError(
            f"{case.source}: the case's stages are not the lab's "
            f"({', '.join(lab.stage_labels())}); set test.stages to the lab's")
    keys = list(grid)
    points = [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]
    cases = [case.with_values(p) for p in points]

    def pack_name(c):
        return store.path("pack", pack_definition(c)).name

    # one packing per distinct packing definition, made first (in parallel)
    by_pack: dict = {}
    for c in cases:
        by_pack.setdefault(pack_name(c), c)
    t0 = time.time()
    packs = executor.run([PackJob(c, str(store.root), profile) for c in by_pack.values()])
    pack_of = dict(zip(by_pack, packs))
    jobs = [CompressJob(c, str(store.root), profile, pack_of[pack_name(c)].pack_dir)
            for c in cases]
    log(f"sweep: {len(jobs)} compressions on {len(packs)} packing(s), {executor.describe()}")
    results = executor.run(jobs)
    table = pd.DataFrame([_row(p, c, r, lab) for p, c, r in zip(points, cases, results)])
    table.attrs["packings"] = len(packs)
    table.attrs["packings_executed"] = sum(1 for r in packs if r.pack_executed)
    table.attrs["wall_s"] = time.time() - t0
    return table


def _row(point: dict, case: Case, r, lab) -> dict:
    """One grid point's line of the sweep table."""
    res = analyse(case, Path(r.run_dir), Path(r.pack_dir)).require_valid()
    s = res.summary
    row = {**point, "initial_porosity": s["initial_porosity"],
           "constrained_modulus_MPa": s["constrained_modulus_MPa"],
           "max_axial_strain": s["max_axial_strain"]}
    if lab is not None:
        cm = compare(res, lab)
        row.update({"error": cm.error, "strain_error": cm.strain_error,
                    **{f"error_{k}": v for k, v in cm.regions.items()}})
    row.update({"executed": r.executed, "liggghts_wall_s": r.liggghts_wall_s,
                "run_dir": r.run_dir})
    return row


def plot_sweep(table, keys: list[str], path, lab_name: str | None = None):
    y = "error" if "error" in table else "constrained_modulus_MPa"
    x = keys[0]
    scale, unit = _axis_unit(x, table[x].to_numpy())
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    groups = [((), table)] if len(keys) == 1 else list(table.groupby(keys[1:]))
    for g, sub in groups:
        sub = sub.sort_values(x)
        label = None if not g else ", ".join(f"{k}={quantity(k, v, digits=5)}" for k, v in
                                             zip(keys[1:], np.atleast_1d(g)))
        yy = sub[y] * (100 if y == "error" else 1)
        ax.plot(sub[x] / scale, yy, "o-", label=label)
        if y == "error" and len(keys) == 1:
            i = int(np.argmin(sub[y].to_numpy()))
            ax.annotate(f"min {sub[y].iloc[i]:.2%}", (sub[x].iloc[i] / scale, yy.iloc[i]),
                        textcoords="offset points", xytext=(5, 8), fontsize=8)
    ax.set_xlabel(f"{x} ({unit})" if unit else x)
    ax.set_ylabel("error against the lab (% of lab stress range)" if y == "error"
                  else "constrained modulus (MPa)")
    if lab_name:
        ax.set_title(f"sweep against lab {lab_name}", fontsize=10)
    ax.grid(alpha=0.3)
    if len(keys) > 1:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _axis_unit(key, values):
    if key.endswith(("youngs_modulus", "effective_modulus")):
        return (1e9, "GPa") if np.nanmax(values) >= 1e9 else (1e6, "MPa")
    if key.endswith(("plate_speed",)):
        return 1e-3, "mm/s"
    return 1.0, ""
