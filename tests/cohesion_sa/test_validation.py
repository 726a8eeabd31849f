"""Validation scores against hand-computed values, coverage as a binomial bound, the plots."""

import warnings

import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami
from cohesion_sa.surrogates import GPSurrogate
from cohesion_sa.validation import (
    learning_curve,
    learning_curve_plot,
    parity_plot,
    scores,
    validate,
    validation_table,
)


def test_scores_by_hand():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    p = np.array([1.0, 2.5, 3.0, 3.0])
    r = scores(y, p, p - 0.6, p + 0.6, response="F_max")
    assert r.rmse == pytest.approx(np.sqrt((0.25 + 1.0) / 4))
    assert r.max_error == pytest.approx(1.0)
    assert r.r2 == pytest.approx(1 - 1.25 / 5.0)
    assert r.coverage == pytest.approx(0.75)  # only y=4 (|err| 1 > 0.6) falls outside


class _Oracle:
    """Predicts N(0, 1) everywhere: calibrated for y ~ N(0, 1) by construction."""

    def predict(self, X):
        return np.zeros(len(X))

    def predict_interval(self, X, level=0.95):
        return np.full(len(X), -1.959963984540054), np.full(len(X), 1.959963984540054)


def test_coverage_of_a_calibrated_predictor_is_near_nominal():
    y = np.random.default_rng(0).standard_normal(4000)
    r = validate(_Oracle(), np.zeros((4000, 1)), y)
    # Binomial(4000, 0.95): standard deviation 0.0034; 4-sigma bound 0.014.
    assert abs(r.coverage - 0.95) < 0.014
    with pytest.raises(ValueError, match="3 held-out points but 2"):
        validate(_Oracle(), np.zeros((3, 1)), np.zeros(2))


def test_gp_learning_curve_improves_and_plots(tmp_path):
    model = Ishigami()
    space = model.space()
    train = designs.sobol_points(space, 128, seed=0)
    test = designs.lhs(space, 300, seed=1)

    def make():
        return GPSurrogate(bounds=space.design_bounds, n_restarts_optimizer=0, random_state=0)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        curve = learning_curve(make, train.X_design, model(train.X), test.X_design,
                               model(test.X), [16, 128])
        gp = make().fit(train.X_design, model(train.X))
    # 16 -> 128 runs of Ishigami: held-out RMSE drops several-fold (measured ~3.6 -> ~0.9).
    assert curve["rmse"].iloc[1] < 0.5 * curve["rmse"].iloc[0]
    res = validate(gp, test.X_design, model(test.X), response="y")
    assert res.r2 > 0.85 and 0.8 <= res.coverage <= 1.0
    assert validation_table([res]).loc["y", "n"] == 300
    png = parity_plot([res, res], tmp_path / "parity.png")
    lc = learning_curve_plot({"y": curve}, tmp_path / "lc.png")
    for f in (png, lc):
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
