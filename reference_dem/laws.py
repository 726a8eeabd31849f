"""Force laws: physics only, scalars in, scalars out (no index arrays).

Each law is a tiny ``@njit(inline="always")`` function that the pair loops call with scalars, so
that no array is passed (and reference-counted) per call; inlined, it is compiled with the loop's
fast-math flags (:data:`FASTMATH`). New optional laws are added here, with an
entry in :class:`ContactLaw` / :class:`BondLaw`, and the loop dispatches on the integer.
"""

from __future__ import annotations

import math
from enum import IntEnum

from numba import njit

# fast-math flags of every kernel: not nnan/ninf, so that the NaN checks keep working
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


class ContactLaw(IntEnum):
    """Normal contact laws (dispatched by integer in compiled code)."""

    WALTON_BRAUN = 0


class BondLaw(IntEnum):
    """Bond laws."""

    POTYONDY_CUNDALL = 0


class OptionalLaw(IntEnum):
    """Optional effects, each off by default (its parameter 0) and dispatched in the pair loop."""

    ROLLING_RESISTANCE = 0  # ContactParams.rolling_friction > 0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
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


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def series(k1, k2):
    """Series combination 1/k = 1/k1 + 1/k2 (paper eq 5)."""
    return k1 * k2 / (k1 + k2)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def rotate_tangential(tx, ty, tz, nx, ny, nz, spin):
    """Carry a tangential history vector into the plane normal to the current unit normal n.

    Removes the component along n, turns it by the angle ``spin`` about n (the mean spin of the
    pair over the step) and restores its length, so a rigid rotation neither creates nor destroys
    elastic deformation (objectivity).

    With u the projected vector, |u + spin n × u|² = |u|² (1 + spin²) and |u|² = |t|² - (t·n)²
    (n is a unit vector), so the squared length after the turn is known without summing it; the
    restoring factor sqrt(|t|²/|u'|²) = (1 - x)^(-1/2), x = 1 - |u'|²/|t|², is the series
    1 + x/2 + 3x²/8 (error below 5x³/16 < 4e-19 for |x| < 1e-6, every ordinary step) and
    the square root otherwise.
    """
    t2 = tx * tx + ty * ty + tz * tz
    if t2 == 0.0:
        return 0.0, 0.0, 0.0
    inv_t2 = 1.0 / t2  # depends on the stored vector only: off the critical path
    dot = tx * nx + ty * ny + tz * nz
    ux = tx - dot * nx
    uy = ty - dot * ny
    uz = tz - dot * nz
    ux, uy, uz = (ux + spin * (ny * uz - nz * uy), uy + spin * (nz * ux - nx * uz),
                  uz + spin * (nx * uy - ny * ux))
    p2 = dot * dot
    x = (p2 - spin * spin * (t2 - p2)) * inv_t2
    if abs(x) < 1e-6:
        f = 1.0 + x * (0.5 + 0.375 * x)
    else:
        u2 = ux * ux + uy * uy + uz * uz
        if u2 == 0.0:
            return 0.0, 0.0, 0.0
        f = math.sqrt(t2 / u2)
    return ux * f, uy * f, uz * f


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def rotate_tangential_series(tx, ty, tz, nx, ny, nz, spin):
    """:func:`rotate_tangential` without branches or roots, for vectorised loops: the turn
    with the series factor 1 + x/2 + 3x²/8, and x. The series is the factor
    :func:`rotate_tangential` takes where |x| < 1e-6 (every ordinary step; a zero vector gives
    zero); elsewhere (a large turn in one step, or a vector along n) the returned vector is
    finite and wrong, and the caller evaluates the law with :func:`rotate_tangential` instead
    (the bond kernel does: the root and the second division the large turn needs cost ~6 % of
    a step when taken for every bond, session 22)."""
    t2 = tx * tx + ty * ty + tz * tz
    dot = tx * nx + ty * ny + tz * nz
    ux = tx - dot * nx
    uy = ty - dot * ny
    uz = tz - dot * nz
    vx = ux + spin * (ny * uz - nz * uy)
    vy = uy + spin * (nz * ux - nx * uz)
    vz = uz + spin * (nx * uy - ny * ux)
    p2 = dot * dot
    x = (p2 - spin * spin * (t2 - p2)) / (t2 if t2 > 0.0 else 1.0)
    f = 1.0 + x * (0.5 + 0.375 * x)
    return vx * f, vy * f, vz * f, x


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def coulomb(tx, ty, tz, fn, mu_s, mu_d, sliding):
    """Coulomb limit with static/dynamic friction on a trial tangential force.

    A sticking contact slides once |F_t| > μ_s F_n and then carries μ_d F_n; a sliding contact
    keeps sliding while the trial force exceeds μ_d F_n, and sticks again below it.
    Returns (fx, fy, fz, sliding). (|F_t| > limit is tested on squares: the square root is taken
    only for a sliding contact.)
    """
    limit = (mu_d if sliding else mu_s) * fn
    t2 = tx * tx + ty * ty + tz * tz
    if limit < 0.0 or t2 > limit * limit:
        t = math.sqrt(t2)
        if t == 0.0:
            return 0.0, 0.0, 0.0, 1
        f = mu_d * fn / t
        return tx * f, ty * f, tz * f, 1
    return tx, ty, tz, 0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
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

