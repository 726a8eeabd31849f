"""The seed paper's polynomial response models, fitted by OLS, with ANOVA effects.

The paper (DESIGN.md §3) fits, on its factorial DEM runs,

* ``F_max, energy ~ 1 + NS + TS + NSL + YM:NS + YM:TS + NS:NSL`` (R² 0.93 and 0.94),
* ``stiffness ~ 1 + YM + YM² + NSL + NSL² + TSL + TSL²`` (R² 0.99),

and ranks effects by ANOVA (its Fig. 5): F_max driven by NSL, NS and NS×NSL, little by the
tangential parameters; stiffness by YM, then TSL. Here the forms are fitted with statsmodels'
formula API in **design coordinates** (log10 NS, log10 TS; YM in MPa, NSL/TSL in kPa), next to a
full quadratic in the same coordinates, and :func:`compare_with_paper` states where a ranking
agrees with the paper's and where it does not.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from statsmodels.stats.anova import anova_lm

from .designs import Design

PAPER_FORMS = {
    "F_max": "NS + TS + NSL + YM:NS + YM:TS + NS:NSL",
    "energy": "NS + TS + NSL + YM:NS + YM:TS + NS:NSL",
    "stiffness": "YM + I(YM**2) + NSL + I(NSL**2) + TSL + I(TSL**2)",
}
"""Right-hand sides of the paper's three polynomials (intercept implied)."""

PAPER_R2 = {"F_max": 0.93, "energy": 0.94, "stiffness": 0.99}
"""Coefficients of determination the paper reports."""

PAPER_DRIVERS = {
    "F_max": {"top": ("NSL", "NS", "NS:NSL"), "minor": ("TS", "TSL")},
    "stiffness": {"first": "YM", "second": "TSL"},
}
"""The paper's effect ranking (Fig. 5 and its discussion)."""


@dataclass(frozen=True, eq=False)
class PolynomialFit:
    """An OLS fit of one response, its coefficients and its ANOVA table.

    Attributes
    ----------
    response : str
    formula : str
        The full statsmodels formula.
    r2, r2_adj : float
    paper_r2 : float or None
        The paper's R² for this response and form (only for the paper's own forms).
    coefficients : DataFrame
        ``coef, std_err, ci_low, ci_high, p_value`` per term (95 % intervals).
    anova : DataFrame
        statsmodels ``anova_lm`` (type II) with an added ``share`` column: the term's sum of
        squares over the total sum of squares of the response.
    n : int
    result : statsmodels RegressionResults
    coding : {"design", "coded"}
        Coordinates of the fit (see :func:`design_frame`).
    """

    response: str
    formula: str
    r2: float
    r2_adj: float
    paper_r2: float | None
    coefficients: pd.DataFrame
    anova: pd.DataFrame
    n: int
    result: object
    coding: str = "design"

    def summary_row(self) -> dict:
        return {"response": self.response, "formula": self.formula, "n": self.n,
                "R2": self.r2, "R2_adj": self.r2_adj, "paper_R2": self.paper_r2}


CODINGS = ("design", "coded")


def design_frame(design: Design, y, response: str, coding: str = "design") -> pd.DataFrame:
    """Parameter columns and one response column, finite rows only.

    ``coding="design"``: design coordinates (log10 NS, log10 TS, others physical);
    ``coding="coded"``: the same mapped linearly onto [−1, 1] over the space's bounds, which makes
    main effects and interactions (nearly) orthogonal on a factorial, so that type-II ANOVA
    shares mean what they say. Failed runs (non-finite responses) are dropped and counted in
    ``attrs['dropped']``.
    """
    if coding not in CODINGS:
        raise ValueError(f"coding={coding!r}; allowed: {', '.join(CODINGS)}")
    y = np.asarray(y, dtype=float).ravel()
    if y.shape != (len(design),):
        raise ValueError(f"response {response!r} has {y.size} values for a design of "
                         f"{len(design)} points")
    Z = design.X_design
    if coding == "coded":
        Z = 2.0 * design.space.to_unit(Z) - 1.0
    frame = pd.DataFrame(Z, columns=list(design.space.names))
    frame[response] = y
    ok = np.isfinite(y)
    if not ok.any():
        raise ValueError(f"response {response!r} has no finite values")
    out = frame[ok].reset_index(drop=True)
    out.attrs["dropped"] = int((~ok).sum())
    return out


def _fit(frame: pd.DataFrame, response: str, rhs: str, paper_r2, coding) -> PolynomialFit:
    formula = f"{response} ~ {rhs}"
    result = smf.ols(formula, data=frame).fit()
    ci = result.conf_int(0.05)
    coefs = pd.DataFrame({"coef": result.params, "std_err": result.bse, "ci_low": ci[0],
                          "ci_high": ci[1], "p_value": result.pvalues})
    with warnings.catch_warnings():  # non-hierarchical paper forms trigger a rank note
        warnings.simplefilter("ignore")
        table = anova_lm(result, typ=2)
    total = float(np.sum((frame[response] - frame[response].mean()) ** 2))
    table["share"] = table["sum_sq"] / total if total > 0 else np.nan
    return PolynomialFit(response, formula, float(result.rsquared), float(result.rsquared_adj),
                         paper_r2, coefs, table, int(result.nobs), result, coding)


def fit_paper_polynomial(design: Design, y, response: str, *, rhs: str | None = None,
                         coding: str = "design") -> PolynomialFit:
    """Fit the paper's form for ``response`` (``F_max``, ``energy`` or ``stiffness``).

    Intended for the factorial design (``design.scheme == 'factorial'``); other designs are
    accepted (the form does not depend on the sampling) but the paper's R² refers to factorial
    runs. ``rhs`` overrides the right-hand side (then no paper R² is attached).
    """
    if rhs is None:
        if response not in PAPER_FORMS:
            raise ValueError(f"no paper form for response {response!r}; known: "
                             f"{', '.join(PAPER_FORMS)} (or pass rhs=...)")
        rhs, paper_r2 = PAPER_FORMS[response], PAPER_R2[response]
    else:
        paper_r2 = None
    return _fit(design_frame(design, y, response, coding), response, rhs, paper_r2, coding)


def full_quadratic_rhs(names) -> str:
    """All main effects, squares and two-way interactions: the comparison model."""
    names = list(names)
    terms = names + [f"I({n}**2)" for n in names]
    terms += [f"{a}:{b}" for a, b in itertools.combinations(names, 2)]
    return " + ".join(terms)


def fit_full_quadratic(design: Design, y, response: str, coding: str = "coded"
                       ) -> PolynomialFit:
    """Full quadratic in log space (log10 NS, TS), coded to [−1, 1] by default, for ANOVA."""
    return _fit(design_frame(design, y, response, coding), response,
                full_quadratic_rhs(design.space.names), None, coding)


def _term_group(term: str) -> str:
    """``I(YM ** 2)`` → ``YM``; ``NS:NSL`` stays; a plain name stays."""
    if term.startswith("I(") and "**" in term:
        return term[2:].split("**")[0].strip()
    return term


def effect_ranking(fit: PolynomialFit) -> pd.DataFrame:
    """Effects ranked by their share of the response's variance (main effect incl. its square).

    Returns a frame with ``effect``, ``kind`` (main / interaction), ``share``, ``rank``.
    Interactions are written with the parameter names in the space's order, e.g. ``NS:NSL``.
    """
    table = fit.anova.drop(index="Residual", errors="ignore")
    groups = {}
    for term, share in table["share"].items():
        key = _term_group(str(term))
        groups[key] = groups.get(key, 0.0) + float(share)
    frame = pd.DataFrame({"effect": list(groups), "share": list(groups.values())})
    frame["kind"] = np.where(frame["effect"].str.contains(":"), "interaction", "main")
    frame = frame.sort_values("share", ascending=False, ignore_index=True)
    frame["rank"] = np.arange(1, len(frame) + 1)
    return frame


@dataclass(frozen=True)
class Agreement:
    """One claim of the paper checked against our fit."""

    response: str
    claim: str
    ours: str
    agrees: bool

    def sentence(self) -> str:
        verdict = "AGREES" if self.agrees else "DISAGREES"
        return f"{self.response}: paper — {self.claim}; ours — {self.ours}. {verdict}."


def compare_with_paper(fits: dict[str, PolynomialFit], minor_share: float = 0.05
                       ) -> list[Agreement]:
    """Check the paper's effect ranking against ``fits`` (one per response, e.g. full quadratic).

    Claims checked: F_max's three largest effects are {NSL, NS, NS:NSL}; the tangential
    parameters (TS, TSL, as main effects) each explain less than ``minor_share`` of F_max's
    variance; stiffness's largest effect is YM and its second TSL.
    """
    out = []
    if "F_max" in fits:
        rank = effect_ranking(fits["F_max"])
        top = list(rank["effect"][:3])
        want = set(PAPER_DRIVERS["F_max"]["top"])
        out.append(Agreement("F_max", "driven by NSL, NS and NS×NSL (top three)",
                             "top three " + ", ".join(f"{e} ({s:.0%})" for e, s in
                                                      zip(top, rank["share"][:3], strict=True)),
                             set(top) == want))
        shares = dict(zip(rank["effect"], rank["share"], strict=True))
        minors = {n: shares.get(n, 0.0) for n in PAPER_DRIVERS["F_max"]["minor"]}
        out.append(Agreement("F_max", f"little influence of tangential parameters "
                             f"(each < {minor_share:.0%})",
                             ", ".join(f"{n} {s:.1%}" for n, s in minors.items()),
                             all(s < minor_share for s in minors.values())))
    if "stiffness" in fits:
        rank = effect_ranking(fits["stiffness"])
        first, second = rank["effect"][0], rank["effect"][1]
        out.append(Agreement("stiffness", "driven by YM first, then TSL",
                             f"first {first} ({rank['share'][0]:.0%}), second {second} "
                             f"({rank['share'][1]:.0%})",
                             first == PAPER_DRIVERS["stiffness"]["first"]
                             and second == PAPER_DRIVERS["stiffness"]["second"]))
    return out


def polynomial_table(fits) -> pd.DataFrame:
    """R² of each fit next to the paper's."""
    return pd.DataFrame([f.summary_row() for f in fits])
