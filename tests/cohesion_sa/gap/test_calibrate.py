"""The feature likelihood, its calibration and its Monte Carlo null distributions, checked on a
linear-Gaussian feature model where the truth is known (the analogue of an analytic test
function for the sensitivity code)."""

import numpy as np
import pytest

from cohesion_sa.gap.calibrate import (
    LabFeatures,
    calibrate,
    null_draws,
    null_likelihood_ratio,
    replicate_covariance,
)
from cohesion_sa.gap.features import CURVE_FEATURES, FEATURES
from cohesion_sa.space import Parameter, ParameterSpace

P = len(FEATURES)
P_CURVE = len(CURVE_FEATURES)
RNG = np.random.default_rng(12)
A = RNG.normal(size=(P_CURVE, 2))      # how the two parameters move the six curve features
A[FEATURES.index("nonlinearity")] = 0.0  # ...but one, as the DEM's do not bend its rise
B = RNG.normal(size=P_CURVE)
C = RNG.normal(size=P_CURVE)           # the candidate effect's direction
# the fracture offset (last): moved neither by the parameters nor by the candidate
A = np.vstack([A, np.zeros((1, 2))])
B = np.append(B, 3.0)
C = np.append(C, 0.0)
SD = np.array([0.05, 0.02, 0.3, 0.05, 0.08, 0.3, 2.0])  # replicate scatter of each feature


class LinearEmulator:
    """mu(theta) = B + A theta (+ m C for the candidate), exact (sd 0), known scatter SD."""

    def __init__(self, effect=False):
        params = (Parameter("a", 0.0, 1.0), Parameter("b", 0.0, 1.0))
        if effect:
            params += (Parameter("m", 0.0, 1.0),)
        self.space = ParameterSpace(params)
        self.effect = effect
        self.replicate_sd = SD

    def mean(self, X):
        X = np.atleast_2d(X)
        mu = B + X[:, :2] @ A.T
        if self.effect:
            mu = mu + X[:, 2:3] * C
        return mu

    def predict_features(self, X):
        mu = self.mean(X)
        return mu, np.zeros_like(mu)


def lab(rng, theta, k=5, shift=None, m=0.0):
    mu = B + A @ np.asarray(theta) + m * C
    if shift is not None:
        mu = mu + shift
    values = mu + SD * rng.standard_normal((k, P))
    return LabFeatures(values, tuple(f"r{i}" for i in range(k)))


def test_calibration_recovers_the_parameters_of_noise_free_data():
    em = LinearEmulator()
    theta = np.array([0.3, 0.7])
    mu = B + A @ theta
    # five identical replicates: the lab scatter is 0, the pooled one the model's alone
    data = LabFeatures(np.tile(mu, (5, 1)), tuple("abcde"))
    cal = calibrate(em, data, seed=0)
    np.testing.assert_allclose(cal.x, theta, atol=1e-3)  # L-BFGS-B tolerance on a quadratic
    assert cal.mahalanobis < 1e-4


def test_pooled_covariance_weighs_lab_and_model_by_their_degrees_of_freedom():
    rng = np.random.default_rng(3)
    values = rng.normal(size=(5, P)) * 2 * SD
    cov, dof = replicate_covariance(values, SD)
    s2 = values.var(axis=0, ddof=1)
    np.testing.assert_allclose(np.diag(cov), (4 * s2 + 4 * SD**2) / 8)
    assert dof == 8
    cov_lab, dof_lab = replicate_covariance(values, None)
    np.testing.assert_allclose(np.diag(cov_lab), np.maximum(s2, 1e-4))
    assert dof_lab == 4


def test_false_alarm_rate_matches_the_level():
    """Effect-free labs: the null p-value of the minimised misfit is about uniform.

    150 labs; the fraction with p < 0.1 is binomial(150, 0.1) if the null is right: mean 15,
    sd 3.7. Accepted: 5..27 (about 3 sd), which a null off by a factor of two on either side
    would miss.
    """
    rng = np.random.default_rng(2026)
    em = LinearEmulator()
    p = []
    for _ in range(150):
        data = lab(rng, rng.uniform(0.2, 0.8, 2))
        cal = calibrate(em, data, seed=1, n_scan=64, n_starts=2)
        p.append(null_draws(em, cal, data.k, n=1000, seed=1).p_value(cal.mahalanobis))
    hits = int(np.sum(np.array(p) < 0.1))
    assert 5 <= hits <= 27, hits


def test_a_shift_outside_the_model_is_detected_and_located():
    """A 3-replicate-sd shift of the one feature that the parameters do not move."""
    rng = np.random.default_rng(7)
    em = LinearEmulator()
    j = FEATURES.index("nonlinearity")
    shift = np.zeros(P)
    shift[j] = 3 * SD[j]
    found = 0
    for _ in range(20):
        data = lab(rng, rng.uniform(0.3, 0.7, 2), shift=shift)
        cal = calibrate(em, data, seed=0, n_scan=64, n_starts=2)
        null = null_draws(em, cal, data.k, n=1000, seed=0)
        z = cal.z_scores(data)
        if null.p_value(cal.mahalanobis) < 0.01 and np.argmax(np.abs(z)) == j:
            found += 1
    # the lab mean's standard error is SD/sqrt(5): the shift is 6.7 of them, a noncentrality
    # of ~45 that the parameters cannot absorb; power > 0.95 at p < 0.01
    assert found >= 17, found


def test_likelihood_ratio_null_and_power():
    rng = np.random.default_rng(11)
    base, cand = LinearEmulator(), LinearEmulator(effect=True)

    def evidence(data):
        cb = calibrate(base, data, seed=0, n_scan=64, n_starts=2)
        cc = calibrate(cand, data, seed=0, n_scan=64, n_starts=3)
        lr = cb.misfit - cc.misfit
        draws = null_likelihood_ratio(base, cb, cand, cc, data.k, n=1000, seed=0)
        return float((1 + np.sum(draws >= lr)) / (1 + draws.size))

    null_p = [evidence(lab(rng, rng.uniform(0.3, 0.7, 2))) for _ in range(60)]
    # the candidate's magnitude is bounded at 0 while the null draws are not: the test is
    # conservative; binomial(60, 0.1) has mean 6, sd 2.3, so more than 14 would be a null off
    assert np.sum(np.array(null_p) < 0.1) <= 14
    strong = [evidence(lab(rng, rng.uniform(0.3, 0.7, 2), m=0.6)) for _ in range(10)]
    assert np.sum(np.array(strong) < 0.001) >= 9, strong


def test_lab_features_need_three_replicates():
    with pytest.raises(ValueError, match="at least 3 replicate"):
        LabFeatures.from_curves({"a": np.zeros((3, 2)), "b": np.zeros((3, 2))})


def test_separation_is_the_distance_to_the_baseline_in_replicate_sd():
    """For the linear model the separation is a weighted least-squares residual: closed form."""
    from cohesion_sa.gap.identifiability import replicates_needed, separation

    base, cand = LinearEmulator(), LinearEmulator(effect=True)
    m = 0.5
    x = np.array([[0.5, 0.5, m]])
    W = np.diag(1 / SD**2)
    # min over theta of |m C - A (theta - theta0)|_W^2 (the optimum lies inside [0, 1]^2 here)
    delta = np.linalg.solve(A.T @ W @ A, A.T @ W @ (m * C))
    assert np.all(np.abs(0.5 + delta) < 1)
    r = m * C - A @ delta
    want = float(r @ W @ r)
    got = separation(base, cand, x)[0]
    assert got == pytest.approx(want, rel=1e-3)  # L-BFGS-B tolerance on a quadratic
    # no effect, no separation; a bigger effect needs fewer replicates
    assert separation(base, cand, np.array([[0.5, 0.5, 0.0]]))[0] < 1e-3 * want
    k_small, k_big = replicates_needed([0.5, 5.0], dof=4, level=0.01)
    assert k_small > k_big >= 3


def test_separation_in_a_given_scatter():
    """The distance is measured in the scatter asked for: twice the sd, a quarter of d²; an
    infinite sd leaves that feature out (the closed form of the weighted least squares)."""
    from cohesion_sa.gap.identifiability import detection_limit, separation

    base, cand = LinearEmulator(), LinearEmulator(effect=True)
    x = np.array([[0.5, 0.5, 0.5]])
    own = separation(base, cand, x)[0]
    assert separation(base, cand, x, scatter=2 * SD)[0] == pytest.approx(own / 4, rel=1e-3)
    sd = SD.copy()
    sd[0] = np.inf
    W = np.diag(1 / sd**2)
    delta = np.linalg.solve(A.T @ W @ A, A.T @ W @ (0.5 * C))
    r = 0.5 * C - A @ delta
    assert separation(base, cand, x, scatter=sd)[0] == pytest.approx(float(r @ W @ r), rel=1e-3)
    # a noisier lab: the same effect needs a larger magnitude to be seen
    params = {"a": 0.5, "b": 0.5}
    quiet = detection_limit(base, cand, params, 5, level=0.01)["limit"]
    noisy = detection_limit(base, cand, params, 5, level=0.01, scatter=3 * SD)["limit"]
    assert quiet is not None and (noisy is None or noisy > quiet)
    with pytest.raises(ValueError, match=r"scatter has shape \(2,\)"):
        separation(base, cand, x, scatter=[1.0, 1.0])
    # with k replicates the baseline emulator's own sd counts as in the test's misfit
    # (variance s²/k + sd_em²): feature j weighs 1 / (s_j² + k sd_em,j²); exact emulators: as before
    assert separation(base, cand, x, k=5)[0] == pytest.approx(own, rel=1e-9)

    class Uncertain(LinearEmulator):
        def predict_features(self, X):
            mu = self.mean(X)
            return mu, np.broadcast_to(0.5 * SD, mu.shape)

    W = np.diag(1 / (SD**2 + 5 * (0.5 * SD) ** 2))
    delta = np.linalg.solve(A.T @ W @ A, A.T @ W @ (0.5 * C))
    r = 0.5 * C - A @ delta
    got = separation(Uncertain(), cand, x, k=5)[0]
    assert got == pytest.approx(float(r @ W @ r), rel=1e-3)
    assert got == pytest.approx(own / (1 + 5 * 0.25), rel=1e-3)  # here a common factor


def test_detection_limit_is_the_smallest_magnitude_with_enough_power():
    from cohesion_sa.gap.identifiability import (
        POWER,
        degrees_of_freedom,
        detection_limit,
        detection_power,
    )

    base, cand = LinearEmulator(), LinearEmulator(effect=True)
    params = {"a": 0.5, "b": 0.5}
    out = detection_limit(base, cand, params, 5, level=0.01, n_magnitudes=10)
    assert out["parameter"] == "m"
    # the separation of the linear model grows as m^2 (closed form as in the test above)
    W = np.diag(1 / SD**2)
    P = np.eye(P_ := len(SD)) - A @ np.linalg.solve(A.T @ W @ A, A.T @ W)
    c_perp = P @ C
    mags = np.array(out["magnitudes"])
    want_d2 = mags**2 * float(c_perp @ W @ c_perp)
    # where the imitating baseline point stays inside [0, 1]^2 the closed form holds; beyond,
    # the bounds make the true separation larger
    delta = np.linalg.solve(A.T @ W @ A, A.T @ W @ C)
    inside = np.all(np.abs(0.5 + np.outer(mags, delta) - 0.5) <= 0.5, axis=1)
    assert inside.sum() >= 5
    got = np.array(out["separation"])
    np.testing.assert_allclose(got[inside], want_d2[inside], rtol=1e-3, atol=1e-6)
    assert np.all(got[~inside] >= want_d2[~inside] * (1 - 1e-3))
    power = detection_power(got, 5, degrees_of_freedom(base), 0.01)
    first = int(np.argmax(power >= POWER))
    assert out["limit"] == pytest.approx(mags[first])
    assert P_ == len(FEATURES)


def test_parameter_interval_is_the_least_squares_one_for_the_linear_model():
    """J is exactly quadratic here: the Laplace interval is theta ± 1.96 sqrt(diag (A'V^-1 A)^-1).

    Five identical replicates: the lab scatter is 0, so the pooled sd is the model's SD / sqrt(2)
    (4 dof each), floored per feature; no correlation; V = diag(sd^2) / 5.
    """
    from cohesion_sa.gap.features import SD_FLOOR

    em = LinearEmulator()
    theta = np.array([0.4, 0.6])
    data = LabFeatures(np.tile(B + A @ theta, (5, 1)), tuple("abcde"))
    cal = calibrate(em, data, seed=0)
    sd = np.maximum(SD / np.sqrt(2), SD_FLOOR)
    Vi = np.diag(5 / sd**2)
    half = 1.96 * np.sqrt(np.diag(np.linalg.inv(A.T @ Vi @ A)))
    want = np.column_stack([theta - half, theta + half])
    assert np.all(want > 0) and np.all(want < 1)  # inside the box: nothing clipped
    # central differences of a quadratic are exact up to rounding: 1 % on the half-width
    np.testing.assert_allclose(cal.interval, want, atol=0.01 * half.min())


def _two_sample_trial(rng, shift, k=5, m=6):
    """A lab of k replicates (mean shifted by ``shift`` replicate sd on the first two
    features) and m model runs from the unshifted population; the calibration's covariance as
    the diagnosis estimates it (lab pooled with the model's scatter)."""
    from types import SimpleNamespace

    mu = B + A @ np.array([0.4, 0.6])
    values = mu + SD * rng.standard_normal((k, P))
    values[:, :2] += shift * SD[:2]
    model = mu + SD * rng.standard_normal((m, P))
    data = LabFeatures(values, tuple(f"r{i}" for i in range(k)))
    cov, dof = replicate_covariance(values, SD)
    cal = SimpleNamespace(mask=np.ones(P, bool), covariance=cov, dof=dof)
    return data, model, cal


def test_two_sample_p_value_is_calibrated_when_lab_and_model_agree():
    """300 labs of 5 replicates against 6 model runs from one population: the rate of p < 0.1
    is 0.1 up to binomial scatter (30 expected; 15..47 is +-3 sd) — the null re-estimates the
    covariance from 5 replicates as the diagnosis does (a fixed-covariance chi-square would
    reject far too often here)."""
    from cohesion_sa.gap.calibrate import two_sample_p_value

    rng = np.random.default_rng(41)
    hits = 0
    for t in range(300):
        data, model, cal = _two_sample_trial(rng, 0.0)
        hits += two_sample_p_value(data, model, cal, SD, n=1000, seed=t) < 0.1
    assert 15 <= hits <= 47


def test_two_sample_p_value_sees_a_real_gap():
    """Lab means 2 replicate sd off on two features (the size of the blind check's weakest
    detected effects): p < 0.1 in at least 80 of 100 labs."""
    from cohesion_sa.gap.calibrate import two_sample_p_value

    rng = np.random.default_rng(42)
    hits = sum(two_sample_p_value(*_two_sample_trial(rng, 2.0), SD, n=1000, seed=t) < 0.1
               for t in range(100))
    assert hits >= 80


def test_two_sample_p_value_uses_only_features_every_run_has():
    from cohesion_sa.gap.calibrate import two_sample_p_value

    rng = np.random.default_rng(43)
    data, model, cal = _two_sample_trial(rng, 0.0)
    model_nan = model.copy()
    model_nan[2, 3] = np.nan
    cal_wo = type(cal)(mask=cal.mask.copy(), covariance=cal.covariance)
    cal_wo.mask[3] = False
    assert two_sample_p_value(data, model_nan, cal, SD, seed=1) == pytest.approx(
        two_sample_p_value(data, model, cal_wo, SD, seed=1))


def test_batched_ledoit_wolf_equals_scikit_learns():
    from cohesion_sa.gap.calibrate import _ledoit_wolf_correlation, _ledoit_wolf_correlation_batch

    rng = np.random.default_rng(44)
    for k, p in ((5, 6), (10, 4), (3, 2)):
        z = rng.standard_normal((30, k, p))
        z[:, :, 1] += 0.8 * z[:, :, 0]  # some correlation to shrink
        want = np.stack([_ledoit_wolf_correlation(zb) for zb in z])
        np.testing.assert_allclose(_ledoit_wolf_correlation_batch(z), want, atol=1e-12)
