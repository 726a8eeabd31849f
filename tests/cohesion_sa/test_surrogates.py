"""GPSurrogate: the scikit-learn contract, exact posterior identities, save/load."""

import warnings

import numpy as np
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami
from cohesion_sa.space import paper_space
from cohesion_sa.surrogates import GPSurrogate, SurrogateSet

_CHECKS = parametrize_with_checks([GPSurrogate(n_restarts_optimizer=0, random_state=0)])
_SLOW_CHECKS = ("check_regressor_data_not_an_array", "check_regressors_train")  # 2-7 s each


def _check_params():
    ids = _CHECKS.kwargs["ids"]
    for est, chk in _CHECKS.args[1]:
        name = chk.func.__name__ if hasattr(chk, "func") else chk.__name__
        marks = [pytest.mark.slow] if name in _SLOW_CHECKS else []
        yield pytest.param(est, chk, marks=marks, id=f"{ids(est)}-{ids(chk)}")


@pytest.mark.parametrize("estimator, check", list(_check_params()))
def test_sklearn_estimator_contract(estimator, check):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check(estimator)


def _fitted(n=40, seed=0, **kw):
    model = Ishigami()
    space = model.space()
    d = designs.lhs(space, n, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gp = GPSurrogate(bounds=space.design_bounds, n_restarts_optimizer=0, random_state=0,
                         **kw).fit(d.X_design, model(d.X))
    return model, space, d, gp


def test_latent_posterior_interpolates_and_matches_sklearn():
    model, space, d, gp = _fitted()
    mu, sd = gp.latent(d.X_design)
    # Nearly noise-free data: the latent mean reproduces the training responses.
    np.testing.assert_allclose(mu, model(d.X), atol=1e-3 * np.ptp(model(d.X)))
    Xq = designs.lhs(space, 25, seed=9).X_design
    # Predictive std = sqrt(latent variance + noise), and equals sklearn's own predictor's std.
    m, s = gp.predict(Xq, return_std=True)
    m_sk, s_sk = gp.gp_.predict(gp._unit(Xq), return_std=True)
    np.testing.assert_allclose(m, gp.y_mean_ + gp.y_scale_ * m_sk, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(s, gp.y_scale_ * s_sk, rtol=1e-6, atol=1e-9)
    lo, hi = gp.predict_interval(Xq, level=0.95)
    np.testing.assert_allclose((hi - lo) / 2, 1.959963984540054 * s, rtol=1e-9)


def test_with_runs_is_bayes_rule_for_replicates_at_one_point():
    """m runs at one point x0 with mean ybar update the latent posterior there exactly as one
    observation of ybar with noise variance s2/m: mean mu0 + k0 (ybar - mu0) / (k0 + s2/m),
    variance k0 (s2/m) / (k0 + s2/m) (k0 the latent variance at x0, s2 the fitted noise).
    Tolerance: 1e-6 relative, the jitter alpha = 1e-10 and the Cholesky round-off."""
    rng = np.random.default_rng(3)
    X = rng.random((30, 2))
    y = np.sin(3 * X[:, 0]) + X[:, 1] + 0.1 * rng.standard_normal(30)
    gp = GPSurrogate(bounds=[(0, 1), (0, 1)], noise=True, random_state=0).fit(X, y)
    x0 = np.array([[0.3, 0.7]])
    mu0, sd0 = gp.latent(x0)
    m = 8
    y_new = mu0[0] + 0.4 + 0.1 * rng.standard_normal(m)
    up = gp.with_runs(np.repeat(x0, m, axis=0), y_new)
    k0, s2m = sd0[0] ** 2, gp.noise_variance_ / m
    mu1, sd1 = up.latent(x0)
    np.testing.assert_allclose(mu1, mu0 + k0 * (y_new.mean() - mu0) / (k0 + s2m), rtol=1e-6)
    np.testing.assert_allclose(sd1 ** 2, k0 * s2m / (k0 + s2m), rtol=1e-6)
    # the kernel and the noise are kept; the original is left as it was
    assert up.kernel_ is gp.kernel_ and up.noise_variance_ == gp.noise_variance_
    np.testing.assert_array_equal(gp.latent(x0)[0], mu0)
    assert gp.X_train_unit_.shape[0] == 30 and up.X_train_unit_.shape[0] == 30 + m
    # the pull falls off with distance (one length scale and more away it is smaller)
    far = np.array([[0.95, 0.05]])
    assert abs(up.latent(far)[0][0] - gp.latent(far)[0][0]) < 0.5 * abs(mu1[0] - mu0[0])
    with pytest.raises(ValueError):
        gp.with_runs(np.zeros((2, 3)), np.zeros(2))  # a third input the surrogate lacks
    cv = GPSurrogate(bounds=[(0, 1), (0, 1)], noise=True, intervals="cv",
                     random_state=0).fit(X, y)
    with pytest.raises(ValueError, match="intervals='cv'"):
        cv.with_runs(np.repeat(x0, m, axis=0), y_new)


def test_log_response_intervals_are_exact_lognormal_quantiles():
    model, space, d, _ = _fitted()
    y = np.exp(0.2 * model(d.X))
    gp = GPSurrogate(bounds=space.design_bounds, log_y=True, n_restarts_optimizer=0,
                     random_state=0).fit(d.X_design, y)
    Xq = designs.lhs(space, 10, seed=3).X_design
    mu, sd = gp.latent(Xq)
    sd = np.sqrt(sd**2 + gp.noise_variance_)
    lo, hi = gp.predict_interval(Xq)
    np.testing.assert_allclose(np.log(lo), mu - 1.959963984540054 * sd, rtol=1e-9, atol=1e-12)
    mean = gp.predict(Xq)
    np.testing.assert_allclose(mean, np.exp(mu + sd**2 / 2), rtol=1e-9)
    with pytest.raises(ValueError, match="log_y=True needs positive responses"):
        GPSurrogate(log_y=True).fit(d.X_design, model(d.X))


@pytest.mark.parametrize("method", ["exact", "pathwise"])
def test_posterior_draws_have_the_posterior_moments(method):
    _, space, _, gp = _fitted(n=30)
    Xq = designs.lhs(space, 40, seed=5).X_design
    mu, cov = gp.latent(Xq, return_cov=True)
    draws = gp.sample_posterior(Xq, 3000, random_state=1, method=method)
    sd = np.sqrt(np.diag(cov))
    # 3000 draws: the sample mean's standard error is sd/55, so 0.1 sd is a ~5-sigma bound;
    # the pathwise sampler's 2000 random features add ~2 % error to the variance (measured 8 %
    # at most on the off-diagonal), hence 15 % on the standard deviations.
    assert np.max(np.abs(draws.mean(axis=0) - mu) / sd) < 0.1
    np.testing.assert_allclose(draws.std(axis=0), sd, rtol=0.15)
    again = gp.sample_posterior(Xq, 3000, random_state=1, method=method)
    np.testing.assert_array_equal(draws, again)


def test_surrogate_set_round_trips_through_a_file(tmp_path):
    space = paper_space()
    d = designs.lhs(space, 30, seed=0)
    Z = d.X_design
    responses = {"F_max": 2 + Z[:, 1] + 0.01 * Z[:, 2], "stiffness": 1 + 0.1 * Z[:, 0]}
    s = SurrogateSet.fit(space, d.X, responses, log_y={"stiffness": True},
                         n_restarts_optimizer=0)
    path = s.save(tmp_path / "s.joblib")
    t = SurrogateSet.load(path)
    Xq = designs.lhs(space, 5, seed=1).X
    a, b = s.predict(Xq), t.predict(Xq)
    for r in responses:
        np.testing.assert_array_equal(a[r]["mean"], b[r]["mean"])
    assert t.space.names == space.names and t.meta["n_train"] == 30
    assert t.models["stiffness"].log_y
    (tmp_path / "x.joblib").write_text("not a surrogate")
    with pytest.raises(ValueError, match="not a cohesion-sa surrogate file"):
        SurrogateSet.load(tmp_path / "x.joblib")
    with pytest.raises(FileNotFoundError):
        SurrogateSet.load(tmp_path / "missing.joblib")
    bad = dict(responses, F_max=np.where(np.arange(30) == 4, np.nan, responses["F_max"]))
    with pytest.raises(ValueError, match="'F_max' has 1 non-finite values"):
        SurrogateSet.fit(space, d.X, bad)
    with pytest.raises(ValueError, match="kernel='cubic'"):
        GPSurrogate(kernel="cubic").fit(Z, responses["F_max"])
