"""Execution: backends agree, cache hits, failure rows, seeds, dead workers, kill -9 and resume."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _exec_models import Counting, Flaky, Noisy, Suicidal, exact

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami
from cohesion_sa.execution import (
    design_frame,
    design_status,
    plan_runs,
    replicate_seeds,
    run_design,
)
from cohesion_sa.models import Delayed, make_model
from cohesion_sa.store import DirectoryStore, MemoryStore

HERE = Path(__file__).parent
SPACE = Ishigami().space()
# columns that must agree between backends (wall_time and `cached` legitimately differ)
SAME = ["point", "replicate", "x1", "x2", "x3", "y", "status", "reason", "seed", "key"]


def _exact(frame):
    return np.array([exact(r) for r in frame[["x1", "x2", "x3"]].to_dict("records")])


def test_serial_and_local_processes_give_the_same_table(tmp_path):
    d = designs.lhs(SPACE, 12, seed=2)
    model = Noisy()
    serial = run_design(model, d, MemoryStore(), seeds=[4, 5], backend="serial", progress=False)
    local = run_design(model, d, tmp_path / "s", seeds=[4, 5], backend="local", workers=2,
                       progress=False)
    pd.testing.assert_frame_equal(serial[SAME], local[SAME])
    assert len(local) == 24 and (local.status == "ok").all()
    # seed-dependent responses: the noise is exactly default_rng(seed).normal()
    noise = {s: np.random.default_rng(s).normal() for s in (4, 5)}
    np.testing.assert_allclose(local.y - _exact(local), local.seed.map(noise), rtol=0, atol=1e-12)
    # 2 cores, 2 workers: each worker process was given 1 numba/OpenMP thread
    recs = list(DirectoryStore(tmp_path / "s").records())
    assert {r.meta["threads"] for r in recs} == {"1"}


def test_cache_hits_compute_only_missing_runs(tmp_path):
    model = Counting()
    d = designs.lhs(SPACE, 10, seed=1)
    store = DirectoryStore(tmp_path / "s")
    first = run_design(model, d, store, backend="serial", progress=False)
    assert len(model.calls) == 10 and not first.cached.any()
    np.testing.assert_array_equal(first.y, _exact(first))  # same expression, bit-identical
    np.testing.assert_array_equal(store.curve(first.key[3])[:, 1],
                                  first.y[3] * np.linspace(0, 1, 5))
    again = run_design(model, d, store, backend="serial", progress=False)
    assert len(model.calls) == 10 and again.cached.all()
    pd.testing.assert_frame_equal(first[SAME], again[SAME])
    bigger = d.concat(designs.lhs(SPACE, 4, seed=9))
    partial = design_frame(model, bigger, store)  # reads the store, computes nothing
    assert len(model.calls) == 10
    assert list(partial.status) == ["ok"] * 10 + ["missing"] * 4
    np.testing.assert_array_equal(partial.y[:10], first.y)
    assert partial.y[10:].isna().all() and list(partial.cached) == [True] * 10 + [False] * 4
    grown = run_design(model, bigger, store, backend="serial", progress=False)
    assert len(model.calls) == 14 and grown.cached.sum() == 10
    assert design_status(model, bigger, store) == {"total": 14, "done": 14, "failed": 0,
                                                   "missing": 0}
    # a duplicated design point is computed once and fills both rows
    dup = designs.given(SPACE, np.vstack([d.X[:1], d.X[:1], [[0.1, 0.2, 0.3]]]))
    rows = run_design(model, dup, store, backend="serial", progress=False)
    assert len(model.calls) == 15 and rows.key[0] == rows.key[1]


def test_failures_are_stored_with_reasons_and_retried_only_on_request(tmp_path):
    # 16 points on a grid of x1 so every failure branch of Flaky is hit
    x1 = np.linspace(-3.0, 3.0, 16)
    d = designs.given(SPACE, np.column_stack([x1, np.full(16, 0.3), np.full(16, -0.7)]))
    store = DirectoryStore(tmp_path / "s")
    frame = run_design(Flaky(), d, store, backend="local", workers=2, progress=False)
    expect = np.where(x1 < -2, "raise", np.where(x1 < -1, "nan", np.where(x1 < -0.5, "miss", "ok")))
    assert set(expect) == {"raise", "nan", "miss", "ok"}
    assert list(frame.status) == ["ok" if e == "ok" else "failed" for e in expect]
    reasons = frame.reason.to_numpy()
    assert all(r.startswith("RuntimeError: DEM unstable: lost particle")
               for r in reasons[expect == "raise"])
    assert all(r == "non-finite response(s): y=nan" for r in reasons[expect == "nan"])
    assert all(r == "missing response(s): y" for r in reasons[expect == "miss"])
    assert (reasons[expect == "ok"] == "").all()
    ok = frame.status == "ok"
    np.testing.assert_array_equal(frame.y[ok], _exact(frame[ok]))
    assert frame.y[~ok].isna().all()
    assert "Traceback" in store.get(frame.key[0]).meta["traceback"]
    n_failed = int((~ok).sum())
    assert design_status(Flaky(), d, store) == {"total": 16, "done": 16 - n_failed,
                                                "failed": n_failed, "missing": 0}
    # failed runs are reused as failed rows unless retry_failed=True, which recomputes only them
    again = run_design(Flaky(), d, store, backend="serial", progress=False)
    assert again.cached.all() and list(again.status) == list(frame.status)
    retried = run_design(Flaky(), d, store, backend="serial", retry_failed=True, progress=False)
    assert list(retried.cached) == list(ok)


def test_seed_assignment_is_explicit_and_reproducible():
    d = designs.lhs(SPACE, 5, seed=0)
    m = Noisy()
    common = plan_runs(m, d, 7)
    assert [s.seed for s in common] == [7] * 5  # common random numbers by default
    reps = plan_runs(m, d, replicate_seeds(3, 2))
    assert [(s.point, s.replicate, s.seed) for s in reps] == [
        (i, k, 3 + k) for i in range(5) for k in range(2)]
    indep = plan_runs(m, d, [3, 4], independent=True)
    assert len({s.seed for s in indep}) == 10
    assert [s.seed for s in indep] == [s.seed for s in plan_runs(m, d, [3, 4], independent=True)]
    assert len({s.key for s in reps}) == 10
    a = run_design(m, d, MemoryStore(), seeds=[3, 4], independent=True, backend="serial",
                   progress=False)
    b = run_design(m, d, MemoryStore(), seeds=[3, 4], independent=True, backend="serial",
                   progress=False)
    np.testing.assert_array_equal(a.y, b.y)


def test_point_seeds_give_each_point_its_own_seed_with_the_usual_keys():
    d = designs.lhs(SPACE, 6, seed=1)
    m = Noisy()
    per_point = plan_runs(m, d, point_seeds=[0, 1, 2, 0, 1, 2])
    assert [(s.point, s.replicate, s.seed) for s in per_point] == [
        (i, 0, i % 3) for i in range(6)]
    # a run keeps the key it has when its point is run alone with that seed
    for s in (0, 1, 2):
        sub = d.subset([i for i in range(6) if i % 3 == s])
        assert [r.key for r in plan_runs(m, sub, s)] == [
            r.key for r in per_point if r.seed == s]
    frame = run_design(m, d, MemoryStore(), point_seeds=[5] * 6, backend="serial",
                       progress=False)
    assert list(frame.seed) == [5] * 6
    with pytest.raises(ValueError, match="3 seeds for 6 points"):
        plan_runs(m, d, point_seeds=[0, 1, 2])
    with pytest.raises(ValueError, match="exclude each other"):
        plan_runs(m, d, point_seeds=[0] * 6, independent=True)
    with pytest.raises(ValueError, match=r"rows=\[7\]"):
        d.subset([7])


@pytest.mark.parametrize("kwargs, match", [
    ({"backend": "gpu"}, "backend='gpu'; allowed: serial, local, dask"),
    ({"workers": 0}, "workers=0; need an integer >= 1"),
    ({"seeds": -1}, r"seeds\[0\]=-1; need an integer >= 0"),
    ({"seeds": [1, 1]}, "must be distinct"),
    ({"seeds": "1"}, "need an int or a non-empty sequence"),
    ({"address": "tcp://x:1"}, "address/client are Dask options"),
    ({"backend": "local", "store": MemoryStore(), "write_on_worker": True}, "needs a shared"),
])
def test_bad_arguments_are_refused(kwargs, match, tmp_path):
    store = kwargs.pop("store", tmp_path / "s")
    with pytest.raises(ValueError, match=match):
        run_design(Noisy(), designs.lhs(SPACE, 2), store, progress=False, **kwargs)


def test_a_worker_that_dies_fails_its_run_and_the_design_goes_on(tmp_path):
    # one worker: the run in flight when the process died is exactly the culprit
    x1 = np.array([-1.0, 3.0, 0.5, 1.0])
    d = designs.given(SPACE, np.column_stack([x1, np.zeros(4), np.zeros(4)]))
    store = DirectoryStore(tmp_path / "s")
    frame = run_design(Suicidal(), d, store, backend="local", workers=1, progress=False)
    assert list(frame.status) == ["ok", "failed", "ok", "ok"]
    assert frame.reason[1].startswith("worker process died")
    # the failure is stored like any other: reused, not rerun, unless asked
    assert store.get(frame.key[1]).reason == frame.reason[1]
    again = run_design(Suicidal(), d, store, backend="serial", progress=False)
    assert again.cached.all() and list(again.status) == list(frame.status)


def test_dask_local_cluster_gives_the_same_table_as_local_processes(tmp_path):
    pytest.importorskip("distributed")
    model = make_model("ishigami")
    d = designs.sobol_points(SPACE, 16, seed=3)
    local = run_design(model, d, tmp_path / "a", backend="local", workers=2, progress=False)
    dask = run_design(model, d, tmp_path / "b", backend="dask", workers=2, progress=False)
    pd.testing.assert_frame_equal(local[SAME], dask[SAME])
    assert not dask.cached.any() and (dask.status == "ok").all()
    # the workers wrote every run, curves absent, identical records in both stores
    a, b = DirectoryStore(tmp_path / "a"), DirectoryStore(tmp_path / "b")
    assert a.keys() == b.keys() and len(a) == 16


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"  # a zombie is dead
    except FileNotFoundError:
        return False


def _log(path):
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _pkey(params):
    return tuple(round(params[n], 9) for n in ("x1", "x2", "x3"))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc, sends SIGKILL")
def test_resume_after_kill_minus_9_loses_nothing_and_recomputes_nothing(tmp_path):
    store_dir, log1, log2 = tmp_path / "store", tmp_path / "calls1.jsonl", tmp_path / "calls2.jsonl"
    driver = [sys.executable, str(HERE / "_crash_driver.py"), str(store_dir)]
    proc = subprocess.Popen([*driver, str(log1), "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (store_dir / "runs").is_dir() or len(DirectoryStore(store_dir)) < 6:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "driver made no progress"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    # the workers notice that their parent died and exit (watchdog polls every 0.25 s)
    pids = {e["pid"] for e in _log(log1)}
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in pids):
        assert time.monotonic() < deadline, "orphaned worker processes"
        time.sleep(0.05)

    store = DirectoryStore(store_dir)
    before = {r.key: r for r in store.records()}
    assert 6 <= len(before) < 20, "the kill should land mid-design"
    for r in before.values():  # every stored run is complete and correct
        assert r.status == "ok" and r.responses["y"] == exact(r.params)
    finished = [_pkey(e["params"]) for e in _log(log1)]
    stored = {_pkey(r.params) for r in before.values()}
    # at most one evaluation per worker (2) finished but was not yet stored when the kill hit
    assert len(set(finished) - stored) <= 2

    out = subprocess.run([*driver, str(log2), "2"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    recomputed = [_pkey(e["params"]) for e in _log(log2)]
    assert len(recomputed) == len(set(recomputed)) == 20 - len(before)
    assert not set(recomputed) & stored, "a run stored before the kill was recomputed"
    assert out.stdout.split() == ["done", "20", "computed", str(20 - len(before))]
    after = DirectoryStore(store_dir)
    assert len(after) == 20 and all(r.ok for r in after.records())
    for k, r in before.items():  # the runs from before the kill are untouched
        assert after.get(k).responses == r.responses


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="sends SIGINT")
def test_ctrl_c_stops_at_once_without_waiting_for_runs_in_flight(tmp_path):
    out = subprocess.run([sys.executable, str(HERE / "_interrupt_driver.py"), str(tmp_path / "s")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("interrupted"), out.stdout
    seconds = float(out.stdout.split()[1])
    # SIGINT 1 s into 5 s runs; they are abandoned, so the caller is back well before they could
    # have finished (terminating the workers < 2.5 s on a loaded 2-core machine)
    assert seconds < 2.5, out.stdout
    assert len(DirectoryStore(tmp_path / "s")) == 0  # nothing half-stored


def test_progress_bar_reports_counts_and_rate(capsys):
    d = designs.lhs(SPACE, 5, seed=0)
    store = MemoryStore()
    run_design(Counting(), d.concat(designs.lhs(SPACE, 1, seed=1)), store,
               backend="serial", progress=True)
    err = capsys.readouterr().err
    assert "6/6" in err and "cached=0" in err and "run/s" in err
    run_design(Counting(), d.concat(designs.lhs(SPACE, 3, seed=2)), store, backend="serial",
               progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err and "cached=5" in err  # only the missing runs are counted


def test_delayed_model_sleeps_and_delegates():
    m = Delayed(0.05, "ishigami")
    t0 = time.perf_counter()
    res = m.evaluate({"x1": 0.1, "x2": 0.2, "x3": 0.3}, 0)
    assert time.perf_counter() - t0 >= 0.05
    assert res.responses["y"] == exact({"x1": 0.1, "x2": 0.2, "x3": 0.3})
    assert m.config()["inner"]["name"] == "ishigami" and m.response_names == ("y",)
    with pytest.raises(ValueError, match="seconds=-1"):
        Delayed(-1)
