"""Checks of studies/detectability_oracle.py: the permutation test's level and power on Gaussian
data with a known answer, its refusals, and the summary's bounds."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "studies" / "detectability_oracle.py"
spec = importlib.util.spec_from_file_location("detectability_oracle", SCRIPT)
oracle = importlib.util.module_from_spec(spec)
spec.loader.exec_module(oracle)

FLOOR = np.full(4, 1e-3)  # far below the data's unit scatter: the floor plays no part


def draws(rng, k, m, shift=0.0, p=4):
    """k lab rows and m model rows of correlated Gaussian features (unit variances, pairwise
    correlation 0.5), the lab's first feature moved by ``shift`` sd."""
    cov = 0.5 * np.eye(p) + 0.5
    L = np.linalg.cholesky(cov)
    lab = rng.standard_normal((k, p)) @ L.T
    lab[:, 0] += shift
    return lab, rng.standard_normal((m, p)) @ L.T


def test_the_test_keeps_its_level_on_exchangeable_data():
    # An exact permutation test rejects at most alpha of the time when lab and model share one
    # distribution. 300 trials at alpha = 0.1: 30 expected, binomial sd 5.2; the bounds are
    # ~3 sd either side (an exact test is not below its level by much either: p is discrete in
    # steps of 1/200 only).
    rng = np.random.default_rng(11)
    hits = 0
    for t in range(300):
        lab, model = draws(rng, 5, 20)
        hits += oracle.oracle_p_value(lab, model, permutations=199, seed=t, floor=FLOOR)["p"] <= 0.1
    assert 0.05 <= hits / 300 <= 0.15


def test_the_test_sees_a_two_sd_shift_of_one_feature():
    # k = 5, m = 20, a 2-sd shift of one of four correlated features: the shift's
    # noncentrality 4 / (1/5 + 1/20) = 16 on the diagonal statistic alone (its chi-square
    # with 4 df passes the 1 % point, 13.3, in most draws) and larger on T², which removes the
    # shared part of the correlated scatter; 40 trials, at least 30 must reject at 1 %.
    rng = np.random.default_rng(12)
    hits = sum(oracle.oracle_p_value(*draws(rng, 5, 20, shift=2.0), permutations=499, seed=t,
                                     floor=FLOOR)["p"] < 0.01 for t in range(40))
    assert hits >= 30


def test_the_combined_p_is_never_below_either_statistics_own():
    # the minimum of two p-values referred to its own permutation distribution: never smaller
    # than the smaller of the two (it pays for choosing)
    rng = np.random.default_rng(13)
    for t in range(10):
        r = oracle.oracle_p_value(*draws(rng, 5, 12, shift=1.0), permutations=199, seed=t,
                                  floor=FLOOR)
        assert r["p"] >= min(r["p_hotelling"], r["p_diagonal"]) - 1e-12


def test_columns_with_a_missing_value_are_left_out():
    rng = np.random.default_rng(14)
    lab, model = draws(rng, 5, 10)
    model[3, 2] = np.nan
    assert oracle.oracle_p_value(lab, model, permutations=99, floor=FLOOR)["columns"] == 3


@pytest.mark.parametrize("kwargs, message", [
    ({"permutations": 10}, "permutations"),
    ({"floor": np.zeros(4)}, "floor"),
])
def test_bad_arguments_are_refused(kwargs, message):
    lab, model = draws(np.random.default_rng(1), 5, 10)
    with pytest.raises(ValueError, match=message):
        oracle.oracle_p_value(lab, model, **kwargs)


def test_too_few_rows_are_refused():
    with pytest.raises(ValueError, match="at least 2"):
        oracle.oracle_p_value(np.zeros((1, 3)), np.zeros((5, 3)))


def test_neyman_pearson_power_matches_its_closed_form():
    # Known answer: four correlated unit-variance features, the effect moves the first by 1 sd
    # on every specimen (paired, so the differences carry no noise but a little jitter):
    # lam = k delta' Sigma^-1 delta = 5 * 1 * (Sigma^-1)_00 = 5 * 1.6 = 8.0 for this Sigma
    # (pairwise correlation 0.5: (Sigma^-1)_00 = 1.6), power Phi(sqrt(8) - 2.326) = 0.69 at
    # 1 %. From m = 400 specimens the estimate's sd is ~ lam sqrt(2 / m) ~ 0.6, so 15 % of lam.
    rng = np.random.default_rng(21)
    cov = 0.5 * np.eye(4) + 0.5
    base = rng.standard_normal((400, 4)) @ np.linalg.cholesky(cov).T
    eff = base + np.array([1.0, 0.0, 0.0, 0.0]) + 1e-3 * rng.standard_normal((400, 4))
    r = oracle.neyman_pearson(base, eff, 5, 0.01, floor=np.full(4, 1e-6))
    assert np.linalg.inv(cov)[0, 0] == pytest.approx(1.6)
    assert r["np_lambda"] == pytest.approx(8.0, rel=0.15)
    assert r["np_power"] == pytest.approx(0.69, abs=0.08)


def test_neyman_pearson_sees_nothing_where_the_effect_does_nothing():
    # the paired differences are pure noise of the size of their own scatter: the bias terms
    # take the estimate to ~0 (floored there), power ~alpha
    rng = np.random.default_rng(22)
    base = rng.standard_normal((20, 3))
    eff = base + 0.05 * rng.standard_normal((20, 3))
    r = oracle.neyman_pearson(base, eff, 5, 0.01, floor=np.full(3, 1e-6))
    assert r["np_lambda"] < 0.05 and r["np_power"] < 0.02


def test_the_calibrated_bound_removes_what_a_recalibration_takes_up():
    # An effect whose shift lies along a parameter's direction is absorbed by recalibrating that
    # parameter: nothing is left (lam ~0). One orthogonal to every direction (in the Sigma^-1
    # metric; Sigma = I here) is left whole: the calibrated lam equals the plain one (both
    # estimates carry the same bias terms, so they agree to rounding).
    rng = np.random.default_rng(23)
    base = rng.standard_normal((400, 4))
    J = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])  # moves features 0 and 1
    along = base + np.array([1.0, 0.5, 0.0, 0.0]) + 1e-3 * rng.standard_normal((400, 4))
    across = base + np.array([0.0, 0.0, 1.0, 0.0]) + 1e-3 * rng.standard_normal((400, 4))
    fl = np.full(4, 1e-6)
    assert oracle.calibrated_neyman_pearson(base, along, 5, 0.01, J, fl)["np_cal_lambda"] < 0.05
    plain = oracle.neyman_pearson(base, across, 5, 0.01, floor=fl)["np_lambda"]
    cal = oracle.calibrated_neyman_pearson(base, across, 5, 0.01, J, fl)["np_cal_lambda"]
    assert plain == pytest.approx(5.0, rel=0.15)
    assert cal == pytest.approx(plain, rel=0.05)


def test_the_lab_p_value_sees_the_effect_and_ignores_a_recalibration():
    # Sigma = I, J moves feature 0, the effect moves feature 2 by 1.5 sd. A lab of 5 made by
    # the effect: z = 1.5 sqrt(5) / sqrt(1 + 5/400) ~ 3.3, p ~ 5e-4 (give or take the lab's own
    # noise: its sd in z is 1, so p < 0.05 in ~99 % of labs; the seed fixes one). The same lab
    # moved along J as far as a recalibration could (5 sd of feature 0): p unchanged, since the
    # statistic is blind to that span. A lab of the baseline: p not small.
    rng = np.random.default_rng(25)
    base = rng.standard_normal((400, 4))
    eff = base + np.array([0.0, 0.0, 1.5, 0.0])
    J = np.array([[1.0], [0.0], [0.0], [0.0]])
    fl = np.full(4, 1e-6)
    lab = rng.standard_normal((5, 4)) + np.array([0.0, 0.0, 1.5, 0.0])
    p = oracle.calibrated_neyman_pearson(base, eff, 5, 0.01, J, fl, lab=lab)["np_cal_lab_p"]
    moved = lab + np.array([5.0, 0.0, 0.0, 0.0])
    p_moved = oracle.calibrated_neyman_pearson(base, eff, 5, 0.01, J, fl,
                                               lab=moved)["np_cal_lab_p"]
    null = rng.standard_normal((5, 4))
    p_null = oracle.calibrated_neyman_pearson(base, eff, 5, 0.01, J, fl, lab=null)["np_cal_lab_p"]
    assert p < 0.05
    assert p_moved == pytest.approx(p, rel=1e-9)
    assert p_null > 0.05


def test_a_parameter_that_moves_nothing_does_not_break_the_calibrated_bound():
    rng = np.random.default_rng(24)
    base = rng.standard_normal((50, 3))
    eff = base + np.array([0.0, 1.0, 0.0])
    J = np.array([[1.0, 0.0], [0.0, 1e-12], [0.0, 0.0]])
    r = oracle.calibrated_neyman_pearson(base, eff, 5, 0.01, J, np.full(3, 1e-6))
    assert np.isfinite(r["np_cal_lambda"]) and r["np_cal_lambda"] > 1.0


def test_neyman_pearson_needs_more_specimens_than_features():
    with pytest.raises(ValueError, match="specimens"):
        oracle.neyman_pearson(np.zeros((5, 4)), np.ones((5, 4)), 5, 0.01)


def test_the_summary_bounds_both_scores_by_the_visible_share():
    rows = [
        {"effect": "residual", "oracle_p": 0.5, "visible": False,
         "verdict_full": "no_gap", "best_full": None, "verdict_removed": "no_gap"},
        {"effect": "residual", "oracle_p": 0.001, "visible": True,
         "verdict_full": "explained", "best_full": "residual", "verdict_removed": "unexplained"},
        {"effect": "weibull", "oracle_p": 0.0005, "visible": True,
         "verdict_full": "explained", "best_full": "residual", "verdict_removed": "unexplained"},
        {"effect": "none", "oracle_p": 0.3, "visible": False},
    ]
    s = oracle.summary(rows, 0.01)
    assert s["visible_share"] == pytest.approx(2 / 3)
    assert s["top1_bound"] == s["unexplained_when_removed_bound"] == s["visible_share"]
    assert s["by_effect"]["residual"] == {"cases": 2, "visible": 1, "median_oracle_p": 0.2505}
    assert s["oracle_rejects_effect_free"] == 0.0
    d = s["diagnosis"]
    assert d["top1"] == pytest.approx(1 / 3)
    split = d["by_oracle_permutation_test"]
    assert split["cases"] == [2, 1]
    assert split["top1"] == [0.5, 0.0] and split["unexplained_when_removed"] == [1.0, 0.0]
