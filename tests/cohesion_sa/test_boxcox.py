"""Box–Cox fitted scales of GPSurrogate and the cross-validated choice of the exponent."""

import pickle
import warnings

import numpy as np
import pytest
from scipy.stats import norm

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami
from cohesion_sa.space import paper_space
from cohesion_sa.surrogates import GPSurrogate, SurrogateSet, select_boxcox_lambda

Z975 = norm.ppf(0.975)


def _data(n=40, seed=0):
    model = Ishigami()
    space = model.space()
    d = designs.lhs(space, n, seed=seed)
    return space, d, model(d.X)


def _fit(space, X, y, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return GPSurrogate(bounds=space.design_bounds, n_restarts_optimizer=0, random_state=0,
                           **kw).fit(X, y)


@pytest.mark.parametrize("lam", [-0.5, 0.3, 1.0])
def test_boxcox_transform_round_trips(lam):
    space, d, g = _data()
    y = np.exp(0.2 * g)
    gp = _fit(space, d.X_design, y, log_y=True, boxcox_lambda=lam)
    np.testing.assert_allclose(gp.transform_y(y), (y**lam - 1) / lam, rtol=1e-12)
    np.testing.assert_allclose(gp.inverse_y(gp.transform_y(y)), y, rtol=1e-12)


def test_lambda_zero_and_none_are_the_log_fit_exactly():
    space, d, g = _data()
    y = np.exp(0.2 * g)
    Xq = designs.lhs(space, 10, seed=3).X_design
    ref = _fit(space, d.X_design, y, log_y=True)
    for lam in (None, 0.0):
        gp = _fit(space, d.X_design, y, log_y=True, boxcox_lambda=lam)
        for a, b in zip(gp.moments(Xq), ref.moments(Xq), strict=True):
            np.testing.assert_array_equal(a, b)


def test_boxcox_moments_and_quantiles_are_those_of_the_transformed_gaussian():
    space, d, g = _data()
    lam = 0.4
    y = (1 + lam * (2.0 + 0.3 * g)) ** (1 / lam)  # positive, Box–Cox-Gaussian by design
    gp = _fit(space, d.X_design, y, log_y=True, boxcox_lambda=lam)
    Xq = designs.lhs(space, 8, seed=4).X_design
    mu, sd = gp.latent(Xq)
    sd = np.sqrt(sd**2 + gp.noise_variance_)
    mean, std, lo, hi = gp.moments(Xq)
    # quantiles: the exact inverse of the latent Gaussian's (the transform is monotone)
    np.testing.assert_allclose(lo, (1 + lam * (mu - Z975 * sd)) ** (1 / lam), rtol=1e-12)
    np.testing.assert_allclose(hi, (1 + lam * (mu + Z975 * sd)) ** (1 / lam), rtol=1e-12)
    # moments: the 40-node Gauss–Hermite rule against 4e5 Monte-Carlo draws (standard error of
    # the mean ~ std/630, so 0.5 % of std on the mean and 1 % on the std are > 3 sigma)
    rng = np.random.default_rng(0)
    draws = gp.inverse_y(mu + sd * rng.standard_normal((400_000, len(mu))))
    assert np.all(np.abs(mean - draws.mean(axis=0)) < 0.005 * draws.std(axis=0))
    np.testing.assert_allclose(std, draws.std(axis=0), rtol=0.01)
    # posterior draws come back through the same inverse
    lat = gp.sample_posterior(Xq, 5, random_state=2)
    assert np.all(lat > 0)


def test_a_surrogate_saved_before_the_parameter_existed_still_predicts():
    space, d, g = _data()
    gp = _fit(space, d.X_design, np.exp(0.2 * g), log_y=True)
    Xq = designs.lhs(space, 5, seed=1).X_design
    ref = gp.predict(Xq)
    del gp.__dict__["boxcox_lambda"]  # what an older pickle holds
    old = pickle.loads(pickle.dumps(gp))
    np.testing.assert_array_equal(old.predict(Xq), ref)


def test_bad_boxcox_settings_are_refused():
    space, d, g = _data(n=20)
    y = np.exp(0.2 * g)
    with pytest.raises(ValueError, match="boxcox_lambda=0.3 needs log_y=True"):
        GPSurrogate(boxcox_lambda=0.3).fit(d.X_design, y)
    with pytest.raises(ValueError, match=r"boxcox_lambda=2.0; need a number in \[-1, 1\]"):
        GPSurrogate(log_y=True, boxcox_lambda=2.0).fit(d.X_design, y)
    with pytest.raises(ValueError, match=r"grid=\(3.0,\)"):
        select_boxcox_lambda(d.X_design, y, grid=(3.0,))
    with pytest.raises(ValueError, match="folds=1; need an integer >= 2"):
        select_boxcox_lambda(d.X_design, y, folds=1)
    with pytest.raises(ValueError, match="20 runs for folds=15"):
        select_boxcox_lambda(d.X_design, y, folds=15)
    with pytest.raises(ValueError, match="boxcox='best'"):
        SurrogateSet.fit(paper_space(), designs.lhs(paper_space(), 12, seed=0).X,
                         {"F_max": np.ones(12)}, boxcox="best")


@pytest.mark.parametrize("kind, allowed", [("log-linear", {0.0, 0.1}), ("additive", {0.3, 0.5})])
def test_the_cross_validated_exponent_follows_the_response_scale_error(kind, allowed):
    """The choice is by response-scale error, not by the scale the data were made on (on
    log-Gaussian data with a curved log mean the larger exponents predict the large values
    better and are picked). Two cases where the answer is clear: a response exactly
    exponential-linear in the inputs, which only the log scale fits with a straight mean,
    and a smooth response with additive noise of 5 % of its range, which the log scale makes
    heteroscedastic."""
    space = paper_space()
    d = designs.lhs(space, 60, seed=1)
    u = (d.X_design - space.design_bounds[:, 0]) / np.ptp(space.design_bounds, axis=1)
    rng = np.random.default_rng(0)
    if kind == "log-linear":
        y = np.exp(0.5 + 2.5 * u[:, 1] + 1.5 * u[:, 2] + 0.01 * rng.standard_normal(60))
    else:
        y = 2.0 + 20 * u[:, 1] + 10 * u[:, 2] ** 2 + 1.5 * rng.standard_normal(60)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sel = select_boxcox_lambda(d.X_design, y, bounds=space.design_bounds,
                                   n_restarts_optimizer=0, repeats=2)
    assert sel.lam in allowed, sel.rmse
    assert sel.rmse[sel.lam] == min(sel.rmse.values())
    assert set(sel.rmse) == {0.0, 0.1, 0.2, 0.3, 0.5}
    assert sel.to_dict()["lambda"] == sel.lam
