"""Critical time step from contact and bond stiffnesses: Δt = C·min sqrt(m/k)."""

from __future__ import annotations

import numpy as np

from .params import ContactParams


def contact_time_scale(radius, mass, contact: ContactParams, has_walls: bool) -> float:
    """min over particles i of sqrt(m_i/k_i), k_i the stiffest contact i can make.

    k_i is the unloading stiffness K_nu = K_nl/ε² (or K_t = r_t K_nl if larger) of i against the
    largest particle, and against a wall when there are walls.
    """
    k_p = contact.E * 2.0 * radius
    k_big = k_p.max()
    k_l = k_p * k_big / (k_p + k_big)
    if has_walls:
        k_b = contact.E_boundary * 2.0 * radius
        k_l = np.maximum(k_l, k_p * k_b / (k_p + k_b))
    k = k_l * max(1.0 / contact.restitution**2, contact.tangential_ratio)
    return float(np.sqrt(mass / k).min())


def bond_time_scale(bonds, mass, inertia, moments: bool) -> float:
    """min over intact bonds of sqrt(m/k) (translation) and sqrt(I/k_rot) (rotation, if moments),
    with m, I the smaller of the two particles' (the particle's, for wall bonds)."""
    live = bonds.intact.astype(bool)
    if not live.any():
        return np.inf
    bi = bonds.i[live]
    bj = bonds.j[live]
    rb = bonds.radius[live]
    kn = bonds.k_n[live]
    kt = bonds.k_t[live]
    jj = np.maximum(bj, 0)
    m = np.where(bj >= 0, np.minimum(mass[bi], mass[jj]), mass[bi])
    area = np.pi * rb**2
    t = np.sqrt(m / (np.maximum(kn, kt) * area)).min()
    if moments:
        inn = np.where(bj >= 0, np.minimum(inertia[bi], inertia[jj]), inertia[bi])
        i_b = np.pi * rb**4 / 4.0
        k_rot = np.maximum(kn * i_b, kt * 2.0 * i_b)
        t = min(t, np.sqrt(inn / k_rot).min())
    return float(t)
