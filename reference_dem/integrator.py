"""Velocity-Verlet for translation and rotation, and the compiled step driver.

One step (dt):
1. half kick v += dt/2 F/m, ω += dt/2 T/I (free particles; optional Cundall local damping
   F - α|F|sign(v) per component), drift x += dt v (fixed particles drift with their prescribed
   velocity); walls move;
2. forces at the new positions: contact pairs and bonds (increments from the half-step
   velocities, so the increments are exactly the drift), then a per-particle gather that adds
   the deferred shares of pairs and bonds, the walls and gravity;
3. second half kick.

The particles are split into ``nch`` chunks (one per thread, see :mod:`reference_dem.arrays`).
Each step is two passes over the chunks: (A) :func:`force_chunk`, (B) :func:`finish_chunk`:
per chunk a gather (:func:`gather_chunk`) and a kick-drift loop (:func:`kick_drift_chunk`) that
does the second half kick and, when another step follows, the next step's first half kick and
drift. After every drift the driver checks the largest
displacement from the Verlet reference; beyond half the skin it returns ``REBUILD`` with the
step's forces pending (``A_PHASE`` = 1), the caller rebuilds the list at these positions and
calls again, which completes the step. So no force is ever evaluated with a stale list.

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
    A_DRIFTS,
    A_FRICTION,
    A_HYST,
    A_PHASE,
    A_STEP,
    A_TIME,
    A_WORK_DRIVEN,
    A_WORK_GRAVITY,
    A_WORK_RESIDUAL,
    A_WORK_WALLS,
)
from .bondforce import bond_block_chunk, bond_chunk, viscous_kick_work, viscous_rates
from .contact_block import contact_block_chunk
from .contacts import contact_chunk
from .laws import FASTMATH, coulomb, rotate_tangential, series, walton_braun

F_NAN = 1
F_LOST = 2
F_REBUILD = 8
F_TOO_FAST = 16

N_CH_ACC = 13  # per-chunk accumulator columns
# 0 hyst, 1 friction, 2 bond viscous, 3 released, 4 broken t, 5 broken s, 6 damping,
# 7 work gravity, 8 work driven, 9 largest squared displacement from x_ref after a drift,
# 10 nan count, 11 lost count, 12 work of residual cohesion bridges

KERNEL = {"cache": True, "fastmath": FASTMATH, "error_model": "numpy"}


@njit(inline="always", **KERNEL)
def _damped(f, v, alpha):
    if alpha == 0.0 or v == 0.0:
        return f
    return f - alpha * abs(f) * (1.0 if v > 0.0 else -1.0)


@njit(inline="always", **KERNEL)
def _drift(pos, vel, x_ref, p, dt, prm):
    """Drift particle p, x += dt v; returns (1.0 if it left the domain else 0.0, its squared
    displacement from the Verlet reference)."""
    x = pos[0, p] + dt * vel[0, p]
    y = pos[1, p] + dt * vel[1, p]
    z = pos[2, p] + dt * vel[2, p]
    pos[0, p] = x
    pos[1, p] = y
    pos[2, p] = z
    inside = (prm.lo_x <= x <= prm.hi_x and prm.lo_y <= y <= prm.hi_y
              and prm.lo_z <= z <= prm.hi_z)
    ex = x - x_ref[0, p]
    ey = y - x_ref[1, p]
    ez = z - x_ref[2, p]
    return (0.0 if inside else 1.0), ex * ex + ey * ey + ez * ez


@njit(**KERNEL)
def _bounds(n, nch, ch):
    size = (n + nch - 1) // nch
    return min(n, ch * size), min(n, (ch + 1) * size)


@njit(**KERNEL)
def drift_chunk(lo, hi, slot, P, prm, ch_acc):
    """First half kick and drift of particles lo <= p < hi (the first step of a call); damping
    work into ``ch_acc[slot, 6]``, lost count into 11, largest squared displacement from the
    Verlet reference into 9."""
    pos = P.pos
    vel = P.vel
    om = P.omega
    force = P.force
    torque = P.torque
    inv_mass = P.inv_mass
    inv_inertia = P.inv_inertia
    fixed = P.fixed
    x_ref = P.x_ref
    dt = prm.dt
    h = 0.5 * dt
    alpha = prm.local_damping
    e_d = 0.0
    lost = 0.0
    disp = 0.0
    for p_ in range(lo, hi):
        p = np.uintp(p_)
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
        out, e2 = _drift(pos, vel, x_ref, p, dt, prm)
        lost += out
        if e2 > disp:
            disp = e2
    ch_acc[slot, 6] += e_d
    ch_acc[slot, 11] += lost
    if disp > ch_acc[slot, 9]:
        ch_acc[slot, 9] = disp


@njit(**KERNEL)
def force_chunk(lo, hi, slot, P, C, B, W, prm, dt_inc, time, ch_acc):
    """Pass A for particles lo <= p < hi: gravity, then the contact pairs and the bonds whose
    first particle is in the chunk (forces on partners in later chunks are deferred); the
    contact pairs and the particle bonds by the vectorised kernels (the pairs by the scalar one
    where rolling resistance is on), the wall bonds by the scalar one."""
    force = P.force
    torque = P.torque
    mass = P.mass
    for p_ in range(lo, hi):
        p = np.uintp(p_)
        m = mass[p]
        force[0, p] = m * prm.gx
        force[1, p] = m * prm.gy
        force[2, p] = m * prm.gz
        torque[0, p] = 0.0
        torque[1, p] = 0.0
        torque[2, p] = 0.0
    # A kernel is called only when its range holds work: every call increfs (and decrefs) each
    # array of the NamedTuples it is given, ~40 atomic operations for the bonds', so an empty
    # call costs microseconds (the wall bonds' kernel 5.6 us, and the two threads contend for
    # the same reference counts). Skipping it is bit for bit: an empty range adds nothing.
    if C.start[hi] > C.start[lo]:
        if prm.mu_r > 0.0:  # rolling resistance: the scalar loop has it
            contact_chunk(lo, hi, hi, slot, P, C, prm, dt_inc, ch_acc)
        else:
            contact_block_chunk(lo, hi, hi, slot, P, C, prm, dt_inc, ch_acc)
    if B.prow[hi] > B.prow[lo]:
        bond_block_chunk(B.prow[lo], B.prow[hi], hi, slot, P, B, W, prm, dt_inc, time,
                         ch_acc)
    if B.wrow[hi] > B.wrow[lo]:
        npb = prm.n_particle_bonds
        bond_chunk(npb + B.wrow[lo], npb + B.wrow[hi], hi, slot, P, B, W, prm, dt_inc, time,
                   ch_acc)


@njit(**KERNEL)
def gather_chunk(lo, hi, slot, P, C, B, W, prm, dt_inc, ch_acc, wall_ch):
    """The first part of pass B for particles lo <= p < hi: add the deferred shares of pairs
    and bonds and the wall contacts into ``P.force``/``P.torque``; hysteresis and friction of
    the wall contacts into ``ch_acc[slot, 0:2]``, the reactions on the walls (contacts and wall
    bonds) into ``wall_ch[slot]`` (W, 6: force, moment about the wall point).

    Wall contact (particle p, wall w): distance to the plane dist = (x - x_w)·n_w, overlap
    s = r - dist, unit normal n = -n_w (particle to wall), K_nl = K_p K_b/(K_p + K_b) with
    K_b = E_b 2 r, lever dist, relative velocity v_p - v_w + dist ω_p × n; same laws as pairs.
    """
    pos = P.pos
    vel = P.vel
    om = P.omega
    force = P.force
    torque = P.torque
    radius = P.radius
    kp = P.k_particle
    kb = P.k_boundary
    touch = C.touch
    c_f = C.out_f
    c_tj = C.out_tj
    c_dstart = C.dstart
    c_dpair = C.dpair
    b_dstart = B.dstart
    b_dbond = B.dbond
    b_f = B.out_f
    b_ti = B.out_ti
    b_tj = B.out_tj
    b_intact = B.intact
    b_wall = B.wall
    wrow = B.wrow
    npb = prm.n_particle_bonds
    w_point = W.point
    w_normal = W.normal
    w_vel = W.vel
    w_active = W.active
    w_fn = W.fn
    w_sn = W.sn
    w_ft = W.ft
    w_slide = W.slide
    nw = w_point.shape[1]
    inv_eps2 = prm.inv_eps2
    lam = prm.lam
    r_t = prm.r_t
    mu_s = prm.mu_s_wall
    mu_d = prm.mu_d_wall
    e_h = 0.0
    e_f = 0.0
    # particles that may touch an active wall or keep a contact history with one: a cheap
    # branch-free pass per active wall, with a margin (1e-6 r) far above the
    # rounding by which its distance could differ from the exact one below (for any wall whose
    # point lies within ~1e9 r of the particles); a non-finite distance counts as near, so that a
    # NaN position reaches the contact below and is flagged at this step, as it always was
    near = np.zeros(hi - lo, dtype=np.uint8)
    for w_ in range(nw):
        w = np.uintp(w_)
        if not w_active[w]:
            continue
        px = w_point[0, w]
        py = w_point[1, w]
        pz = w_point[2, w]
        nwx = w_normal[0, w]
        nwy = w_normal[1, w]
        nwz = w_normal[2, w]
        for p_ in range(lo, hi):
            p = np.uintp(p_)
            dist = (pos[0, p] - px) * nwx + (pos[1, p] - py) * nwy + (pos[2, p] - pz) * nwz
            hit = (not (dist >= radius[p] * (1.0 + 1e-6))) | (w_sn[w, p] != 0.0)
            near[p_ - lo] |= 1 if hit else 0
    for p_ in range(lo, hi):
        if not (near[p_ - lo] or c_dstart[p_] < c_dstart[p_ + 1]
                or b_dstart[p_] < b_dstart[p_ + 1] or wrow[p_] < wrow[p_ + 1]):
            continue  # nothing to add: the walls' loop below would leave every wall alone
        p = np.uintp(p_)
        fx = force[0, p]
        fy = force[1, p]
        fz = force[2, p]
        tx = torque[0, p]
        ty = torque[1, p]
        tz = torque[2, p]
        for kk in range(c_dstart[p_], c_dstart[p_ + 1]):
            k = np.uintp(c_dpair[kk])
            if touch[k]:
                fx -= c_f[0, k]
                fy -= c_f[1, k]
                fz -= c_f[2, k]
                tx += c_tj[0, k]
                ty += c_tj[1, k]
                tz += c_tj[2, k]
        for kk in range(b_dstart[p_], b_dstart[p_ + 1]):
            b = np.uintp(b_dbond[kk])
            fx -= b_f[0, b]
            fy -= b_f[1, b]
            fz -= b_f[2, b]
            tx += b_tj[0, b]
            ty += b_tj[1, b]
            tz += b_tj[2, b]
        for w_ in range(nw if near[p_ - lo] else 0):
            w = np.uintp(w_)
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
        for b_ in range(npb + wrow[p_], npb + wrow[p_ + 1]):
            # reaction of the wall bonds of p (their force and couple on p are already in)
            b = np.uintp(b_)
            w = np.uintp(b_wall[b])
            if b_intact[b] and w_active[w]:
                bfx = b_f[0, b]
                bfy = b_f[1, b]
                bfz = b_f[2, b]
                nwx = w_normal[0, w]
                nwy = w_normal[1, w]
                nwz = w_normal[2, w]
                dist = ((pos[0, p] - w_point[0, w]) * nwx + (pos[1, p] - w_point[1, w]) * nwy
                        + (pos[2, p] - w_point[2, w]) * nwz)
                cx = pos[0, p] - dist * nwx - w_point[0, w]
                cy = pos[1, p] - dist * nwy - w_point[1, w]
                cz = pos[2, p] - dist * nwz - w_point[2, w]
                # the bond's couple on p: out_ti minus the lever term dist*(-n_w) x F
                mx = b_ti[0, b] + dist * (nwy * bfz - nwz * bfy)
                my = b_ti[1, b] + dist * (nwz * bfx - nwx * bfz)
                mz = b_ti[2, b] + dist * (nwx * bfy - nwy * bfx)
                wall_ch[slot, w, 0] -= bfx
                wall_ch[slot, w, 1] -= bfy
                wall_ch[slot, w, 2] -= bfz
                wall_ch[slot, w, 3] -= cy * bfz - cz * bfy + mx
                wall_ch[slot, w, 4] -= cz * bfx - cx * bfz + my
                wall_ch[slot, w, 5] -= cx * bfy - cy * bfx + mz
        force[0, p] = fx
        force[1, p] = fy
        force[2, p] = fz
        torque[0, p] = tx
        torque[1, p] = ty
        torque[2, p] = tz
    ch_acc[slot, 0] += e_h
    ch_acc[slot, 1] += e_f


@njit(**KERNEL)
def kick_drift_chunk(lo, hi, slot, P, prm, dt_inc, kick, drift, ch_acc):
    """The second part of pass B for particles lo <= p < hi, with their total forces in
    ``P.force``/``P.torque``: check for NaN, account the work of gravity and of driven
    particles, then (``kick``) the second half kick and (``drift``) the next step's first
    half kick and drift; with Cundall local damping (any ``prm.local_damping``).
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
    x_ref = P.x_ref
    dt = prm.dt
    h = 0.5 * dt
    alpha = prm.local_damping
    gx = prm.gx
    gy = prm.gy
    gz = prm.gz
    e_d = 0.0
    w_g = 0.0
    w_dr = 0.0
    disp = 0.0
    nan = 0.0
    lost = 0.0
    for p_ in range(lo, hi):
        p = np.uintp(p_)
        fx = force[0, p]
        fy = force[1, p]
        fz = force[2, p]
        tx = torque[0, p]
        ty = torque[1, p]
        tz = torque[2, p]
        # abs(.) < inf, not math.isfinite: the latter is folded away under these fastmath flags
        if not (abs(fx + fy + fz + tx + ty + tz + vel[0, p] + vel[1, p] + vel[2, p]) < math.inf):
            nan += 1.0
        if fixed[p]:
            # work done on the rest of the system by the driven particle
            w_dr -= (fx * vel[0, p] + fy * vel[1, p] + fz * vel[2, p]
                     + tx * om[0, p] + ty * om[1, p] + tz * om[2, p]) * dt_inc
        else:
            m = mass[p]
            w_g += m * (gx * vel[0, p] + gy * vel[1, p] + gz * vel[2, p]) * dt_inc
            if kick:
                im = inv_mass[p]
                ii = inv_inertia[p]
                # second half kick, then (drift) the next step's first one with the same force
                for _ in range(2 if drift else 1):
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
        if drift:
            out, e2 = _drift(pos, vel, x_ref, p, dt, prm)
            lost += out
            if e2 > disp:
                disp = e2
    ch_acc[slot, 6] += e_d
    ch_acc[slot, 7] += w_g
    ch_acc[slot, 8] += w_dr
    if disp > ch_acc[slot, 9]:
        ch_acc[slot, 9] = disp
    ch_acc[slot, 10] += nan
    ch_acc[slot, 11] += lost


@njit(**KERNEL)
def _kick_drift_undamped(lo, hi, slot, P, prm, dt_inc, kick, drift, ch_acc):
    """:func:`kick_drift_chunk` at zero local damping without the per-component damping branches
    and their (zero) damping work, which made the step's particle pass twice as slow (N2000:
    37 -> 17 us): the same state bit for bit; the books' sums to rounding (fast-math may
    associate them differently)."""
    pos = P.pos
    vel = P.vel
    om = P.omega
    force = P.force
    torque = P.torque
    mass = P.mass
    inv_mass = P.inv_mass
    inv_inertia = P.inv_inertia
    fixed = P.fixed
    x_ref = P.x_ref
    dt = prm.dt
    h = 0.5 * dt
    gx = prm.gx
    gy = prm.gy
    gz = prm.gz
    w_g = 0.0
    w_dr = 0.0
    disp = 0.0
    nan = 0.0
    lost = 0.0
    for p_ in range(lo, hi):
        p = np.uintp(p_)
        fx = force[0, p]
        fy = force[1, p]
        fz = force[2, p]
        tx = torque[0, p]
        ty = torque[1, p]
        tz = torque[2, p]
        vx = vel[0, p]
        vy = vel[1, p]
        vz = vel[2, p]
        wx = om[0, p]
        wy = om[1, p]
        wz = om[2, p]
        # abs(.) < inf, not math.isfinite: the latter is folded away under these fastmath flags
        nan += 0.0 if abs(fx + fy + fz + tx + ty + tz + vx + vy + vz) < math.inf else 1.0
        free = fixed[p] == 0
        # work done on the rest of the system by a driven particle; gravity's on a free one
        if free:
            w_g += mass[p] * (gx * vx + gy * vy + gz * vz) * dt_inc
        else:
            w_dr -= (fx * vx + fy * vy + fz * vz + tx * wx + ty * wy + tz * wz) * dt_inc
        if kick and free:
            im = inv_mass[p]
            ii = inv_inertia[p]
            # second half kick, then (drift) the next step's first one with the same force
            for c in range(3):
                vel[c, p] = vel[c, p] + h * force[c, p] * im
                om[c, p] = om[c, p] + h * torque[c, p] * ii
            if drift:
                for c in range(3):
                    vel[c, p] = vel[c, p] + h * force[c, p] * im
                    om[c, p] = om[c, p] + h * torque[c, p] * ii
        if drift:
            out, e2 = _drift(pos, vel, x_ref, p, dt, prm)
            lost += out
            if e2 > disp:
                disp = e2
    ch_acc[slot, 7] += w_g
    ch_acc[slot, 8] += w_dr
    if disp > ch_acc[slot, 9]:
        ch_acc[slot, 9] = disp
    ch_acc[slot, 10] += nan
    ch_acc[slot, 11] += lost


@njit(**KERNEL)
def _kick_row(v, f, inv_m, fixed, h):
    """v += a twice (the second half kick, then the next step's first), a = h f / m for a free
    particle and 0.0 for a fixed one (``fixed``: its velocity is kept exactly, for finite
    forces), on one row of particles: one array written, so LLVM's runtime alias checks stay
    few and the loop is vectorised. A multiplication, not a select, which LLVM would turn into
    masked stores."""
    for k in range(v.shape[0]):
        a = h * f[k] * inv_m[k] * (1.0 if fixed[k] == 0 else 0.0)
        v[k] = (v[k] + a) + a


@njit(**KERNEL)
def _drift_row(x, v, dt):
    for k in range(x.shape[0]):
        x[k] = x[k] + dt * v[k]


@njit(**KERNEL)
def _kick_kick_drift(lo, hi, slot, P, prm, dt_inc, ch_acc):
    """:func:`_kick_drift_undamped` for the ordinary step (kick and drift) in vectorised passes:
    the books from the state before the kicks (reads only), the kicks row by row
    (:func:`_kick_row`; exact for finite forces — a non-finite one is counted as NaN and the
    run stops there), the drift
    row by row, then the domain and Verlet-skin checks (reads only). The branching pass, with
    stores to three arrays in one loop, needed more runtime alias checks than LLVM makes, so it
    stayed scalar (N2000: 26 -> 13 us). The same arithmetic, but the branching pass's kicks
    were fused (h f / m + v in one rounding) and these are not: velocities and spins differ in
    the last bit (TENSILE_VERSION 5 covers it); fixed particles keep theirs exactly."""
    pos = P.pos
    vel = P.vel
    om = P.omega
    force = P.force
    torque = P.torque
    mass = P.mass
    fixed = P.fixed
    x_ref = P.x_ref
    dt = prm.dt
    h = 0.5 * dt
    gx = prm.gx
    gy = prm.gy
    gz = prm.gz
    w_g = 0.0
    w_dr = 0.0
    nan = 0.0
    for p_ in range(lo, hi):
        p = np.uintp(p_)
        fx = force[0, p]
        fy = force[1, p]
        fz = force[2, p]
        tx = torque[0, p]
        ty = torque[1, p]
        tz = torque[2, p]
        vx = vel[0, p]
        vy = vel[1, p]
        vz = vel[2, p]
        nan += 0.0 if abs(fx + fy + fz + tx + ty + tz + vx + vy + vz) < math.inf else 1.0
        free = fixed[p] == 0
        # selects, not products with 0/1: a NaN elsewhere must not reach the other book
        w_g += mass[p] * (gx * vx + gy * vy + gz * vz) * dt_inc if free else 0.0
        w_dr -= 0.0 if free else ((fx * vx + fy * vy + fz * vz + tx * om[0, p] + ty * om[1, p]
                                   + tz * om[2, p]) * dt_inc)
    fx_ = fixed[lo:hi]
    im = P.inv_mass[lo:hi]
    ii = P.inv_inertia[lo:hi]
    for c in range(3):
        _kick_row(vel[c, lo:hi], force[c, lo:hi], im, fx_, h)
        _kick_row(om[c, lo:hi], torque[c, lo:hi], ii, fx_, h)
        _drift_row(pos[c, lo:hi], vel[c, lo:hi], dt)
    lo_x = prm.lo_x
    hi_x = prm.hi_x
    lo_y = prm.lo_y
    hi_y = prm.hi_y
    lo_z = prm.lo_z
    hi_z = prm.hi_z
    disp = 0.0
    lost = 0.0
    for p_ in range(lo, hi):
        p = np.uintp(p_)
        x = pos[0, p]
        y = pos[1, p]
        z = pos[2, p]
        inside = ((lo_x <= x) & (x <= hi_x) & (lo_y <= y) & (y <= hi_y) & (lo_z <= z)
                  & (z <= hi_z))
        lost += 0.0 if inside else 1.0
        ex = x - x_ref[0, p]
        ey = y - x_ref[1, p]
        ez = z - x_ref[2, p]
        e2 = ex * ex + ey * ey + ez * ez
        disp = e2 if e2 > disp else disp
    ch_acc[slot, 7] += w_g
    ch_acc[slot, 8] += w_dr
    if disp > ch_acc[slot, 9]:
        ch_acc[slot, 9] = disp
    ch_acc[slot, 10] += nan
    ch_acc[slot, 11] += lost


@njit(**KERNEL)
def finish_chunk(lo, hi, slot, P, C, B, W, prm, dt_inc, kick, drift, ch_acc, wall_ch):
    """Pass B for particles lo <= p < hi: :func:`gather_chunk` (skipped when the chunk has
    nothing to gather: no walls, no deferred pairs or bonds, no wall bonds), then
    :func:`kick_drift_chunk` (:func:`_kick_drift_undamped` without local damping)."""
    if (W.point.shape[1] > 0 or C.dstart[hi] > C.dstart[lo] or B.dstart[hi] > B.dstart[lo]
            or B.wrow[hi] > B.wrow[lo]):
        gather_chunk(lo, hi, slot, P, C, B, W, prm, dt_inc, ch_acc, wall_ch)
    if prm.local_damping == 0.0:
        if kick and drift:
            _kick_kick_drift(lo, hi, slot, P, prm, dt_inc, ch_acc)
        else:
            _kick_drift_undamped(lo, hi, slot, P, prm, dt_inc, kick, drift, ch_acc)
    else:
        kick_drift_chunk(lo, hi, slot, P, prm, dt_inc, kick, drift, ch_acc)


@njit(cache=True, parallel=True)
def _drift_par(P, prm, ch_acc):
    """Parallel drivers: one call per chunk (NamedTuples are copied on each call, so chunks
    are few and large); each chunk writes only its own particles' state: race-free."""
    n = P.radius.shape[0]
    nch = ch_acc.shape[0]
    for ch in prange(nch):
        lo, hi = _bounds(n, nch, ch)
        drift_chunk(lo, hi, ch, P, prm, ch_acc)


@njit(cache=True, parallel=True)
def _force_par(P, C, B, W, prm, dt_inc, time, ch_acc):
    n = P.radius.shape[0]
    nch = ch_acc.shape[0]
    for ch in prange(nch):
        lo, hi = _bounds(n, nch, ch)
        force_chunk(lo, hi, ch, P, C, B, W, prm, dt_inc, time, ch_acc)


@njit(cache=True, parallel=True)
def _finish_par(P, C, B, W, prm, dt_inc, kick, drift, ch_acc, wall_ch):
    n = P.radius.shape[0]
    nch = ch_acc.shape[0]
    for ch in prange(nch):
        lo, hi = _bounds(n, nch, ch)
        finish_chunk(lo, hi, ch, P, C, B, W, prm, dt_inc, kick, drift, ch_acc, wall_ch)


@njit(**KERNEL)
def move_walls(W, dt):
    for w in range(W.point.shape[1]):
        for c in range(3):
            W.point[c, w] += dt * W.vel[c, w]
            W.disp[c, w] += dt * W.vel[c, w]


@njit(**KERNEL)
def evaluate(P, C, B, W, prm, dt_inc, kick, drift, time, acc, ch_acc, wall_ch):
    """Passes A and B over all chunks (``ch_acc.shape[0]`` of them): forces at the current
    positions, the second half kick if ``kick``, the next drift if ``drift``. Accumulates the
    energies into ``acc`` and sets the wall reactions. Returns (NaN flag, lost flag of the
    drift, largest displacement from the Verlet reference after the drift).

    ``dt_inc`` is the time over which the half-step velocities act on the incremental
    (tangential, rotational) deformations: dt during a step, 0 for a state re-evaluation.
    """
    nch = ch_acc.shape[0]
    n = P.radius.shape[0]
    ch_acc[:] = 0.0
    wall_ch[:] = 0.0
    if nch > 1:
        _force_par(P, C, B, W, prm, dt_inc, time, ch_acc)
        _finish_par(P, C, B, W, prm, dt_inc, kick, drift, ch_acc, wall_ch)
    else:
        force_chunk(0, n, 0, P, C, B, W, prm, dt_inc, time, ch_acc)
        finish_chunk(0, n, 0, P, C, B, W, prm, dt_inc, kick, drift, ch_acc, wall_ch)
    nw = W.point.shape[1]
    work = 0.0
    for w in range(nw):
        for c in range(6):
            s = 0.0
            for ch in range(nch):
                s += wall_ch[ch, w, c]
            if c < 3:
                W.force[c, w] = s
            else:
                W.moment[c - 3, w] = s
        if W.active[w]:
            work -= (W.force[0, w] * W.vel[0, w] + W.force[1, w] * W.vel[1, w]
                     + W.force[2, w] * W.vel[2, w]) * dt_inc
    acc[A_WORK_WALLS] += work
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
    return tot[10] > 0, tot[11] > 0, math.sqrt(ch_acc[:, 9].max())


@njit(**KERNEL)
def book_viscous(P, B, W, acc, h, drifted):
    """Book the bonds' viscous work of a step's half kicks (damped runs; after its forces).

    A viscous force evaluated from velocities v acts in the half kick that ends its step and in
    the next one, which dissipate h R + h² G / 2 and h R + 3 h² G / 2
    (:func:`reference_dem.bondforce.viscous_rates`; h = dt/2): together dt (R + h G), the work
    at the full-step velocity, where the bond kernel books dt R (first order in dt). The next
    half kick is booked here only if it was done in the same sweep (``drifted``); otherwise
    :func:`run_steps` books it when it kicks (:func:`reference_dem.bondforce.
    viscous_kick_work`, from the velocities and forces of that moment), so the books close at
    every pause, whatever is changed before the run goes on.
    """
    rate, grow = viscous_rates(P, B, W)
    acc[A_BOND_VISCOUS] += -h * rate + 0.5 * h * h * grow  # the kernel booked 2 h R
    if drifted:
        acc[A_BOND_VISCOUS] += h * rate + 1.5 * h * h * grow


@njit(**KERNEL)
def _after_drift(W, prm, acc):
    move_walls(W, prm.dt)
    acc[A_TIME] += prm.dt
    acc[A_STEP] += 1.0
    acc[A_DRIFTS] += 1.0
    acc[A_PHASE] = 1.0


@njit(**KERNEL)
def run_steps(P, C, B, W, prm, acc, n_steps, nch):
    """Complete up to ``n_steps`` steps on ``nch`` chunks. Returns (flags, steps completed).

    Entered with ``acc[A_PHASE]`` = 0 (forces valid at the positions, full-step velocities)
    it starts with the first half kick and drift; with 1 (after a ``REBUILD`` return) that
    drift is done and the step's forces are due. Returns ``REBUILD`` (phase 1) when a drift
    took a particle more than half the skin from its Verlet reference, ``TOO_FAST`` when that
    happened in the first drift after a rebuild, and ``NAN``/``LOST`` after the step where
    that happened.
    """
    if n_steps <= 0:
        return 0, 0
    ch_acc = np.zeros((nch, N_CH_ACC))
    wall_ch = np.zeros((nch, W.point.shape[1], 6))
    n = P.radius.shape[0]
    lost = False
    if acc[A_PHASE] == 0.0:
        if prm.damped:  # this first half kick's viscous work (book_viscous)
            acc[A_BOND_VISCOUS] += viscous_kick_work(P, B, W, 0.5 * prm.dt)
        if nch > 1:
            _drift_par(P, prm, ch_acc)
        else:
            drift_chunk(0, n, 0, P, prm, ch_acc)
        acc[A_DAMPING] += ch_acc[:, 6].sum()
        _after_drift(W, prm, acc)
        lost = ch_acc[:, 11].sum() > 0
        if not lost and math.sqrt(ch_acc[:, 9].max()) > prm.half_skin:
            return (F_TOO_FAST if acc[A_DRIFTS] == 1.0 else F_REBUILD), 0
    done = 0
    while True:
        more = done + 1 < n_steps and not lost
        nan, lost_next, disp = evaluate(P, C, B, W, prm, prm.dt, True, more, acc[A_TIME], acc,
                                        ch_acc, wall_ch)
        if prm.damped:
            book_viscous(P, B, W, acc, 0.5 * prm.dt, more)
        done += 1
        acc[A_PHASE] = 0.0
        if lost:
            return F_LOST | (F_NAN if nan else 0), done
        if nan:
            return F_NAN, done
        if not more:
            return 0, done
        _after_drift(W, prm, acc)
        if lost_next:
            lost = True  # complete this step, then report
        elif disp > prm.half_skin:
            return (F_TOO_FAST if acc[A_DRIFTS] == 1.0 else F_REBUILD), done


@njit(**KERNEL)
def stored_energies(P, C, B, W, inertia, eps2, r_t, moments, npb):
    """(kinetic, contact elastic, bond elastic) energy, J, of the current state (one pass each
    over particles, touching pairs, wall contacts and intact bonds).

    Contact springs store F_n²/2K_nu + |F_t|²/2K_t (K_nu = K_nl/ε², K_t = r_t K_nl); an intact
    bond ½K_n A s_n² + ½K_t A |s_t|² (+ ½K_t J θ_n² + ½K_n I |θ_t|² with moments).
    """
    pos = P.pos
    vel = P.vel
    om = P.omega
    kin = 0.0
    for p in range(P.radius.shape[0]):
        kin += 0.5 * P.mass[p] * (vel[0, p] ** 2 + vel[1, p] ** 2 + vel[2, p] ** 2)
        kin += 0.5 * inertia[p] * (om[0, p] ** 2 + om[1, p] ** 2 + om[2, p] ** 2)
    kp = P.k_particle
    ec = 0.0
    for k in range(C.pj.shape[0]):
        if C.touch[k]:
            kl = series(kp[C.pi[k]], kp[C.pj[k]])
            ft2 = C.ft[0, k] ** 2 + C.ft[1, k] ** 2 + C.ft[2, k] ** 2
            ec += C.fn[k] ** 2 * eps2 / (2.0 * kl) + ft2 / (2.0 * r_t * kl)
    for w in range(W.point.shape[1]):
        for p in range(P.radius.shape[0]):
            if W.sn[w, p] > 0.0:
                kl = series(kp[p], P.k_boundary[p])
                ft2 = W.ft[w, 0, p] ** 2 + W.ft[w, 1, p] ** 2 + W.ft[w, 2, p] ** 2
                ec += W.fn[w, p] ** 2 * eps2 / (2.0 * kl) + ft2 / (2.0 * r_t * kl)
    eb = 0.0
    for b in range(B.i.shape[0]):
        if not B.intact[b]:
            continue
        i = B.i[b]
        if b < npb:
            j = B.j[b]
            d = math.sqrt((pos[0, j] - pos[0, i]) ** 2 + (pos[1, j] - pos[1, i]) ** 2
                          + (pos[2, j] - pos[2, i]) ** 2)
        else:
            w = B.wall[b]
            d = ((pos[0, i] - W.point[0, w]) * W.normal[0, w]
                 + (pos[1, i] - W.point[1, w]) * W.normal[1, w]
                 + (pos[2, i] - W.point[2, w]) * W.normal[2, w])
        sn = d - B.length0[b]
        st2 = B.s_t[0, b] ** 2 + B.s_t[1, b] ** 2 + B.s_t[2, b] ** 2
        e = 0.5 * B.kna[b] * sn * sn + 0.5 * B.kta[b] * st2
        if moments:
            th2 = B.theta_t[0, b] ** 2 + B.theta_t[1, b] ** 2 + B.theta_t[2, b] ** 2
            e += 0.5 * B.ktj[b] * B.theta_n[b] ** 2 + 0.5 * B.kni[b] * th2
        eb += e
    return kin, ec, eb
