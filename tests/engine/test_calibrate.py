"""Calibration: the searches on stand-in objectives (no LIGGGHTS: the search loop is apart
from the solver call), then the real thing on the shipped lab set, the CLI and its JSON.

Stand-in model (exact where the search's physics holds): a toe of rearrangement that does
not depend on the modulus, then Hertz-like strain gained beyond it that scales as
E^(-2/3), plus optionally a plastic part that does not scale (the search's fixed-fabric
prediction is then too short and it must iterate). (real LIGGGHTS)"""


from __future__ import annotations

import json

import pytest
from helpers import SMALL_CASE

from liggghts_oedo.cli.main import main
from liggghts_oedo.lab.synth import synth

KEY = "particle.youngs_modulus"


@pytest.mark.liggghts
def test_calibrate_recovers_the_modulus_of_a_synthetic_specimen(engine_run, tmp_path):
    """The small case at 25 GPa against a lab set made by synth from the same case at
    32 GPa with 0.4 % noise (made here, so that it shares the session's packing). At most
    5 compressions on it, then one on each of two more packings for the 90 % interval,
    which must hold the truth and be finite; the --json file has exactly the documented
    keys.

    Tolerance: on this 500-sphere specimen the curve is chaotic in E (different
    rearrangement events), so the answer scatters; 15 % covers it. Packings of 500 spheres
    scatter the fitted modulus by about 15 %, so three of them give a 90 % interval of a
    factor near 3 (t(2) = 2.92): finite, not a bound on precision."""
    case = engine_run.case
    lab_dir = synth(case.with_values({KEY: "32 GPa"}), tmp_path / "lab32", noise=0.004, seed=1,
                    store=engine_run.store, progress=False)
    out = tmp_path / "cal.json"
    main(["calibrate", str(SMALL_CASE), "--lab", str(lab_dir), "--param", "youngs_modulus",
          "--runs", str(engine_run.store.root), "--json", str(out), "-o", str(tmp_path / "res"),
          "--no-progress"])
    doc = json.loads(out.read_text())
    assert set(doc) == {"parameters", "intervals", "error_before", "error_after",
                        "noise_floor", "runs", "packings"}
    E = doc["parameters"][KEY]
    assert E == pytest.approx(32e9, rel=0.15)
    report = json.loads((tmp_path / "res" / "calibration.json").read_text())
    print(json.dumps(doc, indent=1, default=str))
    iv = doc["intervals"][KEY]
    # two more seeds and the grains packed another way, at the lab's porosity again
    assert iv["level"] == 0.9 and len(iv["packings"]) == 4
    assert [p["procedure"] for p in iv["packings"]] == ["the case's"] * 3 + ["insertion 0.15"]
    assert abs(iv["packings"][3]["initial_porosity"] - iv["packings"][0]["initial_porosity"]) \
        <= 2 * 0.003
    assert iv["low"] <= 32e9 <= iv["high"] and iv["high"] / iv["low"] < 4
    assert len({p["seed"] for p in iv["packings"]}) == 4
    assert doc["error_after"] < doc["error_before"]
    est = report["modulus_search"]["per_run_estimates"]
    probes = doc["runs"] - len(est) - 3       # the interval's 3 runs, then the porosity probes
    assert 1 <= probes <= 2 * 4 and doc["packings"] >= 4
    assert (tmp_path / "res" / "calibration.png").stat().st_size > 10_000
