"""Sobol' indices against exact values of analytic models, and SALib as an oracle."""

import warnings

import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami, SobolG
from cohesion_sa.sensitivity import (
    compare_indices,
    jansen_1999_total,
    saltelli_2010_first_order,
    sobol_direct,
    sobol_gp,
    split_saltelli,
)
from cohesion_sa.surrogates import GPSurrogate


@pytest.mark.parametrize("model", [Ishigami(), SobolG()], ids=["ishigami", "sobol_g"])
def test_direct_estimator_matches_exact_indices(model):
    space, exact = model.space(), model.exact_indices()
    design = designs.saltelli(space, 4096, seed=1)
    res = sobol_direct(design, model(design.X), num_resamples=200, seed=0)
    # N = 4096 base samples: the Monte-Carlo standard error of these estimators is about
    # 0.01 (SALib's 95 % half-widths here are 0.01-0.03), so 0.03 is a ~3-sigma bound.
    np.testing.assert_allclose(res.S1, exact["S1"], atol=0.03)
    np.testing.assert_allclose(res.ST, exact["ST"], atol=0.03)
    assert np.all(res.S1_low <= res.S1) and np.all(res.S1 <= res.S1_high)
    assert res.n_evals == 4096 * (space.dim + 2) and res.method == "direct"


def test_own_estimators_equal_salib_on_the_same_runs():
    model = Ishigami()
    design = designs.saltelli(model.space(), 256, seed=3)
    y = model(design.X)
    res = sobol_direct(design, y, num_resamples=10)
    y0 = (y - y.mean()) / y.std()  # SALib standardises Y before estimating
    f_a, f_b, f_ab = split_saltelli(y0, 3)
    np.testing.assert_allclose(saltelli_2010_first_order(f_a, f_b, f_ab), res.S1, atol=1e-12)
    np.testing.assert_allclose(jansen_1999_total(f_a, f_b, f_ab), res.ST, atol=1e-12)


def test_wrong_design_or_bad_runs_are_refused():
    model = Ishigami()
    with pytest.raises(ValueError, match="'saltelli' design; got a 'lhs'"):
        d = designs.lhs(model.space(), 50)
        sobol_direct(d, model(d.X))
    d2 = designs.saltelli(model.space(), 16, calc_second_order=True)
    with pytest.raises(ValueError, match="calc_second_order=False"):
        sobol_direct(d2, model(d2.X))
    d = designs.saltelli(model.space(), 16)
    y = model(d.X)
    y[5] = np.nan
    with pytest.raises(ValueError, match="1 non-finite values"):
        sobol_direct(d, y)
    with pytest.raises(ValueError, match="79 values for a design of 80"):
        sobol_direct(d, y[:-1])


@pytest.mark.parametrize("model", [Ishigami(), SobolG()], ids=["ishigami", "sobol_g"])
def test_gp_route_with_200_runs_matches_exact_indices(model):
    space, exact = model.space(), model.exact_indices()
    train = designs.lhs(space, 200, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # length scales of inert inputs hit their upper bound
        gp = GPSurrogate(bounds=space.design_bounds, n_restarts_optimizer=1,
                         random_state=0).fit(train.X_design, model(train.X))
    res = sobol_gp(gp, space, N=1024, n_draws=40, num_resamples=30, n_train=200, seed=0)
    # A 200-run GP explains 96-98 % of the held-out variance of these functions; what it misses
    # biases individual indices by up to ~0.06 (measured: max 0.063 for Ishigami's ST of x2),
    # and the N = 1024 Monte Carlo adds ~0.02: tolerance 0.1.
    np.testing.assert_allclose(res.S1, exact["S1"], atol=0.1)
    np.testing.assert_allclose(res.ST, exact["ST"], atol=0.1)
    assert np.all(res.ST_low <= res.ST + 1e-12) and np.all(res.ST <= res.ST_high + 1e-12)
    assert res.n_evals == 200 and res.extra["ST_sd_gp"].shape == (space.dim,)
    table = compare_indices(sobol_direct(designs.saltelli(space, 256, seed=1),
                                         model(designs.saltelli(space, 256, seed=1).X)),
                            res, exact=exact)
    np.testing.assert_allclose(table["ST_diff"], table["ST_gp"] - table["ST_direct"])
    assert table.attrs["runs"] == {"direct": 256 * (space.dim + 2), "gp": 200}




def test_gp_interval_widens_when_the_surrogate_knows_less():
    model = Ishigami()
    space = model.space()
    widths = []
    for n in (30, 150):
        train = designs.lhs(space, n, seed=4)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gp = GPSurrogate(bounds=space.design_bounds, n_restarts_optimizer=0,
                             random_state=0).fit(train.X_design, model(train.X))
        res = sobol_gp(gp, space, N=512, n_draws=30, num_resamples=20, seed=0)
        widths.append(res.extra["S1_sd_gp"].sum())
    # The GP share of the uncertainty must fall as training runs are added (30 -> 150 runs).
    assert widths[1] < widths[0]


class _ExactSurrogate:
    """A 'surrogate' whose every posterior draw is the true function (no surrogate error)."""

    def __init__(self, model):
        self.model = model

    def sample_posterior(self, X_design, n_draws, random_state=None):
        y = self.model(self.model.space().to_physical(X_design))
        return np.tile(y, (int(n_draws), 1))


def test_gp_route_on_the_direct_design_shares_its_sample():
    # On the direct design's own points the surrogate route must reproduce the direct estimate
    # exactly when the surrogate is exact: the only difference left is the surrogate's error.
    model = Ishigami()
    space = model.space()
    design = designs.saltelli(space, 128, seed=5)
    direct = sobol_direct(design, model(design.X), num_resamples=10)
    paired = sobol_gp(_ExactSurrogate(model), space, n_draws=3, num_resamples=10,
                      design=design)
    np.testing.assert_allclose(paired.S1, direct.S1, atol=1e-10)
    np.testing.assert_allclose(paired.ST, direct.ST, atol=1e-10)
    assert paired.extra["N"] == 128
    # A fresh sample of the same size gives a different Monte-Carlo estimate (N = 128: the
    # estimators' standard error is ~0.05, so the two differ by far more than 1e-10).
    fresh = sobol_gp(_ExactSurrogate(model), space, N=128, n_draws=3, num_resamples=10, seed=6)
    assert np.max(np.abs(fresh.ST - direct.ST)) > 1e-3


def test_gp_route_refuses_a_design_the_estimator_cannot_use():
    model = Ishigami()
    space = model.space()
    with pytest.raises(ValueError, match="'saltelli' design; got a 'lhs'"):
        sobol_gp(_ExactSurrogate(model), space, design=designs.lhs(space, 40))
    with pytest.raises(ValueError, match="calc_second_order=False"):
        sobol_gp(_ExactSurrogate(model), space,
                 design=designs.saltelli(space, 16, calc_second_order=True))
    other = SobolG().space()
    with pytest.raises(ValueError, match="design is over"):
        sobol_gp(_ExactSurrogate(model), space, design=designs.saltelli(other, 16))
