"""Model against lab: the stated normalisation, branch matching, regions, the
JSON keys, the picture, and assert_matches_lab's message. Curves are inline
(no LIGGGHTS), except the last test which compares a real run. (real LIGGGHTS)"""


from __future__ import annotations

import json

import pytest
from helpers import ROOT, SMALL_CASE
from helpers.compare import lab  # noqa: F401

from liggghts_oedo.cli.main import main
from liggghts_oedo.lab.compare import (
    REGIONS,
    compare,
)
from liggghts_oedo.lab.format import read_lab
from liggghts_oedo.lab.synth import synth


def synth_plain(engine_run, tmp_path):
    return synth(engine_run.case, tmp_path / "plain", noise=0.004, store=engine_run.store,
                 progress=False)


@pytest.mark.liggghts
def test_a_run_against_itself_as_lab(engine_run, tmp_path):
    """A real curve written as a lab folder (no noise) compares to ~0 with itself."""
    res = engine_run.result
    folder = synth(engine_run.case, tmp_path / "self", noise=0.0, store=engine_run.store,
                   progress=False)
    lab = read_lab(folder)
    cmp = compare(res, lab)
    assert cmp.error < 1e-5
    assert cmp.initial_porosity["model"] == pytest.approx(cmp.initial_porosity["lab"], abs=1e-4)


@pytest.mark.liggghts
def test_cli_compare_writes_exactly_the_json_keys(engine_run, tmp_path, capsys):

    out = tmp_path / "cmp.json"
    main(["compare", str(SMALL_CASE), "--lab", str(ROOT / "lab" / "small_e32_noise0p4"),
          "--runs", str(engine_run.store.root), "--json", str(out), "-o", str(tmp_path / "c"),
          "--no-progress"])
    doc = json.loads(out.read_text())
    assert set(doc) == {"error", "regions", "initial_porosity", "constrained_modulus_MPa",
                        "compression", "lateral_error"}
    assert set(doc["regions"]) == set(REGIONS)
    assert doc["error"] > 0.02          # 25 GPa against a 32 GPa specimen
    text = capsys.readouterr().out
    assert "RMS stress misfit at matched strain" in text and "initial porosity: model" in text
    for f in ("comparison.png", "comparison.json", "residuals.csv", "COMMAND.txt"):
        assert (tmp_path / "c" / f).exists()


@pytest.mark.liggghts
def test_synth_leaves_no_trace_of_truth_or_effect(engine_run, tmp_path):
    """A post-processing effect (no new LIGGGHTS run) and a changed value: neither shows in
    the lab folder; the truth file, asked for, holds both."""

    lab_dir, truth = tmp_path / "blind", tmp_path / "truth.json"
    main(["synth", str(SMALL_CASE), "--effect", "apparatus_compliance",
          "--set", "effects.apparatus_compliance.modulus=2GPa", "--noise", "0.4%",
          "-o", str(lab_dir), "--truth", str(truth), "--runs", str(engine_run.store.root),
          "--no-progress"])
    # the marker lists the files the package wrote (and nothing of the truth)
    assert sorted(p.name for p in lab_dir.iterdir()) == [".liggghts-oedo", "curve.csv",
                                                         "meta.json"]
    blob = "".join(p.read_text() for p in lab_dir.iterdir()).lower()
    for word in ("compliance", "effect", "youngs", "modulus", "small_0p7mm", "truth", "gpa"):
        assert word not in blob, word
    t = json.loads(truth.read_text())
    assert "apparatus_compliance" in t["effects"] and t["noise"] == 0.004
    lab = read_lab(lab_dir)
    plain = read_lab(synth_plain(engine_run, tmp_path))
    # the hidden compliance adds strain: the blind curve is softer than the plain one
    assert lab.curve["axial_strain"].max() > plain.curve["axial_strain"].max()


@pytest.mark.liggghts
def test_cli_compare_of_a_result_folder_runs_nothing(engine_run, tmp_path, capsys):
    """A result folder is compared as written: an empty run store stays empty, the error
    is the one of the Result it holds, and an invalid run in it is refused by default."""
    from liggghts_oedo.engine.results import write_result

    folder = write_result(engine_run.result, tmp_path / "res")
    lab_dir = ROOT / "lab" / "small_e32_noise0p4"
    empty = tmp_path / "empty_store"
    out = tmp_path / "cmp.json"
    main(["compare", str(folder), "--lab", str(lab_dir), "--runs", str(empty),
          "--json", str(out), "-o", str(tmp_path / "c"), "--no-progress"])
    assert not empty.exists() or not any(empty.iterdir())
    assert "is a result folder" in capsys.readouterr().out
    direct = compare(engine_run.result, read_lab(lab_dir))
    assert json.loads(out.read_text())["error"] == pytest.approx(direct.error, rel=1e-4)
    summary = json.loads((folder / "summary.json").read_text())
    summary.update(valid=False, validity={"valid": False, "reasons": ["kinetic energy 2.1 x"]})
    (folder / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(SystemExit) as exit_:
        main(["compare", str(folder), "--lab", str(lab_dir), "--runs", str(empty),
              "-o", str(tmp_path / "c2"), "--no-progress"])
    assert exit_.value.code == 1
    err = capsys.readouterr().err
    assert "kinetic energy 2.1 x" in err and "--accept-invalid" in err
    assert not (tmp_path / "c2").exists()
