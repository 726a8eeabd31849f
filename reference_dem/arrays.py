"""Data handed to compiled code: NamedTuples of arrays (structure of arrays, SI units).

Vector quantities are stored as (3, n) C-contiguous arrays so each component is contiguous.
Particles are held in the engine's internal (spatially sorted) order; the Python shell maps the
user's indices onto it.

Chunks: the compiled step splits the particles into ``nch`` contiguous ranges (one per thread;
one for the serial driver). A pair or bond belongs to the chunk of its first particle ``i``; its
force on ``i`` (and on ``j`` when ``j`` lies in the same chunk) is added in place. When ``j``
lies in a later chunk its share is *deferred*: stored per pair/bond and added by ``j``'s chunk
afterwards. So threads never write the same particle, and every sum has a fixed order.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class ParticleArrays(NamedTuple):
    pos: np.ndarray  # (3, N) m
    vel: np.ndarray  # (3, N) m/s (half-step value between the two kicks)
    omega: np.ndarray  # (3, N) rad/s
    force: np.ndarray  # (3, N) N, total force of the last evaluation (incl. gravity)
    torque: np.ndarray  # (3, N) N m
    radius: np.ndarray  # (N,) m
    mass: np.ndarray  # (N,) kg
    inv_mass: np.ndarray  # (N,) 1/kg
    inv_inertia: np.ndarray  # (N,) 1/(kg m2)
    fixed: np.ndarray  # (N,) uint8, prescribed motion
    k_particle: np.ndarray  # (N,) N/m, E_p * 2r
    k_boundary: np.ndarray  # (N,) N/m, E_b * 2r
    inv_k_particle: np.ndarray  # (N,) m/N, 1/(E_p * 2r): K_nl = 1/(1/K_i + 1/K_j)
    x_ref: np.ndarray  # (3, N) m, positions at the last neighbour-list build


class ContactArrays(NamedTuple):
    """Verlet list (pairs i < j, CSR by i) with the per-pair contact history."""

    start: np.ndarray  # (N+1,) int64
    pi: np.ndarray  # (M,) int32
    pj: np.ndarray  # (M,) int32
    dstart: np.ndarray  # (N+1,) int64, CSR by j of the deferred pairs (j in a later chunk)
    dpair: np.ndarray  # int64, pair indices, ascending within each j
    touch: np.ndarray  # (M,) uint8, in contact at the last evaluation
    fn: np.ndarray  # (M,) N, normal force (compressive > 0)
    sn: np.ndarray  # (M,) m, overlap
    ft: np.ndarray  # (3, M) N, tangential force on i
    slide: np.ndarray  # (M,) uint8
    out_f: np.ndarray  # (3, M) N, total force on i (written for deferred pairs only)
    out_tj: np.ndarray  # (3, M) N m, torque on j (deferred pairs only)


class BondArrays(NamedTuple):
    """All bonds: particle bonds first (``j >= 0``, sorted by (i, j)), then wall bonds
    (``j = -1``, sorted by (i, wall))."""

    i: np.ndarray  # (B,) int32
    j: np.ndarray  # (B,) int32, -1 for wall bonds
    wall: np.ndarray  # (B,) int32, -1 for particle bonds
    k_n: np.ndarray  # (B,) N/m3
    k_t: np.ndarray  # (B,) N/m3
    sigma_max: np.ndarray  # (B,) Pa
    tau_max: np.ndarray  # (B,) Pa
    c_n: np.ndarray  # (B,) N s/m, viscous damping coefficients
    c_t: np.ndarray  # (B,) N s/m
    radius: np.ndarray  # (B,) m
    length0: np.ndarray  # (B,) m, centre distance (or distance to the wall) at activation
    # derived per-bond constants (bonds.bond_constants, refreshed when k_n/k_t change)
    ratio: np.ndarray  # (B,) r_i/(r_i + r_j): bond centre at x_i + ratio d n (1 for walls)
    kna: np.ndarray  # (B,) N/m, K_n A
    kta: np.ndarray  # (B,) N/m, K_t A
    ktj: np.ndarray  # (B,) N m/rad, K_t J (twist)
    kni: np.ndarray  # (B,) N m/rad, K_n I (bending)
    area: np.ndarray  # (B,) m2, A = pi r_b^2
    inv_area: np.ndarray  # (B,) 1/m2
    r_over_i: np.ndarray  # (B,) 1/m3, r_b/I (= 2 r_b/J)
    i_over_r: np.ndarray  # (B,) m3, I/r_b
    intact: np.ndarray  # (B,) uint8
    mode: np.ndarray  # (B,) int8: 0 intact, 1 tension, 2 shear
    break_time: np.ndarray  # (B,) s, NaN while intact
    break_pos: np.ndarray  # (3, B) m
    s_t: np.ndarray  # (3, B) m, tangential deformation (rows H_S_T.. of ``hist``)
    theta_n: np.ndarray  # (B,) rad, twist (row H_THETA_N of ``hist``)
    theta_t: np.ndarray  # (3, B) rad, bending (rows H_THETA_T.. of ``hist``)
    out_f: np.ndarray  # (3, B) N, force on i (wall bonds and deferred bonds)
    out_ti: np.ndarray  # (3, B) N m
    out_tj: np.ndarray  # (3, B) N m
    viscous: np.ndarray  # (B, 9) what the viscous force was computed from at the last force
    #   evaluation: v_n (0), v_t (1-3), n (4-6), lever arms a_i, a_j (7, 8); damped runs only
    residual: np.ndarray  # (B,) uint8, residual cohesion bridge active (broken bonds)
    residual_force: np.ndarray  # (B,) N, attraction of the bridge (0: effect off)
    residual_range: np.ndarray  # (B,) m, the bridge acts while d < d_break + range
    residual_dmax: np.ndarray  # (B,) m, d_break + range (set at breakage)
    consts: np.ndarray  # (NK, B + BOND_BLOCK): rows K_* below; ratio..c_t above are its views
    hist: np.ndarray  # (NH, B + BOND_BLOCK): rows H_* below; s_t, theta_t, theta_n are its views
    prow: np.ndarray  # (N+1,) int64, particle bonds of i: prow[i]:prow[i+1]
    wrow: np.ndarray  # (N+1,) int64, wall bonds of i: n_particle_bonds + wrow[i]:wrow[i+1]
    dstart: np.ndarray  # (N+1,) int64, CSR by j of the deferred particle bonds
    dbond: np.ndarray  # int64, bond indices, ascending within each j


class WallArrays(NamedTuple):
    point: np.ndarray  # (3, W) m, current point on each plane
    normal: np.ndarray  # (3, W) unit normals (particle side)
    vel: np.ndarray  # (3, W) m/s
    active: np.ndarray  # (W,) uint8
    disp: np.ndarray  # (3, W) m since start
    force: np.ndarray  # (3, W) N exerted by particles on each wall (last evaluation)
    moment: np.ndarray  # (3, W) N m about the wall point
    fn: np.ndarray  # (W, N) contact history
    sn: np.ndarray  # (W, N)
    ft: np.ndarray  # (W, 3, N)
    slide: np.ndarray  # (W, N) uint8


class StepParams(NamedTuple):
    dt: float
    gx: float
    gy: float
    gz: float
    local_damping: float
    inv_eps2: float
    r_t: float
    mu_s: float
    mu_d: float
    mu_s_wall: float
    mu_d_wall: float
    lam: float
    mu_r: float
    moments: int
    half_skin: float
    lo_x: float
    lo_y: float
    lo_z: float
    hi_x: float
    hi_y: float
    hi_z: float
    n_particle_bonds: int
    damped: int  # 1 if any bond has viscous damping (c_n or c_t > 0)


# indices into the float64 accumulator array
A_TIME = 0
A_PHASE = 1  # 1: the next step's drift is done, its forces are pending (see run_steps)
A_HYST = 2
A_FRICTION = 3
A_DAMPING = 4
A_BOND_VISCOUS = 5
A_BOND_RELEASED = 6
A_WORK_WALLS = 7
A_WORK_GRAVITY = 8
A_WORK_DRIVEN = 9
A_BROKEN_T = 10
A_BROKEN_S = 11
A_STEP = 12
A_WORK_RESIDUAL = 13
A_DRIFTS = 14  # drifts since the last neighbour-list build
N_ACC = 15


# rows of BondArrays.consts (read by the blocked bond kernel through one base pointer)
K_RATIO = 0
K_KNA = 1
K_KTA = 2
K_KTJ = 3
K_KNI = 4
K_AREA = 5
K_INV_AREA = 6
K_R_OVER_I = 7
K_I_OVER_R = 8
K_LENGTH0 = 9
K_SIGMA_MAX = 10
K_TAU_MAX = 11
K_C_N = 12
K_C_T = 13
NK = 14
# rows of BondArrays.hist, the bonds' deformation history (read by the blocked bond kernel
# straight from these rows, as it reads consts)
H_S_T = 0  # 0-2: s_t
H_THETA_T = 3  # 3-5: theta_t
H_THETA_N = 6
NH = 7
BOND_BLOCK = 64  # bonds per block of the vectorised bond kernel; consts has this many spare


def chunk_bounds(n: int, nch: int, ch: int) -> tuple[int, int]:
    """Particle range [lo, hi) of chunk ``ch`` of ``nch`` (the compiled twin is in
    :mod:`reference_dem.integrator`)."""
    size = (n + nch - 1) // nch
    return min(n, ch * size), min(n, (ch + 1) * size)
