"""Bond activation: which pairs (and particle–wall pairs) get a bond, and their initial state.

Particle bonds join pairs whose surface gap h = |x_i - x_j| - r_i - r_j is below f_ac (r_i + r_j),
with r_b = r_i r_j/(r_i + r_j); wall bonds join particles whose gap to an active wall is below
2 f_ac r_p, with r_b = r_p. A bond starts undeformed at its current length.
"""

from __future__ import annotations

import numpy as np

from .arrays import BondArrays
from .neighbours import _pairs_within
from .params import BondParams


def _csr_by_particle(n, bi, bj):
    """Per-particle list of bonds (with side +1 for i, -1 for j), sorted by particle."""
    nb = bi.shape[0]
    parts = np.concatenate([bi, bj[bj >= 0]]).astype(np.int64)
    bonds = np.concatenate([np.arange(nb), np.flatnonzero(bj >= 0)]).astype(np.int64)
    side = np.concatenate([np.ones(nb, np.int8), -np.ones(int((bj >= 0).sum()), np.int8)])
    order = np.argsort(parts, kind="stable")
    start = np.zeros(n + 1, np.int64)
    np.add.at(start, parts + 1, 1)
    np.cumsum(start, out=start)
    return start, bonds[order], side[order]


def find_bonds(pos, radius, walls_point, walls_normal, wall_ids, f_ac):
    """Return (bi, bj, bw, r_b, length0) for the new bonds (particle bonds first).

    ``pos`` is (3, N); ``wall_ids`` the walls that may bond.
    """
    _, pi, pj = _pairs_within(pos, radius, 1.0 + f_ac, 0.0)
    pi = pi.astype(np.int32)
    pj = pj.astype(np.int32)
    d = np.linalg.norm(pos[:, pj] - pos[:, pi], axis=0)
    rb = radius[pi] * radius[pj] / (radius[pi] + radius[pj])
    wi, ww, wd = [], [], []
    for w in wall_ids:
        dist = (pos - walls_point[:, w : w + 1]).T @ walls_normal[:, w]
        sel = np.flatnonzero(dist - radius < 2.0 * f_ac * radius)
        wi.append(sel)
        ww.append(np.full(sel.shape, w))
        wd.append(dist[sel])
    wi = np.concatenate(wi).astype(np.int32) if wi else np.zeros(0, np.int32)
    ww = np.concatenate(ww).astype(np.int32) if ww else np.zeros(0, np.int32)
    wd = np.concatenate(wd) if wd else np.zeros(0)
    bi = np.concatenate([pi, wi]).astype(np.int32)
    bj = np.concatenate([pj, -np.ones(wi.shape[0], np.int32)]).astype(np.int32)
    bw = np.concatenate([-np.ones(pi.shape[0], np.int32), ww]).astype(np.int32)
    r_b = np.concatenate([rb, radius[wi]])
    length0 = np.concatenate([d, wd])
    return bi, bj, bw, r_b, length0, int(pi.shape[0])


def damping_coefficients(params: BondParams, k_n, k_t, r_b, mass, bi, bj):
    """c = 2·β·sqrt(m_eff K A_b) per bond (wall bonds: m_eff = m_i)."""
    if params.damping == 0.0:
        z = np.zeros(bi.shape[0])
        return z, z.copy()
    mi = mass[bi]
    mj = np.where(bj >= 0, mass[np.maximum(bj, 0)], np.inf)
    m_eff = np.where(bj >= 0, mi * mj / (mi + mj), mi)
    area = np.pi * r_b**2
    c_n = 2.0 * params.damping * np.sqrt(m_eff * k_n * area)
    c_t = 2.0 * params.damping * np.sqrt(m_eff * k_t * area)
    return c_n, c_t


def make_bonds(n, params: BondParams, mass, radius, bi, bj, bw, r_b, length0) -> BondArrays:
    """Bond arrays with every bond intact, undeformed and given ``params``."""
    nb = bi.shape[0]
    k_n = np.full(nb, params.k_n)
    k_t = np.full(nb, params.k_t)
    c_n, c_t = damping_coefficients(params, k_n, k_t, r_b, mass, bi, bj)
    pstart, pbond, pside = _csr_by_particle(n, bi, bj)
    z = np.zeros
    particle = bj >= 0
    res_force = np.where(particle, params.residual_stress * np.pi * r_b**2, 0.0)
    rsum = radius[bi] + np.where(particle, radius[np.maximum(bj, 0)], 0.0)
    res_range = params.residual_range * rsum
    return BondArrays(
        bi, bj, bw, k_n, k_t, np.full(nb, params.sigma_max), np.full(nb, params.tau_max),
        c_n, c_t, np.ascontiguousarray(r_b, dtype=float), np.ascontiguousarray(length0, float),
        np.ones(nb, np.uint8), z(nb, np.int8), np.full(nb, np.nan), np.full((3, nb), np.nan),
        z((3, nb)), z(nb), z((3, nb)), z(nb), z(nb), z((3, nb)), z((3, nb)), z((3, nb)),
        z(nb, np.uint8), res_force, res_range, z(nb), pstart, pbond, pside,
    )


def empty_bonds(n) -> BondArrays:
    z = np.zeros
    i32 = np.zeros(0, np.int32)
    return make_bonds(n, BondParams(), np.ones(n), np.ones(n), i32, i32, i32, z(0), z(0))
