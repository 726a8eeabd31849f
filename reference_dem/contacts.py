"""The contact pair loop: Walton–Braun normal + Coulomb tangential force (paper eqs 1–7).

Race-free: the loop over pairs (a chunk of rows i of the Verlet list) adds the forces of the pairs
whose two particles lie in its chunk in place, and stores the share of a partner in a later chunk
per pair, for :mod:`reference_dem.integrator` to gather. Particle–wall contacts (same laws,
boundary modulus) are evaluated in the gather.

The step evaluates the pairs with the vectorised :mod:`reference_dem.contact_block` (same laws)
unless rolling resistance is on; this loop is then its reference (tests/reference_dem/
test_kernels.py) and the rolling-resistance path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .laws import (
    FASTMATH,
    coulomb,
    rolling_resistance,
    rotate_tangential,
    walton_braun,
)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def contact_chunk(lo, hi, own_hi, slot, P, C, prm, dt_inc, ch_acc):
    """Evaluate the pairs of the rows lo <= i < hi; energies into ``ch_acc[slot, 0:2]``.

    Pair (i, j), unit normal n from i to j, overlap s = r_i + r_j - d: Walton–Braun normal
    force F_n (compressive > 0) with K_nl = K_i K_j/(K_i + K_j), K_i = E 2 r_i, K_nu = K_nl/ε²;
    contact-point levers a_i = r_i - s/2, a_j = r_j - s/2 (a_i + a_j = d, so angular momentum
    is conserved); relative velocity v_c = v_i - v_j + (a_i ω_i + a_j ω_j) × n; tangential
    spring K_t = r_t K_nl on the tangential displacement, history rotated into the current
    tangent plane, Coulomb limit. Force on i: -F_n n + F_t; torques a_i n × F_t, a_j n × F_t.

    Dissipated energies: hysteresis = work of F_n minus the change of F_n²/2K_nu; friction =
    work into the tangential spring minus the change of |F_t|²/2K_t.

    Forces are added into ``P.force``/``P.torque`` of i, and of j when j < ``own_hi`` (j in the
    calling chunk); otherwise j's share is stored in ``C.out_f``/``C.out_tj`` for the gather
    (deferred pair, see :mod:`reference_dem.arrays`).

    The arrays are taken out of the NamedTuples once, here: a NamedTuple passed to a function
    called per pair is copied by value on every call (about 20x slower, numba 0.68); the
    callers make one call per chunk. Indices are cast to unsigned so that numba drops the
    negative-index wrap-around on every access.
    """
    pos = P.pos
    vel = P.vel
    om = P.omega
    radius = P.radius
    inv_kp = P.inv_k_particle
    start = C.start
    pj = C.pj
    touch = C.touch
    fn_a = C.fn
    sn_a = C.sn
    ft = C.ft
    slide = C.slide
    out_f = C.out_f
    out_tj = C.out_tj
    force = P.force
    torque = P.torque
    inv_eps2 = prm.inv_eps2
    eps2_half = 0.5 / inv_eps2  # 1/(2 K_nu) = eps2_half / K_nl
    lam = prm.lam
    r_t = prm.r_t
    half_inv_rt = 0.5 / r_t  # 1/(2 K_t) = half_inv_rt / K_nl
    mu_s = prm.mu_s
    mu_d = prm.mu_d
    mu_r = prm.mu_r
    inv_inertia = P.inv_inertia
    own = np.uintp(own_hi)
    e_h = 0.0
    e_f = 0.0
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
                if touch[k]:  # the pair came apart: forget its contact history
                    touch[k] = 0
                    fn_a[k] = 0.0
                    sn_a[k] = 0.0
                    ft[0, k] = 0.0
                    ft[1, k] = 0.0
                    ft[2, k] = 0.0
                    slide[k] = 0
                continue
            d = math.sqrt(d2)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            s = rs - d
            inv_kl = inv_kp[i] + inv_kp[j]
            k_l = 1.0 / inv_kl
            k_u = k_l * inv_eps2
            f_prev = fn_a[k]
            ds = s - sn_a[k]
            fn = walton_braun(s, ds, f_prev, k_l, k_u, lam)
            e_h += 0.5 * (fn + f_prev) * ds - (fn * fn - f_prev * f_prev) * (eps2_half * inv_kl)
            ai = ri - 0.5 * s
            aj = rj - 0.5 * s
            wix = om[0, i]
            wiy = om[1, i]
            wiz = om[2, i]
            wjx = om[0, j]
            wjy = om[1, j]
            wjz = om[2, j]
            wx = ai * wix + aj * wjx
            wy = ai * wiy + aj * wjy
            wz = ai * wiz + aj * wjz
            vx = vel[0, i] - vel[0, j] + (wy * nz - wz * ny)
            vy = vel[1, i] - vel[1, j] + (wz * nx - wx * nz)
            vz = vel[2, i] - vel[2, j] + (wx * ny - wy * nx)
            vn = vx * nx + vy * ny + vz * nz
            ux = (vx - vn * nx) * dt_inc
            uy = (vy - vn * ny) * dt_inc
            uz = (vz - vn * nz) * dt_inc
            spin = 0.5 * dt_inc * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
            px, py, pz = rotate_tangential(ft[0, k], ft[1, k], ft[2, k], nx, ny, nz, spin)
            k_t = r_t * k_l
            fx, fy, fz, sl = coulomb(px - k_t * ux, py - k_t * uy, pz - k_t * uz, fn, mu_s, mu_d,
                                     slide[k])
            e_f += (-0.5 * ((px + fx) * ux + (py + fy) * uy + (pz + fz) * uz)
                    - ((fx * fx + fy * fy + fz * fz) - (px * px + py * py + pz * pz))
                    * (half_inv_rt * inv_kl))
            touch[k] = 1
            fn_a[k] = fn
            sn_a[k] = s
            ft[0, k] = fx
            ft[1, k] = fy
            ft[2, k] = fz
            slide[k] = sl
            gx = fx - fn * nx
            gy = fy - fn * ny
            gz = fz - fn * nz
            cx = ny * fz - nz * fy
            cy = nz * fx - nx * fz
            cz = nx * fy - ny * fx
            # optional rolling resistance (OptionalLaw.ROLLING_RESISTANCE): a pure couple
            rx = 0.0
            ry = 0.0
            rz = 0.0
            if mu_r > 0.0 and dt_inc > 0.0:
                i_red = 1.0 / (inv_inertia[i] + inv_inertia[j])
                rx, ry, rz, pw = rolling_resistance(wix - wjx, wiy - wjy, wiz - wjz, nx, ny, nz,
                                                    fn, mu_r, ri * rj / rs, i_red, dt_inc)
                e_f += pw * dt_inc
            force[0, i] += gx
            force[1, i] += gy
            force[2, i] += gz
            torque[0, i] += ai * cx + rx
            torque[1, i] += ai * cy + ry
            torque[2, i] += ai * cz + rz
            if j < own:
                force[0, j] -= gx
                force[1, j] -= gy
                force[2, j] -= gz
                torque[0, j] += aj * cx - rx
                torque[1, j] += aj * cy - ry
                torque[2, j] += aj * cz - rz
            else:
                out_f[0, k] = gx
                out_f[1, k] = gy
                out_f[2, k] = gz
                out_tj[0, k] = aj * cx - rx
                out_tj[1, k] = aj * cy - ry
                out_tj[2, k] = aj * cz - rz
    ch_acc[slot, 0] += e_h
    ch_acc[slot, 1] += e_f


def reset_wall_history(W, w):
    """Forget the contact history with wall ``w`` (used when it is deactivated)."""
    W.fn[w] = 0.0
    W.sn[w] = 0.0
    W.ft[w] = 0.0
    W.slide[w] = 0
    W.force[:, w] = 0.0
    W.moment[:, w] = 0.0
    np.multiply(W.force[:, w], 0.0, out=W.force[:, w])

