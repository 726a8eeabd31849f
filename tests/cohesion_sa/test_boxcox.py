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


@pytest.mark.parametrize("lam", [0.1, 0.5, 1.0])
def test_boxcox_transform_round_trips(lam):
    space, d, g = _data()
    y = np.exp(0.2 * g)
    gp = _fit(space, d.X_design, y, log_y=True, boxcox_lambda=lam)
    np.testing.assert_allclose(gp.transform_y(y), (y**lam - 1) / lam, rtol=1e-12)
    np.testing.assert_allclose(gp.inverse_y(gp.transform_y(y)), y, rtol=1e-12)
    # outside the transform's range (below -1/λ) the inverse is the range's end, y = 0;
    # a NaN stays a NaN
    out = gp.inverse_y(np.array([-1.0 / lam - 0.5, np.nan]))
    assert out[0] == 0.0 and np.isnan(out[1])


def test_lambda_zero_and_none_are_the_log_fit_exactly():
    """The log path: log-normal moments, exp of the latent quantiles and draws, bit for bit
    (the formulas written out here, as before the Box–Cox option existed)."""
    space, d, g = _data()
    y = np.exp(0.2 * g)
    Xq = designs.lhs(space, 10, seed=3).X_design
    for lam in (None, 0.0):
        gp = _fit(space, d.X_design, y, log_y=True, boxcox_lambda=lam)
        np.testing.assert_array_equal(gp.transform_y(y), np.log(y))
        mu, sd = gp.latent(Xq)
        sd = np.sqrt(sd**2 + gp.noise_variance_)
        mean, std, lo, hi = gp.moments(Xq)
        np.testing.assert_array_equal(mean, np.exp(mu + 0.5 * sd**2))
        np.testing.assert_array_equal(std, mean * np.sqrt(np.expm1(sd**2)))
        np.testing.assert_array_equal(lo, np.exp(mu - Z975 * sd))
        np.testing.assert_array_equal(hi, np.exp(mu + Z975 * sd))
        draws = gp.sample_posterior(Xq, 4, random_state=7)
        latent = gp._sample_exact(Xq, 4, np.random.default_rng(7))
        np.testing.assert_array_equal(draws, np.exp(latent))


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
    latent = gp._sample_exact(Xq, 5, np.random.default_rng(2))
    np.testing.assert_allclose(gp.sample_posterior(Xq, 5, random_state=2),
                               (1 + lam * latent) ** (1 / lam), rtol=1e-13)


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
    for bad in (2.0, -0.5, "0.3"):
        with pytest.raises(ValueError, match=rf"boxcox_lambda={bad!r}; need a number in \[0, 1\]"):
            GPSurrogate(log_y=True, boxcox_lambda=bad).fit(d.X_design, y)
    for bad in ((3.0,), (-0.5, 0.0), "0.3", 0.3, ()):
        with pytest.raises(ValueError, match=r"grid=.*; need a sequence of one or more exponents"):
            select_boxcox_lambda(d.X_design, y, grid=bad)
    with pytest.raises(ValueError, match="random_state=None; need an integer seed"):
        select_boxcox_lambda(d.X_design, y, random_state=None)
    with pytest.raises(ValueError, match="folds=1; need an integer >= 2"):
        select_boxcox_lambda(d.X_design, y, folds=1)
    with pytest.raises(ValueError, match="20 runs for folds=15"):
        select_boxcox_lambda(d.X_design, y, folds=15)
    X12 = designs.lhs(paper_space(), 12, seed=0).X
    with pytest.raises(ValueError, match="boxcox='best'"):
        SurrogateSet.fit(paper_space(), X12, {"F_max": np.ones(12)}, boxcox="best")
    with pytest.raises(ValueError, match="boxcox names 'stiffnes', not responses"):
        SurrogateSet.fit(paper_space(), X12, {"F_max": np.ones(12)}, log_y=True,
                         boxcox={"stiffnes": 0.3})


def test_a_surrogate_set_takes_given_exponents_and_the_selection_is_reproducible():
    space = paper_space()
    d = designs.lhs(space, 30, seed=0)
    u = (d.X_design - space.design_bounds[:, 0]) / np.ptp(space.design_bounds, axis=1)
    y = {"F_max": np.exp(1 + u[:, 1]), "stiffness": 2 + 10 * u[:, 2]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = SurrogateSet.fit(space, d.X, y, log_y=True, boxcox={"stiffness": 0.3},
                             n_restarts_optimizer=0)
        assert s.models["stiffness"].boxcox_lambda == 0.3
        assert s.models["F_max"]._lambda == 0.0 and "boxcox" not in s.meta
        opts = dict(grid=(0.0, 0.5), folds=3, repeats=1, bounds=space.design_bounds,
                    n_restarts_optimizer=0, random_state=4)
        a = select_boxcox_lambda(d.X_design, y["stiffness"], **opts)
        b = select_boxcox_lambda(d.X_design, y["stiffness"], **opts)
        # the selection's own fit is the surrogate a fresh fit at its exponent gives
        fresh = GPSurrogate(log_y=True, boxcox_lambda=a.lam, bounds=space.design_bounds,
                            n_restarts_optimizer=0, random_state=4).fit(d.X_design,
                                                                         y["stiffness"])
    assert a == b
    np.testing.assert_array_equal(a.model.predict(d.X_design[:5]),
                                  fresh.predict(d.X_design[:5]))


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


def test_the_response_scale_batch_of_a_box_cox_surrogate_tends_to_the_log_one():
    """adaptive's response-scale criterion on a Box–Cox GP (Gauss–Hermite variance) picks the
    same batch as the log-normal closed form when λ is small (1e-6: the scales differ by
    ~λ z², far below the spread of the criterion)."""
    from cohesion_sa.adaptive import _batch

    space, d, g = _data(n=30)
    y = np.exp(0.3 * g)
    cand = designs.lhs(space, 200, seed=8).X_design
    picks = []
    for lam in (None, 1e-6):
        gp = _fit(space, d.X_design, y, log_y=True, boxcox_lambda=lam)
        picks.append(list(_batch([gp], gp._unit(cand), 5, scale="response")))
    assert picks[0] == picks[1]


def test_surrogate_files_of_the_previous_format_still_load(tmp_path):
    import joblib

    space = paper_space()
    d = designs.lhs(space, 12, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = SurrogateSet.fit(space, d.X, {"F_max": 1 + d.X_design[:, 1]},
                             n_restarts_optimizer=0)
    old = {"format": "cohesion-sa-surrogates/1", "space": space.to_dict(), "models": s.models,
           "curve": None, "meta": {}}
    joblib.dump(old, tmp_path / "old.joblib")
    t = SurrogateSet.load(tmp_path / "old.joblib")
    np.testing.assert_array_equal(t.predict(d.X[:3])["F_max"]["mean"],
                                  s.predict(d.X[:3])["F_max"]["mean"])
    joblib.dump(dict(old, format="cohesion-sa-surrogates/9"), tmp_path / "new.joblib")
    with pytest.raises(ValueError, match="not a cohesion-sa surrogate file"):
        SurrogateSet.load(tmp_path / "new.joblib")
