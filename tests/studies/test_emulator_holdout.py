"""Checks of studies/emulator_holdout.py: the scores (against hand-computed values) and the
drawn points (the blind check's ranges, the seed)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

STUDIES = Path(__file__).resolve().parents[2] / "studies"
sys.path.insert(0, str(STUDIES))
spec = importlib.util.spec_from_file_location("emulator_holdout", STUDIES / "emulator_holdout.py")
eh = importlib.util.module_from_spec(spec)
spec.loader.exec_module(eh)


def test_score_by_hand():
    pred = np.array([1.0, 2.0, 3.0, np.nan])
    dem = np.array([0.5, 2.5, 3.0, 1.0])
    sd = np.array([0.1, 0.1, 0.1, 0.1])
    s = eh.score(pred, sd, dem, rep_sd=0.5, m=4)
    z = np.array([1.0, -1.0, 0.0])  # the NaN point left out
    assert s["points"] == 3
    assert s["bias"] == pytest.approx(0.0)
    assert s["rms_z"] == pytest.approx(math.sqrt(np.mean(z**2)))
    # mean z² = 2/3, less the DEM mean's own 1/m = 1/4
    assert s["excess"] == pytest.approx(math.sqrt(2 / 3 - 1 / 4))
    # 2 se = 2 sqrt(0.01 + 0.25/4) = 0.539: |0.5| in, |0.5| in, 0 in
    assert s["cover"] == pytest.approx(1.0)
    s = eh.score(pred, sd, dem, rep_sd=0.5, m=1)  # 2 se = 2 sqrt(0.26) = 1.02: all in
    assert s["excess"] == pytest.approx(0.0)  # mean z² 2/3 below the noise's 1: floored


def test_score_counts_points_outside():
    pred = np.array([0.0, 0.0])
    dem = np.array([1.0, 0.05])
    s = eh.score(pred, np.zeros(2), dem, rep_sd=0.1, m=1)  # 2 se = 0.2
    assert s["cover"] == pytest.approx(0.5)
    assert s["bias"] == pytest.approx(-(10.0 + 0.5) / 2)


def test_points_drawn_as_the_blind_check():
    from cohesion_sa.gap.pipeline import calibration_space

    pts = eh.draw_points("weibull", 30, seed=3)
    assert pts == eh.draw_points("weibull", 30, seed=3)
    assert pts != eh.draw_points("weibull", 30, seed=4)
    space = calibration_space()
    lo, hi = eh.MAGNITUDES["weibull"]
    for p in pts:
        assert lo <= p["weibull_cov"] <= hi
        X = np.array([[p[n] for n in space.names]])
        u = space.to_unit(space.to_design(X))[0]
        assert np.all(u >= eh.CENTRAL[0] - 1e-12) and np.all(u <= eh.CENTRAL[1] + 1e-12)


def test_bad_input_named():
    with pytest.raises(ValueError, match="effect = 'rolling'"):
        eh.draw_points("rolling", 5, 0)
    with pytest.raises(ValueError, match="points = 1"):
        eh.draw_points("weibull", 1, 0)


def test_holdout_packings_never_training_and_rotate():
    from cohesion_sa.gap.pipeline import TRAINING_SEEDS

    seen = [eh.holdout_seeds(i, 4) for i in range(20)]
    flat = [s for p in seen for s in p]
    assert not set(flat) & set(TRAINING_SEEDS)
    assert all(8 <= s <= 67 for s in flat)
    assert len(set(flat[:60])) == 60  # the first 15 points share no packing
    assert seen[0] == [8, 9, 10, 11] and seen[15] == [8, 9, 10, 11]  # then cyclic
    with pytest.raises(ValueError, match="packings = 0"):
        eh.holdout_seeds(0, 0)


def test_measured_sd_pools_within_point_scatter():
    blocks = [np.array([[0.0, 1.0], [2.0, 1.0]]), np.array([[5.0, 0.0], [5.0, 2.0]])]
    # within-point variances: point 1 (2, 0), point 2 (0, 2): pooled 1 and 1
    assert eh.measured_sd(blocks) == pytest.approx(np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match="at least 2 packings"):
        eh.measured_sd([np.zeros((1, 2))])
