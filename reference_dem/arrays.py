"""Data handed to compiled code: NamedTuples of arrays (structure of arrays, SI units).

Vector quantities are stored as (3, n) C-contiguous arrays so each component is contiguous.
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
    x_ref: np.ndarray  # (3, N) m, positions at the last neighbour-list build


class ContactArrays(NamedTuple):
    """Verlet list (pairs i < j, CSR by i) with the per-pair contact history."""

    start: np.ndarray  # (N+1,) int64
    pi: np.ndarray  # (M,) int32
    pj: np.ndarray  # (M,) int32
    tstart: np.ndarray  # (N+1,) int64, CSR of the pairs by j
    tpair: np.ndarray  # (M,) int64
    touch: np.ndarray  # (M,) uint8, in contact at the last evaluation
    fn: np.ndarray  # (M,) N, normal force (compressive > 0)
    sn: np.ndarray  # (M,) m, overlap
    ft: np.ndarray  # (3, M) N, tangential force on i
    slide: np.ndarray  # (M,) uint8
    out_f: np.ndarray  # (3, M) N, total force on i
    out_ti: np.ndarray  # (3, M) N m, torque on i
    out_tj: np.ndarray  # (3, M) N m, torque on j


class BondArrays(NamedTuple):
    """All bonds: particle bonds first (``j >= 0``), then wall bonds (``j = -1``)."""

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
    intact: np.ndarray  # (B,) uint8
    mode: np.ndarray  # (B,) int8: 0 intact, 1 tension, 2 shear
    break_time: np.ndarray  # (B,) s, NaN while intact
    break_pos: np.ndarray  # (3, B) m
    s_t: np.ndarray  # (3, B) m, tangential deformation
    theta_n: np.ndarray  # (B,) rad, twist
    theta_t: np.ndarray  # (3, B) rad, bending
    normal_force: np.ndarray  # (B,) N, elastic normal force, tension > 0
    shear_force: np.ndarray  # (B,) N, |elastic tangential force|
    out_f: np.ndarray  # (3, B) N, force on i
    out_ti: np.ndarray  # (3, B) N m
    out_tj: np.ndarray  # (3, B) N m
    residual: np.ndarray  # (B,) uint8, residual cohesion bridge active (broken bonds)
    residual_force: np.ndarray  # (B,) N, attraction of the bridge (0: effect off)
    residual_range: np.ndarray  # (B,) m, the bridge acts while d < d_break + range
    residual_dmax: np.ndarray  # (B,) m, d_break + range (set at breakage)
    pstart: np.ndarray  # (N+1,) int64, CSR of bonds by particle
    pbond: np.ndarray  # int64
    pside: np.ndarray  # int8, +1 particle is i, -1 particle is j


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


# indices into the float64 accumulator array
A_TIME = 0
A_NEXT_DISP = 1  # largest |x + dt v_half - x_ref| predicted for the next drift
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
N_ACC = 14

NCHUNK = 16  # chunks of the parallel drivers (fixed: sums are reproducible run to run)


def empty_contacts(n: int) -> ContactArrays:
    z = np.zeros
    return ContactArrays(z(n + 1, np.int64), z(0, np.int32), z(0, np.int32), z(n + 1, np.int64),
                         z(0, np.int64), z(0, np.uint8), z(0), z(0), z((3, 0)), z(0, np.uint8),
                         z((3, 0)), z((3, 0)), z((3, 0)))
