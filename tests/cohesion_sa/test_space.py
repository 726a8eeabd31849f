import math

import numpy as np
import pytest

from cohesion_sa.analytic import Ishigami, SobolG
from cohesion_sa.space import PAPER_MIDDLE, Parameter, ParameterSpace, paper_space


def test_paper_space_round_trip_and_log_scale():
    space = paper_space()
    assert space.names == ("YM", "NS", "NSL", "TS", "TSL")
    X = np.array([[40.0, 1e9, 500.0, 1e9, 500.0]])
    D = space.to_design(X)
    assert D[0, 1] == pytest.approx(9.0) and D[0, 3] == pytest.approx(9.0)
    np.testing.assert_allclose(space.to_physical(D), X, rtol=1e-12)
    U = space.to_unit(D)
    np.testing.assert_allclose(U, [[0.5, 0.5, 400 / 900, 0.5, 400 / 900]])
    np.testing.assert_allclose(space.from_unit(U), D)
    assert space.point(PAPER_MIDDLE) == PAPER_MIDDLE


def test_salib_dict_round_trip():
    space = paper_space()
    prob = space.to_salib()
    assert prob["bounds"][1] == [8.0, 10.0]
    back = ParameterSpace.from_salib(prob)
    assert back.names == space.names
    np.testing.assert_allclose(back.design_bounds, space.design_bounds)
    assert ParameterSpace.from_dict(space.to_dict()) == space


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(name="NS", low=0.0, high=1.0, scale="log10"), "low=0.0 with scale='log10'"),
        (dict(name="YM", low=5.0, high=1.0), "need finite low < high"),
        (dict(name="YM", low=1.0, high=5.0, scale="cubic"), "scale='cubic'"),
        (dict(name="YM", low=1.0, high=5.0, levels=(0.5,)), "level 0.5 outside"),
    ],
)
def test_bad_parameters_name_the_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Parameter(**kwargs)


def test_point_out_of_bounds_names_parameter_value_and_range():
    space = paper_space()
    bad = dict(PAPER_MIDDLE, NSL=2000.0)
    with pytest.raises(ValueError, match=r"NSL = 2000.0 kPa is outside its bounds \[100, 1000\]"):
        space.point(bad)
    with pytest.raises(ValueError, match="unknown parameter"):
        space.point(dict(PAPER_MIDDLE, XX=1.0))
    with pytest.raises(ValueError, match="missing parameter"):
        space.point({"YM": 40.0})
    with pytest.raises(ValueError, match="row 1"):
        space.check_matrix([[40, 1e9, 500, 1e9, 500], [40, 1e11, 500, 1e9, 500]])


def test_analytic_exact_indices_known_values():
    ish = Ishigami().exact_indices()
    # Published values for a=7, b=0.1 (e.g. Saltelli et al. 2008, Table 4.x / SALib docs).
    np.testing.assert_allclose(ish["S1"], [0.3139, 0.4424, 0.0], atol=5e-4)
    np.testing.assert_allclose(ish["ST"], [0.5576, 0.4424, 0.2437], atol=5e-4)
    g = SobolG(a=(0.0, 0.0)).exact_indices()
    # Two identical factors with a=0: V_i=1/3, V=(4/3)^2-1=7/9, S1=3/7, ST=4/7.
    np.testing.assert_allclose(g["S1"], [3 / 7, 3 / 7])
    np.testing.assert_allclose(g["ST"], [4 / 7, 4 / 7])


def test_analytic_models_evaluate_like_their_vector_form():
    ish = Ishigami()
    x = {"x1": 0.3, "x2": -1.2, "x3": 2.0}
    expected = math.sin(0.3) + 7 * math.sin(-1.2) ** 2 + 0.1 * 2.0**4 * math.sin(0.3)
    assert ish.evaluate(x, seed=0).responses["y"] == pytest.approx(expected)
    rng = np.random.default_rng(0)
    X = rng.random((1000, 6))
    g = SobolG()
    # Monte Carlo mean of G is 1 (each factor has unit mean); 4 sigma bound for n=1000.
    y = g(X)
    assert abs(y.mean() - 1.0) < 4 * y.std() / math.sqrt(len(y))
