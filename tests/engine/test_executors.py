"""Executors: serial, local process pool, Dask (a LocalCluster in this process);
an interrupted or repeated sweep finds its finished runs by hash and runs nothing. (real LIGGGHTS)"""


from __future__ import annotations

import pandas as pd
import pytest
from helpers import ROOT, SMALL_CASE
from helpers.executors import _dask_cluster  # noqa: F401

from liggghts_oedo.cli.main import main
from liggghts_oedo.engine.executors import (
    CompressJob,
    DaskExecutor,
    LocalExecutor,
)
from liggghts_oedo.inference.calibrate import sweep


@pytest.mark.liggghts
def test_sweep_in_parallel_then_resumed_runs_nothing(engine_run):
    """A 2-point modulus sweep on 2 processes, then the same sweep again: every run is found
    by its hash (no LIGGGHTS execution, the finished run directories untouched)."""
    case, store = engine_run.case, engine_run.store
    grid = {"particle.youngs_modulus": [22e9, 29e9]}
    with LocalExecutor(2) as ex:
        first = sweep(case, grid, store=store, executor=ex, log=lambda *a: None)
    assert list(first["executed"]) == [True, True]
    assert first.attrs["packings_executed"] == 0          # the session's packing is reused
    assert first["constrained_modulus_MPa"].iloc[1] > first["constrained_modulus_MPa"].iloc[0]
    stamps = {d: (store.root / d / "done.json").stat().st_mtime_ns
              for d in (p.split("/")[-1] for p in first["run_dir"])}
    with LocalExecutor(2) as ex:
        again = sweep(case, grid, store=store, executor=ex, log=lambda *a: None)
    assert list(again["executed"]) == [False, False]
    assert list(again["run_dir"]) == list(first["run_dir"])
    assert again["liggghts_wall_s"].sum() == 0
    for d, t in stamps.items():
        assert (store.root / d / "done.json").stat().st_mtime_ns == t


@pytest.mark.liggghts
def test_dask_runs_a_compression(engine_run):
    """One real compression through Dask (a LocalCluster in this process)."""
    case = engine_run.case.with_values({"youngs_modulus": "27 GPa"})
    cluster, client = _dask_cluster()
    try:
        with DaskExecutor(client=client) as ex:
            res, = ex.run([CompressJob(case, str(engine_run.store.root), None,
                                       str(engine_run.pack_dir))])
    finally:
        client.close()
        cluster.close()
    assert res.executed and res.liggghts_wall_s > 0
    assert (engine_run.store.root / res.run_dir.split("/")[-1] / "done.json").exists()
    assert res.pack_dir == str(engine_run.pack_dir)


@pytest.mark.liggghts
def test_cli_sweep_table_and_plot_against_the_lab(engine_run, tmp_path, capsys):
    """Two moduli through the command line, with the lab (the runs of the test above are
    found by hash when it ran first)."""
    out = tmp_path / "sw"
    main(["sweep", str(SMALL_CASE), "--set", "youngs_modulus=22GPa,29GPa", "--lab",
          str(ROOT / "lab" / "small_e32_noise0p4"), "--jobs", "2", "--runs",
          str(engine_run.store.root), "-o", str(out)])
    table = pd.read_csv(out / "sweep.csv")
    assert list(table["particle.youngs_modulus"]) == [22e9, 29e9]
    assert {"error", "error_high", "initial_porosity", "constrained_modulus_MPa"} <= set(table)
    assert (out / "sweep.png").stat().st_size > 10_000
    assert "2 compressions:" in capsys.readouterr().out
