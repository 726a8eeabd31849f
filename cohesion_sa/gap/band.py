"""The lab band: replicate force–displacement curves on a common displacement grid.

Replicate lab curves are recorded at different displacements and end at different points. The
band resamples them onto one grid so that a model curve can be compared point by point with the
replicate mean and the replicate scatter.

Conventions
-----------
Displacement in mm, force in N. A replicate that ended *broken* (its last force below
``broken_fraction`` of its own peak) carries zero force beyond its last point — a broken sample
transmits no force. A replicate that ended unbroken is unobserved beyond its last point (NaN) and
is left out of the mean and scatter there.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from reference_dem.tensile.responses import check_curve

BROKEN_FRACTION = 0.1
"""A record whose last force is below this fraction of its own peak ended broken."""

SCATTER_FLOOR = 0.02
"""Smallest scatter admitted, as a fraction of the band's peak force.

Without a floor the scatter vanishes where every replicate is broken (the tail) and any model
force there would count as an infinite gap. Two per cent of the peak is below the resolution of a
typical soil tensile rig's load cell at this range and above the noise of a simulated curve.
"""


def _as_curve(name: str, curve) -> np.ndarray:
    return check_curve(curve, f"curve {name!r}", min_points=3)


def resample(curve, grid: np.ndarray, *, broken_fraction: float = BROKEN_FRACTION) -> np.ndarray:
    """Force of one curve on ``grid`` (mm): linear interpolation inside, see module doc outside."""
    c = _as_curve("curve", curve)
    u, f = c[:, 0], c[:, 1]
    peak = np.max(f)
    beyond = 0.0 if f[-1] < broken_fraction * peak else np.nan
    out = np.interp(grid, u, f, left=0.0, right=np.nan)
    out[grid > u[-1]] = beyond
    return out


@dataclass(frozen=True)
class Band:
    """Replicate curves resampled on a common grid.

    Attributes
    ----------
    grid : ndarray (m,)
        Displacement grid, mm, from 0 to the longest record.
    forces : ndarray (k, m)
        Each replicate's force on the grid, N (NaN where unobserved).
    names : tuple of str
        Replicate ids in row order.
    """

    grid: np.ndarray
    forces: np.ndarray
    names: tuple[str, ...]

    @classmethod
    def from_curves(cls, curves: Mapping[str, np.ndarray], n_grid: int = 400) -> Band:
        """Build a band from ``{replicate id: (n, 2) curve}``; at least two replicates."""
        if len(curves) < 2:
            raise ValueError(f"a band needs at least 2 replicate curves, got {len(curves)}")
        if n_grid < 20:
            raise ValueError(f"n_grid={n_grid}; need at least 20 grid points")
        checked = {str(k): _as_curve(str(k), v) for k, v in curves.items()}
        u_end = max(c[-1, 0] for c in checked.values())
        if u_end <= 0:
            raise ValueError("replicate curves have no positive displacement")
        grid = np.linspace(0.0, u_end, n_grid)
        forces = np.vstack([resample(c, grid) for c in checked.values()])
        return cls(grid, forces, tuple(checked))

    @property
    def k(self) -> int:
        return self.forces.shape[0]

    @property
    def mean(self) -> np.ndarray:
        """Replicate mean on the grid (NaN-aware; NaN where no replicate is observed)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmean(self.forces, axis=0)

    @property
    def peak(self) -> float:
        """Peak of the mean curve, N."""
        return float(np.nanmax(self.mean))

    @property
    def scatter(self) -> np.ndarray:
        """Replicate standard deviation on the grid (ddof=1), floored at SCATTER_FLOOR·peak."""
        n = np.sum(np.isfinite(self.forces), axis=0)
        with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            sd = np.nanstd(self.forces, axis=0, ddof=1)
        sd = np.where(n >= 2, np.nan_to_num(sd), 0.0)
        return np.maximum(sd, SCATTER_FLOOR * self.peak)

    def without(self, index: int) -> Band:
        """The band of the other replicates (for leave-one-out null statistics)."""
        keep = [i for i in range(self.k) if i != index]
        return Band(self.grid, self.forces[keep], tuple(self.names[i] for i in keep))
