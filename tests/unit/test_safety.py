"""Outputs never destroy what the package did not write: the data-loss cases, and the
rules of the one output mechanism (engine.results.ResultFolder / OutputFile).

Every command test here passes a LIGGGHTS that fails at once (``fake_liggghts``) and a
run store of its own, so a check that regressed shows as a failed assertion, never as a
real run."""


from __future__ import annotations

import json
import os
import stat

import pytest
from helpers import ROOT, SMALL_CASE, base_case, toml_text

from liggghts_oedo.case.schema import Case
from liggghts_oedo.cli.main import main
from liggghts_oedo.core.errors import CaseError, OutputError
from liggghts_oedo.engine.results import MARKER, OutputFile, ResultFolder

LAB = ROOT / "lab" / "small_e32_noise0p4"


def tree(folder):
    """Every path under ``folder`` with its content (files) or None (folders)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        out[p.relative_to(folder).as_posix()] = p.read_bytes() if p.is_file() else None
    return out


@pytest.fixture
def fake_liggghts(tmp_path):
    exe = tmp_path / "bin" / "liggghts"
    exe.parent.mkdir()
    exe.write_text("#!/bin/sh\necho 'ERROR: not a real LIGGGHTS'\nexit 1\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return str(exe)


@pytest.fixture
def cli(capsys, fake_liggghts, tmp_path):
    """cli(*argv) -> (exit code, stderr); run commands get the fake LIGGGHTS and a store."""
    def call(*argv):
        argv = [str(a) for a in argv]
        if argv[0] in ("run", "synth", "compare", "calibrate", "diagnose"):
            argv += ["--liggghts", fake_liggghts, "--runs", str(tmp_path / "runs")]
        code = 0
        try:
            main(argv)
        except SystemExit as exc:
            code = exc.code
        return code, capsys.readouterr().err
    return call


def small_case(tmp_path, **top) -> "os.PathLike":
    path = tmp_path / "tiny.toml"
    data = base_case()
    data.update(top)
    path.write_text(toml_text(data))
    return path


OUTPUT_COMMANDS = {
    "run": ["run", SMALL_CASE],
    "render": ["render", SMALL_CASE],
    "compare": ["compare", SMALL_CASE, "--lab", LAB, "--use-lab-stages"],
    "calibrate": ["calibrate", SMALL_CASE, "--lab", LAB],
    "sweep": ["sweep", SMALL_CASE, "--set", "friction=0.3,0.4"],
    "rate-check": ["rate-check", SMALL_CASE, "--speeds", "200,100"],
    "diagnose": ["diagnose", "--lab", LAB, "--case", SMALL_CASE],
    "reproduce": ["reproduce", "paper", "--decks", ROOT / "decks"],
    "synth": ["synth", SMALL_CASE],
    "compression": ["compression", LAB],
    "vtk": ["vtk", ROOT / "results" / "uniform_0p7mm_hertz"],
}


def test_run_into_a_folder_it_did_not_write_refuses_and_keeps_every_file(tmp_path, cli):
    folder = tmp_path / "thesis"
    folder.mkdir()
    (folder / "thesis.txt").write_text("four years of work")
    before = tree(folder)
    code, err = cli("run", SMALL_CASE, "-o", folder)
    assert code == 1
    assert str(folder) in err and "--force" in err and "thesis.txt" in err
    assert tree(folder) == before
    assert not (tmp_path / "runs").exists()          # refused before any work


FILE_OPTIONS = {
    "compare --json": ["compare", SMALL_CASE, "--lab", LAB, "--use-lab-stages", "--json"],
    "calibrate --json": ["calibrate", SMALL_CASE, "--lab", LAB, "--json"],
    "calibrate --write-case": ["calibrate", SMALL_CASE, "--lab", LAB, "--write-case"],
    "diagnose --json": ["diagnose", "--lab", LAB, "--case", SMALL_CASE, "--json"],
    "compression --json": ["compression", LAB, "--json"],
    "synth --truth": ["synth", SMALL_CASE, "--truth"],
}


@pytest.mark.parametrize("what", sorted(FILE_OPTIONS))
def test_a_file_option_never_overwrites_an_existing_file(tmp_path, cli, monkeypatch, what):
    """Every single-file output is refused over an existing file before any work, naming
    the option; --force moves the file aside and keeps it."""
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "notes.json"
    mine.write_text("my own notes")
    argv = FILE_OPTIONS[what] + [mine]
    if argv[0] == "synth":
        argv += ["-o", tmp_path / "lab"]
    code, err = cli(*argv)
    assert code == 1, err
    assert str(mine) in err and what.split()[1] in err and "--force" in err
    assert mine.read_text() == "my own notes"
    assert not (tmp_path / "runs").exists() and not (tmp_path / "results").exists()


def test_add_effect_output_is_a_new_file_and_force_moves_the_old_one_aside(tmp_path, cli):
    case = small_case(tmp_path)
    mine = tmp_path / "other.toml"
    mine.write_text("# my other case\n")
    code, err = cli("add-effect", case, "wall_friction", "-o", mine)
    assert code == 1 and str(mine) in err and "--force" in err
    assert mine.read_text() == "# my other case\n"
    code, err = cli("add-effect", case, "wall_friction", "-o", mine, "--force")
    assert code == 0, err
    assert "wall_friction" in Case.load(mine).effects
    kept = list(tmp_path.glob("other.toml.old-*"))
    assert len(kept) == 1 and kept[0].read_text() == "# my other case\n"


def test_synth_into_an_existing_lab_folder_refuses_and_keeps_it(tmp_path, cli):
    lab = tmp_path / "mylab"
    lab.mkdir()
    (lab / "curve.csv").write_text("axial_strain,axial_stress_MPa\n0,0.05\n")
    before = tree(lab)
    code, err = cli("synth", SMALL_CASE, "-o", lab)
    assert code == 1 and str(lab) in err and "--force" in err
    assert tree(lab) == before


@pytest.mark.parametrize("name", ["", "../x", "a/b", ".hidden", "a\\b"])
def test_a_case_name_that_is_no_folder_name_is_refused_with_file_and_key(tmp_path, name):
    path = small_case(tmp_path, name=name)
    with pytest.raises(CaseError, match=r"tiny\.toml: \[name\]: .*folder name"):
        Case.load(path)


def test_an_empty_case_name_no_longer_removes_the_results_folder(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results" / "older").mkdir(parents=True)
    (tmp_path / "results" / "older" / "notes.txt").write_text("keep me")
    before = tree(tmp_path / "results")
    code, err = cli("run", small_case(tmp_path, name=""))
    assert code == 1 and "[name]" in err
    assert tree(tmp_path / "results") == before


def test_run_with_the_case_file_as_output_keeps_the_case_file(tmp_path, cli):
    case = small_case(tmp_path)
    before = tree(tmp_path)
    code, err = cli("run", case, "-o", case)
    assert code == 1 and str(case) in err and "is a file" in err
    assert tree(tmp_path) == before                   # no hidden .tiny.toml.old-* either


def test_output_dot_is_refused_and_leaves_nothing_behind(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    case = small_case(tmp_path)
    before = tree(tmp_path)
    for out in (".", str(tmp_path)):
        code, err = cli("run", case, "-o", out)
        assert code == 1 and "current folder" in err
    assert tree(tmp_path) == before


def test_an_output_below_a_file_is_a_clear_error(tmp_path, cli):
    case = small_case(tmp_path)
    before = tree(tmp_path)
    code, err = cli("render", case, "-o", tmp_path / "tiny.toml" / "decks")
    assert code == 1 and "cannot be created" in err and "is a file" in err
    assert tree(tmp_path) == before


@pytest.mark.parametrize("command", list(OUTPUT_COMMANDS))
def test_every_command_with_an_output_refuses_a_foreign_folder_before_any_work(
        command, tmp_path, cli, fake_liggghts):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "data.csv").write_text("1,2\n")
    argv = OUTPUT_COMMANDS[command] + ["-o", folder]
    if command not in ("render", "run", "synth", "compression", "vtk"):   # no LIGGGHTS
        argv += ["--liggghts", fake_liggghts, "--runs", tmp_path / "runs"]
    code, err = cli(*argv)
    assert code == 1 and f"{folder}: is a folder liggghts-oedo did not write (data.csv)" in err
    assert "--force" in err
    assert (folder / "data.csv").read_text() == "1,2\n"
    assert not (tmp_path / "runs").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bin", "mine"]


def test_a_result_folder_lists_its_files_and_replaces_its_own_as_a_whole(tmp_path):
    target = tmp_path / "res"
    with ResultFolder(target, command="first") as d:
        (d / "a.txt").write_text("1")
        (d / "sub").mkdir()
        (d / "sub" / "b.txt").write_text("2")
    listed = json.loads((target / MARKER).read_text())["files"]
    assert listed == ["COMMAND.txt", "a.txt", "sub/b.txt"]
    with ResultFolder(target, command="second") as d:
        (d / "c.txt").write_text("3")
    assert sorted(tree(target)) == [MARKER, "COMMAND.txt", "c.txt"]
    assert "second" in (target / "COMMAND.txt").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]   # no old or temporary copy


def test_a_nested_result_folder_is_replaced_without_a_trace(tmp_path):
    for text in ("1", "2"):
        with ResultFolder(tmp_path / "res") as d:
            (d / "decks" / "pack").mkdir(parents=True)
            (d / "decks" / "pack" / "pack.in").write_text(text)
    assert (tmp_path / "res" / "decks" / "pack" / "pack.in").read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_a_marker_never_claims_a_file_outside_its_folder(tmp_path):
    outside = tmp_path / "precious.txt"
    outside.write_text("mine")
    with ResultFolder(tmp_path / "res") as d:
        (d / "a.txt").write_text("1")
    marker = tmp_path / "res" / MARKER
    doc = json.loads(marker.read_text())
    doc["files"] += ["../precious.txt", str(outside)]
    marker.write_text(json.dumps(doc))
    with ResultFolder(tmp_path / "res") as d:
        (d / "b.txt").write_text("2")
    assert outside.read_text() == "mine"


def test_a_file_added_to_a_result_folder_blocks_its_replacement(tmp_path):
    target = tmp_path / "res"
    with ResultFolder(target) as d:
        (d / "a.txt").write_text("1")
    (target / "sub").mkdir()
    (target / "sub" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"res: holds files liggghts-oedo did not write "
                                          r"\(sub/notes\.txt\).*--force"):
        ResultFolder(target)


def test_force_moves_a_foreign_folder_aside_and_deletes_nothing(tmp_path):
    target = tmp_path / "res"
    target.mkdir()
    (target / "thesis.txt").write_text("mine")
    with ResultFolder(target, force=True) as d:
        (d / "a.txt").write_text("new")
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("res.old-")]
    assert len(aside) == 1 and (aside[0] / "thesis.txt").read_text() == "mine"
    assert (target / "a.txt").read_text() == "new"


def test_a_folder_that_changes_during_the_work_is_still_not_replaced(tmp_path):
    target = tmp_path / "res"
    folder = ResultFolder(target)                  # checked: does not exist yet
    target.mkdir()
    (target / "late.txt").write_text("written meanwhile")
    with pytest.raises(OutputError, match="late.txt"):
        with folder as d:
            (d / "a.txt").write_text("1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]
    assert (target / "late.txt").read_text() == "written meanwhile"


def test_a_failed_write_keeps_the_old_folder_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "deep" / "er" / "res"
    with pytest.raises(RuntimeError):
        with ResultFolder(target) as d:
            (d / "a.txt").write_text("1")
            raise RuntimeError("the work failed")
    assert list(tmp_path.iterdir()) == []          # nor the parents it created
    with ResultFolder(tmp_path / "res") as d:
        (d / "a.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with ResultFolder(tmp_path / "res") as d:
            raise RuntimeError
    assert (tmp_path / "res" / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_a_failed_swap_puts_the_old_folder_back(tmp_path, monkeypatch):
    with ResultFolder(tmp_path / "res") as d:
        (d / "a.txt").write_text("old")
    real_rename, failed = os.rename, []

    def rename(src, dst):   # the new folder cannot take its place, once
        if not failed and ".res." in str(src) and ".old-" not in str(src) \
                and str(dst) == str(tmp_path / "res"):
            failed.append(src)
            raise OSError(28, "No space left on device")
        return real_rename(src, dst)
    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OutputError, match="res: cannot be written"):
        with ResultFolder(tmp_path / "res") as d:
            (d / "a.txt").write_text("new")
    assert failed and (tmp_path / "res" / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_an_empty_folder_is_used(tmp_path):
    (tmp_path / "res").mkdir()
    with ResultFolder(tmp_path / "res") as d:
        (d / "a.txt").write_text("1")
    assert (tmp_path / "res" / "a.txt").exists()


def test_one_output_file_is_never_overwritten_without_force(tmp_path):
    mine = tmp_path / "case.toml"
    mine.write_text("mine")
    with pytest.raises(OutputError, match=r"case\.toml: exists.*--force"):
        OutputFile(mine)
    with pytest.raises(OutputError, match="is a folder"):
        OutputFile(tmp_path)
    OutputFile(mine, force=True).write("new")
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("case.toml.old-")]
    assert mine.read_text() == "new" and aside[0].read_text() == "mine"


def test_case_from_lab_keeps_an_existing_case_file(tmp_path, cli):
    case = small_case(tmp_path)
    before = tree(tmp_path)
    code, err = cli("case-from-lab", LAB, "-o", case)
    assert code == 1 and "--force" in err
    code, err = cli("case-from-lab", LAB, "-o", tmp_path)
    assert code == 1 and "is a folder" in err
    assert tree(tmp_path) == before
    code, _ = cli("case-from-lab", LAB, "-o", tmp_path / "new.toml")
    assert code == 0 and Case.load(tmp_path / "new.toml").name == "lab_small_e32_noise0p4"


def test_render_writes_a_result_folder_and_can_write_it_again(tmp_path, cli):
    case = small_case(tmp_path)
    for _ in range(2):
        code, err = cli("render", case, "-o", tmp_path / "decks")
        assert code == 0, err
    listed = set(json.loads((tmp_path / "decks" / MARKER).read_text())["files"])
    assert {"pack/pack.in", "test/oedometer.in"} <= listed
