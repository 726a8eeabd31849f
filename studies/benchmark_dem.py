"""Benchmark of the reference DEM on the peers' bonded tensile packings; one JSON line per case.

Set-up as the YADE peer (../shared/peers/README.md): the packing's spheres (r ~ 1 mm +-20 %,
2650 kg/m3), E = 40 MPa, NS = TS = 1e9 N/m3, NSL = TSL = 500 kPa, bonds at f_ac = 0.05, end
slabs (10 % of the length each) as grips of fixed particles, the +x grip pulled at 0.05 m/s,
no damping, dt = the engine's critical step. Timed: ``--steps`` steps after ``--warmup``.

Fields: particles, bonds, contacts (touching pairs at the end), neighbour_pairs, steps, wall_s,
cpu_s, particle_steps_per_s, ns_per_bond_update and ns_per_contact_update (serial kernels timed
alone, per bond / per Verlet-list pair), threads, dt, load_avg (the machine is shared: read the
figures against it), yade_particle_steps_per_s (peer table, one core) and speedup_vs_yade.
A last line "startup" gives the time a fresh process takes to its first step (warm JIT cache).

Run: ``python studies/benchmark_dem.py [--cases 2000,8000,20000] [--threads 1,2]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from reference_dem import BondParams, ContactParams, Simulation, make_particles, read_packing

PACKS = Path(__file__).resolve().parents[1].parent / "shared" / "peers" / "packs"
YADE_ONE_CORE = {2000: 1.15e6, 8000: 7.80e5, 20000: 6.34e5}  # peers/README.md table


def build(n_target: int, threads: int) -> Simulation:
    pos, r, _ = read_packing(PACKS / f"N{n_target}.spheres")
    x = pos[:, 0]
    lo, hi = (x - r).min(), (x + r).max()
    length = hi - lo
    left = x < lo + 0.1 * length
    right = x > hi - 0.1 * length
    p = make_particles(pos, r, 2650.0, fixed=left | right)
    sim = Simulation(p, contact=ContactParams(E=40e6),
                     bond=BondParams(k_n=1e9, k_t=1e9, sigma_max=500e3, tau_max=500e3),
                     threads=threads)
    sim.activate_bonds(0.05)
    sim.set_particle_velocity(np.flatnonzero(right), velocity=(0.05, 0.0, 0.0))
    return sim


def stage_ns(sim: Simulation, reps: int = 200) -> tuple[float, float]:
    """Serial bond and contact kernels timed alone: ns per bond and per Verlet-list pair."""
    from reference_dem.bondforce import bond_chunk
    from reference_dem.contacts import contact_chunk
    from reference_dem.integrator import N_CH_ACC

    P, C, B, W = sim._P, sim._C, sim._B, sim._W
    prm = sim._params()
    acc = np.zeros((1, N_CH_ACC))
    nb, n = B.i.shape[0], P.radius.shape[0]
    force, torque = P.force.copy(), P.torque.copy()
    out = []
    for fn in (lambda: bond_chunk(0, nb, 0, P, B, W, prm, 0.0, sim.time, acc, True),
               lambda: contact_chunk(0, n, 0, P, C, prm, 0.0, acc, True)):
        fn()
        t = time.perf_counter()
        for _ in range(reps):
            fn()
        out.append((time.perf_counter() - t) / reps * 1e9)
    P.force[:] = force  # the timing loops added into the force arrays: restore them
    P.torque[:] = torque
    return out[0] / max(nb, 1), out[1] / max(C.pj.shape[0], 1)


def case(n_target: int, threads: int, steps: int, warmup: int) -> dict:
    sim = build(n_target, threads)
    sim.step(warmup)
    t0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = sim.particles.n
    ns_b, ns_c = stage_ns(sim)
    rate = n * steps / wall
    yade = YADE_ONE_CORE[n_target]
    return {
        "case": f"N{n_target}", "particles": n, "bonds": sim.n_bonds,
        "contacts": sim.n_contacts, "neighbour_pairs": sim.n_neighbour_pairs, "steps": steps,
        "wall_s": round(wall, 4), "cpu_s": round(cpu, 4), "particle_steps_per_s": rate,
        # per CPU-second of this process: less sensitive to the other users of the machine
        "particle_steps_per_cpu_s": n * steps / cpu,
        "ns_per_bond_update": round(ns_b, 2), "ns_per_contact_update": round(ns_c, 2),
        "threads": threads, "dt": sim.dt, "grip_force_N": float(sim.particle_forces()[
            sim.particles.fixed & (sim.particles.positions[:, 0] > sim.particles.positions[
                :, 0].mean())][:, 0].sum()),
        "load_avg": os.getloadavg()[0], "yade_particle_steps_per_s": yade,
        "speedup_vs_yade": rate / yade,
    }


def startup() -> dict:
    code = ("import time; t=time.perf_counter(); import numpy as np; "
            "from reference_dem import make_particles, Simulation; "
            "s=Simulation(make_particles(np.array([[0,0,0],[2.1e-3,0,0]]),[1e-3,1e-3],2650)); "
            "s.activate_bonds(0.05); s.step(1); print(time.perf_counter()-t)")
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return {"case": "startup", "process_to_first_step_s": time.perf_counter() - t,
            "import_to_first_step_s": float(out.stdout.strip())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="2000,8000,20000")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--steps", type=int, default=0, help="timed steps (0: about 4e6/N)")
    ap.add_argument("--warmup", type=int, default=100)
    args = ap.parse_args(argv)
    for n in (int(v) for v in args.cases.split(",")):
        for th in (int(v) for v in args.threads.split(",")):
            steps = args.steps or max(100, int(4e6 / n))
            print(json.dumps(case(n, th, steps, args.warmup)), flush=True)
    print(json.dumps(startup()), flush=True)


if __name__ == "__main__":
    main()
