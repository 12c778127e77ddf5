"""Outputs never destroy what the package did not write: the data-loss cases, and the
rules of the one output mechanism (engine.results.ResultFolder / OutputFile).

Every command test here passes a LIGGGHTS that fails at once (``fake_liggghts``) and a
run store of its own, so a check that regressed shows as a failed assertion, never as a
real run. (real LIGGGHTS)"""


from __future__ import annotations

import json

import pytest

from liggghts_oedo.engine.results import MARKER, write_result


@pytest.mark.liggghts
def test_a_run_result_keeps_the_decks_it_ran_and_the_logs(engine_run, tmp_path):
    out = write_result(engine_run.result, tmp_path / "res")
    for name in ("pack.in", "bottom.stl"):
        assert (out / "decks" / "pack" / name).read_bytes() == \
            (engine_run.pack_dir / name).read_bytes()
    for name in ("oedometer.in", "packed.data"):
        assert (out / "decks" / "test" / name).read_bytes() == \
            (engine_run.test_dir / name).read_bytes()
    assert (out / "log.pack.liggghts").read_bytes() == \
        (engine_run.pack_dir / "log.liggghts").read_bytes()
    assert "OEDO_DONE" in (out / "log.test.liggghts").read_text()
    listed = set(json.loads((out / MARKER).read_text())["files"])
    assert listed == {p.relative_to(out).as_posix() for p in out.rglob("*")
                      if p.is_file() and p.name != MARKER}
