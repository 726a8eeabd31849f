"""The paper's polynomial forms: OLS recovers known coefficients; ANOVA ranks known effects."""

import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.polynomials import (
    PAPER_R2,
    compare_with_paper,
    design_frame,
    effect_ranking,
    fit_full_quadratic,
    fit_paper_polynomial,
)
from cohesion_sa.space import paper_space


@pytest.fixture(scope="module")
def factorial():
    return designs.factorial(paper_space())


def _coords(design):
    return design.X_design.T  # YM, log10 NS, NSL, log10 TS, TSL


def test_paper_form_recovers_known_coefficients(factorial):
    YM, NS, NSL, TS, TSL = _coords(factorial)
    truth = {"Intercept": 3.0, "NS": 1.2, "TS": -0.4, "NSL": 0.01, "YM:NS": 0.02,
             "YM:TS": -0.01, "NS:NSL": 0.002}
    rng = np.random.default_rng(0)
    y = (3.0 + 1.2 * NS - 0.4 * TS + 0.01 * NSL + 0.02 * YM * NS - 0.01 * YM * TS
         + 0.002 * NS * NSL + rng.normal(0, 0.05, len(YM)))
    fit = fit_paper_polynomial(factorial, y, "F_max")
    assert fit.paper_r2 == PAPER_R2["F_max"] == 0.93 and fit.n == 243
    # Each estimate within 5 of its standard errors of the truth: a 5-sigma miss has
    # probability ~6e-7 per coefficient, while a wrong term or design matrix misses by far more.
    for term, value in truth.items():
        row = fit.coefficients.loc[term]
        assert abs(row["coef"] - value) < 5 * row["std_err"], term
    assert fit.r2 > 0.99


def test_exact_polynomial_gives_r2_one_and_nans_are_dropped(factorial):
    YM, NS, NSL, TS, TSL = _coords(factorial)
    y = 16 + 0.62 * YM - 0.0057 * YM**2 + 0.002 * NSL - 1e-6 * NSL**2 + 0.004 * TSL
    fit = fit_paper_polynomial(factorial, y, "stiffness")
    assert fit.r2 == pytest.approx(1.0, abs=1e-10)
    assert fit.coefficients.loc["I(YM ** 2)", "coef"] == pytest.approx(-0.0057, rel=1e-8)
    y2 = y.copy()
    y2[:3] = np.nan
    frame = design_frame(factorial, y2, "stiffness")
    assert len(frame) == 240 and frame.attrs["dropped"] == 3
    with pytest.raises(ValueError, match="no paper form for response 'bogus'"):
        fit_paper_polynomial(factorial, y, "bogus")
    with pytest.raises(ValueError, match="coding='raw'"):
        fit_full_quadratic(factorial, y, "stiffness", coding="raw")


def test_anova_shares_of_an_orthogonal_model_are_exact(factorial):
    # y = 2 a + b in coded units on a balanced factorial: SS_a / SS_b = 4 exactly (YM, TS are
    # symmetric 3-level factors in coded units, so their columns are orthogonal).
    coded = 2 * factorial.space.to_unit(factorial.X_design) - 1
    y = 2 * coded[:, 0] + coded[:, 3]
    fit = fit_full_quadratic(factorial, y, "F_max")
    rank = effect_ranking(fit)
    assert list(rank["effect"][:2]) == ["YM", "TS"]
    assert rank["share"][0] == pytest.approx(0.8, abs=1e-9)
    assert rank["share"][1] == pytest.approx(0.2, abs=1e-9)


def test_compare_with_paper_states_agreement_and_disagreement(factorial):
    YM, NS, NSL, TS, TSL = _coords(factorial)
    rng = np.random.default_rng(1)
    paper_like = 2 + 1.5 * NS + 0.01 * NSL + 0.004 * (NS - 9) * (NSL - 500) + rng.normal(0, .1, 243)
    stiff = 5 + 0.3 * YM - 0.002 * YM**2 + 0.004 * TSL
    fits = {"F_max": fit_full_quadratic(factorial, paper_like, "F_max"),
            "stiffness": fit_full_quadratic(factorial, stiff, "stiffness")}
    verdicts = compare_with_paper(fits)
    assert [a.agrees for a in verdicts] == [True, True, True]
    # Tangential parameters dominating F_max and NSL dominating stiffness: all disagree.
    other = {"F_max": fit_full_quadratic(factorial, 3 * TS + 0.01 * TSL, "F_max"),
             "stiffness": fit_full_quadratic(factorial, 0.01 * NSL + 0.001 * YM, "stiffness")}
    verdicts = compare_with_paper(other)
    assert [a.agrees for a in verdicts] == [False, False, False]
    assert "DISAGREES" in verdicts[0].sentence() and "TS" in verdicts[1].ours
