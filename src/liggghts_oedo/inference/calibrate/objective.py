"""The lab objective, the only part of a calibration that runs LIGGGHTS.

Given parameter values it compresses ``case.with_values(values)`` on one fixed packing
(through an executor, so several at once), compares the curve with the lab test and
returns an :class:`Evaluation`: the error, the comparison, the run.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import InvalidRunError, LiggghtsError
from liggghts_oedo.engine.executors import (
    BACKGROUND as PACK_AHEAD_PRIORITY,  # packings made for later
)
from liggghts_oedo.engine.executors import CompressJob, PackJob, SerialExecutor, _call
from liggghts_oedo.engine.runner import RunStore
from liggghts_oedo.engine.simulation import analyse
from liggghts_oedo.inference.calibrate.parameters import is_packing_key, tidy
from liggghts_oedo.lab.compare import Comparison, compare


@dataclass
class Evaluation:
    values: dict                  # key -> SI value (as run)
    error: float
    comparison: Comparison
    result: object                # simulation Result
    run_dir: Path
    pack_dir: Path
    executed: bool                # LIGGGHTS ran (False: found in the run store)
    liggghts_wall_s: float
    kind: str = "compression"     # or "probe" (short run to the seating point)

    def with_value(self, key: str, value: float) -> Evaluation:
        """The same run under another spelling of one of its values."""
        return replace(self, values={**self.values, key: value})


def probe_case(case: Case) -> Case:
    """The same test stopped shortly after seating: its initial porosity equals
    the full test's (the trajectory up to seating does not depend on later stages)."""
    seat = case["test.seating_stress"]
    first = case.stages[0]
    target = max(4 * seat, 0.2e6)
    if first.kind == "stress":
        target = min(target, 0.5 * (seat + first.target))
    return case.with_values({"test.stages": [f"load to {target / 1e6:.6g} MPa"]})


def _memo_key(kind: str, values: dict) -> tuple:
    return kind, tuple(sorted(values.items()))


class LabObjective:
    """Runs compressions of ``case.with_values(values)`` and measures them against ``lab``.

    One packing serves every evaluation (``pack_dir``; packed on first use)
    unless a value changes the packing, in which case that evaluation packs
    its own (found again by hash next time). ``evaluate_many`` runs its
    batch through the executor, in parallel, at ``priority`` (of the jobs
    waiting for a worker the highest goes first; packings ahead go at
    PACK_AHEAD_PRIORITY, below everything that waits for its result).
    """
    priority = 0

    def __init__(self, case: Case, lab, store=None, profile=None, executor=None,
                 pack_dir: Path | None = None, modulus_range=None):
        self.case, self.lab = case, lab
        self.store = store or RunStore()
        self.profile = profile
        self.executor = executor or SerialExecutor()
        self.pack_dir = Path(pack_dir) if pack_dir else None
        self.modulus_range = modulus_range
        self.history: list[Evaluation] = []
        self.rejected: dict[tuple, Path] = {}    # runs that failed the energy gate
        self.packings: dict[str, bool] = {}      # pack dir -> LIGGGHTS ran it here
        self.liggghts_wall_s = 0.0
        self._memo: dict[tuple, Evaluation] = {}

    # packing -------------------------------------------------------------
    def ensure_packing(self, case: Case | None = None) -> Path:
        res = self.executor.run([PackJob(case or self.case, str(self.store.root),
                                         self.profile)], priority=self.priority)[0]
        self.packings.setdefault(res.pack_dir, res.pack_executed)
        self.liggghts_wall_s += res.liggghts_wall_s
        if case is None:
            self.pack_dir = Path(res.pack_dir)
        return Path(res.pack_dir)

    def pack_ahead(self, batch: list[dict], case: Case | None = None) -> list:
        """Start the packings of ``batch`` (values that change the packing, on ``case``,
        by default this objective's) on idle workers and return at once (futures; none
        with one worker, where it would only serialise the same work): a later
        evaluation finds them in the run store."""
        if getattr(self.executor, "jobs", 1) <= 1:
            return []
        base = case or self.case
        return [self.executor.submit(_call, PackJob(base.with_values(v) if v else base,
                                                    str(self.store.root), self.profile),
                                     priority=PACK_AHEAD_PRIORITY) for v in batch]

    def rebase(self, case: Case, pack_dir: Path | None = None):
        """Use another base case (e.g. the calibrated packing friction) from now on."""
        self.case = case
        self.pack_dir = Path(pack_dir) if pack_dir else None
        self._memo = {}

    # evaluations ---------------------------------------------------------
    def case_for(self, values: dict) -> Case:
        return self.case.with_values(dict(values)) if values else self.case

    def evaluate(self, values: dict | None = None) -> Evaluation:
        return self.evaluate_many([values or {}])[0]

    def evaluate_many(self, batch: list[dict], kind: str = "compression") -> list[Evaluation]:
        """Evaluate every values of ``batch`` not evaluated before, as one executor batch;
        the objective's own packing is made first where a run needs it (a batch whose every
        run packs its own, a strength of an effect on the packing, makes none)."""
        batch = [{k: (v if isinstance(v, int) else tidy(float(v)))   # seeds stay whole
                  for k, v in (vals or {}).items()} for vals in batch]
        todo, jobs = [], []
        for vals in batch:
            if _memo_key(kind, vals) in self._memo:
                continue
            case = self.case_for(vals)
            if kind == "probe":
                case = probe_case(case)
            own_pack = any(is_packing_key(self.case, k) for k in vals)
            if not own_pack and self.pack_dir is None:
                self.ensure_packing()
            jobs.append(CompressJob(case, str(self.store.root), self.profile,
                                    None if own_pack else str(self.pack_dir)))
            todo.append((vals, case))
        results = self.executor.run(jobs, priority=self.priority) if jobs else []
        for (vals, case), res in zip(todo, results):
            try:
                ev = self._evaluation(vals, case, res, kind)
            except InvalidRunError:
                # a run that was made and left out still counts among the runs spent
                self.rejected[_memo_key(kind, vals)] = Path(res.run_dir)
                raise
            self._memo[_memo_key(kind, vals)] = ev
            self.history.append(ev)
        return [self._memo[_memo_key(kind, v)] for v in batch]

    def evaluate_each(self, batch: list[dict], failures: tuple = (LiggghtsError, InvalidRunError),
                      on_failure=None) -> list[Evaluation | None]:
        """The batch as one executor batch; when a run of it fails with one of
        ``failures``, each values apart (the finished runs are found again by hash), None
        where its run failed and ``on_failure(values, exc)`` told."""
        try:
            return self.evaluate_many(batch)
        except failures:
            out = []
            for vals in batch:
                try:
                    out.append(self.evaluate(vals))
                except failures as exc:
                    if on_failure is not None:
                        on_failure(vals, exc)
                    out.append(None)
            return out

    def _evaluation(self, vals: dict, case: Case, res, kind: str) -> Evaluation:
        """A finished job analysed and, for a compression, compared with the lab."""
        self.packings.setdefault(res.pack_dir, res.pack_executed)
        self.liggghts_wall_s += res.liggghts_wall_s
        result = analyse(case, Path(res.run_dir), Path(res.pack_dir))
        if kind == "compression":
            # a probe only reads the porosity at the seating point, which a plate fast
            # enough to fail the energy gate later in the probe's short stage leaves as it is
            result = result.require_valid()
        cmp = (compare(result, self.lab, modulus_range=self.modulus_range)
               if kind == "compression" else None)
        return Evaluation(vals, cmp.error if cmp else float("nan"), cmp, result,
                          Path(res.run_dir), Path(res.pack_dir), res.executed,
                          res.liggghts_wall_s, kind)

    # counts --------------------------------------------------------------
    @property
    def compressions(self) -> int:
        """Compressions run for this objective, those left out by the energy gate too."""
        return len(self.history) + len(self.rejected)

    @property
    def executed(self) -> int:
        return sum(1 for e in self.history if e.executed)

    def __call__(self, values: dict) -> float:
        """f(values) -> error: the plain callback a generic optimiser wants."""
        return self.evaluate(values).error

