"""Executors: serial, local process pool, Dask (a LocalCluster in this process);
an interrupted or repeated sweep finds its finished runs by hash and runs nothing."""


from __future__ import annotations

import pickle
import time

import pytest
from helpers import SMALL_CASE
from helpers.executors import _dask_cluster  # noqa: F401

from liggghts_oedo.case.schema import Case
from liggghts_oedo.engine.executors import (
    CompressJob,
    DaskExecutor,
    LocalExecutor,
    SerialExecutor,
    make_executor,
)


def _square(x):
    return x * x


def _fail(x):
    raise ValueError(f"bad {x}")


def _span(seconds):
    t = time.time()
    time.sleep(seconds)
    return t, time.time()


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


def test_dask_executor_maps_on_a_local_cluster():
    cluster, client = _dask_cluster()
    try:
        with DaskExecutor(client=client) as ex:
            assert ex.map(_square, [1, 2, 3]) == [1, 4, 9]
            assert ex.jobs == 2
    finally:
        client.close()
        cluster.close()
