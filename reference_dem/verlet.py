"""The Verlet contact list: pairs within r_i + r_j + skin, rebuilt with its contact history."""

from __future__ import annotations

import numpy as np
from numba import njit

from .arrays import ContactArrays
from .neighbours import _pairs_within


@njit(cache=True)
def _deferred(n, nch, pi, pj):
    """CSR by j of the pairs whose j lies in a later chunk than i (pairs ascending per j)."""
    size = (n + nch - 1) // nch
    m = pj.shape[0]
    dstart = np.zeros(n + 1, np.int64)
    for k in range(m):
        if pi[k] // size != pj[k] // size:
            dstart[pj[k] + 1] += 1
    for p in range(n):
        dstart[p + 1] += dstart[p]
    fill = dstart[:-1].copy()
    dpair = np.empty(dstart[n], np.int64)
    for k in range(m):  # k ascending, so each j lists its pairs in ascending order
        if pi[k] // size != pj[k] // size:
            dpair[fill[pj[k]]] = k
            fill[pj[k]] += 1
    return dstart, dpair


@njit(cache=True)
def _transfer(n, old_start, old_pj, old_touch, old_fn, old_sn, old_ft, old_slide,
              start, pj, touch, fn, sn, ft, slide):
    """Copy history of pairs present in both lists (rows sorted by j: a merge per row)."""
    for i in range(n):
        a = old_start[i]
        a_end = old_start[i + 1]
        for k in range(start[i], start[i + 1]):
            j = pj[k]
            while a < a_end and old_pj[a] < j:
                a += 1
            if a < a_end and old_pj[a] == j:
                touch[k] = old_touch[a]
                fn[k] = old_fn[a]
                sn[k] = old_sn[a]
                ft[0, k] = old_ft[0, a]
                ft[1, k] = old_ft[1, a]
                ft[2, k] = old_ft[2, a]
                slide[k] = old_slide[a]


def partition_contacts(c: ContactArrays, nch: int) -> ContactArrays:
    """``c`` with the deferred pairs of an ``nch``-chunk split (see :mod:`reference_dem.arrays`)."""
    dstart, dpair = _deferred(c.start.shape[0] - 1, nch, c.pi, c.pj)
    return c._replace(dstart=dstart, dpair=dpair)


def build_contacts(pos, radius, skin, old: ContactArrays | None, nch: int = 1) -> ContactArrays:
    """Build the Verlet list at ``pos`` (3, N) and carry over the history from ``old``.

    Every pair touching now is within the list, and stays there while no particle moves more
    than skin/2 from these positions.
    """
    n = radius.shape[0]
    start, pi, pj = _pairs_within(pos, radius, 1.0, float(skin))
    m = pj.shape[0]
    dstart, dpair = _deferred(n, nch, pi, pj)
    z = np.zeros
    c = ContactArrays(start, pi, pj, dstart, dpair, z(m, np.uint8), z(m), z(m), z((3, m)),
                      z(m, np.uint8), z((3, m)), z((3, m)))
    if old is not None and old.pj.shape[0] > 0:
        _transfer(n, old.start, old.pj, old.touch, old.fn, old.sn, old.ft, old.slide,
                  c.start, c.pj, c.touch, c.fn, c.sn, c.ft, c.slide)
        # outputs of touching pairs are recomputed at the next evaluation; the caller
        # re-evaluates forces, so stale outputs are never gathered
    return c
