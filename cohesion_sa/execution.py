"""Execute a design: one API over serial, local-process and Dask backends, into a run store.

>>> frame = run_design(model, design, "runs/paper", seeds=0, workers=2)   # doctest: +SKIP

Every run is planned as a :class:`RunSpec` (design row, replicate, parameters, seed, key). Runs
whose key is already in the store are reused (cache hits); only the missing ones are computed, and
each is written to the store the moment it finishes. A failed run (exception, non-finite or
missing response, malformed curve, a worker process that died) is stored with its reason and the
design goes on; failed runs are recomputed only with ``retry_failed=True``.

Seeds
-----
``seeds`` is an int or a sequence of ints, one per *replicate*. By default every design point of
a replicate gets the same seed — common random numbers: every DEM run of a study uses the same
random packing, so differences between design points come from the parameters, not from packing
noise (which would otherwise inflate every sensitivity index's residual). ``seeds=[0, 1, 2]``
runs each point three times, with seeds 0, 1 and 2 (:func:`replicate_seeds` makes such lists).
``independent=True`` gives each (point, replicate) its own seed instead,
``SeedSequence([seeds[k], point]).generate_state(1)[0]``. The seed is part of the run key, so the
same seeds always give the same runs and the same numbers.

Backends
--------
``"serial"``  in this process, one run after another (debugging, cheap models);
``"local"``   ``workers`` worker processes on this machine (default: every core available). Worker
              processes are started with ``spawn``; each gets ``threads_per_worker`` numba/OpenMP
              threads (default: cores // workers) so parallel DEM kernels do not oversubscribe
              the machine, and exits by itself if the calling process dies (``kill -9``);
``"dask"``    Dask distributed: ``client=`` an existing ``distributed.Client``, or ``address=`` a
              scheduler (``"tcp://host:8786"``), or neither, to start a ``LocalCluster`` of
              ``workers`` single-threaded worker processes for the duration of the call.

On a SLURM cluster, start the workers with dask-jobqueue (``pip install cohesion-sa[slurm]``)
and pass the client; the store must be a directory every node can reach (a shared filesystem),
or pass ``write_on_worker=False`` to have the results sent back and written here::

    from dask_jobqueue import SLURMCluster
    from distributed import Client
    cluster = SLURMCluster(cores=1, processes=1, memory="4GB", walltime="02:00:00",
                           job_extra_directives=["--cpus-per-task=1"])
    cluster.scale(jobs=32)                  # 32 single-core DEM workers
    frame = run_design(model, design, "/scratch/me/runs/paper", backend="dask",
                       client=Client(cluster))
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import time
import traceback
from collections.abc import Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .store import META_COLUMNS, RunRecord, RunStore, _json_default, open_store, run_key

if TYPE_CHECKING:  # worker processes import this module: keep pandas/scipy out of it
    import pandas as pd

    from .designs import Design

BACKENDS = ("serial", "local", "dask")

__all__ = [
    "BACKENDS",
    "RunSpec",
    "design_frame",
    "design_status",
    "evaluate_run",
    "plan_runs",
    "replicate_seeds",
    "run_design",
]


@dataclass(frozen=True)
class RunSpec:
    """One planned run: design row ``point``, replicate ``replicate``, its inputs and key."""

    point: int
    replicate: int
    params: dict
    seed: int
    key: str


def _check_int(name: str, value, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}={value!r}; need an integer")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name}={value!r}; need an integer >= {minimum}")
    return int(value)


def replicate_seeds(seed: int, replicates: int) -> tuple[int, ...]:
    """Seeds ``seed, seed + 1, ..., seed + replicates - 1`` (one per replicate)."""
    seed = _check_int("seed", seed, 0)
    replicates = _check_int("replicates", replicates, 1)
    return tuple(seed + k for k in range(replicates))


def _normalise_seeds(seeds) -> tuple[int, ...]:
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        seeds = (seeds,)
    if not isinstance(seeds, Sequence) or isinstance(seeds, str) or not seeds:
        raise ValueError(f"seeds={seeds!r}; need an int or a non-empty sequence of ints")
    out = tuple(_check_int(f"seeds[{i}]", s, 0) for i, s in enumerate(seeds))
    if len(set(out)) != len(out):
        raise ValueError(f"seeds={list(out)}: replicate seeds must be distinct")
    return out


def plan_runs(model, design: Design, seeds=0, *, independent: bool = False,
              point_seeds=None) -> list[RunSpec]:
    """The runs of ``design`` (row-major: point, then replicate) with seeds and store keys.

    ``point_seeds``: one seed per point instead (one run each, replicate 0), e.g. each point on
    its own packing; a run keeps the key it would have with ``seeds=point_seeds[i]``.
    """
    from .designs import Design

    if not isinstance(design, Design):
        raise ValueError(f"design={design!r}; need a cohesion_sa.designs.Design")
    name, version, config = model.name, model.version, model.config()
    if point_seeds is not None:
        if independent:
            raise ValueError("point_seeds and independent=True exclude each other")
        ps = [_check_int(f"point_seeds[{i}]", s, 0) for i, s in enumerate(point_seeds)]
        if len(ps) != len(design):
            raise ValueError(f"point_seeds has {len(ps)} seeds for {len(design)} points")
        return [RunSpec(i, 0, params, s, run_key(name, version, config, params, s))
                for i, (params, s) in enumerate(zip(design.points(), ps, strict=True))]
    seeds = _normalise_seeds(seeds)
    specs = []
    for i, params in enumerate(design.points()):
        for k, s in enumerate(seeds):
            seed = (int(np.random.SeedSequence([s, i]).generate_state(1)[0])
                    if independent else s)
            specs.append(RunSpec(i, k, params, seed, run_key(name, version, config, params, seed)))
    return specs


def _jsonable(meta) -> dict:
    try:
        json.dumps(meta, default=_json_default, allow_nan=True)
        return dict(meta)
    except (TypeError, ValueError):
        return {str(k): repr(v) for k, v in dict(meta).items()}


def _failed(model, spec: RunSpec, reason: str, wall: float, responses=None, meta=None):
    return RunRecord(spec.key, model.name, model.version, dict(spec.params), spec.seed, "failed",
                     reason, dict(responses or {}), wall, None, dict(meta or {}))


def evaluate_run(model, spec: RunSpec) -> RunRecord:
    """Evaluate one run and return its record; never raises for a failing model.

    A run fails when ``evaluate`` raises (reason: exception type and message; the traceback goes
    into ``meta["traceback"]``), returns responses that are missing or not finite, or a curve
    that is not an (n, 2) array.
    """
    t0 = time.perf_counter()
    try:
        result = model.evaluate(dict(spec.params), spec.seed)
    except Exception as exc:  # the study goes on; KeyboardInterrupt/SystemExit propagate
        wall = time.perf_counter() - t0
        tb = traceback.format_exc(limit=-8)
        return _failed(model, spec, f"{type(exc).__name__}: {exc}", wall, meta={"traceback": tb})
    wall = time.perf_counter() - t0
    try:
        responses = {str(k): float(v) for k, v in dict(result.responses).items()}
        meta = _jsonable(getattr(result, "meta", None) or {})
        curve = getattr(result, "curve", None)
    except (AttributeError, TypeError, ValueError) as exc:
        return _failed(model, spec, f"malformed model result: {exc}", wall)
    missing = [r for r in model.response_names if r not in responses]
    if missing:
        return _failed(model, spec, f"missing response(s): {', '.join(missing)}", wall,
                       responses, meta)
    bad = {k: v for k, v in responses.items() if not np.isfinite(v)}
    if bad:
        text = ", ".join(f"{k}={v}" for k, v in bad.items())
        return _failed(model, spec, f"non-finite response(s): {text}", wall, responses, meta)
    try:
        return RunRecord(spec.key, model.name, model.version, dict(spec.params), spec.seed, "ok",
                         "", responses, wall, curve, meta)
    except ValueError as exc:  # malformed curve
        return _failed(model, spec, str(exc), wall, responses, meta)


# -- worker side ------------------------------------------------------------------------------
_WORKER: dict = {}


def _watch_parent(ppid: int, interval: float = 0.25) -> None:
    while True:
        time.sleep(interval)
        if os.getppid() != ppid:  # the calling process died: a killed study leaves no orphans
            os._exit(3)


def _worker_init(model_bytes: bytes, store: RunStore | None, threads: int | None) -> None:
    # Ctrl-C is the calling process's business: it stops the pool and terminates the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    numba = sys.modules.get("numba")  # imported already when spawn's main module imports it
    if threads:
        os.environ["OMP_NUM_THREADS"] = str(threads)
        if numba is None:
            os.environ["NUMBA_NUM_THREADS"] = str(threads)
        # else: numba fixed its thread count at import, and changing the variable now would
        # make its next compilation (a cold cache) fail with "Cannot set NUMBA_NUM_THREADS to a
        # different value once the threads have been launched"; set_num_threads limits it below
    os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
    _WORKER["model"] = pickle.loads(model_bytes)
    numba = sys.modules.get("numba")
    if threads and numba is not None:
        try:
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        except (AttributeError, ValueError):
            pass
    _WORKER["store"] = store
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()


def _run_and_store(model, store: RunStore | None, spec: RunSpec) -> RunRecord:
    """Evaluate; if ``store`` is given write the record there and return it without its curve."""
    record = evaluate_run(model, spec)
    if store is None:
        return record
    store.put(record)
    return dataclasses.replace(record, curve=None)


def _worker_run(spec: RunSpec) -> RunRecord:
    return _run_and_store(_WORKER["model"], _WORKER["store"], spec)


# -- backends: each yields (finished record, whether it is already in the store) ---------------
def _serial(model, store, todo, opts):
    for spec in todo:
        yield evaluate_run(model, spec), False


def _local(model, store, todo, opts):
    workers = opts["workers"]
    ctx = multiprocessing.get_context(opts["mp_context"])
    on_worker = opts["write_on_worker"]
    initargs = (pickle.dumps(model), store if on_worker else None, opts["threads"])
    pending = list(reversed(todo))  # pop() from the end keeps design order
    barren = 0  # consecutive pools that broke before finishing any run
    while pending:
        if barren >= 3:
            raise RuntimeError(
                "local worker processes died 3 times before finishing any run; if the calling "
                "script has no `if __name__ == '__main__':` guard, add one (spawned workers "
                "re-import it); otherwise run backend='serial' to see the error"
            )
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init,
                                   initargs=initargs)
        running = {}
        broken = False
        finished = 0
        try:
            while (pending or running) and not broken:
                # at most `workers` in flight, so a dead worker's runs are exactly these
                while pending and len(running) < workers:
                    spec = pending.pop()
                    running[pool.submit(_worker_run, spec)] = spec
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    spec = running.pop(fut)
                    try:
                        record = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        yield _failed(model, spec, _DIED, float("nan")), False
                    else:
                        finished += 1
                        yield record, on_worker
        except BaseException:  # Ctrl-C, or the caller stopped: do not wait for runs in flight
            _stop_pool(pool)
            raise
        pool.shutdown(wait=True)
        barren = barren + 1 if broken and not finished else 0
        if broken:  # the others that were running in the dead pool
            for spec in running.values():
                yield _failed(model, spec, _DIED, float("nan")), False


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel queued runs and terminate the workers; runs in flight are lost, not half-stored."""
    procs = list(getattr(pool, "_processes", {}).values())  # no public handle on the workers
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(5)


_DIED = ("worker process died while this run was in flight (crash, out of memory or killed); "
         "another run in flight at the same moment may be the cause; retry_failed=True reruns it")


def _dask(model, store, todo, opts):
    from distributed import Client, LocalCluster, as_completed

    client, cluster = opts["client"], None
    if client is None:
        if opts["address"]:
            client = Client(opts["address"])
        else:
            env = {"NUMBA_THREADING_LAYER": "omp"}
            if opts["threads"]:
                env.update(NUMBA_NUM_THREADS=str(opts["threads"]),
                           OMP_NUM_THREADS=str(opts["threads"]))
            cluster = LocalCluster(n_workers=opts["workers"], threads_per_worker=1,
                                   processes=True, dashboard_address=None, env=env)
            client = Client(cluster)
        own = True
    else:
        own = False
    try:
        wstore = store if opts["write_on_worker"] else None
        [mfut] = client.scatter([model], broadcast=True)
        futs = {client.submit(_run_and_store, mfut, wstore, spec, pure=False): spec
                for spec in todo}
        for fut in as_completed(futs):
            spec = futs[fut]
            try:
                record = fut.result()
            except Exception as exc:  # e.g. KilledWorker: the run killed its worker repeatedly
                reason = f"dask: {type(exc).__name__}: {exc}"
                yield _failed(model, spec, reason, float("nan")), False
            else:
                yield record, wstore is not None
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


_BACKEND_FUNCS = {"serial": _serial, "local": _local, "dask": _dask}


def available_cores() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def run_design(model, design: Design, store, *, seeds=0, independent: bool = False,
               point_seeds=None, backend: str = "local", workers: int | None = None,
               address: str | None = None,
               client=None, threads_per_worker: int | None = None, retry_failed: bool = False,
               write_on_worker: bool | None = None, mp_context: str = "spawn",
               progress: bool = True) -> pd.DataFrame:
    """Run every point of ``design`` (times each replicate seed), reusing stored runs.

    Parameters
    ----------
    model : Model
        Must be picklable for the ``local`` and ``dask`` backends.
    design : Design
    store : RunStore or path
        A path opens (or creates) a :class:`~cohesion_sa.store.DirectoryStore`.
    seeds : int or sequence of int
        One seed per replicate, shared by all points (see the module docstring).
    independent : bool
        Give every (point, replicate) its own derived seed instead.
    point_seeds : sequence of int, optional
        One seed per point instead of ``seeds`` (one run per point; see :func:`plan_runs`).
    backend : {"local", "serial", "dask"}
    workers : int, optional
        Worker processes (``local``; ``dask`` LocalCluster). Default: every available core.
    address, client
        Dask scheduler address, or an existing ``distributed.Client`` (``backend="dask"``).
    threads_per_worker : int, optional
        numba/OpenMP threads per worker process; default ``max(1, cores // workers)``.
    retry_failed : bool
        Recompute runs stored as failed (otherwise they are reused as failed rows).
    write_on_worker : bool, optional
        Workers write their own records (default: when the store is shared, i.e. on disk);
        otherwise records travel back and are written here.
    mp_context : str
        multiprocessing start method of the local workers.
    progress : bool
        Show a tqdm progress bar with ETA on stderr.

    Returns
    -------
    DataFrame
        One row per run in design order (point, then replicate): ``point``, ``replicate``, the
        parameter columns (varied, then fixed), the response columns, ``status``, ``reason``,
        ``seed``, ``key``, ``wall_time``, ``model``, ``version`` and ``cached`` (True where the
        run was reused from the store).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}; allowed: {', '.join(BACKENDS)}")
    store = open_store(store)
    cores = available_cores()
    workers = cores if workers is None else _check_int("workers", workers, 1)
    if threads_per_worker is not None:
        threads_per_worker = _check_int("threads_per_worker", threads_per_worker, 1)
    elif backend != "serial":
        threads_per_worker = max(1, cores // workers)
    if write_on_worker is None:
        write_on_worker = store.shared
    if backend != "serial" and write_on_worker and not store.shared:
        raise ValueError(f"write_on_worker=True needs a shared store; {store!r} is in memory")
    if backend != "dask" and (address is not None or client is not None):
        raise ValueError(f"address/client are Dask options; backend={backend!r}")

    specs = plan_runs(model, design, seeds, independent=independent, point_seeds=point_seeds)
    statuses = store.status_of(dict.fromkeys(s.key for s in specs))
    todo_keys = {k for k, st in statuses.items()
                 if st == "missing" or (retry_failed and st == "failed")}
    todo, seen = [], set()
    for s in specs:
        if s.key in todo_keys and s.key not in seen:
            todo.append(s)
            seen.add(s.key)

    new: dict[str, RunRecord] = {}
    if todo:
        opts = {"workers": workers, "threads": threads_per_worker, "mp_context": mp_context,
                "write_on_worker": write_on_worker if backend != "serial" else False,
                "address": address, "client": client}
        from tqdm.auto import tqdm

        cached = len(statuses) - len(todo)
        bar = tqdm(total=len(todo), desc=f"{model.name} runs", unit="run", disable=not progress,
                   file=sys.stderr, dynamic_ncols=True)
        bar.set_postfix(cached=cached, failed=0)
        n_failed = 0
        try:
            for record, written in _BACKEND_FUNCS[backend](model, store, todo, opts):
                if not written:  # computed here, travelled back, or a failure seen only here
                    store.put(record)
                new[record.key] = dataclasses.replace(record, curve=None)
                n_failed += not record.ok
                bar.set_postfix(cached=cached, failed=n_failed, refresh=False)
                bar.update()
        finally:
            bar.close()
    return _design_frame(model, specs, store, new)


def design_frame(model, design: Design, store, seeds=0, *,
                 independent: bool = False) -> pd.DataFrame:
    """The table :func:`run_design` would return, from the store alone; computes nothing.

    Runs not stored yet are rows with ``status = "missing"`` and NaN responses, so an analysis
    can look at a study while it is still running.
    """
    specs = plan_runs(model, design, seeds, independent=independent)
    return _design_frame(model, specs, open_store(store), {}, allow_missing=True)


def _design_frame(model, specs, store: RunStore, new: Mapping[str, RunRecord],
                  allow_missing: bool = False) -> pd.DataFrame:
    import pandas as pd

    rows = []
    records: dict[str, RunRecord | None] = {}
    for s in specs:
        if s.key not in records:
            rec = new.get(s.key) or store.get(s.key, curve=False)
            if rec is None and not allow_missing:  # only if runs are deleted concurrently
                raise RuntimeError(f"run {s.key} is neither stored nor computed")
            records[s.key] = rec
        rows.append((s, records[s.key]))
    pnames = list(dict.fromkeys(n for s in specs for n in s.params))
    rnames = list(dict.fromkeys([*model.response_names,
                                 *(n for _, r in rows if r is not None for n in r.responses)]))
    cols: dict[str, list] = {c: [] for c in ("point", "replicate", *pnames, *rnames,
                                             *META_COLUMNS, "cached")}
    missing = {"status": "missing", "reason": "", "wall_time": float("nan"),
               "model": model.name, "version": model.version}
    for s, r in rows:
        cols["point"].append(s.point)
        cols["replicate"].append(s.replicate)
        for p in pnames:
            cols[p].append(float(s.params[p]))
        for q in rnames:
            cols[q].append(float("nan") if r is None else float(r.responses.get(q, np.nan)))
        for c in META_COLUMNS:
            if c in ("seed", "key"):
                cols[c].append(getattr(s, c))
            else:
                cols[c].append(missing[c] if r is None else getattr(r, c))
        cols["cached"].append(r is not None and s.key not in new)
    frame = pd.DataFrame(cols)
    return frame.astype({"point": "int64", "replicate": "int64", "seed": "int64",
                         "wall_time": float, "cached": bool})


def design_status(model, design: Design, store, seeds=0, *, independent: bool = False) -> dict:
    """Counts of the design's runs: ``total``, ``done`` (ok), ``failed`` and ``missing``."""
    store = open_store(store)
    specs = plan_runs(model, design, seeds, independent=independent)
    st = store.status_of(dict.fromkeys(s.key for s in specs))
    counts = {"ok": 0, "failed": 0, "missing": 0}
    for s in specs:
        counts[st[s.key]] += 1
    return {"total": len(specs), "done": counts["ok"], "failed": counts["failed"],
            "missing": counts["missing"]}
