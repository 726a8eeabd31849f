import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.space import paper_space


def test_paper_factorial_has_243_distinct_rows_at_table1_levels():
    d = designs.factorial(paper_space())
    assert d.X.shape == (243, 5)
    assert len({tuple(r) for r in d.X}) == 243
    assert set(d.X[:, 0]) == {20.0, 40.0, 60.0}
    assert set(d.X[:, 1]) == {1e8, 1e9, 1e10}
    assert set(d.X[:, 2]) == {100.0, 500.0, 1000.0}
    assert d.scheme == "factorial"


def test_saltelli_size_seed_and_log_scale():
    space = paper_space()
    a = designs.saltelli(space, 16, seed=3)
    b = designs.saltelli(space, 16, seed=3)
    c = designs.saltelli(space, 16, seed=4)
    assert len(a) == 16 * (5 + 2)
    np.testing.assert_array_equal(a.X, b.X)
    assert not np.array_equal(a.X, c.X)
    # NS sampled uniformly in log10: about half of the points below 1e9.
    frac = np.mean(a.X[:, 1] < 1e9)
    assert 0.3 < frac < 0.7
    assert len(designs.saltelli(space, 16, calc_second_order=True)) == 16 * 12
    with pytest.raises(ValueError, match="power of two"):
        designs.saltelli(space, 10)


def test_space_filling_designs_are_within_bounds_and_stratified():
    space = paper_space()
    d = designs.lhs(space, 20, seed=1)
    U = space.to_unit(d.X_design)
    assert U.min() >= 0 and U.max() <= 1
    # LHS: exactly one point in each of the 20 strata of every coordinate.
    for k in range(5):
        assert sorted(np.floor(U[:, k] * 20).astype(int)) == list(range(20))
    s = designs.sobol_points(space, 32, seed=1)
    assert len(s) == 32 and s.scheme == "sobol_qmc"
    m = designs.morris(space, 4, seed=0)
    assert len(m) == 4 * 6


def test_scheme_check_refuses_wrong_design():
    space = paper_space()
    d = designs.lhs(space, 8)
    with pytest.raises(ValueError, match="needs a 'saltelli' design; got a 'lhs'"):
        d.require("saltelli")
    s = designs.saltelli(space, 8)
    with pytest.raises(ValueError, match="calc_second_order=True"):
        s.require("saltelli", calc_second_order=True)
    with pytest.raises(ValueError, match="NSL = 5000"):
        designs.given(space, [[40, 1e9, 5000, 1e9, 500]])
    with pytest.raises(ValueError, match="n=0"):
        designs.lhs(space, 0)
