"""Adaptive design: add runs where the surrogate is least certain until a held-out target is met.

Start from a small space-filling design, fit a :class:`~cohesion_sa.surrogates.GPSurrogate`,
and add batches of points of largest predictive standard deviation among a Sobol' candidate
pool (maximum-variance sampling; within a batch the GP is conditioned on the points already
chosen with fixed hyperparameters — the "kriging believer" rule, whose variance does not depend on
the unknown responses). Stop when the error on a fixed held-out set is at or below the target.

:func:`one_shot_size` answers the comparison question: how many runs a one-shot space-filling
design needs for the same held-out error.

The model is reached only through ``evaluate(design) -> ndarray`` (one response per row), so the
caller decides how runs are executed (locally, through the run store, on a cluster).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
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


def _batch(surrogate: GPSurrogate, candidates_unit: np.ndarray, size: int) -> np.ndarray:
    """Indices of ``size`` candidates chosen greedily by largest conditional variance."""
    gp = surrogate.gp_
    Xt = gp.X_train_.copy()
    chosen = []
    for _ in range(size):
        believer = GaussianProcessRegressor(gp.kernel_, alpha=gp.alpha, optimizer=None,
                                            normalize_y=False)
        believer.fit(Xt, np.zeros(len(Xt)))  # variance does not depend on the responses
        _, sd = believer.predict(candidates_unit, return_std=True)
        sd[chosen] = -1.0
        j = int(np.argmax(sd))
        chosen.append(j)
        Xt = np.vstack([Xt, candidates_unit[j]])
    return np.array(chosen)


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
