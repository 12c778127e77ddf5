"""Executors: serial, local process pool, Dask (a LocalCluster in this process);
an interrupted or repeated sweep finds its finished runs by hash and runs nothing."""
from __future__ import annotations

import pickle
import time

import pandas as pd
import pytest
from conftest import ROOT, SMALL_CASE

from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli.main import main
from liggghts_oedo.engine.executors import (
    CompressJob,
    DaskExecutor,
    LocalExecutor,
    SerialExecutor,
    make_executor,
)
from liggghts_oedo.inference.calibrate import sweep


def _square(x):
    return x * x


def _fail(x):
    raise ValueError(f"bad {x}")


def test_serial_and_pool_map_in_order():
    with SerialExecutor() as ex:
        assert ex.map(_square, [3, 1, 2]) == [9, 1, 4]
    with LocalExecutor(2) as ex:
        assert ex.map(_square, range(6)) == [0, 1, 4, 9, 16, 25]
        assert "2 runs at once" in ex.describe()


def test_errors_come_back_through_result():
    f = SerialExecutor().submit(_fail, 7)
    with pytest.raises(ValueError, match="bad 7"):
        f.result()


def _span(seconds):
    t = time.time()
    time.sleep(seconds)
    return t, time.time()


def test_background_jobs_leave_a_worker_for_the_job_somebody_waits_on():
    """Two workers, two background jobs (priority < 0, packings for later): one runs, the
    other waits, and a job submitted after them starts at once on the worker left."""
    with LocalExecutor(2) as ex:
        b1, b2 = (ex.submit(_span, 1.5, priority=-1) for _ in range(2))
        f = ex.submit(_span, 0.0)
        (f0, _), (_, e1), (s2, _) = f.result(), b1.result(), b2.result()
        # the job ran while the first background job did; the second one waited for it
        # (which of the two that started together was first is the processes' business)
        assert f0 < e1 <= s2
    with LocalExecutor(1) as ex:                      # one worker: background still runs
        assert ex.submit(_square, 3, priority=-1).result() == 9


def test_a_pool_runs_the_waiting_job_of_highest_priority_first():
    """One worker busy; three jobs wait, the last submitted with a higher priority: it
    runs first, the others in the order they came. Errors still come back."""
    with LocalExecutor(1) as ex:
        blocker = ex.submit(time.sleep, 0.5)
        a, b = ex.submit(time.time), ex.submit(time.time)
        c = ex.submit(time.time, priority=2)
        bad = ex.submit(_fail, 3, priority=1)
        assert blocker.result() is None
        assert c.result() < a.result() < b.result()
        with pytest.raises(ValueError, match="bad 3"):
            bad.result()
        assert ex.run([], priority=1) == []
    with SerialExecutor() as ex:
        assert ex.run([], priority=3) == [] and ex.submit(_square, 4, priority=9).result() == 16


def test_make_executor_and_bad_jobs():
    assert isinstance(make_executor(1), SerialExecutor)
    ex = make_executor(2)
    assert isinstance(ex, LocalExecutor)
    ex.close()
    with pytest.raises(ValueError, match="--jobs must be >= 1"):
        LocalExecutor(0)


def test_jobs_are_picklable(tmp_path):
    job = CompressJob(Case.load(SMALL_CASE), str(tmp_path), None, None)
    again = pickle.loads(pickle.dumps(job))
    assert again.case.values == job.case.values


def _dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                       dashboard_address=None)
    return cluster, distributed.Client(cluster)


def test_dask_executor_maps_on_a_local_cluster():
    cluster, client = _dask_cluster()
    try:
        with DaskExecutor(client=client) as ex:
            assert ex.map(_square, [1, 2, 3]) == [1, 4, 9]
            assert ex.jobs == 2
    finally:
        client.close()
        cluster.close()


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
