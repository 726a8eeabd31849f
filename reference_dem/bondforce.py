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
plane, no spin of the wall. Each bond writes its force and torques into per-bond arrays
(race-free); the integrator gathers them per particle.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .contacts import FASTMATH
from .laws import rotate_tangential

PI = math.pi


@njit(cache=True, fastmath=FASTMATH)
def _residual_bridge(b, i, j, pos, vel, residual, res_force, res_dmax, force, out_f, out_ti,
                     out_tj, direct, dt_inc):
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
        return 0.0
    f = res_force[b] / d
    fx = f * dx
    fy = f * dy
    fz = f * dz
    if direct:
        force[0, i] += fx
        force[1, i] += fy
        force[2, i] += fz
        force[0, j] -= fx
        force[1, j] -= fy
        force[2, j] -= fz
    else:
        out_f[0, b] = fx
        out_f[1, b] = fy
        out_f[2, b] = fz
        for c in range(3):
            out_ti[c, b] = 0.0
            out_tj[c, b] = 0.0
    return (fx * (vel[0, i] - vel[0, j]) + fy * (vel[1, i] - vel[1, j])
            + fz * (vel[2, i] - vel[2, j])) * dt_inc


@njit(cache=True, fastmath=FASTMATH)
def bond_chunk(lo, hi, slot, P, B, W, prm, dt_inc, time, ch_acc, direct):
    """Evaluate the intact bonds lo <= b < hi; energies into ``ch_acc[slot, 2:4]``, break
    counts into ``ch_acc[slot, 4:6]``.

    The arrays are taken out of the NamedTuples once, here: passing the tuples to a function
    called per bond copied them by value on every call (about 20x slower, numba 0.68).
    ``direct`` (serial only): add particle-bond forces straight into ``P.force``/``P.torque``
    (wall bonds always fill the per-bond arrays too: the wall reactions are summed from them).
    """
    pos = P.pos
    om = P.omega
    vel = P.vel
    radius = P.radius
    bi = B.i
    bj = B.j
    bwall = B.wall
    k_n = B.k_n
    k_t = B.k_t
    sig_max = B.sigma_max
    tau_max = B.tau_max
    c_n = B.c_n
    c_t = B.c_t
    b_rad = B.radius
    length0 = B.length0
    intact = B.intact
    bmode = B.mode
    break_time = B.break_time
    break_pos = B.break_pos
    s_t = B.s_t
    theta_n = B.theta_n
    theta_t = B.theta_t
    normal_force = B.normal_force
    shear_force = B.shear_force
    out_f = B.out_f
    out_ti = B.out_ti
    out_tj = B.out_tj
    force = P.force
    torque = P.torque
    residual = B.residual
    res_force = B.residual_force
    res_range = B.residual_range
    res_dmax = B.residual_dmax
    w_active = W.active
    w_normal = W.normal
    w_point = W.point
    w_vel = W.vel
    moments = prm.moments
    e_v = 0.0
    e_r = 0.0
    n_t = 0.0
    n_s = 0.0
    w_res = 0.0
    for b in range(lo, hi):
        if not intact[b]:
            if residual[b]:
                w_res += _residual_bridge(b, bi[b], bj[b], pos, vel, residual, res_force,
                                          res_dmax, force, out_f, out_ti, out_tj, direct,
                                          dt_inc)
            continue
        # unsigned indices: numba then skips the negative-index wrap-around on every access
        i = np.uintp(bi[b])
        jb = bj[b]
        j = np.uintp(jb if jb >= 0 else 0)
        if jb >= 0:
            dx = pos[0, j] - pos[0, i]
            dy = pos[1, j] - pos[1, i]
            dz = pos[2, j] - pos[2, i]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            ai = d * radius[i] / (radius[i] + radius[j])
            aj = d - ai
            wjx = om[0, j]
            wjy = om[1, j]
            wjz = om[2, j]
            sx = ai * om[0, i] + aj * wjx
            sy = ai * om[1, i] + aj * wjy
            sz = ai * om[2, i] + aj * wjz
            vx = vel[0, i] - vel[0, j] + (sy * nz - sz * ny)
            vy = vel[1, i] - vel[1, j] + (sz * nx - sx * nz)
            vz = vel[2, i] - vel[2, j] + (sx * ny - sy * nx)
            spin = 0.5 * dt_inc * ((om[0, i] + wjx) * nx + (om[1, i] + wjy) * ny
                                   + (om[2, i] + wjz) * nz)
        else:
            w = np.uintp(bwall[b])
            if not w_active[w]:
                for c in range(3):
                    out_f[c, b] = 0.0
                    out_ti[c, b] = 0.0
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
            sx = ai * om[0, i]
            sy = ai * om[1, i]
            sz = ai * om[2, i]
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
        rb = b_rad[b]
        area = PI * rb * rb
        inv_area = 1.0 / area
        kna = k_n[b] * area
        kta = k_t[b] * area
        sn = d - length0[b]
        f_n = kna * sn
        ftx = -kta * stx
        fty = -kta * sty
        ftz = -kta * stz
        f_t = math.sqrt(ftx * ftx + fty * fty + ftz * ftz)
        sigma = f_n * inv_area
        tau = f_t * inv_area
        mnx = 0.0
        mny = 0.0
        mnz = 0.0
        mtx = 0.0
        mty = 0.0
        mtz = 0.0
        th_n = 0.0
        thx = 0.0
        thy = 0.0
        thz = 0.0
        ktj = 0.0
        kni = 0.0
        if moments:
            ine = 0.25 * area * rb * rb  # I = pi rb^4/4, J = 2 I
            jp = 2.0 * ine
            dox = (om[0, i] - wjx) * dt_inc
            doy = (om[1, i] - wjy) * dt_inc
            doz = (om[2, i] - wjz) * dt_inc
            don = dox * nx + doy * ny + doz * nz
            th_n = theta_n[b] + don
            thx, thy, thz = rotate_tangential(theta_t[0, b], theta_t[1, b], theta_t[2, b],
                                              nx, ny, nz, spin)
            thx += dox - don * nx
            thy += doy - don * ny
            thz += doz - don * nz
            ktj = k_t[b] * jp
            kni = k_n[b] * ine
            m_n = -ktj * th_n
            mnx = m_n * nx
            mny = m_n * ny
            mnz = m_n * nz
            mtx = -kni * thx
            mty = -kni * thy
            mtz = -kni * thz
            m_t = math.sqrt(mtx * mtx + mty * mty + mtz * mtz)
            # |M_t| rb/I and |M_n| rb/J, with rb/I = 4/(area rb) = 2 rb/J
            r_over_i = 4.0 * inv_area / rb
            sigma += m_t * r_over_i
            tau += 0.5 * abs(m_n) * r_over_i
        smax = sig_max[b]
        tmax = tau_max[b]
        if sigma > smax or tau > tmax:
            e_el = 0.5 * kna * sn * sn + 0.5 * kta * (stx * stx + sty * sty + stz * stz)
            e_el += 0.5 * ktj * th_n * th_n + 0.5 * kni * (thx * thx + thy * thy + thz * thz)
            mode = 1 if sigma * tmax >= tau * smax else 2  # the larger of sigma/NSL, tau/TSL
            intact[b] = 0
            bmode[b] = mode
            break_time[b] = time
            break_pos[0, b] = pos[0, i] + ai * nx
            break_pos[1, b] = pos[1, i] + ai * ny
            break_pos[2, b] = pos[2, i] + ai * nz
            normal_force[b] = 0.0
            shear_force[b] = 0.0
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
        s_t[0, b] = stx
        s_t[1, b] = sty
        s_t[2, b] = stz
        theta_n[b] = th_n
        theta_t[0, b] = thx
        theta_t[1, b] = thy
        theta_t[2, b] = thz
        normal_force[b] = f_n
        shear_force[b] = f_t
        cn = c_n[b]
        ct = c_t[b]
        e_v += (cn * vn * vn + ct * (vtx * vtx + vty * vty + vtz * vtz)) * dt_inc
        # force on i: elastic normal (along n in tension) + tangential + viscous
        gx = ftx - ct * vtx
        gy = fty - ct * vty
        gz = ftz - ct * vtz
        fnn = f_n - cn * vn
        hx = fnn * nx + gx
        hy = fnn * ny + gy
        hz = fnn * nz + gz
        cx = ny * gz - nz * gy
        cy = nz * gx - nx * gz
        cz = nx * gy - ny * gx
        tix = ai * cx + mnx + mtx
        tiy = ai * cy + mny + mty
        tiz = ai * cz + mnz + mtz
        if direct:
            force[0, i] += hx
            force[1, i] += hy
            force[2, i] += hz
            torque[0, i] += tix
            torque[1, i] += tiy
            torque[2, i] += tiz
            if jb >= 0:
                force[0, j] -= hx
                force[1, j] -= hy
                force[2, j] -= hz
                torque[0, j] += aj * cx - mnx - mtx
                torque[1, j] += aj * cy - mny - mty
                torque[2, j] += aj * cz - mnz - mtz
                continue
        out_f[0, b] = hx
        out_f[1, b] = hy
        out_f[2, b] = hz
        out_ti[0, b] = tix
        out_ti[1, b] = tiy
        out_ti[2, b] = tiz
        out_tj[0, b] = aj * cx - mnx - mtx
        out_tj[1, b] = aj * cy - mny - mty
        out_tj[2, b] = aj * cz - mnz - mtz
    ch_acc[slot, 2] += e_v
    ch_acc[slot, 3] += e_r
    ch_acc[slot, 4] += n_t
    ch_acc[slot, 5] += n_s
    ch_acc[slot, 12] += w_res
