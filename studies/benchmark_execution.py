"""Execution benchmark: runs per minute with 1 and 2 workers, and the per-run overhead.

Overhead = everything but the model: run keys, dispatch to a worker process, the atomic store
write (two fsync-ed files), the result travelling back, the progress bar. It is measured against a
model of known cost (``Delayed``: sleeps a fixed time, then Ishigami) and, when the DEM is
available, against the quick DEM tensile configuration (target: overhead < 5 % of a quick run).

    python studies/benchmark_execution.py [--seconds 0.2] [--runs 40] [--dem-runs 4] [--no-dem]

Prints one JSON document. The per-run overhead is measured in the steady state, from the
completion times of the runs (see :func:`_measure`); the one-off worker start-up and the
teardown are reported apart. The machine's load average is included: with shared cores the
figures are only as quiet as it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami
from cohesion_sa.execution import available_cores, run_design
from cohesion_sa.models import Delayed, make_model
from cohesion_sa.space import paper_space
from cohesion_sa.store import DirectoryStore, RunRecord, run_key


def _measure(model, design, workers, backend="local", allow_failed=False) -> dict:
    """Run ``design`` into a fresh store and split the wall time into its parts.

    Completion times are the modification times of the run records (each written by one
    ``os.replace`` the moment its run finished). With w workers, the runs completed after the
    first w ran back to back, so the steady per-run overhead is
    ``(w * (t_last - t_w) - sum of their model times) / (n - w)``; ``startup`` is the time to the
    first completion minus that run's model time (spawning workers, importing the model);
    ``teardown`` is wall time after the last completion (pool shutdown, building the table).
    """
    with tempfile.TemporaryDirectory() as td:
        root = Path(td) / "s"
        t0 = time.time()
        frame = run_design(model, design, root, backend=backend, workers=workers,
                           progress=False)
        wall = time.time() - t0
        failed = frame[frame.status != "ok"]
        if len(failed) and not allow_failed:
            raise RuntimeError(f"benchmark runs failed: {failed.reason.iloc[0]}")
        done = {p.stem: p.stat().st_mtime - t0 for p in (root / "runs").glob("*/*.json")}
    n, w = len(frame), workers if backend != "serial" else 1
    model_time = dict(zip(frame.key, frame.wall_time, strict=True))
    order = sorted(done, key=done.get)
    t = np.array([done[k] for k in order])
    later = sum(model_time[k] for k in order[w:])
    steady = (w * (t[-1] - t[w - 1]) - later) / (n - w) if n > w else float("nan")
    mean_model = float(frame.wall_time.mean())
    return {
        "runs": n,
        "wall_s": wall,
        "runs_per_minute": 60.0 * n / wall,
        "steady_runs_per_minute": 60.0 * (n - w) / (t[-1] - t[w - 1]) if n > w else None,
        "mean_model_time_s": mean_model,
        "startup_s": float(t[0] - model_time[order[0]]),
        "teardown_s": wall - float(t[-1]),
        "overhead_per_run_s": steady,
        "overhead_fraction": steady / mean_model,
        "failed_runs": int(len(failed)),
        "failure_reasons": failed.reason.value_counts().to_dict(),
    }


def store_put_cost(n: int = 200, curve_points: int = 500) -> dict:
    """Seconds per run key and per DirectoryStore.put of a record with a DEM-sized curve."""
    rng = np.random.default_rng(0)
    curve = np.column_stack([np.linspace(0, 2, curve_points), rng.random(curve_points)])
    params = [{"YM": 40.0, "NS": 1e9, "NSL": 500.0 + i, "TS": 1e9, "TSL": 500.0}
              for i in range(n)]
    t0 = time.perf_counter()
    keys = [run_key("m", "1", {"config": "quick"}, p, 0) for p in params]
    t_key = (time.perf_counter() - t0) / n
    with tempfile.TemporaryDirectory() as td:
        store = DirectoryStore(td)
        t0 = time.perf_counter()
        for k, p in zip(keys, params, strict=True):
            store.put(RunRecord(k, "m", "1", p, 0, "ok", "", {"F_max": 1.0}, 1.0, curve, {}))
        t_put = (time.perf_counter() - t0) / n
    return {"run_key_s": t_key, "put_with_curve_s": t_put, "curve_points": curve_points}


def analytic(seconds: float, runs: int) -> dict:
    space = Ishigami().space()
    _measure(Delayed(0.0), designs.lhs(space, 2, seed=0), 1, "serial")  # imports, warm-up
    out = {"model": f"Delayed({seconds} s) + Ishigami", "model_time_s": seconds,
           "serial": _measure(Delayed(seconds), designs.lhs(space, runs, seed=1), 1, "serial"),
           "workers": {}}
    for w in (1, 2):
        m = _measure(Delayed(seconds), designs.lhs(space, runs, seed=3), w)
        m["ideal_runs_per_minute"] = 60.0 * w / seconds
        out["workers"][str(w)] = m
    return out


def dem(runs: int, workers=(1, 2), warmup: bool = True) -> dict:
    """Quick DEM runs; ``warmup`` first runs one in this process (JIT cache, packing cache)."""
    try:
        model = make_model("dem_tensile", config="quick")
        warm = None
        if warmup:
            point = dict(zip(paper_space().names, [40.0, 1e9, 500.0, 1e9, 500.0], strict=True))
            t0 = time.perf_counter()
            model.evaluate(point, 0)
            warm = time.perf_counter() - t0
    except Exception as exc:  # the DEM is not (yet) runnable here: say so in the JSON
        return {"available": False, "reason": f"{type(exc).__name__}: {exc}"}
    design = designs.lhs(paper_space(), runs, seed=4)
    out = {"available": True, "config": "quick", "first_run_in_process_s": warm, "workers": {}}
    for w in workers:
        m = _measure(model, design, w, allow_failed=True)  # a failed run still costs its time
        m["target_met"] = bool(m["overhead_fraction"] < 0.05)
        out["workers"][str(w)] = m
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.2, help="Delayed model time per run")
    ap.add_argument("--runs", type=int, default=40, help="analytic runs per measurement")
    ap.add_argument("--dem-runs", type=int, default=4, help="quick DEM runs per measurement")
    ap.add_argument("--dem-workers", default="1,2", help="worker counts for the DEM, e.g. 1,2")
    ap.add_argument("--no-dem-warmup", action="store_true",
                    help="skip the in-process DEM warm-up run (JIT and packing caches warm)")
    ap.add_argument("--no-dem", action="store_true", help="skip the DEM measurement")
    args = ap.parse_args(argv)
    result = {
        "cores": available_cores(),
        "load_average_1min_before": os.getloadavg()[0],
        "python": sys.version.split()[0],
        "store": store_put_cost(),
        "analytic": analytic(args.seconds, args.runs),
        "dem": ({"available": False, "reason": "--no-dem"} if args.no_dem else
                dem(args.dem_runs, [int(w) for w in args.dem_workers.split(",")],
                    not args.no_dem_warmup)),
        "load_average_1min_after": os.getloadavg()[0],
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
