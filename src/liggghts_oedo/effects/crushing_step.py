"""One crushing decision, run by LIGGGHTS through ``shell`` after every stage chunk.

    python -I crushing_step.py DUMP COMMANDS --strength S --reference-size D0
        --weibull-modulus M --size-ratio R --min-size-ratio Q --fragment-ratio F --seed N [--init]

With --init, reads DUMP (``id radius``) and writes COMMANDS that give every
particle its strength (``set atom ID property/atom crushStrength S_i``: the
deck uses it to call this script only when some particle is at its
strength). Otherwise reads DUMP (``id radius s1 s2 s3`` with the per-atom
stress x volume of ``compute stress/atom``), decides which particles crush,
and writes COMMANDS (``set atom ID diameter D`` and the new strength), for
``include``; each crushing is a row of crushing_events.txt. State
(original sizes, crushing generation, fines) lives in crushing_state.json and
one line per call is appended to crushing_log.txt, both beside COMMANDS.

Criterion: particle i crushes when its mean stress p_i = -(s1+s2+s3)/(3 V_i)
reaches its strength sigma_i = S (d_i/D0)^(-3/M) (-ln u_i)^(1/M): Weibull
survival P_s = exp(-(d/D0)^3 (sigma/S)^M), with u_i in (0, 1) drawn from a
hash of (seed, id, generation), so runs are reproducible and every crushing
generation draws afresh. A crushed particle keeps its centre and shrinks to
R x d (never below Q x its original size, after which it no longer crushes);
the lost volume becomes fragments of diameter F x d that are not simulated:
they sit in the pores and carry no load, but count in the solid volume (mass
is conserved) and in the size distribution. Standard library only: it starts
in a few tens of milliseconds.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys

STATE = "crushing_state.json"
LOG = "crushing_log.txt"
EVENTS = "crushing_events.txt"
EVENT_COLUMNS = ("step", "id", "generation", "diameter_before_m", "diameter_after_m",
                 "mean_stress_Pa", "strength_Pa")
LOG_COLUMNS = ("step", "particles", "crushed_now", "crushed_total", "particle_volume_m3",
               "fines_volume_m3", "fines_fraction", "d10_m", "d30_m", "d60_m", "Cu", "Cc",
               "specific_surface_per_m", "max_stress_to_strength")


NEVER = 1e300     # strength of a particle at its comminution limit


def write_commands(path, header, lines):
    with open(path + ".tmp", "w") as fh:
        fh.write(header + "\n" + "".join(line + "\n" for line in lines))
    os.replace(path + ".tmp", path)


def uniform(seed: int, atom_id: int, generation: int) -> float:
    """A number in (0, 1) fixed by (seed, id, generation)."""
    h = hashlib.blake2b(f"{seed}:{atom_id}:{generation}".encode(), digest_size=8).digest()
    return (int.from_bytes(h, "big") + 0.5) / 2.0 ** 64


def strength(d, d0, sigma0, m, u) -> float:
    """Weibull strength (Pa) of a particle of diameter d with survival draw u."""
    return sigma0 * (d / d0) ** (-3.0 / m) * (-math.log(u)) ** (1.0 / m)


def read_dump(path, stresses=True):
    """(step, {id: (radius, s1, s2, s3)}) from a LIGGGHTS custom dump
    (stresses 0 when ``stresses`` is False: a dump of id and radius)."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    step = None
    rows = {}
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1].split()[0])
            i += 2
            continue
        if line.startswith("ITEM: ATOMS"):
            cols = line.split()[2:]
            ci, cr = cols.index("id"), cols.index("radius")
            cs = [j for j, c in enumerate(cols) if c not in ("id", "radius")][:3]
            if not stresses:
                for row in lines[i + 1:]:
                    f = row.split()
                    if len(f) == len(cols):
                        rows[int(f[ci])] = (float(f[cr]), 0.0, 0.0, 0.0)
                break
            if len(cs) != 3:
                raise SystemExit(f"crushing_step: {path}: expected id, radius and three stress "
                                 f"columns, got {cols}")
            for row in lines[i + 1:]:
                f = row.split()
                if len(f) != len(cols):
                    continue
                rows[int(f[ci])] = (float(f[cr]), float(f[cs[0]]), float(f[cs[1]]), float(f[cs[2]]))
            break
        i += 1
    if step is None or not rows:
        raise SystemExit(f"crushing_step: {path}: no timestep or no atoms in the dump")
    return step, rows


def percentiles(items, ps):
    """Mass-percentile diameters of [(diameter, volume)], interpolated in log d
    between sizes like PSD.percentile_diameter."""
    items = sorted(items)
    total = sum(v for _, v in items)
    cum, acc = [], 0.0
    for d, v in items:
        acc += v
        cum.append(100.0 * acc / total)
    out = []
    for p in ps:
        if p <= cum[0]:
            out.append(items[0][0])
            continue
        for k in range(1, len(cum)):
            if cum[k] >= p:
                c0, c1 = cum[k - 1], cum[k]
                l0, l1 = math.log(items[k - 1][0]), math.log(items[k][0])
                f = 0.0 if c1 == c0 else (p - c0) / (c1 - c0)
                out.append(math.exp(l0 + f * (l1 - l0)))
                break
        else:
            out.append(items[-1][0])
    return out


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dump")
    ap.add_argument("commands")
    ap.add_argument("--strength", type=float, required=True)
    ap.add_argument("--reference-size", type=float, required=True)
    ap.add_argument("--weibull-modulus", type=float, required=True)
    ap.add_argument("--size-ratio", type=float, required=True)
    ap.add_argument("--min-size-ratio", type=float, required=True)
    ap.add_argument("--fragment-ratio", type=float, required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--init", action="store_true", help="only give every particle its strength")
    return ap.parse_args(argv)


def decide(a, atoms, state, events=None):
    """Crush what is at its strength: (commands, number crushed, worst stress/strength),
    updating ``state`` (generation, fines, total) and ``atoms`` in place; one row per
    crushed particle is appended to ``events`` (EVENT_COLUMNS without the step)."""
    orig, gen, fines = state["original_diameter"], state["generation"], state["fines"]
    commands, crushed, worst = [], 0, 0.0
    events = [] if events is None else events
    for i, (r, s1, s2, s3) in sorted(atoms.items()):
        key, d = str(i), 2 * r
        d_min = a.min_size_ratio * orig.get(key, d)
        if d <= d_min * (1 + 1e-9):
            continue          # at the comminution limit: no further crushing
        volume = math.pi / 6 * d ** 3
        p = -(s1 + s2 + s3) / (3 * volume)
        g = gen.get(key, 0)
        sig = strength(d, a.reference_size, a.strength, a.weibull_modulus, uniform(a.seed, i, g))
        worst = max(worst, p / sig)
        if p < sig:
            continue
        d_new = max(a.size_ratio * d, d_min)
        frag = f"{a.fragment_ratio * d:.6e}"
        fines[frag] = fines.get(frag, 0.0) + volume - math.pi / 6 * d_new ** 3
        gen[key] = g + 1
        crushed += 1
        new_strength = (NEVER if d_new <= d_min * (1 + 1e-9) else
                        strength(d_new, a.reference_size, a.strength, a.weibull_modulus,
                                 uniform(a.seed, i, g + 1)))
        atoms[i] = (d_new / 2, s1, s2, s3)
        events.append((i, g + 1, d, d_new, p, sig))
        commands.append(f"set atom {i} diameter {d_new:.9g}")
        commands.append(f"set atom {i} property/atom crushStrength {new_strength:.9g}")
    state["crushed_total"] += crushed
    return commands, crushed, worst


def log_row(step, atoms, state, crushed, worst):
    """One crushing_log.txt row: counts and the size distribution of particles + fragments."""
    items = [(2 * r, math.pi / 6 * (2 * r) ** 3) for r, *_ in atoms.values()]
    v_particles = sum(v for _, v in items)
    v_fines = sum(state["fines"].values())
    items += [(float(d), v) for d, v in state["fines"].items()]
    d10, d30, d60 = percentiles(items, (10, 30, 60))
    s0 = sum(6.0 / d * v for d, v in items) / (v_particles + v_fines)
    return (step, len(atoms), crushed, state["crushed_total"], v_particles, v_fines,
            v_fines / (v_particles + v_fines), d10, d30, d60, d60 / d10,
            d30 ** 2 / (d60 * d10), s0, worst)


def main(argv=None):
    a = parse_args(argv)
    where = os.path.dirname(os.path.abspath(a.commands))
    state_path, log_path = os.path.join(where, STATE), os.path.join(where, LOG)
    step, atoms = read_dump(a.dump, stresses=not a.init)
    if a.init or not os.path.exists(state_path):
        state = {"original_diameter": {str(i): 2 * r for i, (r, *_) in atoms.items()},
                 "generation": {}, "fines": {}, "crushed_total": 0}
    else:
        with open(state_path) as fh:
            state = json.load(fh)
    if a.init:
        with open(os.path.join(where, EVENTS), "w") as fh:
            fh.write(" ".join(EVENT_COLUMNS) + "\n")
        commands = [f"set atom {i} property/atom crushStrength "
                    f"{strength(2 * r, a.reference_size, a.strength, a.weibull_modulus, uniform(a.seed, i, 0)):.9g}"
                    for i, (r, *_) in sorted(atoms.items())]
        crushed, worst = 0, 0.0
        header = f"# crushing_step --init at step {step}: strengths of {len(commands)} particles"
    else:
        events = []
        commands, crushed, worst = decide(a, atoms, state, events)
        header = f"# crushing_step at step {step}: {crushed} particles crushed"
        with open(os.path.join(where, EVENTS), "a") as fh:
            for e in events:
                fh.write(f"{step} {e[0]} {e[1]} " + " ".join(f"{x:.9g}" for x in e[2:]) + "\n")
    write_commands(a.commands, header, commands)
    row = log_row(step, atoms, state, crushed, worst)
    with open(log_path, "w" if a.init else "a") as fh:
        if a.init:
            fh.write(" ".join(LOG_COLUMNS) + "\n")
        fh.write(" ".join(f"{x:.9g}" if isinstance(x, float) else str(x) for x in row) + "\n")
    with open(state_path + ".tmp", "w") as fh:
        json.dump(state, fh)
    os.replace(state_path + ".tmp", state_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
