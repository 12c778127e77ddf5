"""Where compressions run: in this process, a local process pool, or a Dask cluster.

An executor takes jobs (a case, the run store, the machine profile, the
packing to reuse) and returns where the finished run lives. Every job goes
through the RunStore, so a run that finished before (an interrupted sweep or
calibration, rerun) is found by its hash and not repeated, and two identical
jobs wait for each other instead of running twice.

- ``SerialExecutor``: one job after the other, in this process (``--jobs 1``).
- ``LocalExecutor(jobs)``: a pool of ``jobs`` worker processes (``--jobs K``);
  each LIGGGHTS run uses ``profile.np`` MPI ranks (``--np N``), so K x N cores.
- ``DaskExecutor(address)``: a Dask distributed scheduler (``--scheduler
  tcp://host:8786``). The run store must be on a file system every worker
  sees (set ``--runs`` to a shared path), and LIGGGHTS must be installed on
  the workers.

On a Slurm or PBS cluster, dask-jobqueue starts the workers as batch jobs::

    from dask_jobqueue import SLURMCluster          # or PBSCluster
    cluster = SLURMCluster(cores=4, processes=4, memory="8GB", walltime="02:00:00",
                           job_extra_directives=["--partition=compute"])
    cluster.scale(jobs=2)                            # two batch jobs of 4 workers
    print(cluster.scheduler_address)                 # pass this to --scheduler

or from Python: ``DaskExecutor(client=distributed.Client(cluster))``. With
``processes == cores`` each worker runs one serial LIGGGHTS at a time; for
MPI runs give each worker ``--np`` cores (``cores=8, processes=2`` and ``--np 4``).
"""
from __future__ import annotations

import heapq
import itertools
import json
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.engine.simulation import (
    compress,
    pack,
    pack_definition,
    test_definition,
)

BACKGROUND = -1       # the priority of background work: a job below 0 (Executor doc)


@dataclass
class CompressJob:
    """Pack (if needed) and compress one case in a run store. Picklable."""
    case: object                      # Case
    store_root: str
    profile: object = None            # Profile (None: from the environment)
    pack_dir: str | None = None       # reuse this packing (else the case's own)

    def __call__(self) -> "JobResult":
        return run_compress_job(self)


@dataclass
class PackJob:
    case: object
    store_root: str
    profile: object = None

    def __call__(self) -> "JobResult":
        return run_pack_job(self)


@dataclass
class JobResult:
    run_dir: str
    pack_dir: str
    executed: bool                    # LIGGGHTS ran the compression in this job
    pack_executed: bool               # LIGGGHTS ran the packing in this job
    liggghts_wall_s: float            # wall time of the LIGGGHTS runs done in this job
    wall_s: float
    facts: dict = field(default_factory=dict)


def _done(path: Path) -> dict:
    f = Path(path) / "done.json"
    return json.loads(f.read_text()) if f.exists() else {}


def run_pack_job(job: PackJob) -> JobResult:
    t0 = time.time()
    store = RunStore(job.store_root)
    target = store.path("pack", pack_definition(job.case))
    before = store.is_done(target)
    pack_dir = pack(job.case, store, job.profile, progress=False)
    facts = _done(pack_dir)
    wall = 0.0 if before else float(facts.get("wall_time_s") or 0.0)
    return JobResult(str(pack_dir), str(pack_dir), False, not before, wall, time.time() - t0, facts)


def run_compress_job(job: CompressJob) -> JobResult:
    t0 = time.time()
    store = RunStore(job.store_root)
    lig = 0.0
    pack_executed = False
    if job.pack_dir is None:
        p = run_pack_job(PackJob(job.case, job.store_root, job.profile))
        pack_dir, pack_executed, lig = Path(p.pack_dir), p.pack_executed, p.liggghts_wall_s
    else:
        pack_dir = Path(job.pack_dir)
    target = store.path("test", test_definition(job.case, pack_dir))
    before = store.is_done(target)
    run_dir = compress(job.case, store, job.profile, progress=False, pack_dir=pack_dir)
    facts = _done(run_dir)
    if not before:
        lig += float(facts.get("wall_time_s") or 0.0)
    return JobResult(str(run_dir), str(pack_dir), not before, pack_executed, lig,
                     time.time() - t0, facts)


# ---------------------------------------------------------------------------

class Executor:
    """submit(fn, *args, priority=0) -> Future; map(fn, items) -> results in order.

    ``priority``: of the jobs waiting for a worker, the highest goes first (ties in the
    order submitted). A diagnosis gives a candidate's later rounds a higher one, so each
    candidate's chain of dependent runs moves on as soon as its last batch is back,
    instead of queueing behind every other candidate's first batch. A job below 0
    (BACKGROUND) is background work, a packing for later: at most jobs - 1 of them run
    at once, so a worker is always left for the job somebody waits on (a one-at-a-time
    search submits its next run a moment after the last one returned, and would
    otherwise wait behind a packing)."""
    jobs = 1

    def submit(self, fn: Callable, *args, priority: int = 0) -> Future:
        raise NotImplementedError

    def map(self, fn: Callable, items: Iterable, priority: int = 0) -> list:
        futures = [self.submit(fn, x, priority=priority) for x in items]
        return [f.result() for f in futures]

    def run(self, jobs: Iterable, priority: int = 0) -> list:
        """Run callable jobs (CompressJob, PackJob): results in order."""
        return self.map(_call, list(jobs), priority=priority)

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def describe(self) -> str:
        return type(self).__name__


def _call(job):
    return job()


class SerialExecutor(Executor):
    """In this process, one job at a time."""

    def submit(self, fn, *args, priority: int = 0) -> Future:
        f: Future = Future()
        try:
            f.set_result(fn(*args))
        except BaseException as exc:   # delivered by .result(), like a pool
            if isinstance(exc, KeyboardInterrupt):
                raise
            f.set_exception(exc)
        return f

    def describe(self):
        return "serial (one run at a time)"


class LocalExecutor(Executor):
    """A pool of worker processes on this machine."""

    def __init__(self, jobs: int):
        if jobs < 1:
            raise ValueError(f"--jobs must be >= 1, got {jobs}")
        self.jobs = jobs
        self._pool = ProcessPoolExecutor(max_workers=jobs)
        # the pool gets no more jobs than it has workers; the rest wait here, by priority
        self._lock = threading.Lock()
        self._waiting: list = []          # heap of (-priority, order, fn, args, future)
        self._order = itertools.count()
        self._busy = 0
        self._background = 0              # background jobs (priority < 0) running

    def submit(self, fn, *args, priority: int = 0) -> Future:
        f: Future = Future()
        with self._lock:
            heapq.heappush(self._waiting, (-priority, next(self._order), fn, args, f))
        self._dispatch()
        return f

    def _dispatch(self):
        while True:
            with self._lock:
                if self._busy >= self.jobs or not self._waiting:
                    return
                # the best waiting job has priority below 0 (then all do): background,
                # at most jobs - 1 at once, so one worker is always there for real work
                background = self._waiting[0][0] > 0
                if background and self._background >= max(1, self.jobs - 1):
                    return
                _, _, fn, args, f = heapq.heappop(self._waiting)
                if not f.set_running_or_notify_cancel():
                    continue                      # cancelled while it waited
                self._busy += 1
                self._background += background
            try:
                inner = self._pool.submit(fn, *args)
            except BaseException as exc:          # a pool shut down or broken
                with self._lock:
                    self._busy -= 1
                    self._background -= background
                f.set_exception(exc)
                continue
            inner.add_done_callback(
                lambda done, f=f, b=background: self._finished(done, f, b))

    def _finished(self, done: Future, f: Future, background: bool = False):
        # runs in the pool's thread: whatever happens, the caller's future is settled
        # and the next waiting job goes to the worker just freed
        with self._lock:
            self._busy -= 1
            self._background -= background
        try:
            if done.cancelled():
                f.set_exception(RuntimeError("the run was cancelled: the pool was shut down"))
            elif done.exception() is not None:
                f.set_exception(done.exception())
            else:
                f.set_result(done.result())
        finally:
            self._dispatch()

    def close(self):
        with self._lock:
            waiting, self._waiting = self._waiting, []
        for *_, f in waiting:
            f.cancel()
        self._pool.shutdown(wait=True, cancel_futures=True)

    def describe(self):
        return f"local process pool, {self.jobs} runs at once"


class DaskExecutor(Executor):
    """A Dask distributed cluster (``address`` of its scheduler, or a ``client``)."""

    def __init__(self, address: str | None = None, client=None):
        try:
            from distributed import Client  # lazy: optional ([dask]) and heavy
        except ImportError:   # pragma: no cover - depends on the installation
            raise ImportError("--scheduler needs Dask distributed: pip install "
                              "'liggghts-oedo[dask]'") from None
        self._own = client is None
        self.client = client or Client(address)
        info = self.client.scheduler_info()
        self.jobs = max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))
        self.address = address or self.client.scheduler.address

    def submit(self, fn, *args, priority: int = 0) -> Future:
        # pure=False: each submission is its own task (the run store does the caching)
        return self.client.submit(fn, *args, pure=False, priority=priority)

    def close(self):
        if self._own:
            self.client.close()

    def describe(self):
        return f"Dask scheduler {self.address}, {self.jobs} worker threads"


def make_executor(jobs: int = 1, scheduler: str | None = None) -> Executor:
    """``--scheduler ADDRESS`` -> Dask; ``--jobs K`` > 1 -> local pool; else serial."""
    if scheduler:
        return DaskExecutor(scheduler)
    if jobs and jobs > 1:
        return LocalExecutor(jobs)
    return SerialExecutor()
