"""The contact pair loop (Walton–Braun normal + Coulomb tangential) and the particle–wall contact.

Race-free: the loop over pairs (chunks of rows i of the Verlet list) writes one force and two
torques per pair into per-pair arrays; :mod:`reference_dem.integrator` gathers them per particle.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .arrays import NCHUNK
from .laws import coulomb, rotate_tangential, series, walton_braun

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}  # not nnan/ninf: NaN flags must work


@njit(cache=True, fastmath=FASTMATH)
def _pair(k, i, j, P, C, prm, dt_inc):
    """Contact between particles i and j (pair index k). Returns (dissipated_hyst, dissipated_fric)."""
    pos = P.pos
    dx = pos[0, j] - pos[0, i]
    dy = pos[1, j] - pos[1, i]
    dz = pos[2, j] - pos[2, i]
    ri = P.radius[i]
    rj = P.radius[j]
    rs = ri + rj
    d2 = dx * dx + dy * dy + dz * dz
    if d2 >= rs * rs:
        if C.touch[k]:
            C.touch[k] = 0
            C.fn[k] = 0.0
            C.sn[k] = 0.0
            C.ft[0, k] = 0.0
            C.ft[1, k] = 0.0
            C.ft[2, k] = 0.0
            C.slide[k] = 0
        return 0.0, 0.0
    d = math.sqrt(d2)
    inv = 1.0 / d
    nx = dx * inv
    ny = dy * inv
    nz = dz * inv
    s = rs - d
    k_l = series(P.k_particle[i], P.k_particle[j])
    k_u = k_l * prm.inv_eps2
    f_prev = C.fn[k]
    ds = s - C.sn[k]
    fn = walton_braun(s, ds, f_prev, k_l, k_u, prm.lam)
    e_h = 0.5 * (fn + f_prev) * ds - (fn * fn - f_prev * f_prev) / (2.0 * k_u)
    ai = ri - 0.5 * s
    aj = rj - 0.5 * s
    vel = P.vel
    om = P.omega
    wx = ai * om[0, i] + aj * om[0, j]
    wy = ai * om[1, i] + aj * om[1, j]
    wz = ai * om[2, i] + aj * om[2, j]
    vx = vel[0, i] - vel[0, j] + (wy * nz - wz * ny)
    vy = vel[1, i] - vel[1, j] + (wz * nx - wx * nz)
    vz = vel[2, i] - vel[2, j] + (wx * ny - wy * nx)
    vn = vx * nx + vy * ny + vz * nz
    ux = (vx - vn * nx) * dt_inc
    uy = (vy - vn * ny) * dt_inc
    uz = (vz - vn * nz) * dt_inc
    spin = 0.5 * dt_inc * ((om[0, i] + om[0, j]) * nx + (om[1, i] + om[1, j]) * ny
                           + (om[2, i] + om[2, j]) * nz)
    px, py, pz = rotate_tangential(C.ft[0, k], C.ft[1, k], C.ft[2, k], nx, ny, nz, spin)
    k_t = prm.r_t * k_l
    tx = px - k_t * ux
    ty = py - k_t * uy
    tz = pz - k_t * uz
    fx, fy, fz, sl = coulomb(tx, ty, tz, fn, prm.mu_s, prm.mu_d, C.slide[k])
    # work into the tangential spring minus the change of its stored energy
    e_f = (-0.5 * ((px + fx) * ux + (py + fy) * uy + (pz + fz) * uz)
           - ((fx * fx + fy * fy + fz * fz) - (px * px + py * py + pz * pz)) / (2.0 * k_t))
    C.touch[k] = 1
    C.fn[k] = fn
    C.sn[k] = s
    C.ft[0, k] = fx
    C.ft[1, k] = fy
    C.ft[2, k] = fz
    C.slide[k] = sl
    C.out_f[0, k] = fx - fn * nx
    C.out_f[1, k] = fy - fn * ny
    C.out_f[2, k] = fz - fn * nz
    cx = ny * fz - nz * fy
    cy = nz * fx - nx * fz
    cz = nx * fy - ny * fx
    C.out_ti[0, k] = ai * cx
    C.out_ti[1, k] = ai * cy
    C.out_ti[2, k] = ai * cz
    C.out_tj[0, k] = aj * cx
    C.out_tj[1, k] = aj * cy
    C.out_tj[2, k] = aj * cz
    return e_h, e_f


@njit(cache=True, fastmath=FASTMATH)
def contact_chunk(ch, P, C, prm, dt_inc, ch_acc):
    """Evaluate the pairs of rows i in chunk ``ch``; energies into ``ch_acc[ch, 0:2]``.

    (Called once per chunk from a prange loop: NamedTuples passed to a called function keep
    their writes, unlike NamedTuple attributes written inside a parfor body, numba 0.68.)
    """
    n = P.radius.shape[0]
    size = (n + NCHUNK - 1) // NCHUNK
    e_h = 0.0
    e_f = 0.0
    for i in range(ch * size, min(n, (ch + 1) * size)):
        for k in range(C.start[i], C.start[i + 1]):
            a, b = _pair(k, i, C.pj[k], P, C, prm, dt_inc)
            e_h += a
            e_f += b
    ch_acc[ch, 0] += e_h
    ch_acc[ch, 1] += e_f


@njit(cache=True, fastmath=FASTMATH)
def wall_contact(p, w, P, W, prm, dt_inc):
    """Particle p against wall w. Returns (fx, fy, fz, tx, ty, tz, lever, e_hyst, e_fric):
    force and torque on p, the distance from the centre to the plane, dissipated energies."""
    nwx = W.normal[0, w]
    nwy = W.normal[1, w]
    nwz = W.normal[2, w]
    dist = ((P.pos[0, p] - W.point[0, w]) * nwx + (P.pos[1, p] - W.point[1, w]) * nwy
            + (P.pos[2, p] - W.point[2, w]) * nwz)
    r = P.radius[p]
    s = r - dist
    if s <= 0.0:
        if W.sn[w, p] != 0.0 or W.fn[w, p] != 0.0:
            W.fn[w, p] = 0.0
            W.sn[w, p] = 0.0
            W.ft[w, 0, p] = 0.0
            W.ft[w, 1, p] = 0.0
            W.ft[w, 2, p] = 0.0
            W.slide[w, p] = 0
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dist, 0.0, 0.0
    # n points from the particle to the wall (the "j" side)
    nx = -nwx
    ny = -nwy
    nz = -nwz
    k_l = series(P.k_particle[p], P.k_boundary[p])
    k_u = k_l * prm.inv_eps2
    f_prev = W.fn[w, p]
    ds = s - W.sn[w, p]
    fn = walton_braun(s, ds, f_prev, k_l, k_u, prm.lam)
    e_h = 0.5 * (fn + f_prev) * ds - (fn * fn - f_prev * f_prev) / (2.0 * k_u)
    a = dist
    ox = a * P.omega[0, p]
    oy = a * P.omega[1, p]
    oz = a * P.omega[2, p]
    vx = P.vel[0, p] - W.vel[0, w] + (oy * nz - oz * ny)
    vy = P.vel[1, p] - W.vel[1, w] + (oz * nx - ox * nz)
    vz = P.vel[2, p] - W.vel[2, w] + (ox * ny - oy * nx)
    vn = vx * nx + vy * ny + vz * nz
    ux = (vx - vn * nx) * dt_inc
    uy = (vy - vn * ny) * dt_inc
    uz = (vz - vn * nz) * dt_inc
    # the wall does not rotate, so the history stays in the wall frame (no spin term)
    px, py, pz = rotate_tangential(W.ft[w, 0, p], W.ft[w, 1, p], W.ft[w, 2, p], nx, ny, nz, 0.0)
    k_t = prm.r_t * k_l
    fx, fy, fz, sl = coulomb(px - k_t * ux, py - k_t * uy, pz - k_t * uz, fn,
                             prm.mu_s_wall, prm.mu_d_wall, W.slide[w, p])
    e_f = (-0.5 * ((px + fx) * ux + (py + fy) * uy + (pz + fz) * uz)
           - ((fx * fx + fy * fy + fz * fz) - (px * px + py * py + pz * pz)) / (2.0 * k_t))
    W.fn[w, p] = fn
    W.sn[w, p] = s
    W.ft[w, 0, p] = fx
    W.ft[w, 1, p] = fy
    W.ft[w, 2, p] = fz
    W.slide[w, p] = sl
    tx = a * (ny * fz - nz * fy)
    ty = a * (nz * fx - nx * fz)
    tz = a * (nx * fy - ny * fx)
    return fx - fn * nx, fy - fn * ny, fz - fn * nz, tx, ty, tz, dist, e_h, e_f


def reset_wall_history(W, w):
    """Forget the contact history with wall ``w`` (used when it is deactivated)."""
    W.fn[w] = 0.0
    W.sn[w] = 0.0
    W.ft[w] = 0.0
    W.slide[w] = 0
    np.multiply(W.force[:, w], 0.0, out=W.force[:, w])
