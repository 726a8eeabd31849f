"""How far apart the host has put two CPUs: the round trip of one cache line between them.

Two threads, pinned one to each CPU, bounce a counter in one cache line (each waits, spinning,
for the other's increment): the time per bounce is what a write on one CPU takes to be seen on
the other and answered. On this project's 2-core VM it is ~100-120 ns while the host places the
two virtual CPUs on one shared L3 and ~460-850 ns while it places them apart, and the host moves
them between the two within minutes (docs/STATUS.md, #2 session 18). A two-thread step exchanges
a few hundred cache lines a step between its threads, so its speed-up over one thread follows
this figure; a benchmark of two threads should carry the round trip of its sitting.

The probe is a small C program (C11 atomics, pthreads) compiled on first use with the system's
C compiler (``cc``, or ``$CC``) into a cache directory; where no compiler is found the figure is
reported as unavailable, with the reason, and nothing else depends on it.

Run: ``python studies/cpu_round_trip.py [--cpus 0,1] [--rounds 200000]`` (one JSON line).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

SOURCE = r"""
#define _GNU_SOURCE
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static _Alignas(64) atomic_long line;
static _Alignas(64) atomic_int ready;
static long rounds, batches;
static int cpu_a, cpu_b;

static int pin(int cpu) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    return pthread_setaffinity_np(pthread_self(), sizeof set, &set);
}

static void *answer(void *arg) {
    (void)arg;
    if (pin(cpu_b)) { fprintf(stderr, "cannot pin to cpu %d\n", cpu_b); exit(3); }
    atomic_store_explicit(&ready, 1, memory_order_release);
    for (long i = 0; i < rounds * batches; i++) {
        while (atomic_load_explicit(&line, memory_order_acquire) != 2 * i + 1) {}
        atomic_store_explicit(&line, 2 * i + 2, memory_order_release);
    }
    return NULL;
}

int main(int argc, char **argv) {
    if (argc != 5) { fprintf(stderr, "usage: probe CPU_A CPU_B ROUNDS BATCHES\n"); return 2; }
    cpu_a = atoi(argv[1]); cpu_b = atoi(argv[2]);
    rounds = atol(argv[3]); batches = atol(argv[4]);
    if (pin(cpu_a)) { fprintf(stderr, "cannot pin to cpu %d\n", cpu_a); return 3; }
    pthread_t t;
    if (pthread_create(&t, NULL, answer, NULL)) { fprintf(stderr, "no thread\n"); return 4; }
    /* the clock starts once the answering thread sits on its own CPU */
    while (!atomic_load_explicit(&ready, memory_order_acquire)) {}
    long i = 0;
    for (long b = 0; b < batches; b++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (long r = 0; r < rounds; r++, i++) {
            atomic_store_explicit(&line, 2 * i + 1, memory_order_release);
            while (atomic_load_explicit(&line, memory_order_acquire) != 2 * i + 2) {}
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double ns = (t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec);
        printf("%.3f\n", ns / rounds);
    }
    pthread_join(t, NULL);
    return 0;
}
"""

BATCHES = 10
"""Timed batches per probe; the figures are the median and the least batch (ns a round trip)."""


def _cache_dir() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "cohesion-sa"


def probe_binary() -> tuple[Path | None, str]:
    """(path of the compiled probe, "") or (None, why not): compiled once per source."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        return None, "no C compiler (cc, gcc or $CC) found"
    digest = hashlib.sha256(SOURCE.encode()).hexdigest()[:16]
    target = _cache_dir() / f"cpu_round_trip_{digest}"
    if target.exists():
        return target, ""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        # built beside the target, so that the rename is atomic (one file system): a
        # concurrent build leaves one whole binary
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            src = Path(tmp) / "probe.c"
            src.write_text(SOURCE)
            out = Path(tmp) / "probe"
            done = subprocess.run([*shlex.split(cc), "-O2", "-std=c11", "-pthread", str(src),
                                   "-o", str(out)], capture_output=True, text=True)
            if done.returncode != 0:
                return None, f"{cc} failed: {done.stderr.strip()[:300]}"
            os.replace(out, target)
    except OSError as e:
        return None, f"cannot build the probe with {cc!r} in {target.parent}: {e}"
    return target, ""


def cpu_round_trip(cpus=None, rounds: int = 200_000) -> dict:
    """The round trip of a cache line between two CPUs (module docstring), as a dict:
    ``cpus``, ``rounds`` (per batch), ``round_trip_ns_median`` and ``round_trip_ns_min`` over
    :data:`BATCHES` batches, or ``available: False`` with ``reason`` where the probe cannot be
    built. ``cpus``: two distinct CPUs this process may run on (default: the first two)."""
    allowed = sorted(os.sched_getaffinity(0))
    if cpus is None:
        if len(allowed) < 2:
            raise ValueError(f"cpus: this process may run on CPUs {allowed}; the round trip "
                             "needs two")
        cpus = allowed[:2]
    cpus = [int(c) for c in cpus]
    if len(cpus) != 2 or cpus[0] == cpus[1] or not set(cpus) <= set(allowed):
        raise ValueError(f"cpus = {cpus}; allowed: two distinct CPUs of {allowed}")
    if not (isinstance(rounds, int) and rounds >= 100):
        raise ValueError(f"rounds = {rounds!r}; allowed: an integer >= 100")
    binary, why = probe_binary()
    if binary is None:
        return {"available": False, "reason": why, "cpus": cpus}
    try:
        done = subprocess.run([str(binary), str(cpus[0]), str(cpus[1]), str(rounds),
                               str(BATCHES)], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return {"available": False, "reason": "probe ran past 120 s (the host starved a "
                "spinning thread)", "cpus": cpus}
    except OSError as e:
        return {"available": False, "reason": f"cannot run the probe {binary}: {e}",
                "cpus": cpus}
    if done.returncode != 0:
        return {"available": False, "reason": f"probe rc {done.returncode}: "
                f"{done.stderr.strip()[:300]}", "cpus": cpus}
    ns = sorted(float(v) for v in done.stdout.split())
    return {"available": True, "cpus": cpus, "rounds": rounds, "batches": len(ns),
            "round_trip_ns_median": ns[len(ns) // 2], "round_trip_ns_min": ns[0]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cpus", default=None, help="two CPUs, e.g. 0,1 (default: the first two "
                                                 "this process may use)")
    ap.add_argument("--rounds", type=int, default=200_000, help="round trips per batch")
    args = ap.parse_args(argv)
    cpus = None if args.cpus is None else [int(v) for v in args.cpus.split(",")]
    print(json.dumps(cpu_round_trip(cpus, args.rounds)), flush=True)


if __name__ == "__main__":
    main()
