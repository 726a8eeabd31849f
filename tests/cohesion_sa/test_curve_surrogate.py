"""CurveSurrogate: resampling, PCA reconstruction, held-out curves inside their bands."""

import warnings

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from cohesion_sa import designs
from cohesion_sa.curve_surrogate import CurveSurrogate, resample_curve
from cohesion_sa.space import Parameter, ParameterSpace


@pytest.fixture(autouse=True, scope="module")
def _one_blas_thread():
    # GP fits are small dense linear algebra: extra BLAS threads only contend on a shared box
    # (measured: a 200-point fit took 1.5 s on one thread, 20-30 s with two under load).
    with threadpool_limits(1):
        yield

# A closed-form test model with three responses and a curve (no physics; exact answers):
# F(u) = F_max · (u/u_p) · exp(1 − u/u_p), u ∈ [0, 3 u_p]: peak F_max at u_p = F_max / k (mm),
# initial slope e·k. F_max = 0.02 S (1 + 0.1 (log10 K − 9)), k = 0.5 E + 0.1 √S, energy F_max²/k.

SPACE = ParameterSpace((Parameter("E", 10, 50, "MPa"),
                        Parameter("K", 1e8, 1e10, "N/m^3", scale="log10"),
                        Parameter("S", 100, 1000, "kPa")))


def responses(X):
    E, lk, S = SPACE.to_design(X).T
    F = 0.02 * S * (1 + 0.1 * (lk - 9))
    k = 0.5 * E + 0.1 * np.sqrt(S)
    return {"F_max": F, "stiffness": k, "energy": F**2 / k}


def curves(X, n=80):
    out = []
    r = responses(X)
    for F, k in zip(r["F_max"], r["stiffness"], strict=True):
        up = F / k
        u = np.linspace(0, 3 * up, n)
        out.append(np.column_stack([u, F * (u / up) * np.exp(1 - u / up)]))
    return out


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
