"""The Jinja2 environment over the package's deck templates (StrictUndefined: a missing
value is an error, never an empty string in a deck); decks and effects render with it."""
from __future__ import annotations

import os
from pathlib import Path

import jinja2


def templates_dir() -> Path:
    env = os.environ.get("LIGGGHTS_OEDO_TEMPLATES")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1] / "templates"


_ENV = None


def jinja_env() -> jinja2.Environment:
    global _ENV
    if _ENV is None:
        _ENV = jinja2.Environment(
            loader=jinja2.FileSystemLoader(str(templates_dir())),
            undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
            trim_blocks=False, lstrip_blocks=False)
    return _ENV
