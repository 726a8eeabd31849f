"""Curve emulators for the diagnosis, built from the PCA + GP curve surrogate.

:class:`SurrogateEmulator` adapts a fitted :class:`cohesion_sa.curve_surrogate.CurveSurrogate`
(which predicts curves on a grid normalised by each curve's end displacement) to the
:class:`cohesion_sa.gap.calibrate.CurveEmulator` protocol (curves on the lab band's absolute grid,
in mm). Beyond a predicted curve's end the force is zero when the curve ended broken (below
:data:`cohesion_sa.gap.band.BROKEN_FRACTION` of its peak) and its last value otherwise, the same
rule the lab band applies to replicates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..curve_surrogate import CurveSurrogate
from ..space import ParameterSpace
from .band import BROKEN_FRACTION


def _from_zero(curve) -> np.ndarray:
    """The curve with displacements below zero set to zero.

    A released sample can start under a small residual compression, which a compliant rig (the
    compliance effect) records as a slightly negative displacement (-0.03 mm seen); the curve
    surrogate's normalised grid starts at zero displacement.
    """
    c = np.array(curve, dtype=float)
    c[:, 0] = np.maximum(c[:, 0], 0.0)
    return c


@dataclass
class SurrogateEmulator:
    """A curve surrogate over ``space`` (fitted on design coordinates) as a curve emulator."""

    space: ParameterSpace
    surrogate: CurveSurrogate

    @classmethod
    def fit(cls, space: ParameterSpace, X_physical, curves, *, n_grid: int = 64,
            random_state: int = 0, **options) -> SurrogateEmulator:
        """Fit a curve surrogate on physical points ``X`` and their (n_i, 2) curves (mm, N)."""
        X = space.to_design(space.check_matrix(X_physical))
        sur = CurveSurrogate(n_grid=n_grid, bounds=space.design_bounds,
                             random_state=random_state, **options)
        sur.fit(X, [_from_zero(c) for c in curves])
        return cls(space, sur)

    def predict_curves(self, X_physical, grid) -> tuple[np.ndarray, np.ndarray]:
        """Mean force and its standard deviation on ``grid`` (mm) for each row of X (physical)."""
        X = np.atleast_2d(np.asarray(X_physical, dtype=float))
        pred = self.surrogate.predict(self.space.to_design(X))
        grid = np.asarray(grid, dtype=float)
        n = X.shape[0]
        mean = np.empty((n, grid.size))
        std = np.empty((n, grid.size))
        for i in range(n):
            u = pred.s * max(float(pred.u_end[i]), 1e-12)
            f, sd = pred.force[i], pred.force_std[i]
            broken = f[-1] < BROKEN_FRACTION * max(float(np.max(f)), 1e-300)
            mean[i] = np.interp(grid, u, f, right=0.0 if broken else f[-1])
            std[i] = np.interp(grid, u, sd, right=sd[-1])
        return mean, std
