"""Checks of studies/benchmark_dem.py's paired thread timing: a simulation switched between one
and two threads does the same work as one left on one thread (so a pair's two runs time the same
steps), and the record holds one ratio per pair, refusing an empty one by name."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "studies" / "benchmark_dem.py"
spec = importlib.util.spec_from_file_location("benchmark_dem", SCRIPT)
bd = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bd)


def test_switching_threads_leaves_the_run_as_on_one_thread():
    """300 steps of the N2000 case with the thread count switched every 50 steps against the
    same 300 on one thread: positions within 1e-15 m (seen: 7e-18; the particles are ~1 mm, so
    this is the last bits of a double) and forces within 1e-9 of the largest (seen: 5e-12) --
    the two-thread chunks sum each particle's bonds and contacts in another order, nothing
    more."""
    one, switched = bd.build(2000, 1), bd.build(2000, 2)
    for i in range(6):
        switched.threads = 1 + i % 2
        one.step(50)
        switched.step(50)
    assert one.step_count == switched.step_count == 300
    np.testing.assert_allclose(switched.particles.positions, one.particles.positions,
                               rtol=0, atol=1e-15)
    f1 = one.particle_forces()
    np.testing.assert_allclose(switched.particle_forces(), f1, rtol=0,
                               atol=1e-9 * np.abs(f1).max())


def test_paired_threads_gives_one_ratio_per_pair():
    out = bd.paired_threads(2000, steps=20, warmup=5, pairs=3)
    assert out["case"] == "paired_threads_N2000" and out["pairs"] == 3
    one, two = out["one_thread_particle_steps_per_s"], out["two_thread_particle_steps_per_s"]
    assert len(one) == len(two) == 3 and min(one + two) > 0
    np.testing.assert_allclose(out["ratio_per_pair"], np.divide(two, one), rtol=1e-12)
    assert out["ratio_median"] == pytest.approx(float(np.median(out["ratio_per_pair"])))
    with pytest.raises(ValueError, match="pairs = 0"):
        bd.paired_threads(2000, steps=20, warmup=5, pairs=0)
