"""Pictures like the study's Figs. 7 and 11: the packed Hertz specimens coloured by
size, and the contact force networks of two of them after packing and at the end of
the test (pyvista off screen, through liggghts_oedo.decks.render)."""
from __future__ import annotations

import time

import numpy as np

from liggghts_oedo.analysis.parse import iter_dump, read_data_file
from liggghts_oedo.decks import render
from liggghts_oedo.studies.psd_proppant.paper import PACK_LABELS, PACKS

NETWORK_PACKS = ("0p7mm", "gap_graded")   # the packs whose force networks are drawn
MIN_FORCE_FRACTION = 0.02                 # contacts below this share of the largest are left out


def render_packs(records: dict, out, log=print) -> list[str]:
    """Render every Hertz main pack found in ``records``; the file names written."""
    made = []
    for pack in PACKS:
        rec = records.get(f"main/hertz/{pack}")
        if rec is None:
            continue
        t0 = time.time()
        made += render_pack(rec, pack, out)
        log(f"rendered {pack} ({time.time() - t0:.0f} s)", flush=True)
    return made


def render_pack(rec, pack: str, out) -> list[str]:
    case = rec.spec.case
    atoms = read_data_file(rec.pack_dir / "packed.data")
    label = (f"{PACK_LABELS[pack]}, {len(atoms.id)} spheres, "
             f"D = {case['specimen.cell_diameter']*1e3:g} mm")
    name = f"render_pack_{pack}.png"
    render.render_packing(atoms.xyz, atoms.radius, out / name, title=label)
    if pack not in NETWORK_PACKS:
        return [name]
    return [name] + render_networks(rec, pack, atoms, label, out)


def render_networks(rec, pack: str, atoms, label: str, out) -> list[str]:
    """The force network after packing (gravity) and at the last snapshot of the test."""
    case = rec.spec.case
    net = render.network_of(case, atoms, "pack")
    name = f"render_forces_{pack}_packed.png"
    render.render_force_network(net, out / name, title=f"{label}: after packing (gravity), "
                                f"coordination {net.coordination_number():.2f}",
                                min_fraction=MIN_FORCE_FRACTION)
    made = [name]
    last = None
    for snap in iter_dump(rec.test_dir / "snapshots.dump"):
        last = snap
    if last is None:
        return made
    net = render.network_of(case, last, "test")
    curve = rec.result.curve
    stress = float(np.interp(last.step, curve["step"], curve["axial_stress_MPa"]))
    name = f"render_forces_{pack}_loaded.png"
    render.render_force_network(net, out / name, title=f"{label}: at {stress:.3g} MPa, "
                                f"coordination {net.coordination_number():.2f}",
                                min_fraction=MIN_FORCE_FRACTION)
    return made + [name]
