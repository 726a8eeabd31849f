"""The bond loop: Potyondy & Cundall (2004) parallel bonds as in the paper's eqs 8–18.

Per bond b between i and j (unit normal n from i to j, centre distance d):

* centre c = x_i + a_i n with a_i = d r_i/(r_i + r_j) (a_j = d - a_i);
* relative velocity at c: v_rel = v_i - v_j + (a_i ω_i + a_j ω_j) × n;
* normal deformation s_n = d - d_0, the exact time integral of the normal part of v_rel (the
  rotational terms have no normal component), so it never drifts;
* tangential deformation s_t += v_t dt, carried into the current tangent plane and turned with the
  mean spin of the pair about n (objective);
* twist θ_n += (ω_i - ω_j)·n dt and bending θ_t += tangential part of (ω_i - ω_j) dt;
* F_n = K_n A s_n (on i, along n), F_t = -K_t A s_t, M_n = -K_t J θ_n n, M_t = -K_n I θ_t, with
  A = π r_b², I = π r_b⁴/4, J = π r_b⁴/2; optional viscous forces -c_n v_n n - c_t v_t;
* σ = F_n/A + |M_t| r_b/I (tension > 0) and τ = |F_t|/A + |M_n| r_b/J; the bond breaks when
  σ > σ_max (mode 1, tension) or τ > τ_max (mode 2, shear) - the larger ratio names the mode.

Wall bonds (j = -1) use the wall as the j side: n = -n_wall, d = distance to the plane, c on the
plane, no spin of the wall. A bond adds its force and torques to i, and to j when j lies in the
same chunk; otherwise j's share is stored per bond and gathered by j's chunk (race-free, see
:mod:`reference_dem.arrays`). The elastic forces reported by ``Simulation.bonds`` are computed
there from the state (F_n = K_n A s_n, |F_t| = K_t A |s_t|), not stored each step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .arrays import (
    BOND_BLOCK,
    H_S_T,
    H_THETA_N,
    H_THETA_T,
    K_AREA,
    K_C_N,
    K_C_T,
    K_I_OVER_R,
    K_INV_AREA,
    K_KNA,
    K_KNI,
    K_KTA,
    K_KTJ,
    K_LENGTH0,
    K_R_OVER_I,
    K_RATIO,
    K_SIGMA_MAX,
    K_TAU_MAX,
    NH,
)
from .laws import FASTMATH, rotate_tangential, rotate_tangential_series


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _residual_bridge(b, i, j, own, pos, vel, residual, res_force, res_dmax, force, out_f,
                     out_tj, dt_inc):
    """Residual cohesion of broken bond b (optional law, off unless residual_stress > 0): a
    constant attraction F_res along the axis while d < d_max, then gone for good. Returns the
    work it did on the pair this step, F_res (v_i - v_j)·n dt."""
    dx = pos[0, j] - pos[0, i]
    dy = pos[1, j] - pos[1, i]
    dz = pos[2, j] - pos[2, i]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d >= res_dmax[b]:
        residual[b] = 0
        for c in range(3):
            out_f[c, b] = 0.0
            out_tj[c, b] = 0.0
        return 0.0
    f = res_force[b] / d
    fx = f * dx
    fy = f * dy
    fz = f * dz
    force[0, i] += fx
    force[1, i] += fy
    force[2, i] += fz
    if j < own:
        force[0, j] -= fx
        force[1, j] -= fy
        force[2, j] -= fz
    else:
        out_f[0, b] = fx
        out_f[1, b] = fy
        out_f[2, b] = fz
        for c in range(3):
            out_tj[c, b] = 0.0
    return (fx * (vel[0, i] - vel[0, j]) + fy * (vel[1, i] - vel[1, j])
            + fz * (vel[2, i] - vel[2, j])) * dt_inc


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _store_viscous(visc, b, nx, ny, nz, ai, aj, vn, vtx, vty, vtz):
    """Keep what bond b's viscous force was computed from -- the normal and tangential relative
    velocity at the bond centre, the unit normal and the two lever arms -- for the energy
    books (:func:`viscous_rates`, :func:`viscous_kick_work`). Copies only: no arithmetic
    shared with the force, so the force is compiled exactly as without the books."""
    visc[b, 0] = vn
    visc[b, 1] = vtx
    visc[b, 2] = vty
    visc[b, 3] = vtz
    visc[b, 4] = nx
    visc[b, 5] = ny
    visc[b, 6] = nz
    visc[b, 7] = ai
    visc[b, 8] = aj


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _viscous_force(visc, c_n, c_t, b):
    """Bond b's viscous force on i, F_v = -c_n v_n n - c_t v_t, and n x F_v (from
    :func:`_store_viscous`)."""
    vn = visc[b, 0]
    nx = visc[b, 4]
    ny = visc[b, 5]
    nz = visc[b, 6]
    fx = -c_n[b] * vn * nx - c_t[b] * visc[b, 1]
    fy = -c_n[b] * vn * ny - c_t[b] * visc[b, 2]
    fz = -c_n[b] * vn * nz - c_t[b] * visc[b, 3]
    return fx, fy, fz, ny * fz - nz * fy, nz * fx - nx * fz, nx * fy - ny * fx


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _viscous_sums(P, B, W, current):
    """(R, G) over the intact bonds' viscous forces F_v as the last force evaluation left
    them: G = -Σ_b F_v · a_rel, a_rel the relative acceleration at the bond centre that the
    particles' total forces and torques give (F/m, T/I; zero for fixed particles and walls);
    R = -Σ_b F_v · v_rel with v_rel the velocity the forces were computed from, or with
    ``current`` the relative velocity the particles (and walls) have now. A half kick of
    length h from velocity v dissipates h R + h² G / 2 exactly (the work of F over it is
    h F · (v + h a / 2))."""
    force = P.force
    torque = P.torque
    vel = P.vel
    om = P.omega
    inv_mass = P.inv_mass
    inv_inertia = P.inv_inertia
    fixed = P.fixed
    bi = B.i
    bj = B.j
    bwall = B.wall
    c_n = B.c_n
    c_t = B.c_t
    intact = B.intact
    visc = B.viscous
    w_vel = W.vel
    rate = 0.0
    grow = 0.0
    for b_ in range(bi.shape[0]):
        b = np.uintp(b_)
        if not intact[b]:
            continue
        fx, fy, fz, cx, cy, cz = _viscous_force(visc, c_n, c_t, b)
        ai = visc[b, 7]
        aj = visc[b, 8]
        i = np.uintp(bi[b])
        jb = bj[b]
        j = np.uintp(jb if jb >= 0 else 0)
        if current:
            nx = visc[b, 4]
            ny = visc[b, 5]
            nz = visc[b, 6]
            if jb >= 0:
                sx = ai * om[0, i] + aj * om[0, j]
                sy = ai * om[1, i] + aj * om[1, j]
                sz = ai * om[2, i] + aj * om[2, j]
                vx = vel[0, i] - vel[0, j] + (sy * nz - sz * ny)
                vy = vel[1, i] - vel[1, j] + (sz * nx - sx * nz)
                vz = vel[2, i] - vel[2, j] + (sx * ny - sy * nx)
            else:
                w = np.uintp(bwall[b])
                sx = ai * om[0, i]
                sy = ai * om[1, i]
                sz = ai * om[2, i]
                vx = vel[0, i] - w_vel[0, w] + (sy * nz - sz * ny)
                vy = vel[1, i] - w_vel[1, w] + (sz * nx - sx * nz)
                vz = vel[2, i] - w_vel[2, w] + (sx * ny - sy * nx)
        else:
            vn = visc[b, 0]
            vx = vn * visc[b, 4] + visc[b, 1]
            vy = vn * visc[b, 5] + visc[b, 2]
            vz = vn * visc[b, 6] + visc[b, 3]
        rate -= fx * vx + fy * vy + fz * vz
        p = 0.0
        if not fixed[i]:
            p += ((fx * force[0, i] + fy * force[1, i] + fz * force[2, i]) * inv_mass[i]
                  + ai * (cx * torque[0, i] + cy * torque[1, i] + cz * torque[2, i])
                  * inv_inertia[i])
        if jb >= 0 and not fixed[j]:
            p += (-(fx * force[0, j] + fy * force[1, j] + fz * force[2, j]) * inv_mass[j]
                  + aj * (cx * torque[0, j] + cy * torque[1, j] + cz * torque[2, j])
                  * inv_inertia[j])
        grow -= p
    return rate, grow


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def viscous_rates(P, B, W):
    """(R, G) of :func:`_viscous_sums` at the velocities the forces were computed from."""
    return _viscous_sums(P, B, W, False)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def viscous_kick_work(P, B, W, h):
    """Viscous work of the next half kick of length h, from the velocities the particles have
    now and the forces in place (however they were set: a step, or a re-evaluation), J."""
    rate, grow = _viscous_sums(P, B, W, True)
    return h * rate + 0.5 * h * h * grow


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def bond_chunk(lo, hi, own_hi, slot, P, B, W, prm, dt_inc, time, ch_acc):
    """Evaluate the bonds lo <= b < hi (all of one chunk's particles i); energies into
    ``ch_acc[slot, 2:4]``, break counts into ``ch_acc[slot, 4:6]``.

    Forces are added into ``P.force``/``P.torque`` of i, and of j when j < ``own_hi``;
    otherwise j's share is stored per bond (``out_f`` = force on i, ``out_tj``) for the gather.
    Wall bonds also store their force and couple on i (``out_f``, ``out_ti``): the wall
    reactions are summed from them.

    The break test compares squares (σ > σ_max ⟺ |M_t| > (σ_max - F_n/A) I/r_b, and
    τ > τ_max ⟺ |F_t| > (τ_max - |M_n| r_b/J) A), so the two square roots are taken only for a
    bond that breaks (its mode). The arrays are taken out of the NamedTuples once, here: passing
    the tuples to a function called per bond copied them by value on every call (about 20x
    slower, numba 0.68).
    """
    pos = P.pos
    om = P.omega
    vel = P.vel
    bi = B.i
    bj = B.j
    bwall = B.wall
    ratio = B.ratio
    kna_a = B.kna
    kta_a = B.kta
    ktj_a = B.ktj
    kni_a = B.kni
    area_a = B.area
    inv_area_a = B.inv_area
    r_over_i_a = B.r_over_i
    i_over_r_a = B.i_over_r
    sig_max = B.sigma_max
    tau_max = B.tau_max
    c_n = B.c_n
    c_t = B.c_t
    length0 = B.length0
    intact = B.intact
    bmode = B.mode
    break_time = B.break_time
    break_pos = B.break_pos
    s_t = B.s_t
    theta_n = B.theta_n
    theta_t = B.theta_t
    out_f = B.out_f
    out_ti = B.out_ti
    out_tj = B.out_tj
    force = P.force
    torque = P.torque
    residual = B.residual
    res_force = B.residual_force
    res_range = B.residual_range
    res_dmax = B.residual_dmax
    visc = B.viscous
    w_active = W.active
    w_normal = W.normal
    w_point = W.point
    w_vel = W.vel
    moments = prm.moments
    damped = prm.damped
    own = np.uintp(own_hi)
    e_v = 0.0
    e_r = 0.0
    n_t = 0.0
    n_s = 0.0
    w_res = 0.0
    for b_ in range(lo, hi):
        b = np.uintp(b_)
        # unsigned indices: numba then skips the negative-index wrap-around on every access
        i = np.uintp(bi[b])
        jb = bj[b]
        j = np.uintp(jb if jb >= 0 else 0)
        if not intact[b]:
            if residual[b]:
                w_res += _residual_bridge(b, i, j, own, pos, vel, residual, res_force, res_dmax,
                                          force, out_f, out_tj, dt_inc)
            continue
        wix = om[0, i]
        wiy = om[1, i]
        wiz = om[2, i]
        if jb >= 0:
            dx = pos[0, j] - pos[0, i]
            dy = pos[1, j] - pos[1, i]
            dz = pos[2, j] - pos[2, i]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            ai = d * ratio[b]
            aj = d - ai
            wjx = om[0, j]
            wjy = om[1, j]
            wjz = om[2, j]
            sx = ai * wix + aj * wjx
            sy = ai * wiy + aj * wjy
            sz = ai * wiz + aj * wjz
            vx = vel[0, i] - vel[0, j] + (sy * nz - sz * ny)
            vy = vel[1, i] - vel[1, j] + (sz * nx - sx * nz)
            vz = vel[2, i] - vel[2, j] + (sx * ny - sy * nx)
            spin = 0.5 * dt_inc * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
        else:
            w = np.uintp(bwall[b])
            if not w_active[w]:
                for c in range(3):
                    out_f[c, b] = 0.0
                    out_ti[c, b] = 0.0
                for c in range(9):
                    visc[b, c] = 0.0
                continue
            nx = -w_normal[0, w]
            ny = -w_normal[1, w]
            nz = -w_normal[2, w]
            d = -((pos[0, i] - w_point[0, w]) * nx + (pos[1, i] - w_point[1, w]) * ny
                  + (pos[2, i] - w_point[2, w]) * nz)
            ai = d
            aj = 0.0
            wjx = 0.0
            wjy = 0.0
            wjz = 0.0
            sx = ai * wix
            sy = ai * wiy
            sz = ai * wiz
            vx = vel[0, i] - w_vel[0, w] + (sy * nz - sz * ny)
            vy = vel[1, i] - w_vel[1, w] + (sz * nx - sx * nz)
            vz = vel[2, i] - w_vel[2, w] + (sx * ny - sy * nx)
            spin = 0.0
        vn = vx * nx + vy * ny + vz * nz
        vtx = vx - vn * nx
        vty = vy - vn * ny
        vtz = vz - vn * nz
        stx, sty, stz = rotate_tangential(s_t[0, b], s_t[1, b], s_t[2, b], nx, ny, nz, spin)
        stx += vtx * dt_inc
        sty += vty * dt_inc
        stz += vtz * dt_inc
        kna = kna_a[b]
        kta = kta_a[b]
        sn = d - length0[b]
        f_n = kna * sn
        ftx = -kta * stx
        fty = -kta * sty
        ftz = -kta * stz
        ft2 = ftx * ftx + fty * fty + ftz * ftz
        mx = 0.0  # total bond couple on i, M_n + M_t
        my = 0.0
        mz = 0.0
        m_n = 0.0
        mt2 = 0.0
        th_n = 0.0
        thx = 0.0
        thy = 0.0
        thz = 0.0
        if moments:
            dox = (wix - wjx) * dt_inc
            doy = (wiy - wjy) * dt_inc
            doz = (wiz - wjz) * dt_inc
            don = dox * nx + doy * ny + doz * nz
            th_n = theta_n[b] + don
            thx, thy, thz = rotate_tangential(theta_t[0, b], theta_t[1, b], theta_t[2, b],
                                              nx, ny, nz, spin)
            thx += dox - don * nx
            thy += doy - don * ny
            thz += doz - don * nz
            kni = kni_a[b]
            m_n = -ktj_a[b] * th_n
            mtx = -kni * thx
            mty = -kni * thy
            mtz = -kni * thz
            mt2 = mtx * mtx + mty * mty + mtz * mtz
            mx = m_n * nx + mtx
            my = m_n * ny + mty
            mz = m_n * nz + mtz
        # the new state, kept whether the bond holds or breaks now (a broken bond keeps the
        # state it broke in, as the block kernel's history rows)
        s_t[0, b] = stx
        s_t[1, b] = sty
        s_t[2, b] = stz
        theta_n[b] = th_n
        theta_t[0, b] = thx
        theta_t[1, b] = thy
        theta_t[2, b] = thz
        # sigma = F_n/A + |M_t| r_b/I > sigma_max, tau = |F_t|/A + |M_n| r_b/J > tau_max
        # (r_b/J = r_b/2I), compared on squares
        smax = sig_max[b]
        tmax = tau_max[b]
        q = (smax - f_n * inv_area_a[b]) * i_over_r_a[b]
        rr = (tmax - 0.5 * abs(m_n) * r_over_i_a[b]) * area_a[b]
        if q < 0.0 or mt2 > q * q or rr < 0.0 or ft2 > rr * rr:
            inv_area = inv_area_a[b]
            sigma = f_n * inv_area + math.sqrt(mt2) * r_over_i_a[b]
            tau = math.sqrt(ft2) * inv_area + 0.5 * abs(m_n) * r_over_i_a[b]
            e_el = 0.5 * kna * sn * sn + 0.5 * kta * (stx * stx + sty * sty + stz * stz)
            e_el += 0.5 * ktj_a[b] * th_n * th_n + 0.5 * kni_a[b] * (thx * thx + thy * thy
                                                                     + thz * thz)
            mode = 1 if sigma * tmax >= tau * smax else 2  # the larger of sigma/NSL, tau/TSL
            intact[b] = 0
            bmode[b] = mode
            break_time[b] = time
            break_pos[0, b] = pos[0, i] + ai * nx
            break_pos[1, b] = pos[1, i] + ai * ny
            break_pos[2, b] = pos[2, i] + ai * nz
            for c in range(3):
                out_f[c, b] = 0.0
                out_ti[c, b] = 0.0
                out_tj[c, b] = 0.0
            e_r += e_el
            if res_force[b] > 0.0 and jb >= 0:
                residual[b] = 1
                res_dmax[b] = d + res_range[b]
            if mode == 1:
                n_t += 1.0
            else:
                n_s += 1.0
            continue
        # force on i: elastic normal (along n in tension) + tangential (+ viscous)
        gx = ftx
        gy = fty
        gz = ftz
        fnn = f_n
        if damped:
            cn = c_n[b]
            ct = c_t[b]
            e_v += (cn * vn * vn + ct * (vtx * vtx + vty * vty + vtz * vtz)) * dt_inc
            _store_viscous(visc, b, nx, ny, nz, ai, aj, vn, vtx, vty, vtz)
            gx -= ct * vtx
            gy -= ct * vty
            gz -= ct * vtz
            fnn -= cn * vn
        hx = fnn * nx + gx
        hy = fnn * ny + gy
        hz = fnn * nz + gz
        cx = ny * gz - nz * gy
        cy = nz * gx - nx * gz
        cz = nx * gy - ny * gx
        tix = ai * cx + mx
        tiy = ai * cy + my
        tiz = ai * cz + mz
        force[0, i] += hx
        force[1, i] += hy
        force[2, i] += hz
        torque[0, i] += tix
        torque[1, i] += tiy
        torque[2, i] += tiz
        if jb >= 0 and j < own:
            force[0, j] -= hx
            force[1, j] -= hy
            force[2, j] -= hz
            torque[0, j] += aj * cx - mx
            torque[1, j] += aj * cy - my
            torque[2, j] += aj * cz - mz
        else:
            out_f[0, b] = hx
            out_f[1, b] = hy
            out_f[2, b] = hz
            out_ti[0, b] = tix
            out_ti[1, b] = tiy
            out_ti[2, b] = tiz
            out_tj[0, b] = aj * cx - mx
            out_tj[1, b] = aj * cy - my
            out_tj[2, b] = aj * cz - mz
    ch_acc[slot, 2] += e_v
    ch_acc[slot, 3] += e_r
    ch_acc[slot, 4] += n_t
    ch_acc[slot, 5] += n_s
    ch_acc[slot, 12] += w_res


# The vectorised particle-bond kernel. Bonds are taken in blocks of BLK: a scalar pass gathers
# each bond's particle data into the scratch S, a branch-free pass over the block (which LLVM
# turns into SIMD code: the arrays it writes have one base pointer and compile-time row
# offsets, so no aliasing check defeats the vectoriser) reads the bonds' constants and
# deformation history straight from their rows and computes forces, new history and the break
# test into the scratch Q, a plain copy puts the history back (one short vector loop a row),
# and a scalar pass scatters the forces and handles breakage. The history's gather into S and
# its scatter back, two scalar loads and two stores of seven numbers a bond, cost ~10 % of a
# step until session 20. The last block of a chunk works on a copy of its history rows, since
# its lanes past the chunk's end are the next chunk's (another thread's). Same law and
# formulas as :func:`bond_chunk`.
BLK = BOND_BLOCK
# rows of S: 0-2 x_j - x_i, 3-5 v_i - v_j, 6-8 ω_i, 9-11 ω_j, 12 active (1/0); the history
# (s_t, θ_t, θ_n) is read straight from the rows of BondArrays.hist, as the constants are
N_S = 13
# rows of Q: 0-2 force on i, 3-5 torque on i, 6-8 torque on j, 9 broken (1/0), 10-16 the new
# history (row 10 + r is row r of BondArrays.hist: s_t, θ_t, θ_n), 17 the turn's size |x_s| +
# |x_θ| (laws.rotate_tangential_series), 18 the viscous work. A breaking bond's σ, τ and
# elastic energy are computed from its new history by the scalar pass (:func:`_break_state`),
# and a bond whose history turns by more than the series covers (row 17 >= LARGE_TURN, a block
# with one is flagged by the math's count) is evaluated by :func:`bond_chunk` after the blocks:
# both rare, so the square roots and divisions they need are no longer taken for every bond
# (session 22)
N_O = 19
LARGE_TURN = 1e-6
"""The series factor of the tangential turn is exact (error < 4e-19) below this |x|
(laws.rotate_tangential): a lane at or above it is evaluated by the branching law."""
# rows of V (damped runs): the columns of BondArrays.viscous
N_VISC = 9


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _lane_geometry(S, K, k, b):
    """Centre distance d, unit normal n and lever arms a_i, a_j of lane k (bond b) of a block
    from its gathered separation in S."""
    dx = S[k]
    dy = S[BLK + k]
    dz = S[2 * BLK + k]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    inv = 1.0 / d
    ai = d * K[K_RATIO, b]
    return d, dx * inv, dy * inv, dz * inv, ai, d - ai


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _bond_block_math(S, Q, K, b0, H, h0, dt_inc, mom):
    """Forces, state and break test of the bonds b0..b0+BLK-1 from S into Q (``K`` =
    ``BondArrays.consts``, read from column b0; their history from column h0 of ``H``, the rows
    of ``BondArrays.hist`` or a copy of them); returns the number of active lanes whose turn
    the series does not cover (Q row 17 >= LARGE_TURN: their values in Q are wrong, and the
    caller has them evaluated by the scalar law). ``mom`` is 1.0 with bond moments, 0.0
    without. The forces of a lane that is idle or breaks are left as computed (finite, and
    never read: the scatter skips such lanes); the history row of an active lane (one that
    holds or breaks now) is its new state -- a broken bond keeps the state it broke in --, that
    of an idle lane the old one, kept by the exact blend new·1 + old·0 / new·0 + old·1 (exact
    for finite values; a bond whose new state is not finite -- coincident particles, NaN data
    -- breaks, and its row then holds NaN, which nothing reads again): the selects they were
    written as before (``x if live else 0.0``) were compiled to masked stores,
    two per row, which on AMD's Zen cores are microcoded (~12 cycles each): 147 against 84 us
    for the N2000 benchmark's 82 blocks, bit for bit the same numbers."""
    n_large = 0.0
    for k in range(BLK):
        b = np.uintp(b0 + k)
        d, nx, ny, nz, ai, aj = _lane_geometry(S, K, k, b)
        wix = S[6 * BLK + k]
        wiy = S[7 * BLK + k]
        wiz = S[8 * BLK + k]
        wjx = S[9 * BLK + k]
        wjy = S[10 * BLK + k]
        wjz = S[11 * BLK + k]
        sx = ai * wix + aj * wjx
        sy = ai * wiy + aj * wjy
        sz = ai * wiz + aj * wjz
        vx = S[3 * BLK + k] + (sy * nz - sz * ny)
        vy = S[4 * BLK + k] + (sz * nx - sx * nz)
        vz = S[5 * BLK + k] + (sx * ny - sy * nx)
        spin = 0.5 * dt_inc * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
        vn = vx * nx + vy * ny + vz * nz
        vtx = vx - vn * nx
        vty = vy - vn * ny
        vtz = vz - vn * nz
        h = np.uintp(h0 + k)
        stx, sty, stz, x_s = rotate_tangential_series(H[H_S_T, h], H[H_S_T + 1, h],
                                                          H[H_S_T + 2, h], nx, ny, nz, spin)
        stx += vtx * dt_inc
        sty += vty * dt_inc
        stz += vtz * dt_inc
        kna = K[K_KNA, b]
        kta = K[K_KTA, b]
        sn = d - K[K_LENGTH0, b]
        f_n = kna * sn
        ftx = -kta * stx
        fty = -kta * sty
        ftz = -kta * stz
        ft2 = ftx * ftx + fty * fty + ftz * ftz
        dox = (wix - wjx) * (dt_inc * mom)
        doy = (wiy - wjy) * (dt_inc * mom)
        doz = (wiz - wjz) * (dt_inc * mom)
        don = dox * nx + doy * ny + doz * nz
        th_n = H[H_THETA_N, h] + don
        thx, thy, thz, x_th = rotate_tangential_series(H[H_THETA_T, h],
                                                           H[H_THETA_T + 1, h],
                                                           H[H_THETA_T + 2, h], nx, ny, nz, spin)
        thx += dox - don * nx
        thy += doy - don * ny
        thz += doz - don * nz
        ktj = K[K_KTJ, b] * mom
        kni = K[K_KNI, b] * mom
        m_n = -ktj * th_n
        mtx = -kni * thx
        mty = -kni * thy
        mtz = -kni * thz
        mt2 = mtx * mtx + mty * mty + mtz * mtz
        mx = m_n * nx + mtx
        my = m_n * ny + mty
        mz = m_n * nz + mtz
        inv_area = K[K_INV_AREA, b]
        r_over_i = K[K_R_OVER_I, b]
        q = (K[K_SIGMA_MAX, b] - f_n * inv_area) * K[K_I_OVER_R, b]
        rr = (K[K_TAU_MAX, b] - 0.5 * abs(m_n) * r_over_i) * K[K_AREA, b]
        act = S[12 * BLK + k] > 0.0
        ok = (q >= 0.0) & (mt2 <= q * q) & (rr >= 0.0) & (ft2 <= rr * rr)
        lv = 1.0 if act else 0.0
        nl = 1.0 - lv
        turn = (abs(x_s) + abs(x_th)) * lv  # active lanes only
        n_large += 1.0 if turn >= LARGE_TURN else 0.0
        cn = K[K_C_N, b]
        ct = K[K_C_T, b]
        Q[18 * BLK + k] = (cn * vn * vn + ct * (vtx * vtx + vty * vty + vtz * vtz)) * dt_inc
        Q[17 * BLK + k] = turn
        gx = ftx - ct * vtx
        gy = fty - ct * vty
        gz = ftz - ct * vtz
        fnn = f_n - cn * vn
        cx = ny * gz - nz * gy
        cy = nz * gx - nx * gz
        cz = nx * gy - ny * gx
        Q[k] = fnn * nx + gx
        Q[BLK + k] = fnn * ny + gy
        Q[2 * BLK + k] = fnn * nz + gz
        Q[3 * BLK + k] = ai * cx + mx
        Q[4 * BLK + k] = ai * cy + my
        Q[5 * BLK + k] = ai * cz + mz
        Q[6 * BLK + k] = aj * cx - mx
        Q[7 * BLK + k] = aj * cy - my
        Q[8 * BLK + k] = aj * cz - mz
        Q[9 * BLK + k] = 1.0 if (act & ~ok) else 0.0
        # the new history where the bond is active (holds or breaks now), the old where idle
        Q[10 * BLK + k] = stx * lv + H[H_S_T, h] * nl
        Q[11 * BLK + k] = sty * lv + H[H_S_T + 1, h] * nl
        Q[12 * BLK + k] = stz * lv + H[H_S_T + 2, h] * nl
        Q[13 * BLK + k] = thx * lv + H[H_THETA_T, h] * nl
        Q[14 * BLK + k] = thy * lv + H[H_THETA_T + 1, h] * nl
        Q[15 * BLK + k] = thz * lv + H[H_THETA_T + 2, h] * nl
        Q[16 * BLK + k] = th_n * lv + H[H_THETA_N, h] * nl
    return n_large


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _break_state(Q, K, k, b, d, mom):
    """σ, τ and the elastic energy of lane k (bond b, centre distance d) of a block, from the
    new history that :func:`_bond_block_math` left in Q: the same formulas as there and as
    :func:`bond_chunk`, for a bond that breaks (the scalar pass, rare)."""
    kna = K[K_KNA, b]
    kta = K[K_KTA, b]
    ktj = K[K_KTJ, b] * mom
    kni = K[K_KNI, b] * mom
    sn = d - K[K_LENGTH0, b]
    st2 = Q[10 * BLK + k] ** 2 + Q[11 * BLK + k] ** 2 + Q[12 * BLK + k] ** 2
    th2 = Q[13 * BLK + k] ** 2 + Q[14 * BLK + k] ** 2 + Q[15 * BLK + k] ** 2
    th_n = Q[16 * BLK + k]
    inv_area = K[K_INV_AREA, b]
    r_over_i = K[K_R_OVER_I, b]
    sigma = kna * sn * inv_area + kni * math.sqrt(th2) * r_over_i
    tau = kta * math.sqrt(st2) * inv_area + 0.5 * abs(ktj * th_n) * r_over_i
    e_el = 0.5 * (kna * sn * sn + kta * st2 + ktj * th_n * th_n + kni * th2)
    return sigma, tau, e_el


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _store_history(Q, H, b0, m):
    """The history of the block's first ``m`` lanes from Q into ``H`` (the rows of
    ``BondArrays.hist`` at column b0): a plain copy, since Q holds the old history wherever a
    bond is idle or broke (see :func:`_bond_block_math`)."""
    for r in range(NH):
        hr = H[r, b0:b0 + m]
        q = Q[(10 + r) * BLK:(10 + r) * BLK + m]
        for k in range(m):
            hr[k] = q[k]


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _block_viscous(S, V, K, b0):
    """What :func:`_store_viscous` keeps, for every lane of a block at once, from its gathered
    data in S into V (row c = column c of ``BondArrays.viscous``): the same geometry and
    relative velocity as :func:`_bond_block_math`, recomputed in a branch-free pass of its own
    that LLVM vectorises (so the block's force arithmetic is compiled as without it); damped
    runs only. Idle lanes hold a unit separation in S, so their (discarded) values stay
    finite."""
    for k in range(BLK):
        b = np.uintp(b0 + k)
        d, nx, ny, nz, ai, aj = _lane_geometry(S, K, k, b)
        sx = ai * S[6 * BLK + k] + aj * S[9 * BLK + k]
        sy = ai * S[7 * BLK + k] + aj * S[10 * BLK + k]
        sz = ai * S[8 * BLK + k] + aj * S[11 * BLK + k]
        vx = S[3 * BLK + k] + (sy * nz - sz * ny)
        vy = S[4 * BLK + k] + (sz * nx - sx * nz)
        vz = S[5 * BLK + k] + (sx * ny - sy * nx)
        vn = vx * nx + vy * ny + vz * nz
        V[k] = vn
        V[BLK + k] = vx - vn * nx
        V[2 * BLK + k] = vy - vn * ny
        V[3 * BLK + k] = vz - vn * nz
        V[4 * BLK + k] = nx
        V[5 * BLK + k] = ny
        V[6 * BLK + k] = nz
        V[7 * BLK + k] = ai
        V[8 * BLK + k] = aj


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def bond_block_chunk(lo, hi, own_hi, slot, P, B, W, prm, dt_inc, time, ch_acc):
    """Particle bonds lo <= b < hi, vectorised in blocks (see above): the same contract as
    :func:`bond_chunk` (forces into ``P.force``/``P.torque`` of i, and of j when j <
    ``own_hi``; otherwise j's share per bond; energies and break counts into ``ch_acc[slot]``);
    a bond whose history turns by a large angle in the step is evaluated by :func:`bond_chunk`
    itself, after the blocks (its history row keeps the old state until then)."""
    pos = P.pos
    vel = P.vel
    om = P.omega
    force = P.force
    torque = P.torque
    bi = B.i
    bj = B.j
    K = B.consts
    intact = B.intact
    bmode = B.mode
    break_time = B.break_time
    break_pos = B.break_pos
    H = B.hist
    out_f = B.out_f
    out_ti = B.out_ti
    out_tj = B.out_tj
    residual = B.residual
    res_force = B.residual_force
    res_range = B.residual_range
    res_dmax = B.residual_dmax
    visc = B.viscous
    damped = prm.damped
    mom = 1.0 if prm.moments else 0.0
    own = np.uintp(own_hi)
    TS = np.zeros((NH, BLK))
    S = np.zeros(N_S * BLK)
    Q = np.empty(N_O * BLK)
    V = np.empty(N_VISC * BLK)
    turned = np.empty(max(hi - lo, 0), dtype=np.int64)  # bonds of large turns, for bond_chunk
    n_turned = 0
    e_v = 0.0
    e_r = 0.0
    n_t = 0.0
    n_s = 0.0
    w_res = 0.0
    for b0 in range(lo, hi, BLK):
        m = min(BLK, hi - b0)
        for k_ in range(BLK):
            k = np.uintp(k_)
            b = np.uintp(b0 + k_)
            if k_ < m and intact[b]:
                i = np.uintp(bi[b])
                j = np.uintp(bj[b])
                S[k] = pos[0, j] - pos[0, i]
                S[BLK + k] = pos[1, j] - pos[1, i]
                S[2 * BLK + k] = pos[2, j] - pos[2, i]
                S[3 * BLK + k] = vel[0, i] - vel[0, j]
                S[4 * BLK + k] = vel[1, i] - vel[1, j]
                S[5 * BLK + k] = vel[2, i] - vel[2, j]
                S[6 * BLK + k] = om[0, i]
                S[7 * BLK + k] = om[1, i]
                S[8 * BLK + k] = om[2, i]
                S[9 * BLK + k] = om[0, j]
                S[10 * BLK + k] = om[1, j]
                S[11 * BLK + k] = om[2, j]
                S[12 * BLK + k] = 1.0
            else:
                # an idle lane: a unit separation keeps its (discarded) arithmetic finite
                for r in range(N_S):
                    S[r * BLK + k] = 0.0
                S[k] = 1.0
        if m == BLK:
            n_large = _bond_block_math(S, Q, K, b0, H, b0, dt_inc, mom)
        else:  # the last block of the chunk: its lanes past hi are not this chunk's
            TS[:] = 0.0
            for r in range(NH):
                for k in range(m):
                    TS[r, k] = H[r, b0 + k]
            n_large = _bond_block_math(S, Q, K, b0, TS, 0, dt_inc, mom)
        if n_large > 0.0:
            # the lanes the series does not cover keep their old history for bond_chunk
            for k in range(m):
                if Q[17 * BLK + k] >= LARGE_TURN:
                    for r in range(NH):
                        Q[(10 + r) * BLK + k] = H[r, b0 + k]
        _store_history(Q, H, b0, m)
        if damped:
            _block_viscous(S, V, K, b0)
        for k_ in range(m):
            k = np.uintp(k_)
            b = np.uintp(b0 + k_)
            i = np.uintp(bi[b])
            j = np.uintp(bj[b])
            if not intact[b]:
                if residual[b]:
                    w_res += _residual_bridge(b, i, j, own, pos, vel, residual, res_force,
                                              res_dmax, force, out_f, out_tj, dt_inc)
                continue
            if n_large > 0.0 and Q[17 * BLK + k] >= LARGE_TURN:
                turned[n_turned] = b
                n_turned += 1
                continue
            if Q[9 * BLK + k] > 0.0:
                smax = K[K_SIGMA_MAX, b]
                tmax = K[K_TAU_MAX, b]
                d = math.sqrt(S[k] ** 2 + S[BLK + k] ** 2 + S[2 * BLK + k] ** 2)
                sigma, tau, e_el = _break_state(Q, K, k, b, d, mom)
                mode = 1 if sigma * tmax >= tau * smax else 2  # the larger of sigma/NSL, tau/TSL
                intact[b] = 0
                bmode[b] = mode
                break_time[b] = time
                ratio = K[K_RATIO, b]
                break_pos[0, b] = pos[0, i] + ratio * S[k]
                break_pos[1, b] = pos[1, i] + ratio * S[BLK + k]
                break_pos[2, b] = pos[2, i] + ratio * S[2 * BLK + k]
                for c in range(3):
                    out_f[c, b] = 0.0
                    out_ti[c, b] = 0.0
                    out_tj[c, b] = 0.0
                e_r += e_el
                if res_force[b] > 0.0:
                    residual[b] = 1
                    res_dmax[b] = d + res_range[b]
                if mode == 1:
                    n_t += 1.0
                else:
                    n_s += 1.0
                continue
            e_v += Q[18 * BLK + k]
            if damped:
                for c in range(N_VISC):
                    visc[b, c] = V[c * BLK + k]
            hx = Q[k]
            hy = Q[BLK + k]
            hz = Q[2 * BLK + k]
            force[0, i] += hx
            force[1, i] += hy
            force[2, i] += hz
            torque[0, i] += Q[3 * BLK + k]
            torque[1, i] += Q[4 * BLK + k]
            torque[2, i] += Q[5 * BLK + k]
            if j < own:
                force[0, j] -= hx
                force[1, j] -= hy
                force[2, j] -= hz
                torque[0, j] += Q[6 * BLK + k]
                torque[1, j] += Q[7 * BLK + k]
                torque[2, j] += Q[8 * BLK + k]
            else:
                out_f[0, b] = hx
                out_f[1, b] = hy
                out_f[2, b] = hz
                out_tj[0, b] = Q[6 * BLK + k]
                out_tj[1, b] = Q[7 * BLK + k]
                out_tj[2, b] = Q[8 * BLK + k]
    for t in range(n_turned):  # the large turns: the branching law (one bond at a time)
        bond_chunk(turned[t], turned[t] + 1, own_hi, slot, P, B, W, prm, dt_inc, time, ch_acc)
    ch_acc[slot, 2] += e_v
    ch_acc[slot, 3] += e_r
    ch_acc[slot, 4] += n_t
    ch_acc[slot, 5] += n_s
    ch_acc[slot, 12] += w_res
