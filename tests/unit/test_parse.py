"""Parsers on stored real LIGGGHTS outputs (tests/fixtures/, made by make_fixtures.py),
and property-based fuzzing: a corrupted file gives a clear error or a faithful
table, never a silently wrong one.

"Faithful" means: what the parser returns is exactly what the file says (same
columns as its header, every row a literal reading of one complete line, all
values finite), so rows of lines the corruption did not touch equal the rows
of the uncorrupted file. A truncated file gives an error or exactly the rows of
its complete lines; a line without its end-of-line is never read as data.
"""
from __future__ import annotations

import difflib
import re
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import FIXTURES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from liggghts_oedo.analysis.parse import (
    PACK_COLUMNS,
    TEST_COLUMNS,
    iter_dump,
    parse_log,
    parse_marker_fields,
    parse_table,
    read_data_file,
)
from liggghts_oedo.core.errors import LiggghtsError, ParseError

TEST_TABLE = FIXTURES / "test_table.txt"
PACK_TABLE = FIXTURES / "pack_table.txt"
DUMP = FIXTURES / "snapshots.dump"
LOG = FIXTURES / "log.liggghts"
ERROR_LOG = FIXTURES / "error.log.liggghts"
DATA = FIXTURES / "packed.data"


# ---- stored real outputs: exact numbers ----------------------------------------

def test_fixtures_are_small():
    total = sum(p.stat().st_size for p in FIXTURES.iterdir() if p.is_file())
    assert total < 200 * 1024


def test_test_table_known_rows():
    t = parse_table(TEST_TABLE, TEST_COLUMNS)
    assert list(t.columns) == list(TEST_COLUMNS) + ["dt_rayleigh_fraction", "dt_hertz_fraction"]
    assert len(t) == 70
    first, last = t.iloc[0], t.iloc[-1]
    assert first["step"] == 3127 and first["stage"] == 0 and first["particles"] == 120
    assert first["time"] == 0.00024997791128776
    assert first["plate_z_m"] == 0.00352106596489167
    assert first["bottom_force_N"] == 1.60356564595488e-05
    assert last["step"] == 218890 and last["stage"] == 3
    assert last["top_force_N"] == 39.4068312835238
    assert last["bottom_force_N"] == 39.3998288765507
    assert last["kinetic_energy_J"] == 1.6270416891837e-08
    assert last["ring_radial_force_N"] == 53.8359904821914
    assert last["spin_energy_J"] == 2.15618417919138e-14
    for c in ("step", "stage", "particles"):
        assert t[c].dtype == np.int64
    assert t["step"].is_monotonic_increasing
    assert sorted(t["stage"].unique()) == [0, 1, 2, 3]


def test_pack_table_known_rows():
    t = parse_table(PACK_TABLE, PACK_COLUMNS)
    assert len(t) == 288
    assert t["step"].iloc[0] == 500 and t["kinetic_energy_J"].iloc[0] == 8.362505017161e-10
    assert t["step"].iloc[-1] == 144000
    assert t["bottom_force_N"].iloc[-1] == 0.000427353302503556
    assert t["zmax_m"].iloc[-1] == 0.00316278212777673
    # LIGGGHTS prints a negative zero; it is read as a number
    assert t["bottom_force_N"].iloc[0] == 0.0


def test_dump_two_snapshots():
    snaps = list(iter_dump(DUMP))
    assert [s.step for s in snaps] == [0, 106318]
    for s in snaps:
        assert s.xyz.shape == (120, 3) and len(s.id) == 120
        assert list(s.id) == list(range(1, 121))        # dump_modify sort id
        assert np.all(s.radius == 0.00035) and np.all(s.type == 1)
    a = snaps[0]
    assert a.xyz[0].tolist() == [-0.00148875, -0.0007116, 0.000909885]
    assert a.xyz[2].tolist() == [0.000356778, -0.000728196, 0.00286259]
    assert sorted(a.extra) == ["fx", "fy", "fz", "vx", "vy", "vz"]


def test_dump_missing_column():
    with pytest.raises(ParseError, match=r"lacks columns \['omegax'\]"):
        next(iter_dump(DUMP, required=("id", "omegax")))


def test_data_file():
    atoms = read_data_file(DATA)
    assert len(atoms.id) == 120 and list(atoms.id) == list(range(1, 121))
    assert np.all(atoms.radius == 0.00035) and np.all(atoms.extra["density"] == 2023.0)
    assert atoms.xyz[0].tolist() == [-0.0014887482633120647, -0.0007116001869773449,
                                     0.0009098852312280544]
    assert atoms.xyz[-1].tolist() == [-0.00032771657984066927, -0.0010105635351336875,
                                      0.002970900459192476]


def test_log_markers_and_loop_time():
    info = parse_log(LOG)
    assert info.done and not info.errors
    stages = info.marker("OEDO_STAGE_DONE")
    assert len(stages) == 4
    assert stages[1] == "1 step 187620 stress_Pa 2166224.42186931 ztop_m 0.00318381243212641"
    f = parse_marker_fields(stages[3])
    assert f == {"step": 218890.0, "stress_Pa": 3135895.99626839, "ztop_m": 0.00317238010898173}
    text = LOG.read_text()
    loop = sum(float(m) for m in re.findall(r"^Loop time of (\S+)", text, re.M))
    assert info.loop_time_s == pytest.approx(loop, rel=1e-12) and info.loop_time_s > 0
    assert any("mesh/surface/stress" in w for w in info.warnings)


def test_error_log_is_raised_quoting_the_line():
    with pytest.raises(LiggghtsError) as exc:
        parse_log(ERROR_LOG)
    msg = str(exc.value)
    assert "ERROR: youngsModulus <= 1e9 required for SI units" in msg
    assert "hard_particles yes" in msg and str(ERROR_LOG) in msg
    info = parse_log(ERROR_LOG, raise_errors=False)
    assert len(info.errors) == 1 and not info.done


def test_truncated_table_names_the_line():
    with pytest.raises(ParseError, match=r"test_table_truncated.txt: line 27 is truncated"):
        parse_table(FIXTURES / "test_table_truncated.txt", TEST_COLUMNS)


def test_truncated_dump_yields_the_complete_snapshot_then_fails():
    it = iter_dump(FIXTURES / "snapshots_truncated.dump")
    assert next(it).step == 0
    with pytest.raises(ParseError, match="step 106318.*truncated"):
        next(it)


def test_truncated_log_is_not_done_and_keeps_complete_lines_only():
    info = parse_log(FIXTURES / "log_truncated.liggghts")
    assert not info.done and info.truncated
    full = parse_log(LOG)
    assert info.markers == full.markers[:len(info.markers)]
    assert 0 < info.loop_time_s < full.loop_time_s


def test_missing_files(tmp_path):
    for fn in (parse_table, parse_log, read_data_file, lambda p: next(iter_dump(p))):
        with pytest.raises(ParseError, match="no such"):
            fn(tmp_path / "absent")


@pytest.mark.parametrize("text, fragment", [
    ("", "empty table"),
    ("step time\n", "header only"),
    ("1 2\n3 4\n", "not a header"),
    ("step time\n1 2\n3\n", "line 3 is truncated"),
    ("step time\n1 2\n3 4 5\n", "line 3 is malformed"),
    ("step time\n1 2\n3 abc\n", "not a number"),
    ("step time\n1 2\n3 nan\n", "not finite"),
    ("step time\n1 2\n3 -inf\n", "not finite"),
    ("step time\n5 2\n3 4\n", "steps go backwards at line 3"),
    ("step time\n1.5 2\n", "whole numbers"),
    ("step time time\n1 2 3\n", "repeats column"),
    ("step time\n1 2\n3 4", "line 3 is truncated"),
])
def test_table_edge_cases(tmp_path, text, fragment):
    p = tmp_path / "t.txt"
    p.write_text(text)
    with pytest.raises(ParseError, match=re.escape(fragment)):
        parse_table(p)


def test_table_required_columns(tmp_path):
    p = tmp_path / "t.txt"
    p.write_text("step time\n1 2\n")
    with pytest.raises(ParseError, match=r"missing columns \['stage'\]"):
        parse_table(p, required=("step", "stage"))


def test_log_with_undecodable_bytes(tmp_path):
    p = tmp_path / "log"
    p.write_bytes(b"LIGGGHTS \xff\xfe junk\nOEDO_STAGE_DONE 0 step 5\nOEDO_DONE\n")
    info = parse_log(p)
    assert info.done and info.marker("OEDO_STAGE_DONE") == ["0 step 5"]


# ---- fuzzing ----------------------------------------------------------------------

FUZZ = settings(max_examples=120, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
SCRATCH = Path(tempfile.mkdtemp(prefix="oedo_fuzz_"))

# bytes that matter to these formats, plus any byte at all
BYTE = st.one_of(st.sampled_from(list(b"0123456789.-+eE \n\tnaifITEM:")), st.integers(0, 255))
JUNK_LINE = st.one_of(
    st.text(max_size=40).map(lambda s: s.replace("\r", "")),
    st.sampled_from(["nan nan nan", "ITEM: TIMESTEP", "1 2 3", "-inf", "", "   ",
                     "ERROR: junk inserted", "OEDO_DONE", "Loop time of x on 1 procs",
                     "1 1 0.00035 0 0 0", "ITEM: ATOMS id type radius x y z"]))


def write_scratch(name: str, data: bytes) -> Path:
    p = SCRATCH / name
    p.write_bytes(data)
    return p


def truncate(data: bytes, k: int) -> bytes:
    return data[:k]


def replace_bytes(data: bytes, edits) -> tuple[bytes, set]:
    b = bytearray(data)
    touched = set()
    for pos, byte in edits:
        pos %= len(b)
        b[pos] = byte
        touched.add(pos)
    return bytes(b), touched


def lines_of(data: bytes) -> list[str]:
    return data.decode("utf-8", errors="replace").split("\n")


def delete_lines(data: bytes, which) -> bytes:
    lines = data.split(b"\n")
    drop = {w % len(lines) for w in which}
    return b"\n".join(l for i, l in enumerate(lines) if i not in drop)


def insert_lines(data: bytes, inserts) -> bytes:
    lines = data.split(b"\n")
    for where, junk in sorted(inserts, reverse=True):
        lines.insert(where % (len(lines) + 1), junk.encode("utf-8", errors="replace"))
    return b"\n".join(lines)


CORRUPTIONS = {
    "truncate": st.integers(0, 10 ** 9),
    "replace": st.lists(st.tuples(st.integers(0, 10 ** 9), BYTE), min_size=1, max_size=5),
    "delete": st.lists(st.integers(0, 10 ** 9), min_size=1, max_size=3),
    "insert": st.lists(st.tuples(st.integers(0, 10 ** 9), JUNK_LINE), min_size=1, max_size=3),
}


def corrupt(kind: str, data: bytes, arg) -> bytes:
    if kind == "truncate":
        return truncate(data, arg % len(data))
    if kind == "replace":
        return replace_bytes(data, arg)[0]
    if kind == "delete":
        return delete_lines(data, arg)
    return insert_lines(data, arg)


# ---- tables

def literal_table(data: bytes) -> pd.DataFrame:
    """What the file says, read literally (valid only when the parser accepted it)."""
    lines = [l for l in lines_of(data)]
    header = lines[0].split()
    rows = [[float(x) for x in l.split()] for l in lines[1:] if l.strip()]
    return pd.DataFrame(rows, columns=header, dtype=float)


def check_table(original: Path, required, kind: str, arg):
    data = original.read_bytes()
    bad = corrupt(kind, data, arg)
    path = write_scratch(original.name, bad)
    clean = parse_table(original, required)
    try:
        got = parse_table(path, required)
    except ParseError as exc:
        assert str(path) in str(exc)
        return
    # faithful: finite, the header's columns, every row a complete line read literally
    assert np.all(np.isfinite(got.to_numpy(dtype=float)))
    # (a cut-off last line that is only blanks holds no data: nothing of it can be read)
    assert bad.endswith(b"\n") or not bad.rsplit(b"\n", 1)[-1].strip(), \
        "a line without its end-of-line was read as data"
    lit = literal_table(bad)
    assert list(got.columns) == list(lit.columns)
    np.testing.assert_array_equal(got.to_numpy(dtype=float), lit.to_numpy(dtype=float))
    if kind == "truncate":
        pd.testing.assert_frame_equal(got, clean.iloc[:len(got)], check_dtype=False)
    elif kind == "delete":
        # the rows that are left are original rows, in order
        orig = [tuple(r) for r in clean.to_numpy(dtype=float)]
        it = iter(orig)
        assert all(any(tuple(r) == o for o in it) for r in got.to_numpy(dtype=float))
    else:
        # rows of untouched lines equal the uncorrupted rows
        a, b = lines_of(data)[1:], lines_of(bad)[1:]
        row_of = {}          # corrupted line index -> row of the parsed table
        for j, line in enumerate(b):
            if line.strip():
                row_of[j] = len(row_of)
        sm = difflib.SequenceMatcher(a=a, b=b, autojunk=False)
        for tag, i1, i2, j1, j2 in sm.get_opcodes():
            if tag == "equal":
                for i, j in zip(range(i1, i2), range(j1, j2)):
                    if j in row_of and i < len(clean):
                        np.testing.assert_array_equal(got.iloc[row_of[j]].to_numpy(dtype=float),
                                                      clean.iloc[i].to_numpy(dtype=float))


@FUZZ
@given(kind=st.sampled_from(sorted(CORRUPTIONS)), data=st.data())
def test_fuzz_test_table(kind, data):
    check_table(TEST_TABLE, TEST_COLUMNS, kind, data.draw(CORRUPTIONS[kind]))


@FUZZ
@given(kind=st.sampled_from(sorted(CORRUPTIONS)), data=st.data())
def test_fuzz_pack_table(kind, data):
    check_table(PACK_TABLE, PACK_COLUMNS, kind, data.draw(CORRUPTIONS[kind]))


# ---- dumps

def snapshot_spans(data: bytes) -> list[tuple[int, int]]:
    starts = [m.start() for m in re.finditer(rb"ITEM: TIMESTEP\n", data)]
    return list(zip(starts, starts[1:] + [len(data)]))


def same_snapshot(a, b) -> bool:
    return (a.step == b.step and np.array_equal(a.id, b.id) and np.array_equal(a.type, b.type)
            and np.array_equal(a.radius, b.radius) and np.array_equal(a.xyz, b.xyz))


def literal_snapshot(block: str):
    lines = block.split("\n")
    step, n = int(lines[1]), int(lines[3])
    cols = lines[8].split()[2:]
    arr = np.array([l.split() for l in lines[9:9 + n]], dtype=float).reshape(n, len(cols))
    c = {k: arr[:, i] for i, k in enumerate(cols)}
    return step, c


def read_dump(path: Path):
    """(snapshots yielded, error or None)."""
    out = []
    try:
        for s in iter_dump(path):
            out.append(s)
    except ParseError as exc:
        assert str(path) in str(exc)
        return out, exc
    return out, None


@FUZZ
@given(kind=st.sampled_from(sorted(CORRUPTIONS)), data=st.data())
def test_fuzz_dump(kind, data):
    raw = DUMP.read_bytes()
    clean = list(iter_dump(DUMP))
    arg = data.draw(CORRUPTIONS[kind])
    if kind == "replace":
        bad, touched = replace_bytes(raw, arg)
    else:
        bad, touched = corrupt(kind, raw, arg), None
    path = write_scratch("snapshots.dump", bad)
    got, err = read_dump(path)
    for s in got:
        assert len(s.id) == len(s.radius) == s.xyz.shape[0] and s.xyz.shape[1] == 3
        assert np.all(np.isfinite(s.xyz)) and np.all(s.radius > 0)
    if kind == "truncate":
        # complete snapshots of the prefix, in order, nothing else
        assert len(got) <= len(clean)
        assert all(same_snapshot(a, b) for a, b in zip(got, clean))
        if err is None:
            assert bad == raw[:len(bad)] and (len(bad) == 0 or bad.endswith(b"\n"))
    elif kind == "replace":
        spans = snapshot_spans(raw)
        assert len(got) <= len(clean)
        for k, s in enumerate(got):
            lo, hi = spans[k]
            if not any(lo <= p < hi for p in touched):
                assert same_snapshot(s, clean[k])
            else:   # a touched snapshot must be what its bytes say
                step, c = literal_snapshot(bad[lo:hi].decode("utf-8", errors="replace"))
                assert s.step == step
                np.testing.assert_array_equal(s.xyz, np.c_[c["x"], c["y"], c["z"]])
                np.testing.assert_array_equal(s.radius, c["radius"])
    else:
        # deleting or inserting lines: whatever is yielded before an error is an
        # original snapshot, or (blank lines, junk between snapshots) what the file says
        for k, s in enumerate(got):
            if k < len(clean) and same_snapshot(s, clean[k]):
                continue
            text = bad.decode("utf-8", errors="replace")
            blocks = ["ITEM: TIMESTEP\n" + b for b in text.split("ITEM: TIMESTEP\n")[1:]]
            step, c = literal_snapshot(blocks[k])
            assert s.step == step
            np.testing.assert_array_equal(s.xyz, np.c_[c["x"], c["y"], c["z"]])


# ---- logs

MARKER = re.compile(r"^(OEDO_[A-Z_]+)\s?(.*)$")


def literal_log(data: bytes):
    """Markers, errors and loop time that the complete lines of a log say."""
    lines = lines_of(data)
    complete = lines[:-1]          # the last piece has no end-of-line (or is empty)
    markers, errors, loop = [], [], 0.0
    for line in complete:
        s = line.strip()
        m = MARKER.match(s)
        if m:
            markers.append((m.group(1), m.group(2)))
        elif s.startswith("Loop time of"):
            loop += float(s.split()[3])
    for line in lines:
        if line.strip().startswith("ERROR") and not MARKER.match(line.strip()):
            errors.append(line.strip())
    return markers, errors, loop


@FUZZ
@given(kind=st.sampled_from(sorted(CORRUPTIONS)), data=st.data())
def test_fuzz_log(kind, data):
    raw = LOG.read_bytes()
    bad = corrupt(kind, raw, data.draw(CORRUPTIONS[kind]))
    path = write_scratch("log.liggghts", bad)
    try:
        info = parse_log(path)
    except LiggghtsError as exc:
        _, errors, _ = literal_log(bad)
        assert errors and errors[0] in str(exc), "LiggghtsError without an ERROR line"
        return
    except ParseError as exc:
        assert str(path) in str(exc)
        return
    markers, errors, loop = literal_log(bad)
    assert not errors, "an ERROR line was not raised"
    assert info.markers == markers
    assert info.done == (("OEDO_DONE", "") in markers)
    assert info.loop_time_s == pytest.approx(loop, rel=1e-12, abs=1e-15)
    if kind == "truncate":
        clean = parse_log(LOG)
        assert info.markers == clean.markers[:len(info.markers)]
        assert info.truncated == (len(bad) > 0 and not bad.endswith(b"\n"))


def test_truncated_marker_is_not_read(tmp_path):
    """A cut-off 'OEDO_STAGE_DONE 3 step 346' must not report step 346."""
    p = tmp_path / "log"
    p.write_text("OEDO_STAGE_DONE 0 step 5\nOEDO_STAGE_DONE 3 step 346")
    info = parse_log(p)
    assert info.marker("OEDO_STAGE_DONE") == ["0 step 5"] and info.truncated


def test_a_cut_off_blank_last_line_is_accepted_and_reads_as_nothing():
    """Blanks appended after the last newline (an example hypothesis found): the parser
    accepts them, and the fuzz check must not call such a file a cut-off line read as
    data."""
    check_table(TEST_TABLE, TEST_COLUMNS, "insert", [(7812499, "   ")])
    got = parse_table(write_scratch("blank_tail.txt", TEST_TABLE.read_bytes() + b"   "),
                      TEST_COLUMNS)
    assert len(got) == len(parse_table(TEST_TABLE, TEST_COLUMNS))
