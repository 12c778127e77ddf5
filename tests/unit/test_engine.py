"""The real LIGGGHTS on a small specimen (tests/data/small_case.toml, 500 spheres):
weight on the bottom plate, top/bottom stress balance, stage targets, the strain
origin, the run store (cache hits, failed runs kept, finished runs never
overwritten), and the failure modes of a run.

The packing and the compression are done once per session (conftest.engine_run);
the other LIGGGHTS runs here reuse that packing."""


from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import SMALL_CASE

from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import LiggghtsError
from liggghts_oedo.engine.runner import Profile, RunStore
from liggghts_oedo.engine.simulation import (
    check_test_table,
    pack,
)


def synthetic_table(n=20, particles=500, ke=1e-9, top=1.0):
    return pd.DataFrame({
        "step": np.arange(n) * 100, "time": np.arange(n) * 1e-5, "stage": np.ones(n, int),
        "particles": np.full(n, particles), "plate_z_m": np.linspace(5e-3, 4.9e-3, n),
        "top_force_N": np.full(n, top), "bottom_force_N": np.full(n, top),
        "ring_force_N": np.zeros(n), "kinetic_energy_J": np.full(n, ke)})


def test_finished_run_is_never_overwritten(tmp_path):
    store = RunStore(tmp_path)

    def first(d):
        (d / "out.txt").write_text("first")
        return {"n": 1}
    final = store.run("x", {"a": 1}, first)
    assert (final / "out.txt").read_text() == "first"
    assert json.loads((final / "definition.json").read_text()) == {"a": 1}

    def second(d):
        raise AssertionError("a finished run was built again")
    assert store.run("x", {"a": 1}, second) == final
    assert (final / "out.txt").read_text() == "first"


def test_failed_run_is_kept_and_never_becomes_the_result(tmp_path):
    store = RunStore(tmp_path)

    def fails(d):
        (d / "log.txt").write_text("half a run")
        raise LiggghtsError("it broke", d)
    with pytest.raises(LiggghtsError) as exc:
        store.run("x", {"a": 2}, fails)
    final = store.path("x", {"a": 2})
    assert not final.exists()
    failed = [p for p in tmp_path.iterdir() if p.name.startswith(f"failed-{final.name}")]
    assert len(failed) == 1 and (failed[0] / "log.txt").read_text() == "half a run"
    # the error points at the directory that was kept, not the temporary one
    assert Path(exc.value.run_dir) == failed[0] and str(failed[0]) in str(exc.value)
    assert not any(p.name.startswith(".tmp-") for p in tmp_path.iterdir())
    # asking again builds it afresh and keeps the failed one
    with pytest.raises(LiggghtsError):
        store.run("x", {"a": 2}, fails)
    assert len([p for p in tmp_path.iterdir() if p.name.startswith("failed-")]) == 2
    ok = store.run("x", {"a": 2}, lambda d: {"ok": True})
    assert ok == final and store.is_done(final)


def test_a_run_that_ends_without_a_curve_is_remembered_not_run_again(tmp_path):
    """A deck that reports its physical outcome (a stage not reached by the strain
    limit) gives it again for the same definition: the store says so at once."""
    store = RunStore(tmp_path)
    calls = []

    def collapses(d):
        calls.append(d)
        raise LiggghtsError("LIGGGHTS run failed: stage 1 not reached", d, outcome=True)
    with pytest.raises(LiggghtsError):
        store.run("x", {"a": 4}, collapses)
    with pytest.raises(LiggghtsError) as exc:
        store.run("x", {"a": 4}, collapses)
    assert len(calls) == 1 and exc.value.outcome and "recorded before" in str(exc.value)
    assert Path(exc.value.run_dir).name.startswith("failed-x-")
    # another definition still runs
    assert store.run("x", {"a": 5}, lambda d: {"ok": True}).name.startswith("x-")


def test_unfinished_directory_is_not_trusted(tmp_path):
    store = RunStore(tmp_path)
    final = store.path("x", {"a": 3})
    final.mkdir()
    (final / "junk.txt").write_text("no done.json here")
    built = store.run("x", {"a": 3}, lambda d: {"ok": True})
    assert built == final and not (final / "junk.txt").exists()
    assert any(p.name.startswith(f"stale-{final.name}") for p in tmp_path.iterdir())


@pytest.mark.parametrize("binary", ["/nonexistent", "no-such-liggghts-binary"])
def test_missing_binary_says_how_to_install(tmp_path, binary):
    case = Case.load(SMALL_CASE)
    with pytest.raises(LiggghtsError) as exc:
        pack(case, RunStore(tmp_path), Profile(binary=binary), progress=False)
    assert "apt-get install" in str(exc.value) and "liggghts" in str(exc.value)
    assert binary in str(exc.value)


def test_lost_particles_fail_the_run(tmp_path):
    case = Case.load(SMALL_CASE)
    t = synthetic_table()
    check_test_table(t, case, tmp_path)                       # a clean table passes
    t.loc[12:, "particles"] = 498
    with pytest.raises(LiggghtsError, match="particles were lost at step 1200: 498 of 500"):
        check_test_table(t, case, tmp_path)


def test_exploding_kinetic_energy_fails_the_run(tmp_path):
    case = Case.load(SMALL_CASE)
    t = synthetic_table()
    t.loc[5, "kinetic_energy_J"] = 1e3
    with pytest.raises(LiggghtsError, match="kinetic energy exploded"):
        check_test_table(t, case, tmp_path)
    t.loc[5, "kinetic_energy_J"] = math.nan
    with pytest.raises(LiggghtsError, match="non-finite"):
        check_test_table(t, case, tmp_path)
