"""Frozen, validated configuration: contact law, bond law and planar walls (all SI).

Each dataclass is validated once, in ``__post_init__``; the simulation turns it into plain
arrays/scalars for the compiled kernels. Bad values raise ``ValueError`` naming the parameter,
its value and the allowed range. Nothing is clamped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _positive(owner: str, name: str, value) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{owner}.{name} = {value!r}; must be a finite number > 0")
    return v


def _nonneg(owner: str, name: str, value) -> float:
    v = float(value)
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{owner}.{name} = {value!r}; must be a finite number >= 0")
    return v


def _vec3(owner: str, name: str, value) -> tuple[float, float, float]:
    a = np.asarray(value, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{owner}.{name} = {value!r}; must be 3 finite numbers")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class ContactParams:
    """Walton–Braun normal contact and Coulomb tangential contact (paper eqs 1–7).

    Parameters
    ----------
    E : float
        Bulk Young's modulus of the particles E_p, Pa. K_nl,p = E_p·L with L the diameter.
    E_boundary : float or None
        Young's modulus of the walls E_b, Pa (None: same as ``E``). K_nl,b = E_b·L.
    restitution : float
        Coefficient of restitution ε in (0, 1]; unloading stiffness K_nu = K_nl/ε².
    tangential_ratio : float
        r_t > 0, tangential stiffness K_t = r_t·K_nl.
    mu_s, mu_d : float
        Particle–particle static/dynamic friction, 0 <= mu_d <= mu_s.
    mu_s_wall, mu_d_wall : float
        Particle–wall static/dynamic friction, 0 <= mu_d_wall <= mu_s_wall.
    tension_floor : float
        λ in [0, 1]: while unloading the normal force never falls below λ·K_nl·s_n.
    rolling_friction : float
        μ_r >= 0, rolling resistance between particles (off at 0, the default): a torque
        -μ_r R_eff F_n ω̂_roll opposing the relative rolling, R_eff = r_i r_j/(r_i + r_j)
        (Ai et al. 2011, model A; see :func:`reference_dem.laws.rolling_resistance`).
    """

    E: float = 40e6
    E_boundary: float | None = None
    restitution: float = 0.5
    tangential_ratio: float = 1.0
    mu_s: float = 0.7
    mu_d: float = 0.6
    mu_s_wall: float = 0.4
    mu_d_wall: float = 0.3
    tension_floor: float = 0.0
    rolling_friction: float = 0.0

    def __post_init__(self):
        o = "ContactParams"
        object.__setattr__(self, "rolling_friction",
                           _nonneg(o, "rolling_friction", self.rolling_friction))
        object.__setattr__(self, "E", _positive(o, "E", self.E))
        eb = self.E if self.E_boundary is None else _positive(o, "E_boundary", self.E_boundary)
        object.__setattr__(self, "E_boundary", eb)
        eps = float(self.restitution)
        if not (math.isfinite(eps) and 0.0 < eps <= 1.0):
            raise ValueError(f"{o}.restitution = {self.restitution!r}; allowed range (0, 1]")
        object.__setattr__(self, "restitution", eps)
        rt = _positive(o, "tangential_ratio", self.tangential_ratio)
        object.__setattr__(self, "tangential_ratio", rt)
        for s, d in (("mu_s", "mu_d"), ("mu_s_wall", "mu_d_wall")):
            vs = _nonneg(o, s, getattr(self, s))
            vd = _nonneg(o, d, getattr(self, d))
            if vd > vs:
                raise ValueError(f"{o}.{d} = {vd!r} exceeds {s} = {vs!r}; need {d} <= {s}")
            object.__setattr__(self, s, vs)
            object.__setattr__(self, d, vd)
        lam = float(self.tension_floor)
        if not (math.isfinite(lam) and 0.0 <= lam <= 1.0):
            raise ValueError(f"{o}.tension_floor = {self.tension_floor!r}; allowed range [0, 1]")
        object.__setattr__(self, "tension_floor", lam)


@dataclass(frozen=True)
class BondParams:
    """Default bond properties given to every bond at activation (paper eqs 8–18).

    Parameters
    ----------
    k_n, k_t : float
        Normal / tangential stiffness per unit area NS, TS, N·m⁻³ (> 0).
    sigma_max, tau_max : float
        Normal / tangential stress limits NSL, TSL, Pa (> 0).
    moments : bool
        Twisting and bending moments (and their stress terms) on.
    damping : float
        Viscous bond damping as a fraction of critical damping of the bond spring, >= 0
        (c = 2·damping·sqrt(m_eff·K·A_b), m_eff = m_i m_j/(m_i+m_j)). 0 = off.
    residual_stress : float
        Residual (capillary) cohesion after breakage, Pa >= 0 (0, the default: off). A broken
        particle bond leaves a bridge pulling the pair together with F = residual_stress·A_b
        while the centre distance stays below d_break + residual_range·(r_i + r_j); once
        stretched beyond, it is gone for good.
    residual_range : float
        Reach of the residual bridge as a fraction of r_i + r_j, > 0.
    """

    k_n: float = 1e9
    k_t: float = 1e9
    sigma_max: float = 500e3
    tau_max: float = 500e3
    moments: bool = True
    damping: float = 0.0
    residual_stress: float = 0.0
    residual_range: float = 0.05

    def __post_init__(self):
        o = "BondParams"
        object.__setattr__(self, "residual_stress",
                           _nonneg(o, "residual_stress", self.residual_stress))
        object.__setattr__(self, "residual_range",
                           _positive(o, "residual_range", self.residual_range))
        for name in ("k_n", "k_t", "sigma_max", "tau_max"):
            object.__setattr__(self, name, _positive(o, name, getattr(self, name)))
        object.__setattr__(self, "damping", _nonneg(o, "damping", self.damping))
        if not isinstance(self.moments, bool | np.bool_):
            raise ValueError(f"{o}.moments = {self.moments!r}; must be True or False")
        object.__setattr__(self, "moments", bool(self.moments))


@dataclass(frozen=True)
class Wall:
    """A planar rigid wall.

    Parameters
    ----------
    point : 3 floats, m
        A point on the plane (at time 0).
    normal : 3 floats
        Normal pointing to the particle side (normalised here; must be non-zero).
    velocity : 3 floats, m/s
        Prescribed velocity (translation only).
    active : bool
        Inactive walls exert no force (contacts or bonds).
    """

    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    velocity: tuple = (0.0, 0.0, 0.0)
    active: bool = True

    def __post_init__(self):
        o = "Wall"
        object.__setattr__(self, "point", _vec3(o, "point", self.point))
        n = np.array(_vec3(o, "normal", self.normal))
        norm = float(np.linalg.norm(n))
        if norm == 0.0:
            raise ValueError(f"{o}.normal = {self.normal!r}; must be a non-zero vector")
        object.__setattr__(self, "normal", tuple(float(v) for v in n / norm))
        object.__setattr__(self, "velocity", _vec3(o, "velocity", self.velocity))
        object.__setattr__(self, "active", bool(self.active))
