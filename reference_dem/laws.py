"""Force laws: physics only, scalars in, scalars out (no index arrays).

Each law is a tiny ``@njit(inline="always")`` function that the pair loops call with scalars, so
that no array is passed (and reference-counted) per call. New optional laws are added here, with an
entry in :class:`ContactLaw` / :class:`BondLaw`, and the loop dispatches on the integer.
"""

from __future__ import annotations

import math
from enum import IntEnum

from numba import njit


class ContactLaw(IntEnum):
    """Normal contact laws (dispatched by integer in compiled code)."""

    WALTON_BRAUN = 0


class BondLaw(IntEnum):
    """Bond laws."""

    POTYONDY_CUNDALL = 0


class OptionalLaw(IntEnum):
    """Optional effects, each off by default (its parameter 0) and dispatched in the pair loop."""

    ROLLING_RESISTANCE = 0  # ContactParams.rolling_friction > 0


@njit(cache=True)
def walton_braun(s, ds, f_prev, k_load, k_unload, lam):
    """Walton & Braun (1986) hysteretic linear spring, paper eqs 1–4.

    Loading (ds >= 0): F = min(K_nl·s, F_prev + K_nu·ds); unloading: F = max(F_prev + K_nu·ds,
    λ·K_nl·s). ``s`` is the overlap (> 0), ``ds`` its change over the step, forces compressive > 0.
    """
    trial = f_prev + k_unload * ds
    if ds >= 0.0:
        f = k_load * s
        return trial if trial < f else f
    floor = lam * k_load * s
    return trial if trial > floor else floor


@njit(cache=True)
def series(k1, k2):
    """Series combination 1/k = 1/k1 + 1/k2 (paper eq 5)."""
    return k1 * k2 / (k1 + k2)


@njit(cache=True)
def rotate_tangential(tx, ty, tz, nx, ny, nz, spin):
    """Carry a tangential history vector into the plane normal to the current unit normal n.

    Removes the component along n, turns it by the angle ``spin`` about n (the mean spin of the
    pair over the step) and restores its length, so a rigid rotation neither creates nor destroys
    elastic deformation (objectivity).
    """
    t2 = tx * tx + ty * ty + tz * tz
    if t2 == 0.0:
        return 0.0, 0.0, 0.0
    dot = tx * nx + ty * ny + tz * nz
    ux = tx - dot * nx
    uy = ty - dot * ny
    uz = tz - dot * nz
    ux, uy, uz = (ux + spin * (ny * uz - nz * uy), uy + spin * (nz * ux - nx * uz),
                  uz + spin * (nx * uy - ny * ux))
    u2 = ux * ux + uy * uy + uz * uz
    if u2 == 0.0:
        return 0.0, 0.0, 0.0
    delta = t2 - u2
    if abs(delta) < 1e-6 * t2:
        # small turn (every ordinary step): sqrt(t2/u2) = 1 + delta/(2 u2) to O((delta/u2)^2)
        # < 1e-12, which saves the square root
        f = 1.0 + 0.5 * delta / u2
    else:
        f = math.sqrt(t2 / u2)
    return ux * f, uy * f, uz * f


@njit(cache=True)
def coulomb(tx, ty, tz, fn, mu_s, mu_d, sliding):
    """Coulomb limit with static/dynamic friction on a trial tangential force.

    A sticking contact slides once |F_t| > μ_s F_n and then carries μ_d F_n; a sliding contact
    keeps sliding while the trial force exceeds μ_d F_n, and sticks again below it.
    Returns (fx, fy, fz, sliding).
    """
    limit = (mu_d if sliding else mu_s) * fn
    t = math.sqrt(tx * tx + ty * ty + tz * tz)
    if t > limit:
        if t == 0.0:
            return 0.0, 0.0, 0.0, 1
        f = mu_d * fn / t
        return tx * f, ty * f, tz * f, 1
    return tx, ty, tz, 0


@njit(cache=True)
def rolling_resistance(wx, wy, wz, nx, ny, nz, fn, mu_r, r_eff, i_red, dt):
    """Rolling resistance torque on i, Ai et al. (2011) model A (constant torque).

    ω = ω_i - ω_j is the relative spin; its part normal to n is the rolling. The torque is
    -μ_r R_eff F_n ω̂_roll, limited to |ω_roll| I_red/dt (I_red = I_i I_j/(I_i + I_j)) so that it
    stops the relative rolling within a step instead of reversing it. Returns (tx, ty, tz,
    dissipated power |M| |ω_roll|); j receives the opposite torque.
    """
    wn = wx * nx + wy * ny + wz * nz
    rx = wx - wn * nx
    ry = wy - wn * ny
    rz = wz - wn * nz
    w = math.sqrt(rx * rx + ry * ry + rz * rz)
    if w == 0.0 or fn <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    m = mu_r * r_eff * fn
    cap = w * i_red / dt
    if m > cap:
        m = cap
    f = -m / w
    return rx * f, ry * f, rz * f, m * w
