"""Velocity-Verlet for translation and rotation, and the compiled step driver.

One step (dt):
1. half kick v += dt/2 F/m, ω += dt/2 T/I (free particles; optional Cundall local damping
   F - α|F|sign(v) per component), drift x += dt v (fixed particles drift with their prescribed
   velocity); walls move;
2. forces at the new positions: contact pairs, bonds (increments from the half-step velocities, so
   the increments are exactly the drift), then a per-particle gather that adds walls and gravity;
3. second half kick. The gather also predicts the next drift's largest displacement from the
   Verlet reference so that the driver stops *before* a drift that would invalidate the list.

Compiled code returns :class:`reference_dem.errors.Flag` bits; Python raises.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .arrays import (
    A_BOND_RELEASED,
    A_BOND_VISCOUS,
    A_BROKEN_S,
    A_BROKEN_T,
    A_DAMPING,
    A_FRICTION,
    A_HYST,
    A_NEXT_DISP,
    A_STEP,
    A_TIME,
    A_WORK_DRIVEN,
    A_WORK_GRAVITY,
    A_WORK_RESIDUAL,
    A_WORK_WALLS,
    NCHUNK,
)
from .bondforce import bond_chunk
from .contacts import FASTMATH, contact_chunk
from .laws import coulomb, rotate_tangential, series, walton_braun

F_NAN = 1
F_LOST = 2
F_REBUILD = 8
F_TOO_FAST = 16

N_CH_ACC = 13  # per-chunk accumulator columns
# 0 hyst, 1 friction, 2 bond viscous, 3 released, 4 broken t, 5 broken s, 6 damping,
# 7 work gravity, 8 work driven, 9 next disp (max), 10 nan count, 11 lost count,
# 12 work of residual cohesion bridges


@njit(cache=True, fastmath=FASTMATH)
def _damped(f, v, alpha):
    if alpha == 0.0 or v == 0.0:
        return f
    return f - alpha * abs(f) * (1.0 if v > 0.0 else -1.0)


@njit(cache=True, fastmath=FASTMATH)
def kick_drift_chunk(lo, hi, slot, P, prm, ch_acc):
    """First half kick and drift of particles lo <= p < hi; lost ones counted in
    ``ch_acc[slot, 11]``."""
    pos = P.pos
    vel = P.vel
    om = P.omega
    force = P.force
    torque = P.torque
    inv_mass = P.inv_mass
    inv_inertia = P.inv_inertia
    fixed = P.fixed
    dt = prm.dt
    h = 0.5 * dt
    alpha = prm.local_damping
    lo_x = prm.lo_x
    lo_y = prm.lo_y
    lo_z = prm.lo_z
    hi_x = prm.hi_x
    hi_y = prm.hi_y
    hi_z = prm.hi_z
    e_d = 0.0
    lost = 0.0
    for p in range(lo, hi):
        if not fixed[p]:
            im = inv_mass[p]
            ii = inv_inertia[p]
            for c in range(3):
                v = vel[c, p]
                f = _damped(force[c, p], v, alpha)
                e_d += (force[c, p] - f) * v * h
                vel[c, p] = v + h * f * im
                w = om[c, p]
                t = _damped(torque[c, p], w, alpha)
                e_d += (torque[c, p] - t) * w * h
                om[c, p] = w + h * t * ii
        x = pos[0, p] + dt * vel[0, p]
        y = pos[1, p] + dt * vel[1, p]
        z = pos[2, p] + dt * vel[2, p]
        pos[0, p] = x
        pos[1, p] = y
        pos[2, p] = z
        if not (lo_x <= x <= hi_x and lo_y <= y <= hi_y and lo_z <= z <= hi_z):
            lost += 1.0
    ch_acc[slot, 6] += e_d
    ch_acc[slot, 11] += lost


@njit(cache=True)
def move_walls(W, dt):
    for w in range(W.point.shape[1]):
        for c in range(3):
            W.point[c, w] += dt * W.vel[c, w]
            W.disp[c, w] += dt * W.vel[c, w]


@njit(cache=True, fastmath=FASTMATH)
def gather_chunk(lo, hi, slot, P, C, B, W, prm, dt_inc, kick, ch_acc, wall_ch, direct):
    """Per particle lo <= p < hi: sum pair and bond forces, add wall contacts and gravity,
    then (``kick``) the second half kick, and predict the next drift's displacement from the
    Verlet reference. Wall reactions go into ``wall_ch[slot]`` (W, 6: force, moment).

    Wall contact (particle p, wall w): distance to the plane dist = (x - x_w)·n_w, overlap
    s = r - dist, unit normal n = -n_w (particle to wall), K_nl = K_p K_b/(K_p + K_b) with
    K_b = E_b 2 r, lever dist, relative velocity v_p - v_w + dist ω_p × n; same laws as pairs.
    ``direct``: pair and bond forces are already in ``P.force``/``P.torque`` (serial driver).
    """
    pos = P.pos
    vel = P.vel
    om = P.omega
    force = P.force
    torque = P.torque
    mass = P.mass
    inv_mass = P.inv_mass
    inv_inertia = P.inv_inertia
    fixed = P.fixed
    radius = P.radius
    kp = P.k_particle
    kb = P.k_boundary
    x_ref = P.x_ref
    start = C.start
    touch = C.touch
    c_f = C.out_f
    c_ti = C.out_ti
    c_tj = C.out_tj
    tstart = C.tstart
    tpair = C.tpair
    pstart = B.pstart
    pbond = B.pbond
    pside = B.pside
    b_f = B.out_f
    b_ti = B.out_ti
    b_tj = B.out_tj
    w_point = W.point
    w_normal = W.normal
    w_vel = W.vel
    w_active = W.active
    w_fn = W.fn
    w_sn = W.sn
    w_ft = W.ft
    w_slide = W.slide
    nw = w_point.shape[1]
    dt = prm.dt
    h = 0.5 * dt
    alpha = prm.local_damping
    gx = prm.gx
    gy = prm.gy
    gz = prm.gz
    inv_eps2 = prm.inv_eps2
    lam = prm.lam
    r_t = prm.r_t
    mu_s = prm.mu_s_wall
    mu_d = prm.mu_d_wall
    e_h = 0.0
    e_f = 0.0
    e_d = 0.0
    w_g = 0.0
    w_dr = 0.0
    disp = 0.0
    nan = 0.0
    for p in range(lo, hi):
        m = mass[p]
        if direct:
            fx = force[0, p]
            fy = force[1, p]
            fz = force[2, p]
            tx = torque[0, p]
            ty = torque[1, p]
            tz = torque[2, p]
        else:
            fx = m * gx
            fy = m * gy
            fz = m * gz
            tx = 0.0
            ty = 0.0
            tz = 0.0
            for k in range(start[p], start[p + 1]):
                if touch[k]:
                    fx += c_f[0, k]
                    fy += c_f[1, k]
                    fz += c_f[2, k]
                    tx += c_ti[0, k]
                    ty += c_ti[1, k]
                    tz += c_ti[2, k]
            for kk in range(tstart[p], tstart[p + 1]):
                k = tpair[kk]
                if touch[k]:
                    fx -= c_f[0, k]
                    fy -= c_f[1, k]
                    fz -= c_f[2, k]
                    tx += c_tj[0, k]
                    ty += c_tj[1, k]
                    tz += c_tj[2, k]
            for kk in range(pstart[p], pstart[p + 1]):
                b = pbond[kk]
                if pside[kk] > 0:
                    fx += b_f[0, b]
                    fy += b_f[1, b]
                    fz += b_f[2, b]
                    tx += b_ti[0, b]
                    ty += b_ti[1, b]
                    tz += b_ti[2, b]
                else:
                    fx -= b_f[0, b]
                    fy -= b_f[1, b]
                    fz -= b_f[2, b]
                    tx += b_tj[0, b]
                    ty += b_tj[1, b]
                    tz += b_tj[2, b]
        for w in range(nw):
            if not w_active[w]:
                continue
            nwx = w_normal[0, w]
            nwy = w_normal[1, w]
            nwz = w_normal[2, w]
            dist = ((pos[0, p] - w_point[0, w]) * nwx + (pos[1, p] - w_point[1, w]) * nwy
                    + (pos[2, p] - w_point[2, w]) * nwz)
            s = radius[p] - dist
            if s <= 0.0:
                if w_sn[w, p] != 0.0:
                    w_fn[w, p] = 0.0
                    w_sn[w, p] = 0.0
                    w_ft[w, 0, p] = 0.0
                    w_ft[w, 1, p] = 0.0
                    w_ft[w, 2, p] = 0.0
                    w_slide[w, p] = 0
                continue
            nx = -nwx
            ny = -nwy
            nz = -nwz
            k_l = series(kp[p], kb[p])
            k_u = k_l * inv_eps2
            f_prev = w_fn[w, p]
            ds = s - w_sn[w, p]
            fn = walton_braun(s, ds, f_prev, k_l, k_u, lam)
            e_h += 0.5 * (fn + f_prev) * ds - (fn * fn - f_prev * f_prev) / (2.0 * k_u)
            ox = dist * om[0, p]
            oy = dist * om[1, p]
            oz = dist * om[2, p]
            vx = vel[0, p] - w_vel[0, w] + (oy * nz - oz * ny)
            vy = vel[1, p] - w_vel[1, w] + (oz * nx - ox * nz)
            vz = vel[2, p] - w_vel[2, w] + (ox * ny - oy * nx)
            vn = vx * nx + vy * ny + vz * nz
            ux = (vx - vn * nx) * dt_inc
            uy = (vy - vn * ny) * dt_inc
            uz = (vz - vn * nz) * dt_inc
            # the wall does not rotate: the history stays in the wall frame (no spin term)
            px, py, pz = rotate_tangential(w_ft[w, 0, p], w_ft[w, 1, p], w_ft[w, 2, p],
                                           nx, ny, nz, 0.0)
            k_t = r_t * k_l
            qx, qy, qz, sl = coulomb(px - k_t * ux, py - k_t * uy, pz - k_t * uz, fn, mu_s,
                                     mu_d, w_slide[w, p])
            e_f += (-0.5 * ((px + qx) * ux + (py + qy) * uy + (pz + qz) * uz)
                    - ((qx * qx + qy * qy + qz * qz) - (px * px + py * py + pz * pz))
                    / (2.0 * k_t))
            w_fn[w, p] = fn
            w_sn[w, p] = s
            w_ft[w, 0, p] = qx
            w_ft[w, 1, p] = qy
            w_ft[w, 2, p] = qz
            w_slide[w, p] = sl
            wfx = qx - fn * nx
            wfy = qy - fn * ny
            wfz = qz - fn * nz
            fx += wfx
            fy += wfy
            fz += wfz
            tx += dist * (ny * qz - nz * qy)
            ty += dist * (nz * qx - nx * qz)
            tz += dist * (nx * qy - ny * qx)
            # the wall feels -F at the contact point c = x - dist n_w (moment about its point)
            cx = pos[0, p] - dist * nwx - w_point[0, w]
            cy = pos[1, p] - dist * nwy - w_point[1, w]
            cz = pos[2, p] - dist * nwz - w_point[2, w]
            wall_ch[slot, w, 0] -= wfx
            wall_ch[slot, w, 1] -= wfy
            wall_ch[slot, w, 2] -= wfz
            wall_ch[slot, w, 3] -= cy * wfz - cz * wfy
            wall_ch[slot, w, 4] -= cz * wfx - cx * wfz
            wall_ch[slot, w, 5] -= cx * wfy - cy * wfx
        force[0, p] = fx
        force[1, p] = fy
        force[2, p] = fz
        torque[0, p] = tx
        torque[1, p] = ty
        torque[2, p] = tz
        # abs(.) < inf, not math.isfinite: the latter is folded away under these fastmath flags
        if not (abs(fx + fy + fz + tx + ty + tz + vel[0, p] + vel[1, p] + vel[2, p]) < math.inf):
            nan += 1.0
        if fixed[p]:
            # work done on the rest of the system by the driven particle
            w_dr -= (fx * vel[0, p] + fy * vel[1, p] + fz * vel[2, p]
                     + tx * om[0, p] + ty * om[1, p] + tz * om[2, p]) * dt_inc
            vx = vel[0, p]
            vy = vel[1, p]
            vz = vel[2, p]
        else:
            w_g += m * (gx * vel[0, p] + gy * vel[1, p] + gz * vel[2, p]) * dt_inc
            im = inv_mass[p]
            if kick:
                ii = inv_inertia[p]
                for c in range(3):
                    f = force[c, p]
                    v = vel[c, p]
                    fd = _damped(f, v, alpha)
                    e_d += (f - fd) * v * h
                    vel[c, p] = v + h * fd * im
                    t = torque[c, p]
                    wv = om[c, p]
                    td = _damped(t, wv, alpha)
                    e_d += (t - td) * wv * h
                    om[c, p] = wv + h * td * ii
            # predict the next half-step velocity (same expression as kick_drift)
            vx = vel[0, p] + h * _damped(fx, vel[0, p], alpha) * im
            vy = vel[1, p] + h * _damped(fy, vel[1, p], alpha) * im
            vz = vel[2, p] + h * _damped(fz, vel[2, p], alpha) * im
        ex = pos[0, p] + dt * vx - x_ref[0, p]
        ey = pos[1, p] + dt * vy - x_ref[1, p]
        ez = pos[2, p] + dt * vz - x_ref[2, p]
        e2 = ex * ex + ey * ey + ez * ez
        if e2 > disp:
            disp = e2
    ch_acc[slot, 0] += e_h
    ch_acc[slot, 1] += e_f
    ch_acc[slot, 6] += e_d
    ch_acc[slot, 7] += w_g
    ch_acc[slot, 8] += w_dr
    if disp > ch_acc[slot, 9]:
        ch_acc[slot, 9] = disp
    ch_acc[slot, 10] += nan


@njit(cache=True)
def _init_forces(P, prm):
    """Gravity into ``P.force``, zero torque (the serial driver then scatters into them)."""
    for p in range(P.radius.shape[0]):
        m = P.mass[p]
        P.force[0, p] = m * prm.gx
        P.force[1, p] = m * prm.gy
        P.force[2, p] = m * prm.gz
        P.torque[0, p] = 0.0
        P.torque[1, p] = 0.0
        P.torque[2, p] = 0.0


@njit(cache=True)
def _bounds(n, nch, ch):
    size = (n + nch - 1) // nch
    return min(n, ch * size), min(n, (ch + 1) * size)


@njit(cache=True, parallel=True)
def _kick_par(P, prm, ch_acc):
    """Parallel drivers: one call per chunk (NamedTuples are copied on each call, so chunks
    are few and large); each chunk writes only its own particles/rows/bonds: race-free."""
    n = P.radius.shape[0]
    nch = ch_acc.shape[0]
    for ch in prange(nch):
        lo, hi = _bounds(n, nch, ch)
        kick_drift_chunk(lo, hi, ch, P, prm, ch_acc)


@njit(cache=True, parallel=True)
def _pairs_par(P, C, B, W, prm, dt_inc, time, ch_acc):
    """Contacts and bonds in one parallel region (they write disjoint arrays): tasks
    0..nch-1 are chunks of contact rows, nch..2nch-1 chunks of bonds."""
    n = P.radius.shape[0]
    nb = B.i.shape[0]
    nch = ch_acc.shape[0]
    for t in prange(2 * nch):
        if t < nch:
            lo, hi = _bounds(n, nch, t)
            contact_chunk(lo, hi, t, P, C, prm, dt_inc, ch_acc, False)
        else:
            lo, hi = _bounds(nb, nch, t - nch)
            bond_chunk(lo, hi, t - nch, P, B, W, prm, dt_inc, time, ch_acc, False)


@njit(cache=True, parallel=True)
def _gather_par(P, C, B, W, prm, dt_inc, kick, ch_acc, wall_ch):
    n = P.radius.shape[0]
    nch = ch_acc.shape[0]
    for ch in prange(nch):
        lo, hi = _bounds(n, nch, ch)
        gather_chunk(lo, hi, ch, P, C, B, W, prm, dt_inc, kick, ch_acc, wall_ch, False)


@njit(cache=True, fastmath=FASTMATH)
def _wall_reactions(P, B, W, prm, dt_inc, wall_ch):
    """Total force/moment on each wall (contacts + wall bonds) and the work walls do."""
    nw = W.point.shape[1]
    work = 0.0
    for w in range(nw):
        for c in range(6):
            s = 0.0
            for ch in range(wall_ch.shape[0]):
                s += wall_ch[ch, w, c]
            if c < 3:
                W.force[c, w] = s
            else:
                W.moment[c - 3, w] = s
    for b in range(prm.n_particle_bonds, B.i.shape[0]):
        if B.intact[b]:
            w = B.wall[b]
            if W.active[w]:
                fx = B.out_f[0, b]
                fy = B.out_f[1, b]
                fz = B.out_f[2, b]
                i = B.i[b]
                nwx = W.normal[0, w]
                nwy = W.normal[1, w]
                nwz = W.normal[2, w]
                dist = ((P.pos[0, i] - W.point[0, w]) * nwx + (P.pos[1, i] - W.point[1, w]) * nwy
                        + (P.pos[2, i] - W.point[2, w]) * nwz)
                cx = P.pos[0, i] - dist * nwx - W.point[0, w]
                cy = P.pos[1, i] - dist * nwy - W.point[1, w]
                cz = P.pos[2, i] - dist * nwz - W.point[2, w]
                W.force[0, w] -= fx
                W.force[1, w] -= fy
                W.force[2, w] -= fz
                # the bond's couple on i: out_ti minus the lever term dist*(-n_w) x F
                mx = B.out_ti[0, b] + dist * (nwy * fz - nwz * fy)
                my = B.out_ti[1, b] + dist * (nwz * fx - nwx * fz)
                mz = B.out_ti[2, b] + dist * (nwx * fy - nwy * fx)
                W.moment[0, w] -= cy * fz - cz * fy + mx
                W.moment[1, w] -= cz * fx - cx * fz + my
                W.moment[2, w] -= cx * fy - cy * fx + mz
    for w in range(nw):
        if W.active[w]:
            work -= (W.force[0, w] * W.vel[0, w] + W.force[1, w] * W.vel[1, w]
                     + W.force[2, w] * W.vel[2, w]) * dt_inc
    return work


@njit(cache=True, fastmath=FASTMATH)
def forces(P, C, B, W, prm, dt_inc, kick, time, acc, par):
    """Evaluate all forces at the current positions (and the second half kick if ``kick``).

    ``dt_inc`` is the time over which the half-step velocities act on the incremental
    (tangential, rotational) deformations: dt during a step, 0 for a state re-evaluation.
    Returns the flag bits (NaN).
    """
    nch = NCHUNK if par else 1
    ch_acc = np.zeros((nch, N_CH_ACC))
    wall_ch = np.zeros((nch, W.point.shape[1], 6))
    n = P.radius.shape[0]
    if par:
        _pairs_par(P, C, B, W, prm, dt_inc, time, ch_acc)
        _gather_par(P, C, B, W, prm, dt_inc, kick, ch_acc, wall_ch)
    else:
        _init_forces(P, prm)
        contact_chunk(0, n, 0, P, C, prm, dt_inc, ch_acc, True)
        bond_chunk(0, B.i.shape[0], 0, P, B, W, prm, dt_inc, time, ch_acc, True)
        gather_chunk(0, n, 0, P, C, B, W, prm, dt_inc, kick, ch_acc, wall_ch, True)
    acc[A_WORK_WALLS] += _wall_reactions(P, B, W, prm, dt_inc, wall_ch)
    tot = ch_acc.sum(axis=0)
    acc[A_HYST] += tot[0]
    acc[A_FRICTION] += tot[1]
    acc[A_BOND_VISCOUS] += tot[2]
    acc[A_BOND_RELEASED] += tot[3]
    acc[A_BROKEN_T] += tot[4]
    acc[A_BROKEN_S] += tot[5]
    acc[A_DAMPING] += tot[6]
    acc[A_WORK_GRAVITY] += tot[7]
    acc[A_WORK_DRIVEN] += tot[8]
    acc[A_WORK_RESIDUAL] += tot[12]
    acc[A_NEXT_DISP] = math.sqrt(ch_acc[:, 9].max())
    return F_NAN if tot[10] > 0 else 0


@njit(cache=True, fastmath=FASTMATH)
def run_steps(P, C, B, W, prm, acc, n_steps, par):
    """Advance up to ``n_steps`` steps. Returns (flags, steps done).

    Stops early with ``REBUILD`` before a drift that would move a particle more than half the
    skin from its Verlet reference (the caller rebuilds the list and calls again), and with
    ``NAN``/``LOST`` after the step where that happened.
    """
    ch_acc = np.zeros((NCHUNK if par else 1, N_CH_ACC))
    n = P.radius.shape[0]
    for s in range(n_steps):
        if acc[A_NEXT_DISP] > prm.half_skin:
            return F_REBUILD, s
        ch_acc[:, 6] = 0.0
        ch_acc[:, 11] = 0.0
        if par:
            _kick_par(P, prm, ch_acc)
        else:
            kick_drift_chunk(0, n, 0, P, prm, ch_acc)
        move_walls(W, prm.dt)
        acc[A_DAMPING] += ch_acc[:, 6].sum()
        acc[A_TIME] += prm.dt
        acc[A_STEP] += 1.0
        flag = forces(P, C, B, W, prm, prm.dt, True, acc[A_TIME], acc, par)
        if ch_acc[:, 11].sum() > 0:
            flag |= F_LOST
        if flag:
            return flag, s + 1
    return 0, n_steps


@njit(cache=True)
def predict_displacement(P, prm):
    """Largest |x + dt v_half - x_ref| for the next drift (after the caller changed the state)."""
    n = P.radius.shape[0]
    h = 0.5 * prm.dt
    big = 0.0
    for p in range(n):
        e2 = 0.0
        for c in range(3):
            v = P.vel[c, p]
            if not P.fixed[p]:
                v += h * _damped(P.force[c, p], v, prm.local_damping) * P.inv_mass[p]
            e = P.pos[c, p] + prm.dt * v - P.x_ref[c, p]
            e2 += e * e
        big = max(big, e2)
    return math.sqrt(big)
