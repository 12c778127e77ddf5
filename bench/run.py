#!/usr/bin/env python
"""Benchmarks of liggghts-oedo, each a ratio measured side by side in one run.

    .venv/bin/python bench/run.py [--only overhead,throughput,parse,mpi,mpi-pour,ring,seating]
        [--case CASE] [--work DIR]

1. overhead:   `liggghts-oedo run` against the same rendered decks run with bare `liggghts`
2. throughput: particle-steps/s/core of the package's test deck against the same physics in
               a minimal hand-written deck (no tables, dumps, checks or stage loops)
3. parse:      our table and dump parsers against numpy.loadtxt on the same files, and the
               peak memory of streaming a dump with 4x more snapshots
4. mpi:        np=2 against np=1: the same test deck from one packing of about 20,000
               spheres (slow: --only mpi;
               `--only mpi-pack --work DIR` makes its packing beforehand;
               `--only mpi-pour`: the same pour deck at np=1 and np=2 for 150 s each,
               time per step over the steps both did, a quick stand-in)
5. ring:       the analytic ring (with its per-particle force store and reductions) against
               a faceted mesh ring (tests/fixtures/faceted_ring), on one packing
               of tests/data/small_case.toml: particle-steps/s of each test deck
6. seating:    where a compression's steps go: the seating stage (plate to the seating
               stress) against the whole run, and the same decks with the plate moved
               faster below a small stress (SEATING_BOOSTS), on three packings of
               tests/data/small_case.toml: their steps against the deck as rendered, and
               how far each moves the strain at the reload's peak against the packings'
               own scatter there (a speed-up that is not physically neutral shows here)
The machine is shared and noisy: ratios, not absolute times, are the result. The current
figures, with the date, commit and command of each, are in bench/RESULTS.md.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from liggghts_oedo.analysis.parse import iter_dump, parse_table  # noqa: E402
from liggghts_oedo.case.schema import Case  # noqa: E402
from liggghts_oedo.decks.context import render_pack, render_test  # noqa: E402
from liggghts_oedo.engine.runner import Profile, RunStore  # noqa: E402
from liggghts_oedo.engine.simulation import analyse, compress, pack  # noqa: E402

ROWS: list[tuple[str, str, str, str]] = []


def row(name, ours, theirs, ratio, note=""):
    ROWS.append((name, ours, theirs, f"{ratio:.3f}" + (f"  {note}" if note else "")))


def bare(workdir: Path, deck: str) -> float:
    t = time.perf_counter()
    subprocess.run(["liggghts", "-in", deck], cwd=workdir, stdout=subprocess.DEVNULL,
                   stderr=subprocess.STDOUT, check=True)
    return time.perf_counter() - t


def bench_overhead(case: Case, tmp: Path):
    """Whole `liggghts-oedo run` (render, pack, test, parse, analyse, plots) vs bare runs."""
    store = tmp / "runs"
    t = time.perf_counter()
    subprocess.run([str(ROOT / ".venv/bin/liggghts-oedo"), "run", case.source, "--runs", str(store),
                    "-o", str(tmp / "res"), "--no-progress"], check=True, stdout=subprocess.DEVNULL)
    ours = time.perf_counter() - t
    pdir = next(store.glob("pack-*"))
    zmax = json.loads((pdir / "done.json").read_text())["zmax_m"]
    d = tmp / "bare"
    render_pack(case).write(d / "pack")
    render_test(case, packing_file="../pack/packed.data", packed_zmax=zmax).write(d / "test")
    theirs = bare(d / "pack", "pack.in")
    theirs += bare(d / "test", "oedometer.in")
    row("overhead: liggghts-oedo run / bare liggghts", f"{ours:.1f} s", f"{theirs:.1f} s",
        ours / theirs, "target <= 1.02")
    return pdir


def minimal_deck(deck: str, steps: int, speed: float) -> str:
    """The package's test deck stripped to physics: one run, no outputs, no loops."""
    keep = []
    for line in deck.splitlines():
        s = line.strip()
        if s.startswith(("fix             table", "dump", "fix             dtcheck",
                         "# ---- stage", "variable        stage", "variable        dir",
                         "variable        it", "label", "run ", "if ", "next", "jump",
                         "print", "thermo")):
            continue
        if s.startswith("fix             plate"):
            line = f"fix             plate all move/mesh mesh top linear 0 0 {-speed}"
        keep.append(line)
    keep += ["thermo 100000", f"run {steps}"]
    return "\n".join(keep) + "\n"


def loop_chunks(log: Path) -> list[tuple[float, int]]:
    """(loop time, steps) of every `run` block in a LIGGGHTS log."""
    return [(float(t), int(n)) for t, n in re.findall(
        r"^Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps",
        log.read_text(errors="replace"), re.M)]


def loop_time(log: Path) -> float:
    return sum(t for t, _ in loop_chunks(log))


def bench_throughput(case: Case, tmp: Path, pdir: Path):
    store = RunStore(tmp / "runs")
    tdir = compress(case, store, pack_dir=pdir, progress=False)
    done = json.loads((tdir / "done.json").read_text())
    n = json.loads((pdir / "done.json").read_text())["particles"]
    steps = done["steps"]
    ours = n * steps / done["loop_time_s"]
    # the load stage only, in the minimal deck, for the same number of steps
    d = tmp / "minimal"
    d.mkdir()
    for f in tdir.glob("*.stl"):
        shutil.copy(f, d)
    shutil.copy(tdir / "packed.data", d)
    # the speed the rendered deck moves its plate at (given, or from the strain rate)
    (d / "min.in").write_text(minimal_deck((tdir / "oedometer.in").read_text(), steps,
                                           case.plate_speed))
    subprocess.run(["liggghts", "-in", "min.in", "-log", "log.min"], cwd=d, check=True,
                   stdout=subprocess.DEVNULL)
    theirs = n * steps / loop_time(d / "log.min")
    row("throughput: package deck / minimal deck (particle-steps/s/core)",
        f"{ours/1e6:.2f} M", f"{theirs/1e6:.2f} M", ours / theirs)
    return tdir


def bench_parse(tdir: Path, tmp: Path):
    table = tdir / "test_table.txt"
    big = tmp / "big_table.txt"
    lines = table.read_text().splitlines()
    data = np.loadtxt(table, skiprows=1)
    span = data[-1, 0] + 1
    reps = np.vstack([data + np.r_[k * span, np.zeros(data.shape[1] - 1)] for k in range(20)])
    np.savetxt(big, reps, fmt="%.15g", header=lines[0], comments="")
    t = time.perf_counter()
    for _ in range(3):
        parse_table(big)
    ours = (time.perf_counter() - t) / 3
    t = time.perf_counter()
    for _ in range(3):
        np.loadtxt(big, skiprows=1)
    theirs = (time.perf_counter() - t) / 3
    nrows = len(lines) * 20
    row("parse: table rows/s ours / numpy.loadtxt", f"{nrows/ours:,.0f}", f"{nrows/theirs:,.0f}",
        theirs / ours)
    dump = tdir / "snapshots.dump"
    t = time.perf_counter()
    natoms = sum(len(s.id) for s in iter_dump(dump))
    ours = time.perf_counter() - t
    atoms_only = tmp / "atoms.txt"
    with open(dump) as fh, open(atoms_only, "w") as out:
        # the atom lines: those under an ITEM: ATOMS header, up to the next ITEM
        in_atoms = False
        for line in fh:
            if line.startswith("ITEM:"):
                in_atoms = line.startswith("ITEM: ATOMS")
            elif in_atoms:
                out.write(line)
    if atoms_only.stat().st_size == 0:
        raise SystemExit(f"parse: no atom lines in {dump}")
    t = time.perf_counter()
    np.loadtxt(atoms_only)
    theirs = time.perf_counter() - t
    row("parse: dump atoms/s ours / numpy.loadtxt (atom lines only)", f"{natoms/ours:,.0f}",
        f"{natoms/theirs:,.0f}", theirs / ours)
    # memory of streaming: 4x the snapshots must not need 4x the memory
    text = dump.read_text()
    quad = tmp / "quad.dump"
    quad.write_text(text * 4)
    peaks = []
    for path in (dump, quad):
        tracemalloc.start()
        for _ in iter_dump(path):
            pass
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    row("parse: peak memory streaming 4x snapshots / 1x", f"{peaks[1]/1e6:.1f} MB",
        f"{peaks[0]/1e6:.1f} MB", peaks[1] / peaks[0], "flat = streaming")


def mpi_case(stress: str = "1 MPa") -> Case:
    base = Case.load(ROOT / "decks/uniform_0p7mm_hertz/case.toml")
    return base.with_values({"specimen.cell_diameter": "22 mm", "specimen.particle_count": 20000,
                             "test.stages": [f"load to {stress}"]})


def mpi_pack(tmp: Path) -> Path:
    prof2 = Profile()
    prof2.np = 2
    return pack(mpi_case(), RunStore(tmp / "mpi_pack"), prof2, progress=False)


def bench_mpi(tmp: Path):
    """The same test deck from one packing of about 20,000 spheres, run at np=1 and np=2.

    One packing (made at np=2, the cheaper way) serves both tests, so the two runs do exactly
    the same work and only the rank count differs; separate run stores keep the np=2 test from
    being served the np=1 result. The test loads to 1 MPa (the ratio is per step and does not
    need the full stress range). With --work the packing is kept and found again, so it can be
    made beforehand (`--only mpi-pack`, on a busy machine) and only the two tests timed."""
    big = mpi_case()
    pdir = mpi_pack(tmp)
    n = int(json.loads((pdir / "done.json").read_text()).get("particles") or 20000)
    times = {}
    for np_ in (1, 2):
        prof = Profile()
        prof.np = np_
        tdir = compress(big, RunStore(tmp / f"mpi{np_}"), prof, progress=False, pack_dir=pdir)
        times[np_] = json.loads((tdir / "done.json").read_text())["loop_time_s"]
    row(f"mpi: test loop time np=2 / np=1 ({n:,} spheres, one packing)", f"{times[2]:.0f} s",
        f"{times[1]:.0f} s", times[2] / times[1], "0.5 would be ideal")


def bench_mpi_pour(tmp: Path, seconds: float = 150.0):
    """np=2 against np=1 on the pour of the same 20,000-sphere packing deck, each run for
    `seconds` and then stopped: the time per step over the chunks (`run N` blocks) both
    finished. A quick stand-in for `mpi` when no packing is at hand: the pour has fewer
    contacts per sphere than a compression, so it says how the engine splits the work,
    not what a test gains."""
    deckset = render_pack(mpi_case())
    chunks = {}
    for np_ in (1, 2):
        d = tmp / f"pour_np{np_}"
        d.mkdir(parents=True, exist_ok=True)
        for name, text in deckset.files.items():
            (d / name).write_text(text)
        prof = Profile()
        prof.np = np_
        proc = subprocess.Popen(prof.command(deckset.main), cwd=d, env=prof.environment(),
                                stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            proc.wait(timeout=seconds)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 15)
            proc.wait()
        chunks[np_] = loop_chunks(d / "log.liggghts")
    k = min(len(chunks[1]), len(chunks[2]))
    if k < 2:
        raise SystemExit(f"mpi-pour: too few finished chunks in {seconds:g} s ({k})")
    # the first chunk holds the insertion; both runs did the same k chunks
    t1 = sum(t for t, _ in chunks[1][1:k])
    t2 = sum(t for t, _ in chunks[2][1:k])
    steps = sum(n for _, n in chunks[1][1:k])
    row(f"mpi: pour loop time np=2 / np=1 (20,000 spheres, the same {steps:,} steps)",
        f"{t2:.0f} s", f"{t1:.0f} s", t2 / t1, "0.5 would be ideal")


def bench_ring(tmp: Path):
    """Cost of the analytic ring: the package's test deck against the faceted fixture deck,
    from one packing."""
    case = Case.load(ROOT / "tests/data/small_case.toml").with_values(
        {"test.stages": ["load to 5 MPa", "unload to 1 MPa", "load to 20 MPa"]})
    store = RunStore(tmp / "runs")
    pdir = pack(case, store, progress=False)
    tdir = compress(case, store, pack_dir=pdir, progress=False)
    done = json.loads((tdir / "done.json").read_text())
    n = json.loads((pdir / "done.json").read_text())["particles"]
    ours = n * done["steps"] / done["loop_time_s"]
    d = tmp / "faceted"
    shutil.copytree(ROOT / "tests/fixtures/faceted_ring", d)
    shutil.copy(pdir / "packed.data", d)
    subprocess.run(["liggghts", "-in", "oedometer.in", "-log", "log.faceted"], cwd=d,
                   check=True, stdout=subprocess.DEVNULL)
    steps = int(parse_table(d / "test_table.txt")["step"].iloc[-1])
    theirs = n * steps / loop_time(d / "log.faceted")
    row("ring: analytic cylinder / faceted mesh (particle-steps/s/core)",
        f"{ours/1e6:.2f} M", f"{theirs/1e6:.2f} M", ours / theirs)


# (plate speed factor, below this stress in Pa): the seating stage's variants
SEATING_BOOSTS = ((5, 1e4), (2, 1e3))


def seating_deck(deck: str, factor: float, below: float) -> str:
    """The test deck with the plate at ``factor`` x its speed in the seating stage while
    the plate stress is below ``below`` Pa (the stage's boost variable, 1 as rendered)."""
    head, sep, rest = deck.partition("# ---- stage 0:")
    old = "variable        boost equal 1\n"
    if not sep or old not in rest:
        raise SystemExit("seating: the rendered deck has no stage 0 boost line to vary")
    return head + sep + rest.replace(
        old, f"variable        boost equal 1+{factor - 1:g}*(v_sig_top<{below:g})\n", 1)


def reload_strain(case: Case, run_dir: Path) -> tuple[int, int, float, bool]:
    """(steps, seating steps, strain where the last stage first reaches 99 % of its peak
    stress, whether the run passes the energy gate) of a test run, as the package analyses
    it."""
    res = analyse(case, run_dir)
    c = res.curve
    last = c[c["stage"] == c["stage"].max()]
    stress = last["axial_stress_MPa"].to_numpy()
    i = int(np.argmax(stress >= 0.99 * stress.max()))
    return (int(c["step"].iloc[-1]), int(c["step"].iloc[0]),
            float(last["axial_strain"].iloc[i]), bool(res.summary["valid"]))


def bench_seating(tmp: Path, seeds: int = 3):
    """Seating's share of each compression's steps, and the faster-seating variants."""
    base = Case.load(ROOT / "tests/data/small_case.toml")
    store = RunStore(tmp / "runs")
    rendered, variants = [], {b: [] for b in SEATING_BOOSTS}
    for k in range(seeds):
        case = base.with_values({"packing.seed": base["packing.seed"] + 1000 * k})
        tdir = compress(case, store, pack_dir=pack(case, store, progress=False),
                        progress=False)
        deck = (tdir / "oedometer.in").read_text()
        rendered.append(reload_strain(case, tdir))
        for factor, below in SEATING_BOOSTS:
            d = tmp / f"seating_{factor:g}x_{below:g}Pa_seed{k}"
            d.mkdir(parents=True, exist_ok=True)
            for f in [*tdir.glob("*.stl"), tdir / "packed.data"]:
                shutil.copy(f, d)
            (d / "oedometer.in").write_text(seating_deck(deck, factor, below))
            subprocess.run(["liggghts", "-in", "oedometer.in", "-log", "log.liggghts"],
                           cwd=d, check=True, stdout=subprocess.DEVNULL)
            variants[(factor, below)].append(reload_strain(case, d))
    steps = np.array([r[0] for r in rendered], float)
    share = np.array([r[1] for r in rendered]) / steps
    strain = np.array([r[2] for r in rendered])
    scatter = strain.std(ddof=1) / strain.mean()
    row("seating: seating stage / whole compression (steps, median of packings)",
        f"{np.median(share * steps):.0f}", f"{np.median(steps):.0f}", float(np.median(share)))
    for (factor, below), got in variants.items():
        ratio = np.array([g[0] for g in got]) / steps
        moved = np.array([g[2] for g in got]) / strain - 1
        row(f"seating: plate {factor:g}x below {below / 1e3:g} kPa / as rendered (steps)",
            f"{np.median([g[0] for g in got]):.0f}", f"{np.median(steps):.0f}",
            float(np.median(ratio)),
            f"strain at the reload's peak moved {', '.join(f'{m:+.1%}' for m in moved)}; "
            f"the packings' scatter there {scatter:.1%}; energy gate passed by "
            f"{sum(g[3] for g in got)} of {len(got)}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default="overhead,throughput,parse")
    ap.add_argument("--case", default=str(ROOT / "decks/uniform_0p7mm_hertz/case.toml"))
    ap.add_argument("--work", help="keep run stores here (default: a temporary directory)")
    args = ap.parse_args()
    only = set(args.only.split(","))
    case = Case.load(args.case)
    with tempfile.TemporaryDirectory(prefix="oedo-bench-") as tmp:
        tmp = Path(args.work) if args.work else Path(tmp)
        pdir = tdir = None
        if only & {"overhead", "throughput", "parse"}:
            pdir = bench_overhead(case, tmp) if "overhead" in only else pack(
                case, RunStore(tmp / "runs"), progress=False)
        if only & {"throughput", "parse"}:
            tdir = bench_throughput(case, tmp, pdir)
        if "parse" in only:
            bench_parse(tdir, tmp)
        if "mpi-pour" in only:
            bench_mpi_pour(tmp)
        if "mpi-pack" in only:
            print(f"packed: {mpi_pack(tmp)}")
        if "mpi" in only:
            bench_mpi(tmp)
        if "ring" in only:
            bench_ring(tmp)
        if "seating" in only:
            bench_seating(tmp)
    if not ROWS:
        return
    w = max(len(r[0]) for r in ROWS)
    print(f"\n{'benchmark'.ljust(w)}  {'ours':>14}  {'reference':>14}  ratio")
    for name, ours, theirs, ratio in ROWS:
        print(f"{name.ljust(w)}  {ours:>14}  {theirs:>14}  {ratio}")
    # --case only where a bench reads it: mpi, ring and seating build their own cases
    uses_case = bool(only & {"overhead", "throughput", "parse"})
    print(f"\nrerun: .venv/bin/python bench/run.py --only {args.only}"
          + (f" --case {args.case}" if uses_case else "")
          + (f" --work {args.work}" if args.work else ""))
    print(f"date: {time.strftime('%Y-%m-%d %H:%M')}, cores: {os.cpu_count()}")


if __name__ == "__main__":
    main()
