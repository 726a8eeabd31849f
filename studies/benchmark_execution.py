"""Execution benchmark: runs per minute with 1 and 2 workers, and the per-run overhead.

Overhead = everything but the model: run keys, dispatch to a worker process, the atomic store
write (two fsync-ed files), the result travelling back, the progress bar. It is measured against a
model of known cost (``Delayed``: sleeps a fixed time, then Ishigami) and, when the DEM is
available, against the quick DEM tensile configuration (target: overhead < 5 % of a quick run).

    python studies/benchmark_execution.py [--seconds 0.2] [--runs 40] [--dem-runs 4] [--no-dem]

Prints one JSON document. Per-run overhead with w workers on n runs:
``(wall - startup) * w / n - model_time``, where ``startup`` is the wall time of a design of w
zero-cost runs (spawning the worker processes and importing the model there), reported apart.
The machine's load average is included: with shared cores the figures are only as quiet as it.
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


def _timed_run(model, design, workers, backend="local"):
    with tempfile.TemporaryDirectory() as td:
        t0 = time.perf_counter()
        frame = run_design(model, design, Path(td) / "s", backend=backend, workers=workers,
                           progress=False)
        wall = time.perf_counter() - t0
    if not (frame.status == "ok").all():
        raise RuntimeError(f"benchmark runs failed: {frame.reason[frame.status != 'ok'].iloc[0]}")
    return wall, frame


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
    out = {"model": f"Delayed({seconds} s) + Ishigami", "model_time_s": seconds, "runs": runs,
           "workers": {}}
    _timed_run(Delayed(0.0), designs.lhs(space, 2, seed=0), 1, "serial")  # imports, warm-up
    wall, frame = _timed_run(Delayed(seconds), designs.lhs(space, runs, seed=1), 1, "serial")
    model_time = float(frame.wall_time.mean())  # measured: includes the sleep's overshoot
    out["serial"] = {"wall_s": wall, "mean_model_time_s": model_time,
                     "overhead_per_run_s": wall / runs - model_time}
    for w in (1, 2):
        startup, _ = _timed_run(Delayed(0.0), designs.lhs(space, w, seed=2), w)
        wall, frame = _timed_run(Delayed(seconds), designs.lhs(space, runs, seed=3), w)
        model_time = float(frame.wall_time.mean())
        per_run = (wall - startup) * w / runs - model_time
        out["workers"][str(w)] = {
            "wall_s": wall,
            "runs_per_minute": 60.0 * runs / wall,
            "ideal_runs_per_minute": 60.0 * w / seconds,
            "mean_model_time_s": model_time,
            "startup_s": startup,
            "overhead_per_run_s": per_run,
            "overhead_fraction": per_run / model_time,
        }
    return out


def dem(runs: int) -> dict:
    try:
        model = make_model("dem_tensile", config="quick")
        point = dict(zip(paper_space().names, [40.0, 1e9, 500.0, 1e9, 500.0], strict=True))
        t0 = time.perf_counter()
        model.evaluate(point, 0)  # JIT compile / load cache, prepare and cache the packing
        warm = time.perf_counter() - t0
    except Exception as exc:  # the DEM is not (yet) runnable here: say so in the JSON
        return {"available": False, "reason": f"{type(exc).__name__}: {exc}"}
    design = designs.lhs(paper_space(), runs, seed=4)
    out = {"available": True, "config": "quick", "runs": runs, "first_run_s": warm,
           "workers": {}}
    for w in (1, 2):
        startup, _ = _timed_run(Delayed(0.0), designs.lhs(Ishigami().space(), w, seed=2), w)
        wall, frame = _timed_run(model, design, w)
        model_time = float(frame.wall_time.mean())
        per_run = (wall - startup) * w / runs - model_time
        out["workers"][str(w)] = {
            "wall_s": wall,
            "runs_per_minute": 60.0 * runs / wall,
            "mean_model_time_s": model_time,
            "startup_s": startup,
            "overhead_per_run_s": per_run,
            "overhead_fraction": per_run / model_time,
            "target_met": per_run / model_time < 0.05,
        }
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.2, help="Delayed model time per run")
    ap.add_argument("--runs", type=int, default=40, help="analytic runs per measurement")
    ap.add_argument("--dem-runs", type=int, default=4, help="quick DEM runs per measurement")
    ap.add_argument("--no-dem", action="store_true", help="skip the DEM measurement")
    args = ap.parse_args(argv)
    result = {
        "cores": available_cores(),
        "load_average_1min_before": os.getloadavg()[0],
        "python": sys.version.split()[0],
        "store": store_put_cost(),
        "analytic": analytic(args.seconds, args.runs),
        "dem": {"available": False, "reason": "--no-dem"} if args.no_dem else dem(args.dem_runs),
        "load_average_1min_after": os.getloadavg()[0],
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
