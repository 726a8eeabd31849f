"""Adaptive design on an analytic model: reaches the held-out target, no worse than one-shot."""

import warnings

import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.adaptive import adaptive_design, one_shot_size
from cohesion_sa.space import Parameter, ParameterSpace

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
