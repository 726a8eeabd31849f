"""Adaptive design: add runs where the surrogate is least certain until a held-out target is met.

Start from a small space-filling design, fit a :class:`~cohesion_sa.surrogates.GPSurrogate`,
and add batches of points of largest predictive standard deviation among a Sobol' candidate
pool (maximum-variance sampling; within a batch the GP is conditioned on the points already
chosen with fixed hyperparameters — the "kriging believer" rule, whose variance does not depend on
the unknown responses). Stop when the error on a fixed held-out set is at or below the target.

:func:`augment_design` spends a fixed budget of runs the same way for several responses at once,
optionally on the responses' own scale (where a held-out R² is judged), without looking at any
held-out run.

:func:`one_shot_size` answers the comparison question: how many runs a one-shot space-filling
design needs for the same held-out error.

The model is reached only through ``evaluate(design) -> ndarray`` (one response per row), so the
caller decides how runs are executed (locally, through the run store, on a cluster).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import qmc
from sklearn.gaussian_process import GaussianProcessRegressor

from .designs import Design, given, lhs
from .space import ParameterSpace
from .surrogates import GPSurrogate


def normalised_rmse(surrogate, X_design, y) -> float:
    """Held-out RMSE divided by the held-out standard deviation (≈ sqrt(1 − R²))."""
    err = surrogate.predict(X_design) - y
    return float(np.sqrt(np.mean(err**2)) / np.std(y))


@dataclass(frozen=True, eq=False)
class AdaptiveResult:
    """Outcome of :func:`adaptive_design`.

    Attributes
    ----------
    design : Design
        All points run (the initial design first), a ``given`` design.
    y : ndarray
        Their responses.
    surrogate : GPSurrogate
        Fitted on all of them.
    history : DataFrame
        ``n_runs``, ``error`` after each refit.
    reached : bool
        Whether the target was met within ``max_runs``.
    target : float
    """

    design: Design
    y: np.ndarray
    surrogate: GPSurrogate
    history: pd.DataFrame
    reached: bool
    target: float

    @property
    def n_runs(self) -> int:
        return len(self.y)


def _believers(surrogates: Sequence[GPSurrogate]) -> list:
    """One fixed-hyperparameter copy of each surrogate's GP ("kriging believer")."""
    return [GaussianProcessRegressor(s.gp_.kernel_, alpha=s.gp_.alpha, optimizer=None,
                                     normalize_y=False) for s in surrogates]


def _batch(surrogates, candidates_unit: np.ndarray, size: int,
           scale: str = "fitted") -> np.ndarray:
    """Indices of ``size`` candidates chosen greedily by largest conditional variance.

    ``surrogates`` is one :class:`GPSurrogate` or a sequence of them fitted on the same points;
    the criterion is the sum over surrogates of the predictive variance divided by that
    surrogate's training variance, so each response counts by its share of ``1 − R²``.

    ``scale="fitted"`` takes the variance on the scale the GP was fitted on (``log y`` for
    ``log_y`` surrogates); ``scale="response"`` the log-normal variance on the response's own
    scale, ``exp(2μ + s²) (exp(s²) − 1)`` with μ the current latent mean of ``log y`` and s² the
    conditional latent variance (on a Box–Cox scale, the same variance by Gauss–Hermite) — the
    scale a held-out R² is judged on, which sends runs where the response is both large and
    uncertain. The conditional variance does not depend on the
    unknown responses; μ is held at the current fit's.
    """
    if scale not in ("fitted", "response"):
        raise ValueError(f"scale={scale!r}; allowed: fitted, response")
    if isinstance(surrogates, GPSurrogate):
        surrogates = [surrogates]
    surrogates = list(surrogates)
    Xt = surrogates[0].gp_.X_train_.copy()
    for sur in surrogates[1:]:
        if sur.gp_.X_train_.shape != Xt.shape or not np.allclose(sur.gp_.X_train_, Xt):
            raise ValueError("the surrogates of one batch must be fitted on the same points")
    weights, means = [], []
    for sur in surrogates:
        y_t = sur.gp_.y_train_ * sur.y_scale_ + sur.y_mean_  # fitted scale
        if scale == "response" and sur.log_y:
            mu, _ = sur._latent_unit(candidates_unit)
            means.append(mu)
            weights.append(1.0 / max(float(np.var(sur.inverse_y(y_t))), 1e-300))
        else:
            means.append(None)
            weights.append(1.0 / max(float(np.var(y_t)), 1e-300))
    believers = _believers(surrogates)
    chosen = []
    for _ in range(size):
        crit = np.zeros(len(candidates_unit))
        for sur, b, w, mu in zip(surrogates, believers, weights, means, strict=True):
            b.fit(Xt, np.zeros(len(Xt)))  # the variance does not depend on the responses
            _, sd = b.predict(candidates_unit, return_std=True)
            var = np.maximum((sd * sur.y_scale_) ** 2 - sur.noise_variance_, 0.0)  # latent
            if mu is not None and sur._lambda == 0.0:
                var = np.exp(2 * mu + var) * np.expm1(var)
            elif mu is not None:  # a Box–Cox scale: its Gauss–Hermite response variance
                var = sur.response_moments(mu, np.sqrt(var))[1] ** 2
            crit += w * var
        crit[chosen] = -np.inf
        j = int(np.argmax(crit))
        chosen.append(j)
        Xt = np.vstack([Xt, candidates_unit[j]])
    return np.array(chosen)


def augment_design(evaluate: Callable[[Design], Mapping[str, np.ndarray]],
                   space: ParameterSpace, design: Design, Y: Mapping[str, np.ndarray], *,
                   runs: int, batch_size: int = 16, n_candidates: int = 4096,
                   scale: str = "response",
                   make_surrogate: Callable[[str], GPSurrogate] | None = None,
                   seed: int = 0) -> tuple[Design, dict[str, np.ndarray], pd.DataFrame]:
    """Add ``runs`` points to ``design`` where the responses' surrogates are least certain.

    A fixed budget, not a held-out stopping rule: the held-out runs stay held out and judge the
    result. Each batch refits one surrogate per response on everything run so far and picks the
    ``batch_size`` candidates of a scrambled Sobol' pool with the largest summed conditional
    variance (:func:`_batch`, on ``scale``).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(design) -> {response: ndarray (len(design),)}`` for the new points.
    design, Y : Design and {response: ndarray}
        The runs made so far (e.g. a Latin hypercube) and their responses.
    make_surrogate : callable, optional
        ``make_surrogate(response) -> unfitted GPSurrogate``; default Matérn 5/2 with ``log_y``.

    Returns
    -------
    (design, Y, history): all points (the given ones first), their responses, and one row per
    added batch (``n_runs`` after it, ``batch`` number).
    """
    for name, v, lo in (("runs", runs, 0), ("batch_size", batch_size, 1),
                        ("n_candidates", n_candidates, 1)):
        if isinstance(v, bool) or int(v) != v or v < lo:
            raise ValueError(f"{name}={v!r}; need an integer >= {lo}")
    if runs > n_candidates:
        raise ValueError(f"runs={runs} exceeds n_candidates={n_candidates}")
    if scale not in ("fitted", "response"):
        raise ValueError(f"scale={scale!r}; allowed: fitted, response")
    make_surrogate = make_surrogate or (lambda name: GPSurrogate(
        bounds=space.design_bounds, log_y=True, n_restarts_optimizer=1, random_state=seed))
    Y = {r: np.asarray(v, dtype=float) for r, v in Y.items()}
    for r, v in Y.items():
        if len(v) != len(design):
            raise ValueError(f"Y[{r!r}] has {len(v)} values for {len(design)} design points")
    pool = qmc.Sobol(space.dim, scramble=True, seed=seed + 1).random(n_candidates)
    used = np.zeros(n_candidates, bool)
    rows = []
    added = 0
    while added < runs:
        surs = [make_surrogate(r).fit(design.X_design, Y[r]) for r in Y]
        size = min(batch_size, runs - added)
        free = np.flatnonzero(~used)
        cand = surs[0]._unit(space.from_unit(pool[free]))
        pick = free[_batch(surs, cand, size, scale=scale)]
        used[pick] = True
        new = given(space, space.to_physical(space.from_unit(pool[pick])))
        got = evaluate(new)
        missing = set(Y) - set(got)
        if missing:
            raise ValueError(f"evaluate returned no {', '.join(sorted(missing))}")
        Y = {r: np.concatenate([Y[r], np.asarray(got[r], dtype=float)]) for r in Y}
        design = design.concat(new)
        added += size
        rows.append({"n_runs": len(design), "batch": len(rows) + 1})
    return design, Y, pd.DataFrame(rows)


def adaptive_design(evaluate: Callable[[Design], np.ndarray], space: ParameterSpace,
                    validation: tuple[Design, np.ndarray], *, target: float,
                    n_initial: int = 10, batch_size: int = 5, max_runs: int = 200,
                    n_candidates: int = 2048,
                    make_surrogate: Callable[[], GPSurrogate] | None = None,
                    seed: int = 0) -> AdaptiveResult:
    """Grow a design until the held-out normalised RMSE is at most ``target``.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(design) -> ndarray (len(design),)``: runs the model on the new points.
    space : ParameterSpace
    validation : (Design, ndarray)
        Held-out points and responses, never used in fitting.
    target : float
        Normalised RMSE (RMSE / std of held-out responses) to reach, e.g. 0.1 (R² ≈ 0.99).
    n_initial, batch_size, max_runs, n_candidates : int
    make_surrogate : callable, optional
        Returns an unfitted GPSurrogate (default: Matérn 5/2 on the space's bounds).
    seed : int
        Seeds the initial LHS, the candidate pool and the surrogate.
    """
    if not target > 0:
        raise ValueError(f"target={target!r}; need a positive normalised RMSE")
    for name, v, lo in (("n_initial", n_initial, 2), ("batch_size", batch_size, 1),
                        ("max_runs", max_runs, n_initial), ("n_candidates", n_candidates, 1)):
        if int(v) != v or v < lo:
            raise ValueError(f"{name}={v!r}; need an integer >= {lo}")
    make_surrogate = make_surrogate or (lambda: GPSurrogate(
        bounds=space.design_bounds, n_restarts_optimizer=1, random_state=seed))
    X_val = validation[0].X_design
    y_val = np.asarray(validation[1], dtype=float)
    design = lhs(space, n_initial, seed=seed)
    y = np.asarray(evaluate(design), dtype=float)
    pool = qmc.Sobol(space.dim, scramble=True, seed=seed + 1).random(n_candidates)
    used = np.zeros(n_candidates, bool)
    rows = []
    while True:
        sur = make_surrogate().fit(design.X_design, y)
        err = normalised_rmse(sur, X_val, y_val)
        rows.append({"n_runs": len(y), "error": err})
        if err <= target or len(y) >= max_runs:
            break
        size = min(batch_size, max_runs - len(y))
        free = np.flatnonzero(~used)
        cand = sur._unit(space.from_unit(pool[free]))
        pick = free[_batch(sur, cand, size)]
        used[pick] = True
        new = given(space, space.to_physical(space.from_unit(pool[pick])))
        y = np.concatenate([y, np.asarray(evaluate(new), dtype=float)])
        design = design.concat(new)
    return AdaptiveResult(design, y, sur, pd.DataFrame(rows), bool(err <= target), target)


def one_shot_size(evaluate: Callable[[Design], np.ndarray], space: ParameterSpace,
                  validation: tuple[Design, np.ndarray], *, target: float,
                  sizes: Sequence[int], make_surrogate: Callable[[], GPSurrogate] | None = None,
                  seed: int = 0) -> pd.DataFrame:
    """Held-out error of one-shot LHS designs of each size; ``attrs['n_needed']`` the smallest
    size meeting ``target`` (``None`` if none does)."""
    make_surrogate = make_surrogate or (lambda: GPSurrogate(
        bounds=space.design_bounds, n_restarts_optimizer=1, random_state=seed))
    X_val, y_val = validation[0].X_design, np.asarray(validation[1], dtype=float)
    rows = []
    for n in sizes:
        d = lhs(space, int(n), seed=seed)
        sur = make_surrogate().fit(d.X_design, np.asarray(evaluate(d), dtype=float))
        rows.append({"n_runs": int(n), "error": normalised_rmse(sur, X_val, y_val)})
    frame = pd.DataFrame(rows)
    ok = frame[frame["error"] <= target]
    frame.attrs["n_needed"] = int(ok["n_runs"].min()) if len(ok) else None
    return frame
