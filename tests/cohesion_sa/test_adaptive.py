"""Adaptive design on an analytic model: reaches the held-out target, no worse than one-shot."""

import warnings

import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.adaptive import adaptive_design, augment_design, normalised_rmse, one_shot_size
from cohesion_sa.space import Parameter, ParameterSpace
from cohesion_sa.surrogates import GPSurrogate

SPACE = ParameterSpace((Parameter("a", 0.0, 1.0), Parameter("b", 0.0, 1.0),
                        Parameter("c", 0.0, 1.0)))


def f(X):
    """Strongly anisotropic: fast in a, slow in b, inert in c."""
    return np.sin(6 * X[:, 0]) + 0.3 * X[:, 1] ** 2 + 0.0 * X[:, 2]


def test_adaptive_reaches_target_with_no_more_runs_than_one_shot():
    val = designs.lhs(SPACE, 400, seed=9)
    calls = []

    def evaluate(d):
        calls.append(len(d))
        return f(d.X)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = adaptive_design(evaluate, SPACE, (val, f(val.X)), target=0.02, n_initial=6,
                              batch_size=3, max_runs=60, seed=0)
        shot = one_shot_size(lambda d: f(d.X), SPACE, (val, f(val.X)), target=0.02,
                             sizes=range(6, 61, 3), seed=0)
    assert res.reached and res.history["error"].iloc[-1] <= 0.02
    assert sum(calls) == res.n_runs == len(res.design)  # every run counted once
    assert len({tuple(r) for r in res.design.X}) == res.n_runs  # no point run twice
    assert shot.attrs["n_needed"] is not None
    # Variance-driven points are at least as efficient as a one-shot LHS (one batch of slack).
    assert res.n_runs <= shot.attrs["n_needed"] + 3


def test_bad_settings_are_refused():
    val = designs.lhs(SPACE, 10, seed=1)
    with pytest.raises(ValueError, match="target=0"):
        adaptive_design(lambda d: f(d.X), SPACE, (val, f(val.X)), target=0)
    with pytest.raises(ValueError, match="batch_size=0"):
        adaptive_design(lambda d: f(d.X), SPACE, (val, f(val.X)), target=0.1, batch_size=0)


def g(X):
    """Positive, spanning two decades, and steep in one corner (like the DEM's stiffness)."""
    return np.exp(4.5 * X[:, 0] * X[:, 1]) + 0.2 * X[:, 2]


def test_augment_spends_its_budget_once_and_response_scale_goes_where_errors_are_large():
    start = designs.lhs(SPACE, 20, seed=3)
    val = designs.lhs(SPACE, 500, seed=8)
    calls, picked = [], {}

    def evaluate(d):
        calls.append(len(d))
        return {"g": g(d.X), "h": g(d.X) ** 0.5}

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for scale in ("fitted", "response"):
            calls.clear()
            design, Y, hist = augment_design(evaluate, SPACE, start,
                                             {"g": g(start.X), "h": g(start.X) ** 0.5},
                                             runs=20, batch_size=5, scale=scale, seed=0)
            assert sum(calls) == 20 and list(hist["n_runs"]) == [25, 30, 35, 40]
            assert len(design) == 40 and len(Y["g"]) == len(Y["h"]) == 40
            np.testing.assert_allclose(Y["g"], g(design.X))  # responses stay with their points
            assert len({tuple(r) for r in design.X}) == 40  # no point run twice
            picked[scale] = design.X[20:]
            sur = GPSurrogate(bounds=SPACE.design_bounds, log_y=True,
                              random_state=0).fit(design.X_design, Y["g"])
            picked[scale + "_err"] = normalised_rmse(sur, val.X_design, g(val.X))
    # On the response's own scale the variance is largest where g is large (the a-b corner):
    # the response-scale rule puts its runs nearer that corner than the log-scale rule ...
    # (measured: mean a·b of the added runs 0.56 against 0.24; the space's mean is 0.25) ...
    corner = {s: np.mean(picked[s][:, 0] * picked[s][:, 1]) for s in ("fitted", "response")}
    assert corner["response"] > corner["fitted"] + 0.15
    # ... and its held-out error on that scale is lower (measured normalised RMSE 6.2e-4
    # against 9.2e-4; 40 one-shot LHS runs: 1.7e-3, the 20 initial runs: 1.4e-2).
    assert picked["response_err"] < picked["fitted_err"] < 1.4e-2


def test_augment_refuses_bad_settings():
    start = designs.lhs(SPACE, 6, seed=1)
    with pytest.raises(ValueError, match="runs=-1"):
        augment_design(lambda d: {"g": g(d.X)}, SPACE, start, {"g": g(start.X)}, runs=-1)
    with pytest.raises(ValueError, match="5 values for 6 design points"):
        augment_design(lambda d: {"g": g(d.X)}, SPACE, start, {"g": g(start.X)[:5]}, runs=2)
    with pytest.raises(ValueError, match="scale='linear'"):
        augment_design(lambda d: {"g": g(d.X)}, SPACE, start, {"g": g(start.X)}, runs=2,
                       scale="linear")
    with pytest.raises(ValueError, match="evaluate returned no g"):
        augment_design(lambda d: {"x": g(d.X)}, SPACE, start, {"g": g(start.X)}, runs=2)
