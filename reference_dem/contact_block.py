"""The vectorised contact pair loop: the laws of :func:`reference_dem.contacts.contact_chunk`
(Walton–Braun normal force, Coulomb tangential force) for the touching pairs, in blocks.

Most Verlet-list pairs of a bonded sample do not touch (N2000: ~2,100 of ~6,000); a touching
pair's force law is some sixty operations with three square roots and three divisions, which
the scalar loop does one pair at a time. Here a scalar pass tests each pair's distance (the
cheap part), resets the history of pairs that came apart, and gathers each touching pair's data
into the scratch S; when BLK pairs are gathered, a branch-free pass over the block (which LLVM
turns into SIMD code) computes their forces and new history into the scratch Q, and a scalar
pass writes the history back and adds the forces in the pairs' order, so the forces of a
particle are summed in the same order as by the scalar loop. The energies are summed in that
pass too, in the same order. Rolling resistance (an optional law) is left to the scalar loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .laws import FASTMATH

BLK = 64
"""Touching pairs per block."""
# rows of S: 0-2 x_j - x_i, 3-5 v_i - v_j, 6-8 ω_i, 9-11 ω_j, 12 r_i, 13 r_j, 14 1/K_i + 1/K_j,
# 15 F_n before, 16 overlap before, 17-19 tangential force before, 20 sliding (1/0), 21 d²
N_S = 22
# rows of Q: 0-2 force on i, 3-5 torque on i, 6-8 torque on j, 9 F_n, 10 overlap, 11-13
# tangential force, 14 sliding (1/0), 15 hysteresis, 16 friction
N_Q = 17


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _contact_block_math(S, Q, dt_inc, inv_eps2, eps2_half, lam, r_t, half_inv_rt, mu_s, mu_d):
    """Forces, new history and dissipated energies of the BLK pairs gathered in S, into Q:
    :func:`reference_dem.contacts.contact_chunk`'s arithmetic, its branches (loading or
    unloading, the λ floor, a zero history, the large turn, sticking or sliding) as selects."""
    for k in range(BLK):
        dx = S[k]
        dy = S[BLK + k]
        dz = S[2 * BLK + k]
        ri = S[12 * BLK + k]
        rj = S[13 * BLK + k]
        inv_kl = S[14 * BLK + k]
        f_prev = S[15 * BLK + k]
        d = math.sqrt(S[21 * BLK + k])
        inv = 1.0 / d
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
        s = (ri + rj) - d
        k_l = 1.0 / inv_kl
        k_u = k_l * inv_eps2
        ds = s - S[16 * BLK + k]
        # Walton–Braun (laws.walton_braun)
        trial = f_prev + k_u * ds
        f_load = k_l * s
        floor = lam * k_l * s
        fn_load = trial if trial < f_load else f_load
        fn_unload = trial if trial > floor else floor
        fn = fn_load if ds >= 0.0 else fn_unload
        e_h = 0.5 * (fn + f_prev) * ds - (fn * fn - f_prev * f_prev) * (eps2_half * inv_kl)
        ai = ri - 0.5 * s
        aj = rj - 0.5 * s
        wix = S[6 * BLK + k]
        wiy = S[7 * BLK + k]
        wiz = S[8 * BLK + k]
        wjx = S[9 * BLK + k]
        wjy = S[10 * BLK + k]
        wjz = S[11 * BLK + k]
        wx = ai * wix + aj * wjx
        wy = ai * wiy + aj * wjy
        wz = ai * wiz + aj * wjz
        vx = S[3 * BLK + k] + (wy * nz - wz * ny)
        vy = S[4 * BLK + k] + (wz * nx - wx * nz)
        vz = S[5 * BLK + k] + (wx * ny - wy * nx)
        vn = vx * nx + vy * ny + vz * nz
        ux = (vx - vn * nx) * dt_inc
        uy = (vy - vn * ny) * dt_inc
        uz = (vz - vn * nz) * dt_inc
        spin = 0.5 * dt_inc * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
        # the history carried into the current tangent plane (laws.rotate_tangential)
        tx = S[17 * BLK + k]
        ty = S[18 * BLK + k]
        tz = S[19 * BLK + k]
        t2 = tx * tx + ty * ty + tz * tz
        inv_t2 = 1.0 / (t2 if t2 != 0.0 else 1.0)
        dot = tx * nx + ty * ny + tz * nz
        qx = tx - dot * nx
        qy = ty - dot * ny
        qz = tz - dot * nz
        rx = qx + spin * (ny * qz - nz * qy)
        ry = qy + spin * (nz * qx - nx * qz)
        rz = qz + spin * (nx * qy - ny * qx)
        p2 = dot * dot
        x = (p2 - spin * spin * (t2 - p2)) * inv_t2
        u2 = rx * rx + ry * ry + rz * rz
        f_root = math.sqrt(t2 / (u2 if u2 != 0.0 else 1.0))
        small = abs(x) < 1e-6
        f_rot = 1.0 + x * (0.5 + 0.375 * x) if small else f_root
        keep = (t2 != 0.0) & (small | (u2 != 0.0))
        f_rot = f_rot if keep else 0.0
        px = rx * f_rot
        py = ry * f_rot
        pz = rz * f_rot
        # Coulomb (laws.coulomb) on the trial force
        k_t = r_t * k_l
        cx_ = px - k_t * ux
        cy_ = py - k_t * uy
        cz_ = pz - k_t * uz
        was_sliding = S[20 * BLK + k] > 0.0
        limit = (mu_d if was_sliding else mu_s) * fn
        c2 = cx_ * cx_ + cy_ * cy_ + cz_ * cz_
        slides = (limit < 0.0) | (c2 > limit * limit)
        c = math.sqrt(c2)
        f_slide = mu_d * fn / (c if c != 0.0 else 1.0)
        f_slide = f_slide if c != 0.0 else 0.0
        fx = cx_ * f_slide if slides else cx_
        fy = cy_ * f_slide if slides else cy_
        fz = cz_ * f_slide if slides else cz_
        e_f = (-0.5 * ((px + fx) * ux + (py + fy) * uy + (pz + fz) * uz)
               - ((fx * fx + fy * fy + fz * fz) - (px * px + py * py + pz * pz))
               * (half_inv_rt * inv_kl))
        gx = fx - fn * nx
        gy = fy - fn * ny
        gz = fz - fn * nz
        cx = ny * fz - nz * fy
        cy = nz * fx - nx * fz
        cz = nx * fy - ny * fx
        Q[k] = gx
        Q[BLK + k] = gy
        Q[2 * BLK + k] = gz
        Q[3 * BLK + k] = ai * cx
        Q[4 * BLK + k] = ai * cy
        Q[5 * BLK + k] = ai * cz
        Q[6 * BLK + k] = aj * cx
        Q[7 * BLK + k] = aj * cy
        Q[8 * BLK + k] = aj * cz
        Q[9 * BLK + k] = fn
        Q[10 * BLK + k] = s
        Q[11 * BLK + k] = fx
        Q[12 * BLK + k] = fy
        Q[13 * BLK + k] = fz
        Q[14 * BLK + k] = 1.0 if slides else 0.0
        Q[15 * BLK + k] = e_h
        Q[16 * BLK + k] = e_f


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _scatter(m, L, Q, C_arrays, force, torque, own, e):
    """Write the history of the block's first ``m`` pairs back and add their forces (in the
    pairs' order); returns the energies (hysteresis, friction) summed on to ``e``."""
    pi_l, pj_l, pk_l = L
    touch, fn_a, sn_a, ft, slide, out_f, out_tj = C_arrays
    e_h, e_f = e
    for k_ in range(m):
        k = np.uintp(k_)
        p = np.uintp(pk_l[k])
        i = np.uintp(pi_l[k])
        j = np.uintp(pj_l[k])
        e_h += Q[15 * BLK + k]
        e_f += Q[16 * BLK + k]
        touch[p] = 1
        fn_a[p] = Q[9 * BLK + k]
        sn_a[p] = Q[10 * BLK + k]
        ft[0, p] = Q[11 * BLK + k]
        ft[1, p] = Q[12 * BLK + k]
        ft[2, p] = Q[13 * BLK + k]
        slide[p] = 1 if Q[14 * BLK + k] > 0.0 else 0
        gx = Q[k]
        gy = Q[BLK + k]
        gz = Q[2 * BLK + k]
        force[0, i] += gx
        force[1, i] += gy
        force[2, i] += gz
        torque[0, i] += Q[3 * BLK + k]
        torque[1, i] += Q[4 * BLK + k]
        torque[2, i] += Q[5 * BLK + k]
        if j < own:
            force[0, j] -= gx
            force[1, j] -= gy
            force[2, j] -= gz
            torque[0, j] += Q[6 * BLK + k]
            torque[1, j] += Q[7 * BLK + k]
            torque[2, j] += Q[8 * BLK + k]
        else:
            out_f[0, p] = gx
            out_f[1, p] = gy
            out_f[2, p] = gz
            out_tj[0, p] = Q[6 * BLK + k]
            out_tj[1, p] = Q[7 * BLK + k]
            out_tj[2, p] = Q[8 * BLK + k]
    return e_h, e_f


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def contact_block_chunk(lo, hi, own_hi, slot, P, C, prm, dt_inc, ch_acc):
    """The pairs of the rows lo <= i < hi, vectorised in blocks of touching pairs: the contract
    of :func:`reference_dem.contacts.contact_chunk` (forces into ``P.force``/``P.torque`` of
    i, and of j when j < ``own_hi``, otherwise j's share per pair; hysteresis and friction into
    ``ch_acc[slot, 0:2]``), without rolling resistance (``prm.mu_r`` must be 0: the caller
    takes the scalar loop otherwise)."""
    pos = P.pos
    vel = P.vel
    om = P.omega
    radius = P.radius
    inv_kp = P.inv_k_particle
    force = P.force
    torque = P.torque
    start = C.start
    pj = C.pj
    touch = C.touch
    fn_a = C.fn
    sn_a = C.sn
    ft = C.ft
    slide = C.slide
    inv_eps2 = prm.inv_eps2
    eps2_half = 0.5 / inv_eps2
    lam = prm.lam
    r_t = prm.r_t
    half_inv_rt = 0.5 / r_t
    mu_s = prm.mu_s
    mu_d = prm.mu_d
    own = np.uintp(own_hi)
    S = np.empty(N_S * BLK)
    Q = np.empty(N_Q * BLK)
    pi_l = np.empty(BLK, dtype=np.int64)
    pj_l = np.empty(BLK, dtype=np.int64)
    pk_l = np.empty(BLK, dtype=np.int64)
    L = (pi_l, pj_l, pk_l)
    C_arrays = (touch, fn_a, sn_a, ft, slide, C.out_f, C.out_tj)
    e = (0.0, 0.0)
    m = 0
    for i_ in range(lo, hi):
        i = np.uintp(i_)
        xi = pos[0, i]
        yi = pos[1, i]
        zi = pos[2, i]
        ri = radius[i]
        for k_ in range(start[i_], start[i_ + 1]):
            k = np.uintp(k_)
            j = np.uintp(pj[k])
            dx = pos[0, j] - xi
            dy = pos[1, j] - yi
            dz = pos[2, j] - zi
            rj = radius[j]
            rs = ri + rj
            d2 = dx * dx + dy * dy + dz * dz
            if d2 >= rs * rs:
                # the pair came apart: forget its contact history (written out here and in
                # contacts.contact_chunk: through an inline="always" helper this kernel ran
                # 2.7x slower, 74 -> 197 us at N2000, session 22)
                if touch[k]:
                    touch[k] = 0
                    fn_a[k] = 0.0
                    sn_a[k] = 0.0
                    ft[0, k] = 0.0
                    ft[1, k] = 0.0
                    ft[2, k] = 0.0
                    slide[k] = 0
                continue
            q = np.uintp(m)
            pi_l[q] = i_
            pj_l[q] = pj[k]
            pk_l[q] = k_
            S[q] = dx
            S[BLK + q] = dy
            S[2 * BLK + q] = dz
            S[3 * BLK + q] = vel[0, i] - vel[0, j]
            S[4 * BLK + q] = vel[1, i] - vel[1, j]
            S[5 * BLK + q] = vel[2, i] - vel[2, j]
            S[6 * BLK + q] = om[0, i]
            S[7 * BLK + q] = om[1, i]
            S[8 * BLK + q] = om[2, i]
            S[9 * BLK + q] = om[0, j]
            S[10 * BLK + q] = om[1, j]
            S[11 * BLK + q] = om[2, j]
            S[12 * BLK + q] = ri
            S[13 * BLK + q] = rj
            S[14 * BLK + q] = inv_kp[i] + inv_kp[j]
            S[15 * BLK + q] = fn_a[k]
            S[16 * BLK + q] = sn_a[k]
            S[17 * BLK + q] = ft[0, k]
            S[18 * BLK + q] = ft[1, k]
            S[19 * BLK + q] = ft[2, k]
            S[20 * BLK + q] = 1.0 if slide[k] else 0.0
            S[21 * BLK + q] = d2
            m += 1
            if m == BLK:
                _contact_block_math(S, Q, dt_inc, inv_eps2, eps2_half, lam, r_t, half_inv_rt,
                                    mu_s, mu_d)
                e = _scatter(m, L, Q, C_arrays, force, torque, own, e)
                m = 0
    if m > 0:
        for r in range(N_S):  # idle lanes: a unit pair, finite and discarded
            for q in range(m, BLK):
                S[r * BLK + q] = 0.0
        for q in range(m, BLK):
            S[q] = 1.0
            S[14 * BLK + q] = 1.0
            S[21 * BLK + q] = 1.0
        _contact_block_math(S, Q, dt_inc, inv_eps2, eps2_half, lam, r_t, half_inv_rt, mu_s,
                            mu_d)
        e = _scatter(m, L, Q, C_arrays, force, torque, own, e)
    ch_acc[slot, 0] += e[0]
    ch_acc[slot, 1] += e[1]
