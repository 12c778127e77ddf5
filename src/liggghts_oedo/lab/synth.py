"""Synthetic lab data: run a truth case and write it as a lab folder.

The folder looks like a real test and holds nothing of the truth: curve.csv
(strain, top and bottom stress, porosity from the height; the lateral stress of a K0
cell when asked) with measurement noise, and meta.json with what a lab knows
(geometry at seating, initial porosity, PSD, density, the stage protocol, column
units). No modulus, no effect, no case name, no command line: the truth goes to a
separate file only when asked (``truth=``; ``--truth FILE`` on the command line).

Measurement noise (Gaussian, seeded): the standard deviation is ``noise``
times the full scale of each channel in this test, i.e. noise x the largest
stress for the load cells and noise x the largest strain for the displacement
gauge, as instrument accuracy is quoted. Seating convention of a real test:
the strain gauge is zeroed at the seating stress, so the first row reads
strain 0 exactly and its noise offsets every later reading; rows before
seating are not recorded.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.columns import LATERAL
from liggghts_oedo.core.errors import UsageError
from liggghts_oedo.engine.results import ResultFolder, output_file
from liggghts_oedo.engine.simulation import run_case

KNOWN_CHOICES = {"poisson_ratio": "particle.poisson_ratio", "friction": "particle.friction"}


def lab_frame(curve: pd.DataFrame, noise: float, rng: np.random.Generator,
              initial_porosity: float, lateral: bool = False) -> pd.DataFrame:
    """Model curve -> lab-like table with noise and the seating zero; ``lateral``: with
    the ring's lateral stress as a K0 cell reads it (its own gauge, the same noise)."""
    e = curve["axial_strain"].to_numpy(float)
    s = curve["axial_stress_MPa"].to_numpy(float)
    b = curve["bottom_stress_MPa"].to_numpy(float)
    n = len(e)
    sd_e = noise * float(np.abs(e).max())
    sd_s = noise * float(np.abs(s).max())
    e_read = e + rng.normal(0.0, sd_e, n)
    e_read = e_read - e_read[0]          # gauge zeroed at seating
    s_read = s + rng.normal(0.0, sd_s, n)
    b_read = b + rng.normal(0.0, sd_s, n)
    porosity = 1.0 - (1.0 - initial_porosity) / (1.0 - e_read)
    out = pd.DataFrame({"axial_strain": e_read, "axial_stress_MPa": s_read,
                        "bottom_stress_MPa": b_read, "porosity": porosity})
    if lateral:
        h = curve[LATERAL].to_numpy(float)
        out[LATERAL] = h + rng.normal(0.0, noise * float(np.abs(h).max()), n)
    return out


def lab_meta(case: Case, result, known=(), lateral: bool = False) -> dict:
    psd = case.psd
    stages = []
    curve = result.curve
    for k, st in enumerate(case.stages, start=1):
        if st.kind == "stress":
            target = st.target / 1e6
        else:   # a strain target: the lab states the stress it reached
            seg = curve.loc[curve["stage"] == k, "axial_stress_MPa"]
            target = float(seg.max() if st.direction == "load" else seg.min())
        stages.append([st.direction, float(f"{target:.6g}")])
    particles = {"sizes_mm": [float(f"{d * 1e3:.6g}") for d in psd.d],
                 "fractions": [float(f"{w:.6g}") for w in psd.w],
                 "density_kg_m3": float(f"{case['particle.density']:.6g}")}
    for k in known:
        if k not in KNOWN_CHOICES:
            raise UsageError(f"known={k!r}: choose from {', '.join(KNOWN_CHOICES)}")
        particles[k] = case[KNOWN_CHOICES[k]]
    return {
        "specimen": {"diameter_mm": float(f"{case['specimen.cell_diameter'] * 1e3:.6g}"),
                     "height_mm": round(result.summary["seating"]["initial_height_m"] * 1e3, 4),
                     "initial_porosity": round(float(result.summary["initial_porosity"]), 4)},
        "particles": particles,
        "test": {"type": "oedometer",
                 "seating_stress_kPa": float(f"{case['test.seating_stress'] / 1e3:.6g}"),
                 "stages": stages},
        "columns": {"axial_strain": "1", "axial_stress_MPa": "MPa",
                    "bottom_stress_MPa": "MPa", "porosity": "1",
                    **({LATERAL: "MPa"} if lateral else {})},
    }


def synth(case: Case, out_dir, noise: float = 0.004, seed: int = 1, *, store=None,
          profile=None, progress=None, truth=None, known=(), command: str | None = None,
          record_command: bool = False, force: bool = False, lateral: bool = False) -> Path:
    """Run ``case`` (the truth) and write a lab folder at ``out_dir``.

    noise: standard deviation as a fraction of each channel's full scale
    (0.004 = 0.4 %); seed: seed of the noise. truth: a path to write the truth
    to (case, effects, noise, seed), outside the lab folder unless you put it
    there. known: particle properties the lab states in meta.json
    ("poisson_ratio", "friction"); none by default, so nothing that might be
    calibrated leaks. lateral: the lab measured the lateral stress too (a K0 cell:
    ``lateral_stress_MPa``); off by default, as in most oedometers. record_command:
    also write COMMAND.txt (the command shows the truth; off by default). The folder is
    written as a result folder (see results.py: refused over files the package did not
    write, unless ``force``); so is the truth file, which never replaces an existing file.
    Returns the folder.
    """
    if not 0 <= noise < 0.2:
        raise UsageError(f"noise {noise!r} must be a fraction in [0, 0.2), e.g. 0.004 for 0.4 %")
    folder = ResultFolder(out_dir, command=command, force=force, record_command=False)
    truth_file = output_file(truth, force, "--truth")
    result = run_case(case, store, profile, progress).require_valid()   # no lab from a spin-up
    rng = np.random.default_rng(seed)
    n0 = round(float(result.summary["initial_porosity"]), 4)
    table = lab_frame(result.curve, noise, rng, n0, lateral)
    meta = lab_meta(case, result, known, lateral)
    with folder as tmp:
        table.to_csv(tmp / "curve.csv", index=False, float_format="%.7g")
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
        if record_command and command:
            (tmp / "COMMAND.txt").write_text(
                "# made by liggghts-oedo synth (this command states the truth); regenerate with:\n"
                f"{command}\n")
    out = folder.target
    if truth_file is not None:
        truth_file.write(json.dumps({
            "lab_folder": str(out), "noise": noise, "seed": seed,
            "effects": case.effects, "values": {k: v for k, v in case.values.items()
                                               if k != "test.stages"},
            "stages": [s.label() for s in case.stages],
            "case_toml": case.to_toml(), "command": command}, indent=2, default=str) + "\n")
    return out


UNSEEN_VARIANTS = ("other seed", "other insertion", "wider cell")


def unseen_case(case: Case, k: int) -> tuple[Case, str]:
    """The truth of the k-th lab a calibration or diagnosis of ``case`` must never have
    seen: another seed (50021 + 7919 k, none of the package's own), and in turn the case's
    own packing procedure, another insertion (a sparse cloud, volume fraction 0.10), or
    another specimen (the cell 1.25 times wider, as many more spheres)."""
    variant = UNSEEN_VARIANTS[k % len(UNSEEN_VARIANTS)]
    changes = {"packing.seed": 50021 + 7919 * k}
    if variant == "other insertion":
        changes["packing.insertion_volume_fraction"] = 0.10
    elif variant == "wider cell":
        changes["specimen.cell_diameter"] = 1.25 * case["specimen.cell_diameter"]
        if case.get("specimen.particle_count"):
            changes["specimen.particle_count"] = int(round(1.25 ** 2 *
                                                           case["specimen.particle_count"]))
    return case.with_values(changes), variant
