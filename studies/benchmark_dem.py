"""Benchmark of the reference DEM on the peers' bonded tensile packings; one JSON line per case.

Set-up as the YADE peer (../shared/peers/README.md): the packing's spheres (r ~ 1 mm +-20 %,
2650 kg/m3), E = 40 MPa, NS = TS = 1e9 N/m3, NSL = TSL = 500 kPa, bonds at f_ac = 0.05, end
slabs (10 % of the length each) as grips of fixed particles, the +x grip pulled at 0.05 m/s,
no damping, dt = the engine's critical step. Timed: ``--steps`` steps after ``--warmup``.

Fields: particles, bonds, contacts (touching pairs at the end), neighbour_pairs, steps, repeats
(timed runs of ``steps`` steps), wall_s (best run) and wall_s_median, cpu_s (best run, all
threads), particle_steps_per_s (best run) and particle_steps_per_s_median,
particle_steps_per_cpu_s, step_us (best run), serial_stage_us (one serial call each of the
contact loop, the vectorised particle-bond loop and the per-particle pass -- gather, kick,
drift --, us, a real step's call from a restored state, less the Python-to-numba dispatch of
the call, which it lists as dispatch_us),
ns_per_bond_update and ns_per_contact_update (the same bond and contact loops per bond / per
Verlet-list pair), threads, dt, grip_force_N, load_avg (the machine is shared: read the figures
against it), yade_particle_steps_per_s (peer table, one core) and speedup_vs_yade.
A last line "startup" gives the time a fresh process takes to its first step (warm JIT cache).
A case of more than one thread also carries cpu_round_trip: the round trip of a cache line
between the first two CPUs, measured just before its timed runs (studies/cpu_round_trip.py; the
two-thread speed-up on a VM follows it: docs/STATUS.md, #2 session 18; meaningful on an idle
host only, since under load the spinning probe measures the scheduler).

With ``--paired PAIRS`` a line "paired_threads_N..." per case: one simulation stepped on one
and on two threads in turn, PAIRS pairs, the speed-up taken within each pair (ratio_per_pair,
ratio_median: robust to the host's speed drifting between the sequential cases).

With ``--host-check`` a line "host_check_N..." per case first: the one-thread case alone and
then twice at once in two processes pinned to the two cores, timed together
(two_process_throughput_ratio: what the second core gives work that shares nothing).

Run: ``python studies/benchmark_dem.py [--cases 2000,8000,20000] [--threads 1,2] [--repeats 3]
[--host-check] [--paired PAIRS]``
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

import reference_dem
from reference_dem import Simulation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cpu_round_trip import cpu_round_trip  # noqa: E402

PACKS = Path(__file__).resolve().parents[1].parent / "shared" / "peers" / "packs"
YADE_ONE_CORE = {2000: 1.15e6, 8000: 7.80e5, 20000: 6.34e5}  # peers/README.md table


def build(n_target: int, threads: int, engine=reference_dem) -> Simulation:
    """The case of ``n_target`` particles, built with ``engine`` (the reference_dem package, or
    another version of it imported under its own name: studies/engine_ab.py)."""
    pos, r, _ = engine.read_packing(PACKS / f"N{n_target}.spheres")
    x = pos[:, 0]
    lo, hi = (x - r).min(), (x + r).max()
    length = hi - lo
    left = x < lo + 0.1 * length
    right = x > hi - 0.1 * length
    p = engine.make_particles(pos, r, 2650.0, fixed=left | right)
    sim = engine.Simulation(p, contact=engine.ContactParams(E=40e6),
                            bond=engine.BondParams(k_n=1e9, k_t=1e9, sigma_max=500e3,
                                                   tau_max=500e3),
                            threads=threads)
    sim.activate_bonds(0.05)
    sim.set_particle_velocity(np.flatnonzero(right), velocity=(0.05, 0.0, 0.0))
    return sim


def stage_us(sim: Simulation, reps: int = 20) -> dict:
    """Serial kernels of one step timed alone: microseconds per call of the contact loop, the
    vectorised particle-bond loop and the per-particle pass (the gather, the second half kick
    and the next drift), and ns per Verlet-list pair / per bond. Each call is a real step's
    (time increment dt) from the same state, restored untimed before every call; best of
    5 x ``reps`` calls (the machine is shared). So the three add up to the step (N2000: 187 of
    199 us; N20000: 2,480 of 2,403); calls with a zero increment, as timed before session 9,
    did not at N20000 (contacts 648 against 949 us)."""
    from reference_dem.bondforce import bond_block_chunk
    from reference_dem.contact_block import contact_block_chunk
    from reference_dem.integrator import N_CH_ACC, finish_chunk

    P, C, B, W = sim._P, sim._C, sim._B, sim._W
    prm = sim._params()
    acc = np.zeros((1, N_CH_ACC))
    wall_ch = np.zeros((1, W.point.shape[1], 6))
    npb, n, dt = sim._n_particle_bonds, P.radius.shape[0], sim.dt
    state = [a for tup in (P, C, B, W) for a in tup if isinstance(a, np.ndarray)]
    saved = [a.copy() for a in state]

    def restore():
        for a, v in zip(state, saved, strict=True):
            a[...] = v
        acc[:] = 0.0

    def best_us(fn):
        restore()
        fn()
        best = np.inf
        for _ in range(5 * reps):
            restore()
            t = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t)
        return best * 1e6

    out, dispatch = {}, {}
    for name, fn in (
        ("contacts", lambda m: contact_block_chunk(0, m, n, 0, P, C, prm, dt, acc)),
        ("bonds", lambda m: bond_block_chunk(0, npb if m else 0, n, 0, P, B, W, prm, dt,
                                             sim.time, acc)),
        ("particle_pass", lambda m: finish_chunk(0, m, 0, P, C, B, W, prm, dt, True, True, acc,
                                                 wall_ch)),
    ):
        # a call from Python unboxes every array of the NamedTuples (9-12 us, measured on an
        # empty range); inside the compiled step loop that cost does not exist, so it is taken off
        dispatch[name] = best_us(lambda fn=fn: fn(0))
        out[name] = max(best_us(lambda fn=fn: fn(n)) - dispatch[name], 0.0)
    out["dispatch_us"] = dispatch
    restore()  # the timed calls changed the state: the simulation goes on from where it was
    out["ns_per_contact_update"] = out["contacts"] * 1e3 / max(C.pj.shape[0], 1)
    out["ns_per_bond_update"] = out["bonds"] * 1e3 / max(npb, 1)
    return out


def case(n_target: int, threads: int, steps: int, warmup: int, repeats: int) -> dict:
    sim = build(n_target, threads)
    sim.step(warmup)
    trip = None
    if threads > 1:
        time.sleep(0.5)  # the OpenMP worker's spin after the warm-up (~0.25 s) is over
        try:
            trip = cpu_round_trip(rounds=100_000)
        except ValueError as e:  # fewer than two CPUs allowed
            trip = {"available": False, "reason": str(e)}
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        sim.step(steps)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    k = int(np.argmin(walls))
    wall, cpu, med = walls[k], cpus[k], float(np.median(walls))
    n = sim.particles.n
    st = stage_us(sim)
    rate = n * steps / wall
    yade = YADE_ONE_CORE[n_target]
    step_us = wall / steps * 1e6
    return {
        "case": f"N{n_target}", "particles": n, "bonds": sim.n_bonds,
        "contacts": sim.n_contacts, "neighbour_pairs": sim.n_neighbour_pairs, "steps": steps,
        "repeats": repeats, "wall_s": round(wall, 4), "wall_s_median": round(med, 4),
        "cpu_s": round(cpu, 4), "particle_steps_per_s": rate,
        "particle_steps_per_s_median": n * steps / med,
        # per CPU-second of this process (all its threads): less sensitive to the other users
        "particle_steps_per_cpu_s": n * steps / cpu,
        "ns_per_bond_update": round(st["ns_per_bond_update"], 2),
        "ns_per_contact_update": round(st["ns_per_contact_update"], 2),
        "step_us": round(step_us, 1),
        "serial_stage_us": {k: round(st[k], 1) for k in ("contacts", "bonds", "particle_pass")},
        "dispatch_us": {k: round(v, 1) for k, v in st["dispatch_us"].items()},
        "threads": threads, "dt": sim.dt, "grip_force_N": float(sim.particle_forces()[
            sim.particles.fixed & (sim.particles.positions[:, 0] > sim.particles.positions[
                :, 0].mean())][:, 0].sum()),
        "load_avg": os.getloadavg()[0], "yade_particle_steps_per_s": yade,
        "speedup_vs_yade": rate / yade,
        **({"cpu_round_trip": trip} if trip is not None else {}),
    }


def paired_threads(n_target: int, steps: int, warmup: int, pairs: int) -> dict:
    """The two-thread speed-up from interleaved runs of one simulation: ``pairs`` pairs of
    ``steps`` steps, one on one thread and one on two (``Simulation.threads`` switched between
    them; the order alternates pair by pair, 1-2 then 2-1, so a drift of the host's speed
    within a pair falls on both sides alike), the ratio taken within each pair. On a host whose
    CPUs change speed from one minute to the next (docs/STATUS.md, #2 session 39: 8.1-12.3 M
    particle-steps/s on one thread within a minute) the sequential cases' two rates come from
    different minutes; a pair's two runs are seconds apart. Before a one-thread run that
    follows a two-thread one the second thread's spin (~0.25 s, reference_dem/__init__.py) is
    waited out, so it does not share the CPUs with the run that does not use it."""
    if pairs < 1 or steps < 1:
        raise ValueError(f"pairs = {pairs!r}, steps = {steps!r}; both must be >= 1")
    sim = build(n_target, 2)
    sim.step(warmup)
    sim.threads = 1
    sim.step(warmup)  # the one-thread chunks' first steps, untimed too
    n = sim.particles.n
    rates = {1: [], 2: []}
    for i in range(pairs):
        for th in ((1, 2) if i % 2 == 0 else (2, 1)):
            if th == 1 and sim.threads == 2:
                time.sleep(0.5)
            sim.threads = th
            t0 = time.perf_counter()
            sim.step(steps)
            rates[th].append(n * steps / (time.perf_counter() - t0))
    ratio = [b / a for a, b in zip(rates[1], rates[2], strict=True)]
    return {"case": f"paired_threads_N{n_target}", "particles": n, "steps": steps,
            "pairs": pairs, "one_thread_particle_steps_per_s": rates[1],
            "two_thread_particle_steps_per_s": rates[2], "ratio_per_pair": ratio,
            "ratio_median": float(np.median(ratio)), "ratio_min": float(min(ratio)),
            "ratio_max": float(max(ratio)), "load_avg": os.getloadavg()[0]}


def startup() -> dict:
    """A second process's start: from launching it to its first step done, as the launcher
    sees it (the child says so on stdout the moment the step returns), and the child's own
    clock from its first import to that step. ``process_exit_s`` is the launch to the child's
    exit, which adds the interpreter's teardown (numba's and LLVM's, ~0.5 s on this host in
    session 38): not part of the start, and what ``process_to_first_step_s`` counted before
    session 38."""
    code = ("import time; t=time.perf_counter(); import numpy as np; "
            "from reference_dem import make_particles, Simulation; "
            "s=Simulation(make_particles(np.array([[0,0,0],[2.1e-3,0,0]]),[1e-3,1e-3],2650)); "
            "s.activate_bonds(0.05); s.step(1); print(time.perf_counter()-t, flush=True)")
    t = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    line = child.stdout.readline()
    first_step = time.perf_counter() - t
    child.stdout.close()
    if child.wait() != 0 or not line.strip():
        raise RuntimeError(f"the startup child failed (exit {child.returncode})")
    return {"case": "startup", "process_to_first_step_s": first_step,
            "import_to_first_step_s": float(line.strip()),
            "process_exit_s": time.perf_counter() - t}


HOST_CHILD = """
import json, os, sys, time
sys.path.insert(0, {here!r})
os.sched_setaffinity(0, {{{core}}})
import benchmark_dem as b
sim = b.build({n}, 1)
sim.step({warmup})
print("ready", flush=True)
sys.stdin.readline()
walls = []
for _ in range({repeats}):
    t = time.perf_counter()
    sim.step({steps})
    walls.append(time.perf_counter() - t)
print(json.dumps(walls), flush=True)
"""


def host_check(n_target: int, steps: int, warmup: int, repeats: int) -> dict:
    """What the second core gives work that shares nothing: the one-thread case (no stage
    timings) run alone on the first allowed core, then in two processes at once pinned to the
    first two, their timed runs started together (each waits, built and warmed up, for a go
    line). Rates from the median run. The two-process rate over the solo one bounds what two
    threads of one process can reach on this host; far below it, the loss is in the engine's
    parallel passes, not in the machine."""
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        raise RuntimeError(f"host check: this process may run on cores {cores}; it needs two")
    here = str(Path(__file__).parent)
    n = reference_dem.read_packing(PACKS / f"N{n_target}.spheres")[1].size  # particles

    def start(core):
        code = HOST_CHILD.format(here=here, core=core, n=n_target, warmup=warmup,
                                 repeats=repeats, steps=steps)
        return subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)

    def run(procs):
        try:
            for p in procs:
                if p.stdout.readline().strip() != "ready":
                    raise RuntimeError("host check: a benchmark process failed before its "
                                       f"timed runs (rc {p.wait()})")
            for p in procs:
                p.stdin.write("go\n")
                p.stdin.flush()
            walls = [json.loads(p.stdout.readline()) for p in procs]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                p.wait()
        return [n * steps / float(np.median(w)) for w in walls]

    solo = run([start(cores[0])])[0]
    pair = run([start(c) for c in cores[:2]])
    return {"case": f"host_check_N{n_target}", "cores": cores[:2], "steps": steps,
            "repeats": repeats, "solo_particle_steps_per_s": solo,
            "pair_particle_steps_per_s": pair,
            "two_process_throughput_ratio": sum(pair) / solo,
            "load_avg": os.getloadavg()[0]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="2000,8000,20000")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--steps", type=int, default=0, help="timed steps (0: about 4e6/N)")
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per case (best reported)")
    ap.add_argument("--host-check", action="store_true",
                    help="also run each case's one-thread benchmark alone and twice at once "
                         "in two pinned processes (host_check)")
    ap.add_argument("--paired", type=int, default=0, metavar="PAIRS",
                    help="also time each case's one- and two-thread runs interleaved in one "
                         "simulation, PAIRS pairs (paired_threads)")
    args = ap.parse_args(argv)
    for n in (int(v) for v in args.cases.split(",")):
        steps = args.steps or max(100, int(4e6 / n))
        if args.host_check:
            print(json.dumps(host_check(n, steps, args.warmup, args.repeats)), flush=True)
        if args.paired:
            print(json.dumps(paired_threads(n, steps, args.warmup, args.paired)), flush=True)
        for th in (int(v) for v in args.threads.split(",")):
            print(json.dumps(case(n, th, steps, args.warmup, args.repeats)), flush=True)
    print(json.dumps(startup()), flush=True)


if __name__ == "__main__":
    main()
