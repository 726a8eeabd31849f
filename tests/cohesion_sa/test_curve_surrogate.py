"""CurveSurrogate: resampling, PCA reconstruction, held-out curves inside their bands."""

import warnings

import numpy as np
import pytest
from _curve_model import SPACE, curves  # noqa: E402

from cohesion_sa import designs
from cohesion_sa.curve_surrogate import CurveSurrogate, resample_curve


def test_resample_curve_is_exact_for_piecewise_linear_curves():
    c = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 0.0]])
    u_end, f = resample_curve(c, 5)
    assert u_end == 2.0
    np.testing.assert_allclose(f, [0.0, 1.0, 2.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="non-decreasing"):
        resample_curve(c[::-1], 5)
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        resample_curve(np.zeros((4, 3)), 5)


@pytest.fixture(scope="module")
def fitted():
    train = designs.lhs(SPACE, 60, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cs = CurveSurrogate(n_grid=48, bounds=SPACE.design_bounds, n_restarts_optimizer=0,
                            random_state=0).fit(train.X_design, curves(train.X))
    return cs


def test_curve_family_is_one_component_and_held_out_curves_fit(fitted):
    # On the normalised grid every curve is F_max · g(s): a rank-one family around its mean.
    assert len(fitted.components_) <= 2
    test = designs.lhs(SPACE, 20, seed=7)
    pred = fitted.predict(test.X_design)
    truth = np.vstack([resample_curve(c, 48)[1] for c in curves(test.X)])
    u_true = np.array([c[-1, 0] for c in curves(test.X)])
    peak = truth.max(axis=1, keepdims=True)
    # 60 runs of a smooth 3-D family: GP errors are ~0.1 % of the peak; 2 % is a loose bound.
    assert np.max(np.abs(pred.force - truth) / peak) < 0.02
    np.testing.assert_allclose(pred.u_end, u_true, rtol=0.02)
    z = np.abs(pred.force - truth) / pred.force_std
    assert np.mean(z < 1.96) > 0.8  # the 95 % band holds the truth at most grid points
    c0 = pred.curve(0)
    assert c0.shape == (48, 2) and c0[-1, 0] == pytest.approx(pred.u_end[0])


def test_curve_draws_scatter_like_the_band(fitted):
    X = designs.lhs(SPACE, 3, seed=11).X_design
    u, F = fitted.sample(X, 400, random_state=0)
    pred = fitted.predict(X)
    assert F.shape == (400, 3, 48) and u.shape == (400, 3)
    # 400 draws: the std of the sample std is ~3.5 %; allow 20 % (noise vs latent difference).
    np.testing.assert_allclose(F.std(axis=0)[:, 5:], pred.force_std[:, 5:], rtol=0.2)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="2 parameter points but 1 curves"):
        CurveSurrogate().fit(np.zeros((2, 3)), [np.array([[0, 0], [1, 1.0]])])
    with pytest.raises(ValueError, match="n_grid=2"):
        CurveSurrogate(n_grid=2).fit(np.zeros((1, 3)), [np.array([[0, 0], [1, 1.0]])])
