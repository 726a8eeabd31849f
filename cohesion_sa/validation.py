"""Validation of surrogates against held-out runs: scores, interval coverage, parity plots,
learning curves.

Everything here takes explicit arrays (design coordinates ``X``, responses ``y``) and a fitted
estimator with ``predict(X, return_std=True)`` and ``predict_interval(X, level)``; it never looks
at how the runs were produced.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd


@dataclass(frozen=True)
class ValidationResult:
    """Held-out scores of one response.

    Attributes
    ----------
    response : str
    n : int
        Held-out runs.
    r2 : float
        1 − SS_res / SS_tot about the held-out mean.
    rmse, max_error : float
        Root-mean-square and maximum absolute error (response units).
    coverage : float
        Fraction of held-out values inside the ``level`` predictive intervals.
    level : float
    y_true, y_pred, y_low, y_high : ndarray
        The held-out values and predictions (for parity plots).
    """

    response: str
    n: int
    r2: float
    rmse: float
    max_error: float
    coverage: float
    level: float
    y_true: np.ndarray
    y_pred: np.ndarray
    y_low: np.ndarray
    y_high: np.ndarray

    def scores(self) -> dict:
        """JSON-able scalars."""
        d = asdict(self)
        return {k: v for k, v in d.items() if not isinstance(v, np.ndarray)}


def _check_pair(X, y):
    X = np.atleast_2d(np.asarray(X, dtype=float))
    y = np.asarray(y, dtype=float).ravel()
    if len(X) != len(y):
        raise ValueError(f"{len(X)} held-out points but {len(y)} responses")
    if len(y) < 2:
        raise ValueError(f"validation needs at least 2 held-out runs; got {len(y)}")
    if not np.all(np.isfinite(y)):
        raise ValueError(f"{int((~np.isfinite(y)).sum())} held-out responses are not finite")
    return X, y


def scores(y_true, y_pred, y_low, y_high, *, response="y", level=0.95) -> ValidationResult:
    """R², RMSE, maximum error and interval coverage from explicit arrays."""
    y_true, y_pred = np.asarray(y_true, float), np.asarray(y_pred, float)
    y_low, y_high = np.asarray(y_low, float), np.asarray(y_high, float)
    err = y_pred - y_true
    ss_tot = float(np.sum((y_true - y_true.mean()) ** 2))
    r2 = 1.0 - float(np.sum(err**2)) / ss_tot if ss_tot > 0 else float("nan")
    cover = float(np.mean((y_low <= y_true) & (y_true <= y_high)))
    return ValidationResult(response, len(y_true), r2, float(np.sqrt(np.mean(err**2))),
                            float(np.max(np.abs(err))), cover, level, y_true, y_pred, y_low,
                            y_high)


def validate(surrogate, X, y, *, response="y", level=0.95) -> ValidationResult:
    """Score a fitted surrogate on held-out design coordinates ``X`` and responses ``y``."""
    X, y = _check_pair(X, y)
    pred = surrogate.predict(X)
    lo, hi = surrogate.predict_interval(X, level=level)
    return scores(y, pred, lo, hi, response=response, level=level)


def validate_set(surrogates, X_physical, responses, *, level=0.95) -> list[ValidationResult]:
    """Validate every response of a :class:`~cohesion_sa.surrogates.SurrogateSet`.

    ``responses`` maps response names to held-out values (a dict or a DataFrame).
    """
    Xd = surrogates.space.to_design(surrogates.space.check_matrix(X_physical))
    return [validate(m, Xd, responses[name], response=name, level=level)
            for name, m in surrogates.models.items()]


def validation_table(results: Sequence[ValidationResult]) -> pd.DataFrame:
    return pd.DataFrame([r.scores() for r in results]).set_index("response")


def learning_curve(make_estimator: Callable[[], object], X_train, y_train, X_test, y_test,
                   sizes: Sequence[int], *, level=0.95) -> pd.DataFrame:
    """Held-out scores against the number of training runs.

    The first ``n`` rows of the training set are used for each ``n`` in ``sizes`` (order the
    training design so that prefixes are space-filling, e.g. Sobol' points).
    """
    X_train, y_train = _check_pair(X_train, y_train)
    X_test, y_test = _check_pair(X_test, y_test)
    rows = []
    for n in sizes:
        n = int(n)
        if not 2 <= n <= len(X_train):
            raise ValueError(f"training size {n} outside [2, {len(X_train)}]")
        est = make_estimator().fit(X_train[:n], y_train[:n])
        res = validate(est, X_test, y_test, level=level)
        rows.append({"n_train": n, "r2": res.r2, "rmse": res.rmse,
                     "max_error": res.max_error, "coverage": res.coverage})
    return pd.DataFrame(rows)


def parity_plot(results: Sequence[ValidationResult], path) -> Path:
    """Predicted vs held-out values with 95 % interval bars, one panel per response (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = list(results)
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 4.0), squeeze=False)
    for ax, r in zip(axes[0], results, strict=True):
        inside = (r.y_low <= r.y_true) & (r.y_true <= r.y_high)
        if r.n <= 200:
            yerr = np.vstack([r.y_pred - r.y_low, r.y_high - r.y_pred])
            ax.errorbar(r.y_true[inside], r.y_pred[inside], yerr=yerr[:, inside], fmt="o",
                        ms=3, color="tab:blue", ecolor="0.7", elinewidth=0.8,
                        label="inside interval")
            ax.errorbar(r.y_true[~inside], r.y_pred[~inside], yerr=yerr[:, ~inside], fmt="o",
                        ms=3, color="tab:red", ecolor="tab:red", elinewidth=0.8,
                        label="outside interval")
        else:  # thousands of points: bars would hide the cloud; log axes show every decade
            ax.scatter(r.y_true[inside], r.y_pred[inside], s=3, alpha=0.4, color="tab:blue",
                       label="inside interval")
            ax.scatter(r.y_true[~inside], r.y_pred[~inside], s=4, alpha=0.8, color="tab:red",
                       label="outside interval")
            if min(r.y_true.min(), r.y_pred.min()) > 0:
                from matplotlib.ticker import NullFormatter

                ax.set_xscale("log")
                ax.set_yscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())
                ax.yaxis.set_minor_formatter(NullFormatter())
        lo = min(r.y_true.min(), r.y_pred.min())
        hi = max(r.y_true.max(), r.y_pred.max())
        ax.plot([lo, hi], [lo, hi], "k--", lw=1)
        ax.set_xlabel(f"held-out {r.response}")
        ax.set_ylabel(f"surrogate {r.response}")
        ax.set_title(f"{r.response}: R²={r.r2:.3f}, cover {r.coverage:.0%} (n={r.n})",
                     fontsize=10)
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path = path if hasattr(path, "write") else Path(path)  # a file name or a binary buffer
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return path


def learning_curve_plot(curves: dict[str, pd.DataFrame], path) -> Path:
    """Held-out RMSE (normalised by each curve's largest) and R² against training runs (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.8))
    for name, c in curves.items():
        ax1.plot(c["n_train"], c["rmse"] / c["rmse"].max(), "o-", label=name)
        ax2.plot(c["n_train"], c["r2"], "o-", label=name)
    ax1.set_yscale("log")
    ax1.set_xlabel("training runs")
    ax1.set_ylabel("held-out RMSE / largest")
    ax2.set_xlabel("training runs")
    ax2.set_ylabel("held-out R²")
    ax2.axhline(0.95, color="0.5", ls="--", lw=1)
    for ax in (ax1, ax2):
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
