"""Write a result folder (results/<case>/) atomically, with the command that made it.

Every output of the package goes through ``ResultFolder`` (a folder) or ``OutputFile``
(one file), so one rule keeps a user's files safe: a result folder carries a marker,
``.liggghts-oedo``, listing the files the package wrote into it. A folder is replaced
only when every file in it is listed there (or it is empty); anything else is refused
before the work starts, naming the folder and ``--force``. ``--force`` never deletes
what the package did not write: it moves that folder (or file) aside to
``<name>.old-<date>`` and writes the new one in its place. A folder is built beside its
target and renamed into place when complete, so it is never half written.
"""
from __future__ import annotations

import json
import os
import shlex
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.analysis.compression import analyse_compression
from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import OedoError, OutputError
from liggghts_oedo.core.version import __version__
from liggghts_oedo.decks.context import geometry, render_pack, render_test
from liggghts_oedo.engine.simulation import Result
from liggghts_oedo.report import plots
from liggghts_oedo.report.paraview import export_run

CURVE_COLUMNS = ["axial_strain", "axial_stress_MPa", "bottom_stress_MPa", "porosity",
                 "void_ratio", "permeability_m2", "stage", "branch"]
MARKER = ".liggghts-oedo"
FORCE_HINT = "--force"


def command_line() -> str:
    argv = list(sys.argv)
    if argv and argv[0].endswith(("liggghts-oedo", "__main__.py", "cli.py")):
        argv[0] = "liggghts-oedo"
    return " ".join(shlex.quote(a) for a in argv)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def json_text(obj) -> str:
    return json.dumps(obj, indent=2, default=_json_default) + "\n"


def write_json(path, obj):
    """A JSON file inside a folder the package owns (a ResultFolder being built)."""
    Path(path).write_text(json_text(obj))


# ---------------------------------------------------------------------------
# ownership: which files in a folder the package wrote

def files_in(folder: Path) -> set[str]:
    """Every file (and symlink) under ``folder``, as relative POSIX paths."""
    out = set()
    for root, dirs, files in os.walk(folder):
        for name in files + [d for d in dirs if os.path.islink(os.path.join(root, d))]:
            out.add(Path(os.path.relpath(os.path.join(root, name), folder)).as_posix())
    return out


def listed_files(folder: Path) -> set[str] | None:
    """The files the marker of ``folder`` says the package wrote (None: no valid marker).
    Only paths inside the folder count: a marker can never claim a file elsewhere."""
    try:
        doc = json.loads((Path(folder) / MARKER).read_text())
        files = {str(f) for f in doc["files"]}
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return {f for f in files if not Path(f).is_absolute() and ".." not in Path(f).parts}


def foreign_files(folder: Path) -> list[str]:
    """Files in ``folder`` that its marker does not list (all of them without a marker)."""
    listed = listed_files(folder) or set()
    return sorted(files_in(folder) - listed - {MARKER})


def _aside_name(path: Path) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    aside, k = path.with_name(f"{path.name}.old-{stamp}"), 1
    while os.path.lexists(aside):
        aside, k = path.with_name(f"{path.name}.old-{stamp}-{k}"), k + 1
    return aside


def _check_parent(target: Path):
    """The first existing ancestor of ``target`` must be a writable folder."""
    p = target.absolute().parent
    while not os.path.lexists(p):
        p = p.parent
    if not p.is_dir():
        raise OutputError(f"{target}: cannot be created: {p} is a file, not a folder; "
                          "choose another output path")
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputError(f"{target}: cannot be created: {p} is not writable; "
                          "choose another output path")


def check_output(target, force: bool = False, kind: str = "folder", option: str = "-o") -> Path:
    """Refuse, before any work, an output that would lose files the package did not write
    or that cannot be created. ``kind`` is "folder" (a result folder) or "file";
    ``option`` is the command-line option the path came from, named in the refusal."""
    target = Path(target)
    here = Path.cwd().resolve()
    resolved = target.resolve()
    if str(target) in ("", ".", "..") or resolved == here or here.is_relative_to(resolved):
        raise OutputError(f"{target}: is the current folder or holds it, which an output can "
                          "never replace; choose a new folder, e.g. -o results/NAME")
    aside = f"add {FORCE_HINT} to move it aside to {_aside_name(target).name} (nothing is deleted)"
    if kind == "file":
        if target.is_dir() and not target.is_symlink():
            raise OutputError(f"{target}: is a folder; {option} takes the file to write, e.g. "
                              f"{target / 'out.json'}")
        if os.path.lexists(target) and not force:
            raise OutputError(f"{target}: exists and liggghts-oedo will not overwrite it; "
                              f"choose another {option}, or {aside}")
    elif os.path.lexists(target) and not force:
        if target.is_symlink() or not target.is_dir():
            raise OutputError(f"{target}: is a file, not a result folder; nothing was written: "
                              f"choose another -o, or {aside}")
        foreign = foreign_files(target)
        if foreign:
            what = ("is a folder liggghts-oedo did not write" if listed_files(target) is None
                    else "holds files liggghts-oedo did not write")
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more"
                                             if len(foreign) > 3 else "")
            raise OutputError(f"{target}: {what} ({shown}); refused so that nothing is lost: "
                              f"choose another -o, or {aside}")
    _check_parent(target)
    return target


def _move_aside(target: Path):
    aside = _aside_name(target)
    os.rename(target, aside)
    print(f"liggghts-oedo: note: {target} held files liggghts-oedo did not write; moved "
          f"aside to {aside}", file=sys.stderr)
    return aside


def _remove_owned(folder: Path):
    """Delete a replaced result folder: only the files its marker lists, then its empty
    folders; anything else is left where it is (and said)."""
    listed = (listed_files(folder) or set()) | {MARKER}
    for rel in sorted(listed):
        p = folder / rel
        if p.is_file() or p.is_symlink():
            p.unlink()
    for root, dirs, _ in os.walk(folder, topdown=False):   # the deepest first
        for d in dirs:
            try:
                os.rmdir(os.path.join(root, d))
            except OSError:
                pass
    try:
        os.rmdir(folder)
    except OSError:
        print(f"liggghts-oedo: note: {folder} kept: it held files liggghts-oedo did not "
              "write", file=sys.stderr)


def _make_parents(path: Path) -> list[Path]:
    """Create the missing parents of ``path``; return them, deepest first, for undoing."""
    made, p = [], path.absolute().parent
    while not p.exists():
        made.append(p)
        p = p.parent
    try:
        path.absolute().parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path}: cannot be created: {exc.strerror}") from None
    return made


def _remove_made(made: list[Path]):
    for p in made:
        try:
            p.rmdir()
        except OSError:
            break


class ResultFolder:
    """A result folder, checked when made (before the work), built beside its target and
    swapped in when complete, with its marker and (``record_command``) COMMAND.txt."""

    def __init__(self, target, command: str | None = None, force: bool = False,
                 record_command: bool = True):
        self.target = check_output(target, force)
        self.force = force
        self.record_command = record_command
        self.command = command or command_line()

    def __enter__(self) -> Path:
        self._made = _make_parents(self.target)
        try:
            self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.",
                                             dir=self.target.absolute().parent))
        except OSError as exc:
            _remove_made(self._made)
            raise OutputError(f"{self.target}: cannot be created: {exc.strerror}") from None
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self._undo()
            return False
        old = aside = None
        try:
            if self.record_command:
                (self.tmp / "COMMAND.txt").write_text(
                    f"# made by liggghts-oedo on {time.strftime('%Y-%m-%d %H:%M:%S')}; "
                    f"regenerate with:\n{self.command}\n")
            (self.tmp / MARKER).write_text(json.dumps(
                {"written_by": f"liggghts-oedo {__version__}",
                 "files": sorted(files_in(self.tmp) - {MARKER})}, indent=1) + "\n")
            check_output(self.target, self.force)   # again: it may have changed meanwhile
            if os.path.lexists(self.target):
                if self.target.is_dir() and not self.target.is_symlink() \
                        and not foreign_files(self.target):
                    old = self.target.with_name(f".{self.target.name}.old-{os.getpid()}")
                    os.rename(self.target, old)
                else:
                    aside = _move_aside(self.target)
            os.rename(self.tmp, self.target)
        except BaseException as err:
            self._undo()
            for back in (old, aside):   # the old folder returns to its place
                if back is not None and not os.path.lexists(self.target):
                    os.rename(back, self.target)
            if isinstance(err, OSError):
                raise OutputError(f"{self.target}: cannot be written: {err}") from None
            raise
        if old is not None:
            _remove_owned(old)
        return False

    def _undo(self):
        shutil.rmtree(self.tmp, ignore_errors=True)
        _remove_made(self._made)


class OutputFile:
    """One output file (a case file, a --json or --truth file): checked when made, before
    the work, written beside its target and renamed into place; an existing file is moved
    aside only with ``force``, never overwritten."""

    def __init__(self, target, force: bool = False, option: str = "-o"):
        self.option = option
        self.target = check_output(target, force, kind="file", option=option)
        self.force = force

    def write(self, text: str) -> Path:
        made = _make_parents(self.target)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.target.name}.",
                                   dir=self.target.absolute().parent)
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            check_output(self.target, self.force, kind="file", option=self.option)
            if os.path.lexists(self.target):
                _move_aside(self.target)
            os.rename(tmp, self.target)
        except BaseException as err:
            if os.path.lexists(tmp):
                os.unlink(tmp)
            _remove_made(made)
            if isinstance(err, OSError):
                raise OutputError(f"{self.target}: cannot be written: {err}") from None
            raise
        return self.target

    def write_json(self, obj) -> Path:
        return self.write(json_text(obj))


def output_file(path, force: bool, option: str) -> OutputFile | None:
    """The OutputFile of an optional file option (None when not given)."""
    return None if path is None else OutputFile(path, force=force, option=option)


def _keep_runs(result, d: Path):
    """The decks LIGGGHTS ran and its logs, from the run store, so that a LIGGGHTS user can
    rerun the test by hand: decks/pack/, decks/test/ (with the packing it reads),
    log.pack.liggghts, log.test.liggghts."""
    test_dir = Path(result.run_dir)
    done = json.loads((test_dir / "done.json").read_text()) if (
        test_dir / "done.json").exists() else {}
    pack_dir = test_dir.parent / done["packing"] if done.get("packing") else None
    runs = [("test", test_dir, list(render_test(result.case).files) + ["packed.data"])]
    if pack_dir is not None and pack_dir.is_dir():
        runs.insert(0, ("pack", pack_dir, list(render_pack(result.case).files)))
    for kind, run_dir, names in runs:
        for name in names:
            if (run_dir / name).is_file():
                (d / "decks" / kind).mkdir(parents=True, exist_ok=True)
                shutil.copyfile(run_dir / name, d / "decks" / kind / name)
        if (run_dir / "log.liggghts").is_file():
            shutil.copyfile(run_dir / "log.liggghts", d / f"log.{kind}.liggghts")


RESULT_FILES = ("case.toml", "curve.csv", "summary.json")


def is_result_folder(path) -> bool:
    """Whether ``path`` is a folder `run` wrote (its case, curve and summary)."""
    path = Path(path)
    return path.is_dir() and all((path / f).is_file() for f in RESULT_FILES)


def read_result(folder) -> Result:
    """The Result a result folder holds, read back without running anything: its case,
    curve, summary (energy gate included) and window porosities. ``run_dir`` is the
    stored run when the store still has it."""
    folder = Path(folder)
    missing = [f for f in RESULT_FILES if not (folder / f).is_file()]
    if missing:
        raise OedoError(f"{folder}: not a result folder (no {', '.join(missing)}; "
                        "`liggghts-oedo run CASE` writes one)")
    summary = json.loads((folder / "summary.json").read_text())
    snaps = folder / "snapshots.csv"
    run = summary.get("run_dir")
    return Result(case=Case.load(folder / "case.toml"),
                  curve=pd.read_csv(folder / "curve.csv"), summary=summary,
                  snapshots=pd.read_csv(snaps) if snaps.is_file() else pd.DataFrame(),
                  run_dir=Path(run) if run and Path(run).is_dir() else None)


def compression_of(result, modulus_range=None):
    """The compression quantities of a simulation Result, over ``modulus_range`` (Pa),
    by default its case's."""
    return analyse_compression(result.curve, modulus_range=modulus_range or
                               result.case["analysis.modulus_stress_range"])


def write_result(result, out_dir, command: str | None = None, force: bool = False,
                 vtk: bool = False) -> Path:
    """results/<case>/: curve.csv, summary.json, snapshots.csv, plots, the case, the decks
    run and their logs, and with ``vtk`` the ParaView series in vtk/ (paraview.py).
    ``out_dir`` is a path or a ResultFolder made (checked) before."""
    folder = out_dir if isinstance(out_dir, ResultFolder) else ResultFolder(out_dir, command,
                                                                            force)
    with folder as d:
        c = result.curve
        cols = CURVE_COLUMNS + [k for k in c.columns if k not in CURVE_COLUMNS]
        c[cols].to_csv(d / "curve.csv", index=False, float_format="%.8g")
        if len(result.snapshots):
            result.snapshots.to_csv(d / "snapshots.csv", index=False, float_format="%.8g")
        s = dict(result.summary)
        if result.run_dir is not None:
            s["run_dir"] = str(result.run_dir)
            _keep_runs(result, d)
        write_json(d / "summary.json", s)
        (d / "case.toml").write_text(result.case.to_toml())
        name = result.case.name
        invalid = None if result.valid else "; ".join(result.summary["validity"]["reasons"])
        plots.stress_strain({name: c}, d / "stress_strain.png", title=name, invalid=invalid)
        plots.porosity_permeability(c, d / "porosity_permeability.png", title=name,
                                    invalid=invalid)
        if "energy" in result.summary:
            plots.energy(c, result.summary["energy"], geometry(result.case).area,
                         d / "energy.png", title=f"{name}: energy balance")
        plots.e_log_stress({name: (c, compression_of(result))}, d / "e_log_stress.png",
                           title=name, invalid=invalid)
        if vtk:
            export_run(result.run_dir, d / "vtk")
    return folder.target
