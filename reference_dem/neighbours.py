"""Neighbour search: a cell list giving all pairs closer than a cutoff, in O(N).

``pairs_within`` returns every pair i < j with |x_i - x_j| < factor·(r_i + r_j) + skin, grouped by
i (CSR: ``start[i]:start[i+1]`` indexes the partners j of i). It serves both the Verlet contact
list (factor 1, skin > 0) and bond activation (factor 1 + f_ac, skin 0). ``pairs_brute_force`` is
the O(N²) oracle the tests compare it with.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

MAX_CELLS_PER_PARTICLE = 8  # grid coarsened beyond this many cells per particle


@njit(cache=True)
def _grid(pos, cell):
    n = pos.shape[1]
    lo = np.empty(3)
    ncell = np.empty(3, np.int64)
    for d in range(3):
        lo[d] = pos[d].min()
        hi = pos[d].max()
        ncell[d] = max(1, int((hi - lo[d]) / cell))
    # keep memory O(N): coarsen (cells only get larger, so the search stays complete)
    while ncell[0] * ncell[1] * ncell[2] > MAX_CELLS_PER_PARTICLE * n + 27:
        for d in range(3):
            ncell[d] = max(1, ncell[d] // 2)
    size = np.empty(3)
    for d in range(3):
        size[d] = max((pos[d].max() - lo[d]) / ncell[d], cell)
    return lo, ncell, size


@njit(cache=True)
def _bin(pos, lo, ncell, size):
    n = pos.shape[1]
    cid = np.empty(n, np.int64)
    for i in range(n):
        c = np.empty(3, np.int64)
        for d in range(3):
            k = int((pos[d, i] - lo[d]) / size[d])
            c[d] = min(max(k, 0), ncell[d] - 1)
        cid[i] = (c[0] * ncell[1] + c[1]) * ncell[2] + c[2]
    total = ncell[0] * ncell[1] * ncell[2]
    cstart = np.zeros(total + 1, np.int64)
    for i in range(n):
        cstart[cid[i] + 1] += 1
    for c in range(total):
        cstart[c + 1] += cstart[c]
    fill = cstart[:-1].copy()
    cpart = np.empty(n, np.int64)
    for i in range(n):
        cpart[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return cid, cstart, cpart


@njit(cache=True)
def _row(i, pos, radius, factor, skin, ncell, cid, cstart, cpart, out, write):
    """Count (write=False) or store into ``out`` the partners j > i of particle i."""
    c = cid[i]
    cz = c % ncell[2]
    cy = (c // ncell[2]) % ncell[1]
    cx = c // (ncell[1] * ncell[2])
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    ri = radius[i]
    m = 0
    for ax in range(max(cx - 1, 0), min(cx + 2, ncell[0])):
        for ay in range(max(cy - 1, 0), min(cy + 2, ncell[1])):
            for az in range(max(cz - 1, 0), min(cz + 2, ncell[2])):
                cc = (ax * ncell[1] + ay) * ncell[2] + az
                for k in range(cstart[cc], cstart[cc + 1]):
                    j = cpart[k]
                    if j <= i:
                        continue
                    dx = pos[0, j] - xi
                    dy = pos[1, j] - yi
                    dz = pos[2, j] - zi
                    cut = factor * (ri + radius[j]) + skin
                    if dx * dx + dy * dy + dz * dz < cut * cut:
                        if write:
                            out[m] = j
                        m += 1
    return m


@njit(cache=True, parallel=True)
def _pairs_within(pos, radius, factor, skin):
    n = pos.shape[1]
    cutoff = 2.0 * factor * radius.max() + skin
    lo, ncell, size = _grid(pos, cutoff)
    cid, cstart, cpart = _bin(pos, lo, ncell, size)
    counts = np.zeros(n, np.int64)
    dummy = np.empty(0, np.int32)
    for i in prange(n):
        counts[i] = _row(i, pos, radius, factor, skin, ncell, cid, cstart, cpart, dummy, False)
    start = np.zeros(n + 1, np.int64)
    for i in range(n):
        start[i + 1] = start[i] + counts[i]
    pj = np.empty(start[n], np.int32)
    pi = np.empty(start[n], np.int32)
    for i in prange(n):
        _row(i, pos, radius, factor, skin, ncell, cid, cstart, cpart,
             pj[start[i]:start[i + 1]], True)
        # sorted rows make the lists comparable and history transfer a merge
        pj[start[i]:start[i + 1]].sort()
        for k in range(start[i], start[i + 1]):
            pi[k] = i
    return start, pi, pj


def pairs_within(pos, radius, factor=1.0, skin=0.0):
    """All pairs i < j with distance < factor·(r_i + r_j) + skin, by cell list.

    Parameters
    ----------
    pos : ndarray (N, 3), m
    radius : ndarray (N,), m
    factor, skin : float

    Returns
    -------
    start : ndarray (N+1,) int64, CSR row offsets by i
    pi, pj : ndarray int32, the pairs (pi < pj), j ascending within a row
    """
    pos = _as_soa(pos, radius)
    return _pairs_within(pos, np.ascontiguousarray(radius, dtype=np.float64),
                         float(factor), float(skin))


def pairs_brute_force(pos, radius, factor=1.0, skin=0.0):
    """O(N²) oracle for :func:`pairs_within`: sorted (i, j) array of shape (M, 2)."""
    pos = _as_soa(pos, radius).T
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    cut = factor * (radius[:, None] + radius[None, :]) + skin
    i, j = np.nonzero(np.triu(d < cut, k=1))
    return np.stack([i, j], axis=1)


def _as_soa(pos, radius):
    pos = np.asarray(pos, dtype=np.float64)
    n = np.shape(radius)[0]
    if pos.shape != (n, 3):
        raise ValueError(f"pos has shape {pos.shape}; need ({n}, 3)")
    return np.ascontiguousarray(pos.T)


def _spread_bits(v):
    """Insert two zero bits between the low 21 bits of each uint64 (3-D Morton interleave)."""
    v = v & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def spatial_order(pos, cell):
    """A permutation of the particles along a Z-order (Morton) curve of cells of size ``cell``.

    Particles near each other in space get nearby indices, so the pair and bond loops read
    memory nearly in sequence and contiguous index ranges (the chunks of the parallel step) are
    compact regions. ``pos`` is (N, 3); ties (same cell) keep their input order.
    """
    pos = np.asarray(pos, dtype=np.float64)
    c = np.floor((pos - pos.min(axis=0)) / float(cell))
    c = np.minimum(c, 2**21 - 1).astype(np.uint64)
    key = _spread_bits(c[:, 0]) | (_spread_bits(c[:, 1]) << np.uint64(1)) | (
        _spread_bits(c[:, 2]) << np.uint64(2))
    return np.argsort(key, kind="stable")
