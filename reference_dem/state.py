"""Particle state: polydisperse spheres with mass, inertia and a fixed (prescribed-motion) flag."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Particles(NamedTuple):
    """Particle state, one row per sphere (SI units).

    Attributes
    ----------
    positions : ndarray (N, 3), m
    velocities : ndarray (N, 3), m/s
    omega : ndarray (N, 3), rad/s
    radius : ndarray (N,), m
    mass : ndarray (N,), kg
    inertia : ndarray (N,), kg·m² (solid sphere, 2/5 m r²)
    fixed : ndarray (N,) bool
        Fixed particles move with their prescribed velocity and spin; forces do not act on them.
    group : ndarray (N,) int
        Free integer labels (e.g. grips); the engine only reports sums by group.
    """

    positions: np.ndarray
    velocities: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    fixed: np.ndarray
    group: np.ndarray

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.radius.shape[0])


def _check_vectors(name: str, a, n: int) -> np.ndarray:
    a = np.array(a, dtype=float)
    if a.shape != (n, 3):
        raise ValueError(f"{name} has shape {a.shape}; need ({n}, 3)")
    bad = ~np.all(np.isfinite(a), axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}[{k}] = {a[k].tolist()}; must be finite (no NaN/inf)")
    return a


def make_particles(positions, radii, density, fixed=None, velocities=None, omega=None,
                   group=None) -> Particles:
    """Build and validate a :class:`Particles` state of solid spheres.

    Parameters
    ----------
    positions : array (N, 3), m
    radii : array (N,), m, each > 0
    density : float or array (N,), kg/m³, > 0
    fixed : array (N,) bool, optional
    velocities, omega : array (N, 3), optional (default zero)
    group : array (N,) int, optional (default zero)

    Returns
    -------
    Particles
    """
    radii = np.array(radii, dtype=float).ravel()
    n = radii.shape[0]
    if n == 0:
        raise ValueError("radii is empty; need at least one particle")
    positions = _check_vectors("positions", positions, n)
    bad = ~(np.isfinite(radii) & (radii > 0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"radii[{k}] = {float(radii[k])!r}; radii must be finite and > 0")
    rho = np.broadcast_to(np.asarray(density, dtype=float), (n,)).copy()
    bad = ~(np.isfinite(rho) & (rho > 0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"density[{k}] = {float(rho[k])!r}; density must be finite and > 0")
    mass = rho * (4.0 / 3.0) * np.pi * radii**3
    inertia = 0.4 * mass * radii**2
    if fixed is None:
        fixed = np.zeros(n, dtype=bool)
    fixed = np.asarray(fixed)
    if fixed.shape != (n,):
        raise ValueError(f"fixed has shape {fixed.shape}; need ({n},)")
    fixed = fixed.astype(bool)
    vel = np.zeros((n, 3)) if velocities is None else _check_vectors("velocities", velocities, n)
    om = np.zeros((n, 3)) if omega is None else _check_vectors("omega", omega, n)
    grp = np.zeros(n, dtype=np.int64) if group is None else np.asarray(group, dtype=np.int64)
    if grp.shape != (n,):
        raise ValueError(f"group has shape {grp.shape}; need ({n},)")
    return Particles(positions, vel, om, radii, mass, inertia, fixed, grp)


def check_particles(p: Particles) -> None:
    """Validate a :class:`Particles` given directly (masses and inertias > 0, shapes, finite)."""
    n = p.radius.shape[0]
    _check_vectors("positions", p.positions, n)
    _check_vectors("velocities", p.velocities, n)
    _check_vectors("omega", p.omega, n)
    for name in ("radius", "mass", "inertia"):
        a = np.asarray(getattr(p, name), dtype=float)
        if a.shape != (n,):
            raise ValueError(f"{name} has shape {a.shape}; need ({n},)")
        bad = ~(np.isfinite(a) & (a > 0))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name}[{k}] = {float(a[k])!r}; must be finite and > 0")
