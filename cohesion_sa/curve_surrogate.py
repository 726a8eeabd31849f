"""Surrogate of whole force–displacement curves: normalised grid, principal components, one GP each.

Each training curve ``(u, F)`` (displacement mm, force N) is described by its end displacement
``u_end`` and its force on a common **normalised** grid ``s = u/u_end ∈ [0, 1]`` (linear
interpolation). The forces are reduced to principal components (PCA by SVD of the centred
matrix); one :class:`~cohesion_sa.surrogates.GPSurrogate` predicts each component score and one
more predicts ``log u_end``. A prediction is a whole curve with a pointwise standard deviation:

    var F(s) = Σ_k σ_k² φ_k(s)² + r(s),

with σ_k the GP standard deviation of score k, φ_k the component and r(s) the training
reconstruction error of the truncated basis, so the band does not shrink below what the basis
cannot represent. The inverse query (:mod:`cohesion_sa.queries`) and the gap diagnosis use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from .surrogates import GPSurrogate


class CurvePrediction(NamedTuple):
    """Predicted curves on the normalised grid.

    Attributes
    ----------
    s : ndarray (m,)
        Normalised grid, 0 … 1.
    u_end, u_end_std : ndarray (n,)
        End displacement (mm), log-normal mean and standard deviation.
    force, force_std : ndarray (n, m)
        Force (N) on the grid and its pointwise standard deviation.
    """

    s: np.ndarray
    u_end: np.ndarray
    u_end_std: np.ndarray
    force: np.ndarray
    force_std: np.ndarray

    def curve(self, i: int = 0) -> np.ndarray:
        """Curve ``i`` as an (m, 2) array of displacement (mm) and force (N)."""
        return np.column_stack([self.s * self.u_end[i], self.force[i]])


def resample_curve(curve, n_grid: int) -> tuple[float, np.ndarray]:
    """``(u_end, F(s))`` of one (n, 2) curve on ``n_grid`` normalised points.

    Displacement must start at or above 0, be non-decreasing and end above 0.
    """
    from reference_dem.tensile.responses import check_curve

    c = check_curve(curve, min_points=2)
    u, f = c[:, 0], c[:, 1]
    if u[-1] <= 0 or u[0] < 0:
        raise ValueError(f"curve displacement spans [{u[0]:g}, {u[-1]:g}] mm; need 0 <= u, "
                         "u_end > 0")
    s = np.linspace(0.0, 1.0, n_grid)
    return float(u[-1]), np.interp(s * u[-1], u, f)


class CurveSurrogate(BaseEstimator):
    """PCA + GP surrogate of force–displacement curves.

    Parameters
    ----------
    n_grid : int
        Points of the normalised grid.
    n_components : int or None
        Principal components kept; ``None``: the fewest explaining ``variance`` of the curves.
    variance : float
        Explained-variance target when ``n_components`` is None.
    kernel, bounds, n_restarts_optimizer, random_state
        Passed to each :class:`GPSurrogate` (``bounds``: the space's design bounds).
    """

    def __init__(self, n_grid=64, n_components=None, variance=0.999, kernel="matern52",
                 bounds=None, n_restarts_optimizer=1, random_state=None):
        self.n_grid = n_grid
        self.n_components = n_components
        self.variance = variance
        self.kernel = kernel
        self.bounds = bounds
        self.n_restarts_optimizer = n_restarts_optimizer
        self.random_state = random_state

    def _gp(self, log_y: bool = False):
        return GPSurrogate(kernel=self.kernel, bounds=self.bounds, log_y=log_y, noise=True,
                           n_restarts_optimizer=self.n_restarts_optimizer,
                           random_state=self.random_state)

    def fit(self, X, curves: Sequence):
        """Fit on design coordinates ``X`` (n, d) and ``n`` curves, each (m_i, 2). Returns self."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if len(curves) != len(X):
            raise ValueError(f"{len(X)} parameter points but {len(curves)} curves")
        if int(self.n_grid) < 4:
            raise ValueError(f"n_grid={self.n_grid!r}; need >= 4")
        if not 0 < self.variance <= 1:
            raise ValueError(f"variance={self.variance!r}; need 0 < variance <= 1")
        pairs = [resample_curve(c, int(self.n_grid)) for c in curves]
        u_end = np.array([p[0] for p in pairs])
        F = np.vstack([p[1] for p in pairs])
        self.s_ = np.linspace(0.0, 1.0, int(self.n_grid))
        self.mean_ = F.mean(axis=0)
        _, sing, vt = np.linalg.svd(F - self.mean_, full_matrices=False)
        ratio = sing**2 / max(np.sum(sing**2), 1e-300)
        kmax = max(1, min(len(X) - 1, len(sing)))
        if self.n_components is None:
            k = int(np.searchsorted(np.cumsum(ratio), self.variance) + 1)
        else:
            k = int(self.n_components)
            if not 1 <= k <= kmax:
                raise ValueError(f"n_components={k}; need 1 <= n_components <= {kmax}")
        k = min(k, kmax)
        self.components_ = vt[:k]
        self.explained_variance_ratio_ = ratio[:k]
        scores = (F - self.mean_) @ self.components_.T
        recon = self.mean_ + scores @ self.components_
        self.residual_var_ = np.mean((F - recon) ** 2, axis=0)
        self.score_models_ = [self._gp().fit(X, scores[:, j]) for j in range(k)]
        self.u_end_model_ = self._gp(log_y=True).fit(X, u_end)
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X, include_noise=True) -> CurvePrediction:
        """Mean curves and pointwise standard deviations at design coordinates ``X``."""
        check_is_fitted(self, "components_")
        X = np.atleast_2d(np.asarray(X, dtype=float))
        mus, sds = zip(*(m.predict(X, return_std=True, include_noise=include_noise)
                         for m in self.score_models_), strict=True)
        mu, sd = np.column_stack(mus), np.column_stack(sds)
        force = self.mean_ + mu @ self.components_
        var = (sd**2) @ (self.components_**2) + self.residual_var_
        u, u_sd = self.u_end_model_.predict(X, return_std=True, include_noise=include_noise)
        return CurvePrediction(self.s_, u, u_sd, force, np.sqrt(var))

    def sample(self, X, n_draws: int, random_state=None):
        """Draws of whole curves: ``(u_end (D, n), force (D, n, m))``, independent per point."""
        check_is_fitted(self, "components_")
        X = np.atleast_2d(np.asarray(X, dtype=float))
        rng = np.random.default_rng(random_state)
        scores = np.stack([m.sample_posterior(X, n_draws, random_state=rng)
                           for m in self.score_models_], axis=-1)  # (D, n, k)
        force = self.mean_ + scores @ self.components_
        force = force + rng.standard_normal(force.shape) * np.sqrt(self.residual_var_)
        u_end = self.u_end_model_.sample_posterior(X, n_draws, random_state=rng)
        return u_end, force
