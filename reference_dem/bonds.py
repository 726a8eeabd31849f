"""Bond activation: which pairs (and particle–wall pairs) get a bond, and their initial state.

Particle bonds join pairs whose surface gap h = |x_i - x_j| - r_i - r_j is below f_ac (r_i + r_j),
with r_b = r_i r_j/(r_i + r_j); wall bonds join particles whose gap to an active wall is below
2 f_ac r_p, with r_b = r_p. A bond starts undeformed at its current length.

Indices here are the engine's internal particle indices; particle bonds come sorted by (i, j)
with i < j, wall bonds after them sorted by (i, wall), so each chunk of particles owns a
contiguous range of each.
"""

from __future__ import annotations

import numpy as np

from . import arrays as A
from .arrays import BondArrays
from .neighbours import _pairs_within
from .params import BondParams


def find_bonds(pos, radius, walls_point, walls_normal, wall_ids, f_ac):
    """Return (bi, bj, bw, r_b, length0, n_particle_bonds) for the new bonds.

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
    o = np.lexsort((ww, wi))  # wall bonds by particle, then wall
    wi, ww, wd = wi[o], ww[o], wd[o]
    bi = np.concatenate([pi, wi]).astype(np.int32)
    bj = np.concatenate([pj, -np.ones(wi.shape[0], np.int32)]).astype(np.int32)
    bw = np.concatenate([-np.ones(pi.shape[0], np.int32), ww]).astype(np.int32)
    r_b = np.concatenate([rb, radius[wi]])
    length0 = np.concatenate([d, wd])
    return bi, bj, bw, r_b, length0, int(pi.shape[0])


def damping_coefficients(params: BondParams, k_n, k_t, r_b, mass, bi, bj):
    """c = 2·β·sqrt(m_eff K A_b) per bond, m_eff = m_i m_j/(m_i + m_j) (wall bonds: m_i)."""
    if params.damping == 0.0:
        z = np.zeros(bi.shape[0])
        return z, z.copy()
    m_eff = mass[bi].astype(float)
    pair = bj >= 0
    mi = m_eff[pair]
    mj = mass[bj[pair]]
    m_eff[pair] = mi * mj / (mi + mj)
    area = np.pi * r_b**2
    c_n = 2.0 * params.damping * np.sqrt(m_eff * k_n * area)
    c_t = 2.0 * params.damping * np.sqrt(m_eff * k_t * area)
    return c_n, c_t


def bond_constants(B: BondArrays, radius) -> None:
    """(Re)compute the derived per-bond constants of ``B`` in place from k_n, k_t and r_b.

    ratio = r_i/(r_i + r_j) (1 for wall bonds: the centre is on the plane), A = π r_b²,
    I = π r_b⁴/4, J = 2I: K_n A, K_t A, K_t J, K_n I, 1/A, r_b/I, I/r_b.
    """
    rb = B.radius
    pair = B.j >= 0
    ri = radius[B.i]
    rj = radius[np.maximum(B.j, 0)]
    B.ratio[:] = 1.0
    B.ratio[pair] = ri[pair] / (ri[pair] + rj[pair])
    area = np.pi * rb * rb
    ine = 0.25 * area * rb * rb
    B.area[:] = area
    B.inv_area[:] = 1.0 / area
    B.kna[:] = B.k_n * area
    B.kta[:] = B.k_t * area
    B.ktj[:] = B.k_t * 2.0 * ine
    B.kni[:] = B.k_n * ine
    B.r_over_i[:] = rb / ine
    B.i_over_r[:] = ine / rb


def _csr(n, keys):
    """Row offsets (n+1,) of sorted integer ``keys`` in 0..n-1."""
    start = np.zeros(n + 1, np.int64)
    np.add.at(start, keys.astype(np.int64) + 1, 1)
    np.cumsum(start, out=start)
    return start


def bond_partition(B: BondArrays, n: int, n_particle_bonds: int, nch: int) -> BondArrays:
    """``B`` with its row offsets and the deferred bonds of an ``nch``-chunk split.

    A particle bond (i, j) is deferred when j lies in a later chunk than i: j's chunk adds its
    share (CSR by j, bonds ascending within each j).
    """
    npb = n_particle_bonds
    bi = B.i[:npb]
    bj = B.j[:npb]
    wi = B.i[npb:]
    size = (n + nch - 1) // nch
    deferred = np.flatnonzero(bi // size != bj // size)
    dj = bj[deferred]
    o = np.argsort(dj, kind="stable")
    return B._replace(prow=_csr(n, bi), wrow=_csr(n, wi), dstart=_csr(n, dj[o]),
                      dbond=deferred[o].astype(np.int64))


def make_bonds(n, params: BondParams, mass, radius, bi, bj, bw, r_b, length0, npb, nch=1
               ) -> BondArrays:
    """Bond arrays with every bond intact, undeformed and given ``params``."""
    nb = bi.shape[0]
    k_n = np.full(nb, params.k_n)
    k_t = np.full(nb, params.k_t)
    c_n, c_t = damping_coefficients(params, k_n, k_t, r_b, mass, bi, bj)
    z = np.zeros
    particle = bj >= 0
    res_force = np.where(particle, params.residual_stress * np.pi * r_b**2, 0.0)
    rsum = radius[bi] + np.where(particle, radius[np.maximum(bj, 0)], 0.0)
    res_range = params.residual_range * rsum
    e = np.zeros(n + 1, np.int64)
    # the constants are rows of one array (spare columns: a bond block may read past the end)
    K = np.zeros((A.NK, nb + A.BOND_BLOCK))
    K[A.K_SIGMA_MAX, :nb] = params.sigma_max
    K[A.K_TAU_MAX, :nb] = params.tau_max
    K[A.K_C_N, :nb] = c_n
    K[A.K_C_T, :nb] = c_t
    K[A.K_LENGTH0, :nb] = length0
    row = [K[r, :nb] for r in range(A.NK)]
    H = np.zeros((A.NH, nb + A.BOND_BLOCK))  # the deformation history, as consts
    B = BondArrays(
        bi, bj, bw, k_n, k_t, row[A.K_SIGMA_MAX], row[A.K_TAU_MAX], row[A.K_C_N], row[A.K_C_T],
        np.ascontiguousarray(r_b, dtype=float), row[A.K_LENGTH0], row[A.K_RATIO], row[A.K_KNA],
        row[A.K_KTA], row[A.K_KTJ], row[A.K_KNI], row[A.K_AREA], row[A.K_INV_AREA],
        row[A.K_R_OVER_I], row[A.K_I_OVER_R],
        np.ones(nb, np.uint8), z(nb, np.int8), np.full(nb, np.nan), np.full((3, nb), np.nan),
        *_history_views(H, nb), z((3, nb)), z((3, nb)), z((3, nb)), z((nb, 9)),
        z(nb, np.uint8), res_force, res_range, z(nb), K, H, e, e, e, z(0, np.int64),
    )
    bond_constants(B, radius)
    return bond_partition(B, n, npb, nch)


_CONST_FIELDS = {"sigma_max": A.K_SIGMA_MAX, "tau_max": A.K_TAU_MAX, "c_n": A.K_C_N,
                 "c_t": A.K_C_T, "length0": A.K_LENGTH0, "ratio": A.K_RATIO, "kna": A.K_KNA,
                 "kta": A.K_KTA, "ktj": A.K_KTJ, "kni": A.K_KNI, "area": A.K_AREA,
                 "inv_area": A.K_INV_AREA, "r_over_i": A.K_R_OVER_I, "i_over_r": A.K_I_OVER_R}
"""The BondArrays fields that are views of rows of ``consts``."""


def _history_views(H, nb):
    """s_t, theta_n and theta_t: views of the rows of the history array ``H``."""
    return (H[A.H_S_T:A.H_S_T + 3, :nb], H[A.H_THETA_N, :nb],
            H[A.H_THETA_T:A.H_THETA_T + 3, :nb])


def rebind_views(B: BondArrays) -> BondArrays:
    """``B`` with its per-bond constants and deformation history made views of ``B.consts``
    and ``B.hist`` again.

    ``copy.deepcopy`` and pickling copy a view into an array of its own, so afterwards a write
    to e.g. ``sigma_max`` would no longer reach the ``consts`` rows the bond kernel reads, and
    ``s_t`` would no longer show the history the kernel updates in ``hist``; the values are
    the same, only the aliasing is restored.
    """
    nb = B.i.shape[0]
    s_t, theta_n, theta_t = _history_views(B.hist, nb)
    return B._replace(s_t=s_t, theta_n=theta_n, theta_t=theta_t,
                      **{name: B.consts[row, :nb] for name, row in _CONST_FIELDS.items()})


def empty_bonds(n) -> BondArrays:
    z = np.zeros
    i32 = np.zeros(0, np.int32)
    return make_bonds(n, BondParams(), np.ones(n), np.ones(n), i32, i32, i32, z(0), z(0), 0)
