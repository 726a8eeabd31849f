"""Session 31 probe (#2): the Verlet skin of the N2000 benchmark case (default 0.2 x the mean
radius) against 0.1, 0.05 and 0.02: the list's pairs, the rebuilds in 4,000 steps and the time
a step, four alternating rounds in one process. Run while two blind-check workers held both
cores, so the times are noisy; the pair counts and rebuilds are not. Output:
s31_skin_probe.txt.

    python docs/results/benchmarks/s31_skin_probe.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import reference_dem as engine

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "studies"))
from benchmark_dem import PACKS  # noqa: E402

FRACTIONS = (0.2, 0.1, 0.05, 0.02)


def build(skin_fraction: float):
    """The benchmark's N2000 case (studies/benchmark_dem.build) with the skin asked for, and a
    counter of its Verlet rebuilds."""
    pos, r, _ = engine.read_packing(PACKS / "N2000.spheres")
    x = pos[:, 0]
    lo, hi = (x - r).min(), (x + r).max()
    length = hi - lo
    right = x > hi - 0.1 * length
    p = engine.make_particles(pos, r, 2650.0, fixed=(x < lo + 0.1 * length) | right)
    sim = engine.Simulation(p, contact=engine.ContactParams(E=40e6),
                            bond=engine.BondParams(k_n=1e9, k_t=1e9, sigma_max=500e3,
                                                   tau_max=500e3),
                            threads=1, skin=skin_fraction * float(r.mean()))
    sim.activate_bonds(0.05)
    sim.set_particle_velocity(np.flatnonzero(right), velocity=(0.05, 0.0, 0.0))
    count = [0]
    rebuild = sim._rebuild

    def counted():
        count[0] += 1
        rebuild()

    sim._rebuild = counted
    return sim, count


def main():
    sims = {f: build(f) for f in FRACTIONS}
    for f, (sim, _) in sims.items():
        sim.step(500)
        print(f, "pairs", sim._C.pj.shape[0], "bonds", sim._n_particle_bonds, flush=True)
    res = {f: [] for f in sims}
    for _ in range(4):
        for f, (sim, count) in sims.items():
            before = count[0]
            t = time.perf_counter()
            sim.step(4000)
            res[f].append(((time.perf_counter() - t) / 4000 * 1e6, count[0] - before))
    for f, rounds in res.items():
        print(f, "us/step", [round(a, 1) for a, _ in rounds], "rebuilds",
              [b for _, b in rounds], "pairs", sims[f][0]._C.pj.shape[0])


if __name__ == "__main__":
    main()
