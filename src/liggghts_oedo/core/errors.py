"""Errors that name the file, key or column at fault and what would be valid."""
from __future__ import annotations


class OedoError(Exception):
    """Base class of every error this package raises on purpose."""


class CaseError(OedoError, ValueError):
    """A case file (or a value in it) is invalid."""

    def __init__(self, file, key: str, message: str):
        self.file, self.key = str(file), key
        where = f"{self.file}: [{key}]" if key else self.file
        super().__init__(f"{where}: {message}")


class LabDataError(OedoError, ValueError):
    """A lab data folder or file is invalid."""


class ParseError(OedoError, ValueError):
    """A LIGGGHTS output file is malformed, truncated or not what was expected."""


class LiggghtsError(OedoError, RuntimeError):
    """LIGGGHTS failed: an ERROR line, lost particles, a stage never reached..."""

    def __init__(self, message: str, run_dir=None, outcome: bool = False):
        self.run_dir = run_dir
        # outcome: the deck ran to its end and reported a physical result that is not a
        # curve (a stage never reached within the strain limit): the same definition
        # gives it again, so a run store remembers it instead of running it twice
        self.outcome = outcome
        if run_dir is not None:
            message = f"{message}\n  run directory kept for inspection: {run_dir}"
        super().__init__(message)


class InvalidRunError(OedoError, RuntimeError):
    """A finished run failed its validity check (its energy balance): its curve is not
    a quasi-static oedometer test and is not judged or fitted unless asked to."""

    def __init__(self, reasons: list[str], run_dir=None, option: str = "--accept-invalid"):
        self.run_dir = run_dir
        where = f" (run {run_dir})" if run_dir is not None else ""
        super().__init__("; ".join(reasons) + where +
                         f"; refusing to judge or fit with it ({option} accepts it)")


class OutputError(OedoError):
    """An output path that cannot be written without losing files the package did not write,
    or that cannot be created at all."""


class UsageError(OedoError, ValueError):
    """A command-line option value that cannot be used (exit status 2, like argparse)."""
