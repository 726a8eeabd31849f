"""Calibrate a curve emulator to a lab band: weighted least squares on the whole curve.

A *curve emulator* is anything with a parameter space and a vectorised curve prediction on a
displacement grid, with its own predictive standard deviation (a GP curve surrogate; an analytic
curve model with zero uncertainty in tests; the DEM itself is too slow for this inner loop):

    emulator.space                       -> ParameterSpace
    emulator.predict_curves(X, grid)     -> (mean (n, m), std (n, m)); X physical (n, d), grid mm

The misfit of a parameter point θ is the Gaussian −2 log-likelihood over the grid,

    J(θ) = Σ_u [ (μ(θ, u) − F̄(u))² / v(θ, u) + log(v(θ, u) / v_lab(u)) ],
    v = v_lab + σ_em(θ, u)²,   v_lab = s(u)² (1 + 1/K),

with F̄ and s the replicate mean and scatter of the band and σ_em the emulator's own uncertainty,
so that a point where the emulator is unsure weighs less — and the log term keeps the
calibration from preferring regions only because the emulator is unsure there (without it, a
surrogate's wide extrapolation bands at a corner of the space looked like a good fit). For an
exact emulator (σ_em = 0) J is the plain sum of squared standardised residuals. Grid points are
correlated, so J is rescaled by n_eff / m (:func:`effective_sample_size`) before it is used as
−2 log-likelihood.

Minimisation: J on a scrambled Sobol' set in the unit cube (vectorised), then L-BFGS-B from the
best few points. The parameter sets whose rescaled misfit is within :data:`SPREAD_DELTA` of the
best (a likelihood-ratio region) are returned as the spread of the answer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from ..space import ParameterSpace
from .band import Band

SPREAD_DELTA = 4.0
"""Points within this rescaled misfit of the best one form the answer's spread (about a 2σ
likelihood-ratio region in one dimension)."""


FD_STEP = 1e-4
"""Finite-difference step in the unit cube for the misfit gradient."""


class CurveEmulator(Protocol):
    space: ParameterSpace

    def predict_curves(self, X, grid) -> tuple[np.ndarray, np.ndarray]: ...


def effective_sample_size(band: Band) -> float:
    """Number of effectively independent grid points of the band's replicate residuals.

    n_eff = m / τ, with τ = 1 + 2 Σ_k ρ_k the integrated autocorrelation time of the replicates'
    standardised deviations from their mean along the grid, summed until ρ first drops below zero
    (Sokal's windowing, as emcee's autocorrelation estimate). Clipped to [1, m].
    """
    mean, sd = band.mean, band.scatter
    dev = (band.forces - mean) / sd
    dev = dev[:, np.all(np.isfinite(dev), axis=0)]
    m = dev.shape[1]
    if m < 4 or band.k < 2:
        return 1.0
    dev = dev - dev.mean(axis=1, keepdims=True)
    var = np.mean(dev**2)
    if var <= 0:
        return float(m)
    tau = 1.0
    for lag in range(1, m // 2):
        rho = np.mean(dev[:, lag:] * dev[:, :-lag]) / var
        if rho < 0:
            break
        tau += 2 * rho
    return float(np.clip(m / tau, 1.0, m))


@dataclass(frozen=True)
class Calibration:
    """The result of calibrating an emulator to a band.

    Attributes
    ----------
    params : dict
        Best physical parameter point.
    misfit : float
        Rescaled misfit J · n_eff / m at the best point (−2 log-likelihood up to a constant).
    n_params : int
        Number of calibrated parameters (for the information criterion).
    spread : ndarray (k, d)
        Physical parameter points within SPREAD_DELTA of the best misfit.
    curve : ndarray (m, 2)
        Emulated curve at the best point on the band grid (mm, N).
    curve_std : ndarray (m,)
        Emulator standard deviation along that curve.
    """

    params: dict
    misfit: float
    n_params: int
    spread: np.ndarray
    curve: np.ndarray
    curve_std: np.ndarray

    def bic(self, n_eff: float) -> float:
        """Bayesian information criterion: misfit + p log n_eff."""
        return self.misfit + self.n_params * np.log(max(n_eff, 1.0))


def misfit(emulator: CurveEmulator, X_physical, band: Band) -> np.ndarray:
    """Unscaled J (−2 log-likelihood up to a constant) for each row of X (physical)."""
    mu, sd_em = emulator.predict_curves(np.atleast_2d(X_physical), band.grid)
    var_lab = (band.scatter**2) * (1.0 + 1.0 / band.k)
    var = var_lab + sd_em**2
    terms = (mu - band.mean) ** 2 / var + np.log(var / var_lab)
    ok = np.isfinite(band.mean)
    return np.sum(terms[:, ok], axis=1)


def calibrate(emulator: CurveEmulator, band: Band, *, n_scan: int = 512, n_starts: int = 6,
              seed: int = 0) -> Calibration:
    """Calibrate ``emulator`` to ``band`` (see module docstring); deterministic for a seed."""
    space = emulator.space
    m = int(np.sum(np.isfinite(band.mean)))
    scale = effective_sample_size(band) / m

    def j_unit(U):
        X = space.to_physical(space.from_unit(np.clip(np.atleast_2d(U), 0.0, 1.0)))
        return misfit(emulator, X, band) * scale

    U0 = qmc.Sobol(d=space.dim, scramble=True, seed=seed).random(n_scan)
    J0 = j_unit(U0)
    order = np.argsort(J0)
    found_U, found_J = [U0], [J0]
    eye = np.eye(space.dim) * FD_STEP

    def value_and_gradient(u):
        # one batched emulator call for the point and its d forward (or, at the upper bound,
        # backward) neighbours: d + 1 times fewer calls than scipy's own finite differences
        step = np.where(u + FD_STEP <= 1.0, 1.0, -1.0)[:, None] * eye
        J = j_unit(np.vstack([u, u + step]))
        return float(J[0]), (J[1:] - J[0]) / np.diag(step)

    for i in order[:n_starts]:
        res = minimize(value_and_gradient, U0[i], method="L-BFGS-B", jac=True,
                       bounds=[(0.0, 1.0)] * space.dim, options={"maxiter": 200})
        found_U.append(np.atleast_2d(res.x))
        found_J.append(np.atleast_1d(res.fun))
    U = np.vstack(found_U)
    J = np.concatenate(found_J)
    best = int(np.argmin(J))
    X = space.to_physical(space.from_unit(U))
    spread = X[J <= J[best] + SPREAD_DELTA]
    mu, sd = emulator.predict_curves(X[best : best + 1], band.grid)
    params = dict(zip(space.names, (float(v) for v in X[best]), strict=True))
    params.update(space.fixed)
    return Calibration(params, float(J[best]), space.dim, spread,
                       np.column_stack([band.grid, mu[0]]), sd[0])
