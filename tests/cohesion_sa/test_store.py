"""Run stores: keys, round trips, failure records, atomic writes, concurrent writers."""

import json
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
import pytest

from cohesion_sa import store as store_mod
from cohesion_sa.store import DirectoryStore, MemoryStore, RunRecord, run_key

PARAMS = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}


def _record(key_seed=0, status="ok", curve=True, **params):
    p = {**PARAMS, **params}
    key = run_key("m", "1", {"c": 1}, p, key_seed)
    if status == "ok":
        c = np.column_stack([np.linspace(0, 2, 7), np.sin(np.arange(7.0))]) if curve else None
        return RunRecord(key, "m", "1", p, key_seed, "ok", "",
                         {"F_max": 1.0 / 3.0, "energy": 2e-3}, 0.25, c, {"steps": 10})
    return RunRecord(key, "m", "1", p, key_seed, "failed", "RuntimeError: boom",
                     {"F_max": float("nan")}, 0.5)


def test_run_key_rounds_noise_but_separates_real_differences():
    k = run_key("m", "1", {"c": 1}, PARAMS, 0)
    assert len(k) == 64
    # the same point written differently: key order, 10**9.0 from a log10 design, 1 ulp of noise
    same = {"TSL": 500.0, "TS": 10 ** 9.0, "NSL": 500.0 * (1 + 2e-16), "NS": 1e9, "YM": 40}
    assert run_key("m", "1", {"c": 1}, same, 0) == k
    # 12 significant digits are kept: a relative change of 1e-10 is a different run
    assert run_key("m", "1", {"c": 1}, {**PARAMS, "NSL": 500.0 * (1 + 1e-10)}, 0) != k
    assert run_key("m", "1", {"c": 1}, {**PARAMS, "YM": -0.0}, 0) == run_key(
        "m", "1", {"c": 1}, {**PARAMS, "YM": 0.0}, 0)
    for other in (run_key("m", "2", {"c": 1}, PARAMS, 0), run_key("n", "1", {"c": 1}, PARAMS, 0),
                  run_key("m", "1", {"c": 2}, PARAMS, 0), run_key("m", "1", {"c": 1}, PARAMS, 1),
                  run_key("m", "1", {"c": 1}, {**PARAMS, "f_ac": 0.05}, 0)):
        assert other != k
    with pytest.raises(ValueError, match="not finite"):
        run_key("m", "1", {}, {"x": float("nan")}, 0)
    with pytest.raises(ValueError, match="seed"):
        run_key("m", "1", {}, {"x": 1.0}, True)


@pytest.fixture(params=["memory", "directory"])
def any_store(request, tmp_path):
    return MemoryStore() if request.param == "memory" else DirectoryStore(tmp_path / "s")


def test_round_trip_of_ok_and_failed_records(any_store, tmp_path):
    ok, bad, nocurve = _record(0), _record(1, "failed"), _record(2, curve=False)
    for r in (ok, bad, nocurve):
        any_store.put(r)
    assert len(any_store) == 3 and ok.key in any_store and "0" * 64 not in any_store
    got = any_store.get(ok.key)
    # exact equality: JSON floats round-trip exactly (repr) and the curve is stored as float64
    assert got.responses == ok.responses and got.params == ok.params
    np.testing.assert_array_equal(got.curve, ok.curve)
    assert got.meta == {"steps": 10} and got.wall_time == 0.25
    assert any_store.get(nocurve.key).curve is None
    gbad = any_store.get(bad.key)
    assert gbad.status == "failed" and gbad.reason == "RuntimeError: boom"
    assert math.isnan(gbad.responses["F_max"])
    assert any_store.status_of([ok.key, bad.key, "f" * 64]) == {
        ok.key: "ok", bad.key: "failed", "f" * 64: "missing"}

    frame = any_store.to_frame()
    assert list(frame.columns) == [*PARAMS, "F_max", "energy", *store_mod.META_COLUMNS]
    assert frame["seed"].dtype == np.int64 and len(frame) == 3
    row = frame.set_index("key").loc[bad.key]
    assert row["status"] == "failed" and np.isnan(row["F_max"]) and np.isnan(row["energy"])
    back = pd.read_parquet(any_store.to_parquet(tmp_path / "out" / "runs.parquet"))
    pd.testing.assert_frame_equal(back.sort_values("key").reset_index(drop=True),
                                  frame.sort_values("key").reset_index(drop=True),
                                  check_dtype=False)
    any_store.discard(ok.key)
    assert ok.key not in any_store and len(any_store) == 2


def test_directory_store_persists_and_refuses_foreign_directories(tmp_path):
    s = DirectoryStore(tmp_path / "runs")
    s.put(_record(0))
    again = DirectoryStore(tmp_path / "runs")
    np.testing.assert_array_equal(again.get(_record(0).key).curve, _record(0).curve)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="not a run store"):
        DirectoryStore(tmp_path / "other")
    (tmp_path / "runs" / "store.json").write_text(json.dumps({"format": "x", "version": 9}))
    with pytest.raises(ValueError, match="is not a version-1 run store"):
        DirectoryStore(tmp_path / "runs")


def test_record_validation():
    with pytest.raises(ValueError, match="status 'done'"):
        RunRecord("k", "m", "1", {}, 0, "done")
    with pytest.raises(ValueError, match="needs a reason"):
        RunRecord("k", "m", "1", {}, 0, "failed")
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        RunRecord("k", "m", "1", {}, 0, "ok", curve=np.zeros(3))


def test_interrupted_write_leaves_no_record(tmp_path, monkeypatch):
    """A writer that dies at the commit point (the record's os.replace) leaves the run absent."""
    s = DirectoryStore(tmp_path / "s")
    rec = _record(0)
    real_replace = os.replace

    def dying_replace(src, dst):
        if str(dst).endswith(".json"):
            raise KeyboardInterrupt  # stands in for a kill between fsync and rename
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", dying_replace)
    with pytest.raises(KeyboardInterrupt):
        s.put(rec)
    monkeypatch.setattr(os, "replace", real_replace)
    assert rec.key not in s and s.keys() == [] and s.get(rec.key) is None
    # a stale temporary file from a SIGKILL-ed writer is invisible and cleaned on request
    (s.root / "runs" / rec.key[:2] / f".tmp-abc{rec.key}.json").write_text("{partial")
    assert s.keys() == [] and s.clean() == 1
    s.put(rec)  # the retried run goes in normally
    assert s.keys() == [rec.key]


def _writer(root, worker, n):
    """Write n records; keys 0..n/2 are shared with the other worker (same content)."""
    s = DirectoryStore(root)
    for i in range(n):
        seed = i if i < n // 2 else 1000 * (worker + 1) + i
        s.put(_record(seed))
    return n


def test_concurrent_writers_do_not_corrupt(tmp_path):
    root = str(tmp_path / "shared")
    DirectoryStore(root)
    n = 60
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx) as pool:
        assert list(pool.map(_writer, [root, root], [0, 1], [n, n])) == [n, n]
    s = DirectoryStore(root)
    expected = {_record(i).key for i in range(n // 2)}
    expected |= {_record(1000 * (w + 1) + i).key for w in (0, 1) for i in range(n // 2, n)}
    assert set(s.keys()) == expected and len(expected) == 2 * n - n // 2
    for rec in s.records(curve=True):  # every file parses and holds exactly what was written
        ref = _record(rec.seed)
        assert rec.key == ref.key and rec.responses == ref.responses
        np.testing.assert_array_equal(rec.curve, ref.curve)
    assert not list(s.root.rglob(".tmp-*"))
