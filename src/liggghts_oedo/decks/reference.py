"""The reference cases in decks/: each folder a case.toml plus its rendered decks.

``render_reference_decks`` re-renders them (one command: ``liggghts-oedo
render-decks``); with ``check=True`` it instead fails when a stored deck
differs from what the templates render now, so decks cannot drift.
"""
from __future__ import annotations

from pathlib import Path

from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.core.files import atomic_write
from liggghts_oedo.decks.context import render_pack, render_test


def rendered_files(case: Case) -> dict:
    files = {f"pack/{k}": v for k, v in render_pack(case).files.items()}
    files.update({f"test/{k}": v for k, v in
                  render_test(case, packing_file="../pack/packed.data").files.items()})
    return files


def render_reference_decks(decks_dir: Path, check: bool = False) -> list[Path]:
    decks_dir = Path(decks_dir)
    written, drift = [], []
    case_files = sorted(decks_dir.glob("*/case.toml"))
    if not case_files:
        raise OedoError(f"{decks_dir}: " + ("no such folder" if not decks_dir.is_dir() else
                        "holds no reference case (<case>/case.toml)") +
                        "; --decks names the folder of the reference cases, e.g. decks")
    for case_file in case_files:
        case = Case.load(case_file)
        for rel, text in rendered_files(case).items():
            path = case_file.parent / rel
            if check:
                if not path.exists() or path.read_text() != text:
                    drift.append(path)
                continue
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, text)
            written.append(path)
    if drift:
        raise OedoError("rendered decks drifted from the templates (run `liggghts-oedo "
                        "render-decks`): " + ", ".join(map(str, drift)))
    return written
