"""The LIGGGHTS process: machine profile, progress, errors, run directories.

A *profile* holds what is machine-specific (binary, MPI launcher, ranks),
apart from the physics. A *run store* gives each run its own directory named
by a hash of its full definition; the definition is stored beside the
results, a repeated request is a cache hit, and a run is built in a temporary
directory that is renamed into place only when it finished: an interrupted or
failed run never leaves a half result where a finished one would be, and a
finished one is never overwritten.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from tqdm import tqdm

from liggghts_oedo.analysis.parse import LogInfo, parse_log
from liggghts_oedo.case.schema import stable_hash
from liggghts_oedo.core.errors import LiggghtsError, OedoError, OutputError

INSTALL_HINT = ("install it with `sudo apt-get install -y liggghts` (Debian/Ubuntu), "
                "or point LIGGGHTS_OEDO_BINARY (or --liggghts) at the binary")


@dataclass
class Profile:
    """How to launch LIGGGHTS on this machine."""
    binary: str = field(default_factory=lambda: os.environ.get("LIGGGHTS_OEDO_BINARY", "liggghts"))
    np: int = field(default_factory=lambda: int(os.environ.get("LIGGGHTS_OEDO_NP", "1")))
    mpirun: str = field(default_factory=lambda: os.environ.get("LIGGGHTS_OEDO_MPIRUN", "mpirun"))

    def resolve(self) -> str:
        if os.sep in self.binary and os.path.isdir(self.binary):
            raise LiggghtsError(f"LIGGGHTS binary {self.binary!r} is a folder, not a program; "
                                f"{INSTALL_HINT}")
        path = shutil.which(self.binary) if os.sep not in self.binary else (
            self.binary if os.path.isfile(self.binary) and os.access(self.binary, os.X_OK)
            else None)
        if not path:
            raise LiggghtsError(f"LIGGGHTS binary {self.binary!r} not found (or not an "
                                f"executable file); {INSTALL_HINT}")
        return path

    def command(self, deck: str) -> list[str]:
        exe = self.resolve()
        cmd = [exe, "-in", deck, "-log", "log.liggghts"]
        if self.np > 1:
            mpi = shutil.which(self.mpirun)
            if not mpi:
                raise LiggghtsError(f"--np {self.np} needs {self.mpirun!r}, which is not on PATH "
                                    "(apt-get install -y openmpi-bin)")
            cmd = [mpi, "--allow-run-as-root", "--oversubscribe", "-np", str(self.np)] + cmd
        return cmd

    def environment(self) -> dict:
        env = dict(os.environ)
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        env.setdefault("OMPI_MCA_btl_vader_single_copy_mechanism", "none")
        return env


def note(message: str):
    """A line for the user on stderr (a reused run, a folder moved aside)."""
    print(f"liggghts-oedo: {message}", file=sys.stderr, flush=True)


class Progress:
    """Progress fed with thermo rows (step, stress) from the live screen output: a bar on a
    terminal; without one (nohup, Slurm, CI logs) a line every ``LINE_INTERVAL`` seconds
    with the stage, the stress, the percentage and the time left. ``enabled`` None: the
    bar or the lines by whether stderr is a terminal; False: nothing; True: the bar."""

    LINE_INTERVAL = float(os.environ.get("LIGGGHTS_OEDO_PROGRESS_INTERVAL", "30"))

    def __init__(self, label: str, total_steps: float, enabled: bool | None = None,
                 stage_names: dict | None = None):
        tty = sys.stderr.isatty()
        self.enabled = tty if enabled is None else enabled
        self.lines = enabled is None and not tty
        self.bar = None
        self.label, self.total = label, max(1, int(total_steps))
        self.stage_names = stage_names or {}
        self.t0 = self.t_line = time.time()
        if self.enabled:
            self.bar = tqdm(total=self.total, desc=label, unit="step",
                            unit_scale=True, dynamic_ncols=True, leave=False)
        self.last = 0

    def _line(self, step: int, info: dict):
        now = time.time()
        if now - self.t_line < self.LINE_INTERVAL or step <= 0:
            return
        self.t_line = now
        self.total = max(self.total, int(step * 1.1))
        parts = [self.label]
        if "stage" in info:
            parts.append(f"stage {self.stage_names.get(info['stage'], info['stage'])}")
        if "sig_top" in info:
            parts.append(f"stress {info['sig_top'] / 1e6:.2f} MPa")
        left = (now - self.t0) / step * (self.total - step)
        parts.append(f"{100 * step / self.total:.0f} % of ~{self.total:,} steps, about "
                     + (f"{left:.0f} s left" if left < 120 else f"{left / 60:.0f} min left"))
        print("liggghts-oedo: " + ", ".join(parts), file=sys.stderr, flush=True)

    def update(self, step: int, info: dict):
        if self.lines:
            self._line(step, info)
        if self.bar is None:
            return
        if step > self.last:
            if step > self.bar.total:
                self.bar.total = int(step * 1.1)
            self.bar.update(step - self.last)
            self.last = step
        post = {}
        if "sig_top" in info:
            post["stress"] = f"{info['sig_top']/1e6:.2f} MPa"
        if "stage" in info:
            post["stage"] = self.stage_names.get(info["stage"], info["stage"])
        if post:
            self.bar.set_postfix(post, refresh=False)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _follow_thermo(line: str, header: list[str] | None,
                   progress: Progress | None) -> list[str] | None:
    """Feed a thermo row of the screen output to ``progress``; returns the thermo header
    in force after ``line`` (None outside a thermo table)."""
    if line.startswith("Step "):
        return line.split()
    if not header or progress is None:
        return header
    parts = line.split()
    if len(parts) == len(header) and parts[0].isdigit():
        try:
            vals = dict(zip(header, map(float, parts)))
        except ValueError:
            return header
        # LIGGGHTS names a v_x thermo column x in its header
        sig = vals.get("v_sig_top", vals.get("sig_top"))
        stage = vals.get("v_stage", vals.get("stage"))
        progress.update(int(vals["Step"]), {k: v for k, v in (
            ("sig_top", sig), ("stage", None if stage is None else int(stage)))
            if v is not None})
    elif not parts or not parts[0].lstrip("-").replace(".", "").isdigit():
        return None if line.startswith("Loop time") else header
    return header


def _finished_log(workdir: Path, first_error: str | None, rc: int) -> LogInfo:
    """The parsed log of a run that ended, or LiggghtsError naming why it failed."""
    log = workdir / "log.liggghts"
    if first_error:
        raise LiggghtsError(f"LIGGGHTS stopped with: {first_error}", workdir)
    if not log.exists():
        raise LiggghtsError(f"LIGGGHTS wrote no log (exit code {rc}); see screen.txt", workdir)
    info = parse_log(log, raise_errors=False)
    if info.errors:
        raise LiggghtsError(f"LIGGGHTS stopped with: {info.errors[0]}", workdir)
    fails = info.marker("OEDO_FAIL")
    if fails:
        raise LiggghtsError(f"LIGGGHTS run failed: {fails[0]}", workdir, outcome=True)
    if rc != 0:
        raise LiggghtsError(f"LIGGGHTS exited with code {rc}; see {workdir/'screen.txt'}", workdir)
    if not info.done:
        raise LiggghtsError("LIGGGHTS ended before the deck finished (no OEDO_DONE marker)",
                            workdir)
    return info


def execute(workdir: Path, deck: str, profile: Profile | None = None,
            progress: Progress | None = None, timeout: float | None = None) -> LogInfo:
    """Run one deck in ``workdir``; stream its screen output; raise on any failure."""
    profile = profile or Profile()
    workdir = Path(workdir)
    cmd = profile.command(deck)
    t0 = time.time()
    header: list[str] | None = None
    first_error = None
    with open(workdir / "screen.txt", "wb") as screen:
        proc = subprocess.Popen(cmd, cwd=workdir, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, env=profile.environment())
        try:
            for raw in proc.stdout:
                screen.write(raw)
                line = raw.decode("utf-8", errors="replace").strip()
                if line.startswith("ERROR") and first_error is None:
                    first_error = line
                header = _follow_thermo(line, header, progress)
                if timeout and time.time() - t0 > timeout:
                    proc.kill()
                    raise LiggghtsError(f"LIGGGHTS ran longer than {timeout:.0f} s and was stopped",
                                        workdir)
            rc = proc.wait()
        except BaseException:
            with contextlib.suppress(Exception):
                proc.kill()
                proc.wait()
            raise
        finally:
            if progress is not None:
                progress.close()
    info = _finished_log(workdir, first_error, rc)
    info.wall_time_s = time.time() - t0
    return info


class RunStore:
    """Run directories named by a hash of their definition, written atomically."""

    def __init__(self, root=None):
        self.root = Path(root or os.environ.get("LIGGGHTS_OEDO_RUNS", "runs")).resolve()
        if self.root.exists() and not self.root.is_dir():
            self._unusable("it is a file")

    def _unusable(self, why: str):
        raise OutputError(f"{self.root}: cannot be used as the run store (--runs, "
                          f"$LIGGGHTS_OEDO_RUNS): {why}")

    def _make_root(self):
        """Made when the first run is built, not before: a command refused on its inputs
        leaves no run store behind."""
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self._unusable(exc.strerror)

    def path(self, kind: str, definition: dict) -> Path:
        return self.root / f"{kind}-{stable_hash(definition)}"

    @staticmethod
    def is_done(path: Path) -> bool:
        return (Path(path) / "done.json").exists()

    @contextlib.contextmanager
    def _lock(self, name: str):
        with open(self.root / f".{name}.lock", "w") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def run(self, kind: str, definition: dict, build: Callable[[Path], dict]) -> Path:
        """Return the finished directory for ``definition``, building it if needed.

        ``build(tmpdir)`` does the work and returns facts for done.json. Two
        processes asking for the same run wait for each other (file lock).
        """
        final = self.path(kind, definition)
        if self.is_done(final):
            return self._reused(kind, final)
        self._make_root()
        with self._lock(final.name):
            if self.is_done(final):
                return self._reused(kind, final)
            self._raise_known_outcome(final)
            if final.exists():   # a directory without done.json: never ours to trust
                final.rename(self.root / f"stale-{final.name}-{int(time.time())}")
            tmp = self.root / f".tmp-{final.name}-{os.getpid()}-{int(time.time()*1e3)}"
            tmp.mkdir()
            (tmp / "definition.json").write_text(json.dumps(definition, indent=1, sort_keys=True,
                                                            default=str))
            try:
                facts = build(tmp) or {}
                (tmp / "done.json").write_text(json.dumps(facts, indent=1, default=float))
                os.rename(tmp, final)
            except BaseException as exc:
                stamp = time.strftime('%Y%m%d-%H%M%S')
                failed = self.root / f"failed-{final.name}-{stamp}"
                k = 1
                while failed.exists():          # two failures within one second
                    failed = self.root / f"failed-{final.name}-{stamp}-{k}"
                    k += 1
                try:
                    os.rename(tmp, failed)
                except OSError:
                    failed = tmp
                # the error names the directory that is kept, not the temporary one
                if isinstance(exc, OedoError) and exc.args:
                    exc.args = (str(exc.args[0]).replace(str(tmp), str(failed)),) + exc.args[1:]
                if isinstance(exc, LiggghtsError) and exc.run_dir is not None \
                        and Path(exc.run_dir) == tmp:
                    exc.run_dir = failed
                if isinstance(exc, LiggghtsError) and exc.outcome:
                    message = str(exc.args[0]).split("\n  run directory kept")[0]
                    self._outcome_file(final).write_text(json.dumps(
                        {"message": message, "run_dir": failed.name}, indent=1))
                raise
            return final

    def _reused(self, kind: str, final: Path) -> Path:
        note(f"{kind} run found in the run store, reused (not run again): {final}")
        return final

    def _outcome_file(self, final: Path) -> Path:
        return self.root / f"{final.name}.outcome.json"

    def _raise_known_outcome(self, final: Path):
        """Raise again the recorded outcome of a definition that ran to its end without
        a curve (LiggghtsError.outcome): an interrupted sweep that resumes does not
        spend a run to learn it twice."""
        f = self._outcome_file(final)
        if not f.exists():
            return
        rec = json.loads(f.read_text())
        raise LiggghtsError(f"{rec['message']} (recorded before; delete {f} to run it again)",
                            self.root / rec["run_dir"], outcome=True)
