"""Every bad input gets a clear error (or a warning where the data may be
right), the exit status says which kind (1 bad data, 2 usage), the help says so; and a
fuzz test of the command line and the input files: no traceback, a message with every
non-zero exit, nothing changed outside the command's own output.

Nothing here runs LIGGGHTS: the inputs fail validation, or the command is ``render`` or
``case-from-lab``; a command that would run is given a LIGGGHTS that fails at once.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import shutil
import stat
import string
import tempfile
from pathlib import Path

import pandas as pd
import pytest
from helpers import ROOT, base_case, toml_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from liggghts_oedo import __version__
from liggghts_oedo.case.schema import SCHEMA
from liggghts_oedo.cli.main import build_parser, main
from liggghts_oedo.engine.runner import Progress, RunStore
from liggghts_oedo.lab.format import read_lab

LAB = ROOT / "lab" / "small_e32_noise0p4"


def invoke(argv) -> tuple[int, str, str]:
    """main(argv) in-process: (exit status, stdout, stderr). Any exception other than
    SystemExit propagates, so a traceback fails the test that called it."""
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return code, out.getvalue(), err.getvalue()


def fake_liggghts(folder: Path) -> str:
    exe = folder / "fake-liggghts"
    exe.write_text("#!/bin/sh\necho 'ERROR: not a real LIGGGHTS'\nexit 1\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return str(exe)


# ---------------------------------------------------------------------------
# the inputs of the issue, one row each

def case_file(tmp, text=None, prefix=b"", **edits) -> Path:
    data = base_case()
    for section, values in edits.items():   # a value None takes the key out
        data.setdefault(section, {}).update(values)
        data[section] = {k: v for k, v in data[section].items() if v is not None}
    path = tmp / "case.toml"
    path.write_bytes(prefix + (text if text is not None else toml_text(data)).encode())
    return path


def lab_folder(tmp, meta=None, curve=None, raw_meta=None) -> Path:
    """The shipped lab, with ``meta`` (a function of the dict) and ``curve`` (a function
    of the table) applied."""
    folder = tmp / "lab"
    shutil.copytree(LAB, folder)
    if meta is not None:
        doc = json.loads((folder / "meta.json").read_text())
        meta(doc)
        (folder / "meta.json").write_text(json.dumps(doc))
    if raw_meta is not None:
        (folder / "meta.json").write_bytes(raw_meta((folder / "meta.json").read_bytes()))
    if curve is not None:
        table = pd.read_csv(folder / "curve.csv")
        curve(table)
        table.to_csv(folder / "curve.csv", index=False)
    return folder


def _set(path, value):
    def edit(doc):
        *head, last = path.split(".")
        d = doc
        for h in head:
            d = d[h]
        d[last] = value
    return edit


def _rename(section, old, new):
    def edit(doc):
        sec = doc[section] if section else doc
        sec[new] = sec.pop(old)
    return edit


def _outlier(t):
    t.loc[60, "axial_strain"] = 0.3


def _times10(t):
    t["axial_strain"] *= 10


CASES = {
    # id: (argv from tmp, exit status, pattern in stderr)
    "latin1 case file": (lambda t: ["estimate", case_file(t, prefix="# café\n".encode("latin-1"))],
                         1, r"case\.toml: is not UTF-8 text \(byte 0xe9 on line 1\)"),
    "binary case file": (lambda t: ["estimate", case_file(t, prefix=b"\x7fELF\x00\x01")],
                         1, r"case\.toml: is a binary file"),
    "UTF-8 BOM accepted": (lambda t: ["estimate", case_file(t, prefix=b"\xef\xbb\xbf")], 0, ""),
    "render -o FILE": (lambda t: ["render", case_file(t), "-o", case_file(t)],
                       1, r"case\.toml: is a file, not a result folder.*--force"),
    "case-from-lab -o DIR": (lambda t: ["case-from-lab", LAB, "-o", t],
                             1, r"is a folder; -o takes the file to write"),
    "rate-check --speeds abc": (lambda t: ["rate-check", case_file(t), "--speeds", "abc"],
                                2, r"argument --speeds: 'abc' is not a plate speed"),
    "rate-check --speeds -5": (lambda t: ["rate-check", case_file(t), "--speeds", "100,-5"],
                               2, r"argument --speeds: '-5': a plate speed must be > 0"),
    "synth --noise 40": (lambda t: ["synth", case_file(t), "-o", t / "x", "--noise", "40"],
                         2, r"argument --noise: '40' means 40 x full scale"),
    "synth --known bogus": (lambda t: ["synth", case_file(t), "-o", t / "x", "--known", "bogus",
                                       "--liggghts", fake_liggghts(t)],
                            2, r"--known 'bogus': choose from poisson_ratio, friction"),
    "synth --seed -1": (lambda t: ["synth", case_file(t), "-o", t / "x", "--seed", "-1"],
                        2, r"argument --seed: '-1': must be a whole number >= 0"),
    "--liggghts DIR": (lambda t: ["run", case_file(t), "--liggghts", t],
                       2, r"argument --liggghts: '.*' is a folder, not the LIGGGHTS program"),
    "--np 0": (lambda t: ["run", case_file(t), "--np", "0"], 2,
               r"argument --np: '0': must be a whole number >= 1"),
    "--np -3": (lambda t: ["estimate", case_file(t), "--np", "-3"], 2,
                r"argument --np: '-3': must be a whole number >= 1"),
    "--jobs 0": (lambda t: ["sweep", case_file(t), "--set", "friction=0.1,0.2", "--jobs", "0"],
                 2, r"argument --jobs: '0': must be a whole number >= 1"),
    "--budget-hours -1": (lambda t: ["run", case_file(t), "--budget-hours", "-1"],
                          2, r"argument --budget-hours: '-1': must be a number > 0"),
    "--max-particles 0": (lambda t: ["case-from-lab", LAB, "-o", t / "c.toml",
                                     "--max-particles", "0"], 2, r"--max-particles: '0'"),
    "--seating-stress abc": (lambda t: ["case-from-lab", LAB, "-o", t / "c.toml",
                                        "--seating-stress", "abc"],
                             2, r"--seating-stress: 'abc' is not a stress"),
    "diagnose --seeds -1": (lambda t: ["diagnose", "--lab", LAB, "--seeds", "-1"],
                            2, r"argument --seeds: '-1': must be a whole number >= 0"),
    "plate speed 90 m/s": (lambda t: ["estimate", case_file(t, test={"plate_speed": "90 m/s"})],
                           1, r"\[test\.plate_speed\]: '90 m/s' is out of range; valid: "
                              r"1e-06 \.\. 5\.0 \(m/s\)"),
    "fill height below a grain": (
        lambda t: ["estimate", case_file(t, specimen={"particle_count": None,
                                                      "fill_height": "0.5 mm"})],
        1, r"\[specimen\.fill_height\]: 0\.5 mm is less than 2 of the largest grains"),
    "render-decks --check --decks /nonexistent": (
        lambda t: ["render-decks", "--check", "--decks", t / "nonexistent"],
        1, r"nonexistent: no such folder; --decks names the folder"),
    "strain declared % holding fractions": (
        lambda t: ["case-from-lab", lab_folder(t, meta=_set("columns.axial_strain", "%")),
                   "-o", t / "c.toml"],
        1, r"curve\.csv, row \d+ \(line \d+\), column 'axial_strain': the largest strain is "
           r"0\.0[0-9]+ % .*declared in percent, are its values fractions"),
    "percent strain the porosity contradicts": (
        lambda t: ["case-from-lab", lab_folder(t, curve=_times10), "-o", t / "c.toml"],
        0, r"warning: .*column 'axial_strain': the strain \(declared '1'\) is 10 x the strain "
           r"the porosity column gives"),
    "one strain outlier": (
        lambda t: ["case-from-lab", lab_folder(t, curve=_outlier), "-o", t / "c.toml"],
        0, r"warning: .*row 61 \(line 62\), column 'axial_strain': strain 0\.3 is far from its "
           r"neighbours.*outlier"),
    "meta.json diamter_mm": (
        lambda t: ["case-from-lab", lab_folder(t, meta=_rename("specimen", "diameter_mm",
                                                               "diamter_mm")), "-o", t / "c.toml"],
        1, r"meta\.json: \[specimen\.diamter_mm\] unknown key\. Did you mean 'diameter_mm'\?"),
    "meta.json colums": (
        lambda t: ["case-from-lab", lab_folder(t, meta=_rename("", "columns", "colums")),
                   "-o", t / "c.toml"],
        1, r"meta\.json: \[colums\] unknown key\. Did you mean 'columns'\?"),
    "meta.json columns naming no column": (
        lambda t: ["case-from-lab", lab_folder(t, meta=_rename("columns", "porosity", "porosty")),
                   "-o", t / "c.toml"],
        1, r"\[columns\.porosty\] names no column of .*curve\.csv\. Did you mean 'porosity'"),
    "meta.json sizes_mm [700]": (
        lambda t: ["case-from-lab", lab_folder(t, meta=_set("particles.sizes_mm", [700])),
                   "-o", t / "c.toml"],
        1, r"\[particles\.sizes_mm\] the largest size, 700 mm, is more than a quarter of the "
           r"specimen diameter \(6 mm\): sizes in micrometres"),
    "meta.json diameter_mm in metres": (
        lambda t: ["case-from-lab", lab_folder(t, meta=_set("specimen.diameter_mm", 0.006)),
                   "-o", t / "c.toml"],
        1, r"\[specimen\.diameter_mm\] 0\.006 mm is no oedometer specimen .*a diameter in "
           r"metres\? .*\(0\.006 m is 6 mm\)"),
    "meta.json null column unit": (
        lambda t: ["case-from-lab", lab_folder(t, meta=_set("columns.axial_strain", None)),
                   "-o", t / "c.toml"],
        1, r"\[columns\.axial_strain\] is null; give the column's unit as a string"),
    "compression RESULT --stress-unit": (
        lambda t: ["compression", ROOT / "results" / "uniform_0p7mm_hertz", "--stress-unit",
                   "kPa"],
        2, r"uniform_0p7mm_hertz is a result folder, .*--stress-unit applies to lab data only"),
    "meta.json and curve.csv with a BOM": (
        lambda t: ["case-from-lab", lab_folder(t, raw_meta=lambda b: b"\xef\xbb\xbf" + b),
                   "-o", t / "c.toml"], 0, ""),
    "compare: stages not the lab's": (
        lambda t: ["compare", case_file(t, test={"stages": ["load to 8 MPa"]}), "--lab", LAB,
                   "-o", t / "cmp", "--liggghts", fake_liggghts(t), "--runs", t / "runs"],
        1, r"the case's stages \(load to 8 MPa\) are not the lab's"),
    "compare: a result folder's stages not the lab's": (
        lambda t: ["compare", ROOT / "results" / "uniform_0p7mm_hertz", "--lab", LAB,
                   "-o", t / "cmp", "--runs", t / "runs"],
        1, r"are not the lab's .*the result folder's curve was run on its case's stages"),
    "--runs naming a file": (lambda t: ["run", case_file(t), "-o", t / "out", "--runs",
                                        case_file(t), "--liggghts", fake_liggghts(t)],
                             1, r"case\.toml: cannot be used as the run store \(--runs, "
                                r"\$LIGGGHTS_OEDO_RUNS\): it is a file"),
    "sweep --set without =": (lambda t: ["sweep", case_file(t), "--set", "friction"],
                              2, r"--set 'friction': write key=value, key=lo:hi:n or key=a,b,c"),
    "sweep without a grid": (lambda t: ["sweep", case_file(t), "--set", "friction=0.3"],
                             2, r"sweep needs at least one --set key=lo:hi:n"),
}


@pytest.mark.parametrize("row", list(CASES), ids=list(CASES))
def test_each_bad_input_of_the_issue_gets_its_message_and_exit_status(row, tmp_path):
    make_argv, status, pattern = CASES[row]
    code, _, err = invoke(make_argv(tmp_path))
    assert code == status, err
    assert re.search(pattern, err), err
    if status:
        assert "Traceback" not in err and "error:" in err
    assert not (tmp_path / "runs").exists() or row.startswith("compare")


def test_the_shipped_lab_draws_no_warning():
    assert read_lab(LAB).warnings == []


# ---------------------------------------------------------------------------
# conventions

def test_every_argument_and_option_has_help():
    missing = []
    parsers = [("liggghts-oedo", build_parser())]
    while parsers:
        name, p = parsers.pop()
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                parsers += [(f"{name} {n}", sp) for n, sp in a.choices.items()]
            if not a.help or a.help == argparse.SUPPRESS:
                missing.append(f"{name} {'/'.join(a.option_strings) or a.dest}")
    assert missing == []


def test_version_and_the_exit_status_in_help():
    code, out, _ = invoke(["--version"])
    assert code == 0 and out.strip() == f"liggghts-oedo {__version__}"
    code, out, _ = invoke(["run", "--help"])
    assert code == 0
    assert re.search(r"exit status:\s+0 +success\s+1 +bad data.*\s+2 +usage error", out)
    assert re.search(r"--force\s+write even where an output \(-o, --json.*moved\s+aside", out, re.S)


def test_a_usage_error_exits_2_and_bad_data_1(tmp_path):
    assert invoke(["run"])[0] == 2
    assert invoke(["no-such-command"])[0] == 2
    assert invoke(["estimate", tmp_path / "missing.toml"])[0] == 1


# ---------------------------------------------------------------------------
# feedback without a terminal

def test_progress_without_a_terminal_prints_lines_at_an_interval(capsys, monkeypatch):
    monkeypatch.setattr(Progress, "LINE_INTERVAL", 0.0)
    bar = Progress("test tiny", 1000, enabled=None, stage_names={1: "load to 5 MPa"})
    assert bar.bar is None and bar.lines                      # capsys: stderr is no TTY
    bar.update(250, {"sig_top": 2.5e6, "stage": 1})
    monkeypatch.setattr(Progress, "LINE_INTERVAL", 3600.0)
    bar.update(500, {"sig_top": 3e6, "stage": 1})             # within the interval: silent
    bar.close()
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1
    assert re.fullmatch(r"liggghts-oedo: test tiny, stage load to 5 MPa, stress 2\.50 MPa, "
                        r"25 % of ~1,000 steps, about \d+ s left", lines[0])
    Progress("quiet", 10, enabled=False).update(5, {})
    assert capsys.readouterr().err == ""


def test_a_reused_stored_run_says_so(tmp_path, capsys):
    store = RunStore(tmp_path)
    built = []
    for _ in range(2):
        final = store.run("pack", {"x": 1}, lambda d: built.append(d) or {})
    assert len(built) == 1
    err = capsys.readouterr().err
    assert err.count("found in the run store, reused") == 1 and str(final) in err


# ---------------------------------------------------------------------------
# fuzz: the command line and the input files

def snapshot(root: Path, skip: Path) -> dict:
    out = {}
    for dirpath, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(dirpath) / name
            if p == skip or skip in p.parents:
                continue
            out[p.relative_to(root).as_posix()] = None if p.is_dir() else p.read_bytes()
    return out


def fuzz_run(write_inputs, argv_of):
    """In a fresh folder: write the inputs, run the command, check what the fuzz asserts."""
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        os.chdir(root)
        try:
            write_inputs(root)
            out = root / "out"
            before = snapshot(root, out)
            code, _, err = invoke(argv_of(root, out))
            after = snapshot(root, out)
        finally:
            os.chdir(cwd)
    assert code in (0, 1, 2), err
    if code:
        assert re.search(r"^liggghts-oedo[\w -]*: error: \S", err, re.M), err
    assert "Traceback" not in err
    assert after == before, "files outside the output changed"
    return code


KEYS = [(s, k) for s, keys in SCHEMA.items() for k in keys]
TEXT = st.text(alphabet=string.ascii_letters + string.digits + " ./_-%\\\"'é", max_size=12)
VALUES = st.one_of(
    TEXT, st.integers(-10**6, 10**9), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.lists(st.one_of(TEXT, st.floats(-10, 10), st.integers(-5, 5)), max_size=3),
    st.sampled_from(["0.7 mm", "25 GPa", "-1 mm", "200 mm/s", "90 m/s", "1e99 Pa", "",
                     "load to 5 MPa", "0 mm", "1 kg/m^3", "nan mm", "../x", "a/b"]))
EDIT = st.tuples(st.one_of(st.sampled_from(KEYS),
                           st.tuples(st.sampled_from(list(SCHEMA) + ["effects", "bogus"]),
                                     st.text(string.ascii_lowercase + "_", min_size=1,
                                             max_size=8))),
                 VALUES)
FUZZ = settings(max_examples=50, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(edits=st.lists(EDIT, min_size=1, max_size=4), raw=st.booleans())
def test_fuzz_case_files(edits, raw):
    data = base_case()
    for (section, key), value in edits:
        if section == "case":
            data[key] = value
        else:
            sec = data.get(section)
            data[section] = sec = sec if isinstance(sec, dict) else {}
            sec[key] = value
    text = toml_text(data)

    def write(root):
        (root / "case.toml").write_bytes(text.encode("utf-8", "surrogateescape")
                                         if not raw else text.encode("latin-1", "replace"))
    fuzz_run(write, lambda root, out: ["render", "case.toml", "-o", out])


META_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-100, 10**4), st.floats(allow_nan=False),
              TEXT), lambda inner: st.one_of(st.lists(inner, max_size=3),
                                             st.dictionaries(TEXT, inner, max_size=3)),
    max_leaves=6)
META_KEYS = st.sampled_from(["specimen.diameter_mm", "specimen.height_mm",
                             "specimen.initial_porosity", "particles.sizes_mm",
                             "particles.fractions", "particles.density_kg_m3", "test.stages",
                             "test.type", "test.seating_stress_kPa", "columns.axial_strain",
                             "columns.axial_stress_MPa", "columns", "specimen", "bogus",
                             "particles.diamter", "test"])


@FUZZ
@given(meta_edits=st.lists(st.tuples(META_KEYS, META_VALUES), max_size=3),
       rows=st.lists(st.tuples(st.integers(0, 308), st.sampled_from(
           ["axial_strain", "axial_stress_MPa", "porosity"]),
           st.one_of(st.floats(allow_nan=True, allow_infinity=True), TEXT)), max_size=3),
       drop=st.sampled_from([None, "axial_strain", "axial_stress_MPa", "meta.json", "curve.csv"]),
       truncate=st.one_of(st.none(), st.integers(0, 12)))
def test_fuzz_lab_folders(meta_edits, rows, drop, truncate):
    def write(root):
        lab = root / "lab"
        shutil.copytree(LAB, lab)
        doc = json.loads((lab / "meta.json").read_text())
        for path, value in meta_edits:
            *head, last = path.split(".")
            d = doc
            for h in head:
                d = d.setdefault(h, {}) if isinstance(d.get(h), dict) else d
            d[last] = value
        (lab / "meta.json").write_text(json.dumps(doc))
        table = pd.read_csv(lab / "curve.csv").astype(object)
        for i, col, value in rows:
            table.loc[i, col] = value
        if drop in table.columns:
            table = table.drop(columns=drop)
        if truncate is not None:
            table = table.iloc[:truncate]
        table.to_csv(lab / "curve.csv", index=False)
        if drop in ("meta.json", "curve.csv"):
            (lab / drop).unlink()
    fuzz_run(write, lambda root, out: ["case-from-lab", "lab", "-o", out])


BAD_OPTIONS = {
    "--np": st.one_of(st.integers(max_value=0).map(str), TEXT.filter(lambda s: not s.isdigit())),
    "--jobs": st.integers(max_value=0).map(str),
    "--seeds": st.integers(max_value=-1).map(str),
    "--seed": st.integers(max_value=-1).map(str),
    "--max-particles": st.integers(max_value=0).map(str),
    "--budget-hours": st.floats(max_value=0).map(str),
    "--tolerance": st.one_of(st.floats(max_value=0).map(str), st.just("abc")),
    "--noise": st.one_of(st.floats(min_value=0.2, max_value=1e6).map(str),
                         st.floats(max_value=-1e-9).map(lambda v: f"{v}%"), st.just("x%")),
    "--speeds": st.one_of(st.just(""), st.just("abc"), st.just("100,-1"), st.just("5 GPa")),
    "--seating-stress": st.sampled_from(["abc", "-5", "5 mm", "-1 kPa"]),
    "--liggghts": st.sampled_from(["/", "/nonexistent/liggghts", "no-such-liggghts-binary"]),
}
COMMANDS = {
    "--np": ["run", "estimate", "compare", "synth", "rate-check", "diagnose"],
    "--jobs": ["sweep", "calibrate", "diagnose", "reproduce"],
    "--seeds": ["diagnose"], "--seed": ["synth"], "--max-particles": ["case-from-lab"],
    "--budget-hours": ["run", "reproduce"], "--tolerance": ["rate-check"], "--noise": ["synth"],
    "--speeds": ["rate-check"], "--seating-stress": ["case-from-lab", "compare", "calibrate"],
    "--liggghts": ["run", "compare", "rate-check", "synth", "diagnose"],
}
REQUIRED = {"run": ["missing.toml"], "estimate": ["missing.toml"], "synth": ["missing.toml",
            "-o", "out"], "rate-check": ["missing.toml"], "diagnose": ["--lab", "missing"],
            "compare": ["missing.toml", "--lab", "missing"], "sweep": ["missing.toml", "--set",
            "friction=0.1,0.2"], "calibrate": ["missing.toml", "--lab", "missing"],
            "reproduce": ["paper", "--estimate"], "case-from-lab": ["missing", "-o", "out"]}


@FUZZ
@given(data=st.data())
def test_fuzz_bad_option_values(data):
    option = data.draw(st.sampled_from(sorted(BAD_OPTIONS)))
    command = data.draw(st.sampled_from(COMMANDS[option]))
    value = data.draw(BAD_OPTIONS[option])
    code = fuzz_run(lambda root: None,
                    lambda root, out: [command, *REQUIRED[command], f"{option}={value}"])
    assert code == 2                          # refused by argparse, before any input is read


WORDS = ["run", "render", "estimate", "compare", "calibrate", "sweep", "synth", "diagnose",
         "add-effect", "rate-check", "case-from-lab", "render-decks", "-o", "out", "--lab",
         "missing", "bad.toml", "--set", "friction=abc", "youngs_modulus=1:2:3", "--np", "0",
         "--force", "--json", "--decks", "nowhere", "--check", "-5", "%", "--effects", "bogus",
         "wall_friction", "--speeds", "--noise", "40", "--param", "--bounds", "x=1", "."]


@FUZZ
@given(argv=st.lists(st.sampled_from(WORDS), min_size=1, max_size=7))
def test_fuzz_the_command_line(argv):
    def write(root):
        (root / "bad.toml").write_text('name = "x"\n[specimen]\ncell_diameter = 6\n')
    fuzz_run(write, lambda root, out: argv)


def test_compression_of_an_invalid_result_folder_is_refused_unless_accepted(tmp_path):
    """A result folder whose run failed the energy gate gives no Cc by default; with
    --accept-invalid it does, saying so."""
    folder = tmp_path / "res"
    folder.mkdir()
    src = ROOT / "results" / "uniform_0p7mm_hertz"
    for name in ("case.toml", "curve.csv", "summary.json"):
        shutil.copyfile(src / name, folder / name)
    summary = json.loads((folder / "summary.json").read_text())
    summary.update(valid=False, validity={"valid": False,
                                          "reasons": ["kinetic energy 2.1 x the plate's work"]})
    (folder / "summary.json").write_text(json.dumps(summary))
    code, out, err = invoke(["compression", folder])
    assert code == 1 and "kinetic energy 2.1 x the plate's work" in err, err
    assert "--accept-invalid" in err and "Cc" not in out
    code, out, err = invoke(["compression", folder, "--accept-invalid"])
    assert code == 0 and "Cc" in out and "INVALID" in err, err
