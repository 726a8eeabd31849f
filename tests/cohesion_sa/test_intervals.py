"""Cross-validated (conformal) predictive intervals of the GP surrogates, ``intervals="cv"``.

Checked on analytic responses with many held-out points, over eight training sets each (the
coverage of one training set scatters by ±2–3 %, so single draws cannot tell 92 % from 95 %):

* a response with a regime switch (a step the smooth kernel cannot follow, like the DEM's
  stiffness corner): Gaussian intervals cover ~92 %, the calibrated ones ~95 %;
* a smooth response with Gaussian noise: the calibration must not widen what was right.
"""

import numpy as np
import pytest

from cohesion_sa.space import Parameter, ParameterSpace
from cohesion_sa.surrogates import (
    GPSurrogate,
    IntervalCalibration,
    SurrogateSet,
    cross_validate,
    select_boxcox_lambda,
)

UNIT2 = [[0.0, 1.0], [0.0, 1.0]]


def smooth(X):
    return np.sin(3 * X[:, 0]) + 0.5 * np.cos(5 * X[:, 1])


def with_step(X):
    return smooth(X) + 0.3 * (X[:, 0] + X[:, 1] > 1.0)


def coverages(f, noise_sd, n=150, n_test=1000, sets=8):
    """Mean held-out coverage of the 95 % intervals, Gaussian and calibrated, over ``sets``,
    and the mean multiplier."""
    gauss, calibrated, q = [], [], []
    for s in range(sets):
        rng = np.random.default_rng(100 + s)
        X, Xt = rng.uniform(size=(n, 2)), rng.uniform(size=(n_test, 2))
        y = f(X) + noise_sd * rng.standard_normal(n)
        yt = f(Xt) + noise_sd * rng.standard_normal(n_test)
        gp = GPSurrogate(bounds=UNIT2, random_state=s, intervals="cv",
                         n_restarts_optimizer=0).fit(X, y)
        lo, hi = gp.predict_interval(Xt)
        calibrated.append(np.mean((yt >= lo) & (yt <= hi)))
        mean, sd = gp.predict(Xt, return_std=True)
        gauss.append(np.mean(np.abs(yt - mean) <= 1.959964 * sd))
        q.append(gp.interval_calibration_.multiplier(0.95))
    return float(np.mean(gauss)), float(np.mean(calibrated)), float(np.mean(q))


def test_calibration_mends_undercoverage_at_a_regime_switch():
    # measured: Gaussian 0.920, calibrated 0.954 (8 sets x 1,000 points; the mean of eight
    # coverages scatters by ~0.005, so 0.935-0.975 is four of its sd around 0.955)
    gauss, calibrated, _ = coverages(with_step, 0.02)
    assert gauss < 0.935
    assert 0.935 <= calibrated <= 0.975
    assert abs(calibrated - 0.95) < abs(gauss - 0.95)


def test_calibration_keeps_right_intervals_right():
    # smooth response, Gaussian noise: measured Gaussian 0.940, calibrated 0.956 (the
    # plug-in hyperparameters make the Gaussian intervals a little narrow at 100 runs) and a
    # multiplier near the Gaussian 1.96 (measured 2.10: the fold models see 80 % of the runs
    # and predict a little worse than the full one; > 2.3 would be a calibration gone wide)
    gauss, calibrated, q = coverages(smooth, 0.1, n=100)
    assert 0.935 <= calibrated <= 0.975
    assert 1.9 <= q <= 2.3


def test_multiplier_is_the_conformal_rank():
    cal = IntervalCalibration(np.arange(1.0, 20.0)[None, :], folds=5)  # 19 runs, one repeat
    assert cal.multiplier(0.95) == 19.0  # ceil(0.95 * 20) = 19th smallest
    assert cal.multiplier(0.5) == 10.0  # ceil(0.5 * 20) = 10th
    with pytest.raises(ValueError, match=r"level=0.96 needs a calibration on at least 24 runs"):
        cal.multiplier(0.96)
    with pytest.raises(ValueError, match="level=1.0"):
        cal.multiplier(1.0)
    # signed residuals count by their size; two repeats pool at the same rank
    two = IntervalCalibration(np.vstack([-np.arange(1.0, 40.0), np.arange(1.0, 40.0) + 0.5]), 5)
    assert two.multiplier(0.95) == 38.5  # rank 38 of 39 -> the 76th of the 78 pooled values
    assert two.coverage(19.5) == pytest.approx(38 / 78)
    # the rank by index, where a quantile at rank / n would round up (n = 708, three repeats)
    scores = np.random.default_rng(0).standard_normal((3, 708))
    pooled = np.sort(np.abs(scores).ravel())
    for level in (0.5, 0.68, 0.9, 0.95):
        rank = int(np.ceil(level * 709 - 1e-9))
        assert IntervalCalibration(scores, 5).multiplier(level) == pooled[3 * rank - 1]


def test_intervals_follow_the_fitted_scale_and_leave_the_rest_alone():
    rng = np.random.default_rng(3)
    X = rng.uniform(size=(60, 2))
    y = np.exp(with_step(X) + 0.05 * rng.standard_normal(60))
    plain = GPSurrogate(bounds=UNIT2, log_y=True, random_state=1).fit(X, y)
    cv = GPSurrogate(bounds=UNIT2, log_y=True, random_state=1, intervals="cv").fit(X, y)
    assert plain.interval_calibration_ is None
    Xq = rng.uniform(size=(25, 2))
    # the same fit: means, sds, latent intervals and draws are untouched
    for a, b in zip(plain.predict(Xq, return_std=True), cv.predict(Xq, return_std=True),
                    strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(plain.predict_interval(Xq, include_noise=False),
                                  cv.predict_interval(Xq, include_noise=False))
    np.testing.assert_array_equal(plain.sample_posterior(Xq, 3, random_state=0),
                                  cv.sample_posterior(Xq, 3, random_state=0))
    # predictive intervals: mean +- q sd on the log scale, q the calibration's multiplier
    mu, sd = cv.latent(Xq)
    sd = np.sqrt(sd**2 + cv.noise_variance_)
    q = cv.interval_calibration_.multiplier(0.9)
    lo, hi = cv.predict_interval(Xq, level=0.9)
    np.testing.assert_allclose(lo, np.exp(mu - q * sd), rtol=1e-12)
    np.testing.assert_allclose(hi, np.exp(mu + q * sd), rtol=1e-12)
    # reproducible: the same seed, the same residuals
    again = GPSurrogate(bounds=UNIT2, log_y=True, random_state=1, intervals="cv").fit(X, y)
    np.testing.assert_array_equal(again.interval_calibration_.scores,
                                  cv.interval_calibration_.scores)
    direct = cross_validate(plain, X, y, random_state=1)
    np.testing.assert_array_equal(direct.calibration.scores, cv.interval_calibration_.scores)


def test_boxcox_selection_reuses_its_cross_validation():
    rng = np.random.default_rng(4)
    X = rng.uniform(size=(50, 2))
    y = np.exp(1.5 * smooth(X)) + 0.02 * rng.standard_normal(50)
    opts = dict(bounds=UNIT2, n_restarts_optimizer=0)
    chosen = select_boxcox_lambda(X, y, grid=(0.0, 0.5), random_state=2, intervals="cv", **opts)
    model = chosen.model
    assert model.intervals == "cv"
    fresh = GPSurrogate(log_y=True, boxcox_lambda=chosen.lam, random_state=2, intervals="cv",
                        **opts).fit(X, y)
    np.testing.assert_array_equal(model.interval_calibration_.scores,
                                  fresh.interval_calibration_.scores)
    plain = select_boxcox_lambda(X, y, grid=(0.0, 0.5), random_state=2, **opts)
    assert plain.lam == chosen.lam and plain.rmse == chosen.rmse
    assert plain.model.interval_calibration_ is None
    # the table as the selection computed it before cross_validate was factored out (ec27ce1),
    # to 1e-5: other fold splits or another fit move it by percents, while new numpy / scipy /
    # scikit-learn releases move the GP optimiser's last digits (2e-7 seen between the
    # versions of session 9 and those of 2026-12-21)
    assert plain.lam == 0.0
    assert plain.rmse == pytest.approx({0.0: 0.09734872562519535, 0.5: 0.12243373520498939},
                                       rel=1e-5)
    # other folds for the selection: the calibration is still the fit's own (5 x 3)
    other = select_boxcox_lambda(X, y, grid=(0.0, 0.5), folds=4, repeats=2, random_state=2,
                                 intervals="cv", **opts)
    fresh = GPSurrogate(log_y=True, boxcox_lambda=other.lam, random_state=2, intervals="cv",
                        **opts).fit(X, y)
    np.testing.assert_array_equal(other.model.interval_calibration_.scores,
                                  fresh.interval_calibration_.scores)
    with pytest.raises(ValueError, match=r"intervals='cv' with 15 runs; need at least 20"):
        select_boxcox_lambda(X[:15], y[:15], grid=(0.0,), intervals="cv", **opts)


def test_surrogate_set_carries_the_calibration(tmp_path):
    space = ParameterSpace([Parameter("a", 0.0, 1.0), Parameter("b", 0.0, 1.0)])
    rng = np.random.default_rng(5)
    X = rng.uniform(size=(40, 2))
    s = SurrogateSet.fit(space, X, {"y": with_step(X)}, intervals="cv", random_state=0)
    info = s.meta["intervals"]["y"]
    assert info["runs"] == 40 and info["folds"] == 5 and info["repeats"] == 3
    assert info["multiplier_95"] == s.models["y"].interval_calibration_.multiplier(0.95)
    back = SurrogateSet.load(s.save(tmp_path / "s.pkl"))
    q = back.predict(X[:5])["y"]
    np.testing.assert_array_equal(q["high"], s.predict(X[:5])["y"]["high"])
    plain = SurrogateSet.fit(space, X, {"y": with_step(X)})
    assert "intervals" not in plain.meta
    # a file of format /2 (before calibrated intervals) loads with Gaussian intervals
    import joblib

    old = s.models["y"]
    del old.interval_calibration_, old.intervals  # back to the class defaults, as unpickled
    joblib.dump({"format": "cohesion-sa-surrogates/2", "space": space.to_dict(),
                 "models": {"y": old}, "curve": None, "meta": {}}, tmp_path / "v2.pkl")
    v2 = SurrogateSet.load(tmp_path / "v2.pkl")
    assert v2.models["y"].intervals == "gaussian" and v2.models["y"].interval_calibration_ is None
    np.testing.assert_array_equal(v2.predict(X[:5])["y"]["high"],
                                  plain.predict(X[:5])["y"]["high"])


def test_the_setting_decides_and_a_missing_calibration_is_an_error():
    rng = np.random.default_rng(6)
    X = rng.uniform(size=(30, 2))
    y = with_step(X) + 0.02 * rng.standard_normal(30)
    cv = GPSurrogate(bounds=UNIT2, random_state=0, intervals="cv").fit(X, y)
    gauss = GPSurrogate(bounds=UNIT2, random_state=0).fit(X, y)
    cv.set_params(intervals="gaussian")  # calibrated model asked for Gaussian intervals
    np.testing.assert_array_equal(cv.predict_interval(X[:4]), gauss.predict_interval(X[:4]))
    gauss.set_params(intervals="cv")  # asked for calibrated intervals it never computed
    with pytest.raises(ValueError, match="no calibration: fit it again"):
        gauss.predict_interval(X[:4])
    mean, sd = gauss.predict(X[:4], return_std=True)  # the moments need no calibration
    np.testing.assert_array_equal(mean, cv.predict(X[:4]))
    np.testing.assert_array_equal(gauss.predict_interval(X[:4], include_noise=False),
                                  cv.predict_interval(X[:4], include_noise=False))


def test_bad_interval_options():
    X = np.random.default_rng(0).uniform(size=(12, 2))
    with pytest.raises(ValueError, match=r"intervals='bootstrap'; allowed: gaussian, cv"):
        GPSurrogate(intervals="bootstrap").fit(X, X[:, 0])
    space = ParameterSpace([Parameter("a", 0.0, 1.0), Parameter("b", 0.0, 1.0)])
    with pytest.raises(ValueError, match=r"intervals='conformal'"):
        SurrogateSet.fit(space, X, {"y": X[:, 0]}, intervals="conformal")
    gp = GPSurrogate(n_restarts_optimizer=0).fit(X, X[:, 0])
    with pytest.raises(ValueError, match=r"12 runs for folds=10; need at least 20"):
        cross_validate(gp, X, X[:, 0], folds=10)
    with pytest.raises(ValueError, match=r"random_state=None; need an integer seed"):
        cross_validate(gp, X, X[:, 0], random_state=None)
    with pytest.raises(ValueError, match=r"intervals='cv' with 12 runs; need at least 20"):
        GPSurrogate(intervals="cv").fit(X, X[:, 0])
    with pytest.raises(ValueError, match=r"random_state=RandomState.*needs an integer seed"):
        GPSurrogate(intervals="cv", random_state=np.random.RandomState(0)).fit(X, X[:, 0])
    X30 = np.random.default_rng(1).uniform(size=(30, 2))
    with pytest.raises(ValueError, match=r"random_state=4294967295; the cross-validation "
                                         r"needs 0 <= seed <= 4294965295"):
        GPSurrogate(intervals="cv", random_state=2**32 - 1).fit(X30, X30[:, 0])
    with pytest.raises(ValueError, match=r"random_state=-1; the cross-validation needs 0"):
        cross_validate(gp, X, X[:, 0], folds=3, random_state=-1)
    with pytest.raises(ValueError, match=r"intervals='cv' with 9 runs; need at least 20"):
        select_boxcox_lambda(X[:9], np.exp(X[:9, 0]), grid=(0.0,), intervals="cv")
