"""The simulation shell: validated setup, bond activation, stepping, observables.

All physics runs in compiled kernels (:mod:`reference_dem.integrator`); this class validates
input once, owns the arrays, rebuilds the Verlet list when a kernel asks for it, and turns kernel
flags into :class:`reference_dem.errors.DEMError` exceptions.

Internally the particles are stored along a space-filling (Morton) curve of the initial
positions, so that neighbours are near in memory and each thread's chunk is a compact region.
Every public method speaks the user's particle order and indices (and lists the bonds in the
order of :meth:`Simulation.bonds`); ``_order[k]`` is the user index of internal particle k.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import NamedTuple

import numba
import numpy as np

from . import arrays as A
from .arrays import ParticleArrays, StepParams, WallArrays
from .bonds import (
    bond_constants,
    bond_partition,
    damping_coefficients,
    empty_bonds,
    find_bonds,
    make_bonds,
)
from .contacts import reset_wall_history
from .errors import Flag, TimeStepError, raise_for_flags
from .integrator import F_REBUILD, N_CH_ACC, evaluate, run_steps, stored_energies
from .neighbours import spatial_order
from .params import BondParams, ContactParams, Wall
from .state import Particles, check_particles
from .timestep import bond_time_scale, contact_time_scale
from .verlet import build_contacts, partition_contacts


class Snapshot(NamedTuple):
    """State summary after a step.

    Attributes
    ----------
    step : int
    time : float, s
    wall_force : ndarray (n_walls, 3), N, force exerted BY the particles ON each wall
    wall_displacement : ndarray (n_walls, 3), m, since the start
    n_intact, n_broken_tension, n_broken_shear : int
    energies : dict of float, J (see :meth:`Simulation.energies`)
    """

    step: int
    time: float
    wall_force: np.ndarray
    wall_displacement: np.ndarray
    n_intact: int
    n_broken_tension: int
    n_broken_shear: int
    energies: dict


class BondView(NamedTuple):
    """Copies of the bond arrays (particle bonds first, then wall bonds).

    i, j : particle indices (j = -1 for wall bonds); wall : wall index (-1 for particle bonds);
    intact : bool; mode : 0 intact, 1 tension, 2 shear; break_time : s (NaN while intact);
    break_position : (n, 3) m (NaN while intact); normal_force : N, elastic, tension > 0;
    shear_force : N, |elastic tangential force|; radius : m; k_n, k_t : N/m3;
    sigma_max, tau_max : Pa.
    """

    i: np.ndarray
    j: np.ndarray
    wall: np.ndarray
    intact: np.ndarray
    mode: np.ndarray
    break_time: np.ndarray
    break_position: np.ndarray
    normal_force: np.ndarray
    shear_force: np.ndarray
    radius: np.ndarray
    k_n: np.ndarray
    k_t: np.ndarray
    sigma_max: np.ndarray
    tau_max: np.ndarray


def _positive_array(name, value, n):
    a = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    bad = ~(np.isfinite(a) & (a > 0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}[{k}] = {float(a[k])!r}; must be finite and > 0")
    return a


@contextmanager
def numba_threads(n: int):
    """Run the enclosed compiled calls on ``n`` threads and give the calling thread its own
    count back afterwards (numba's count is per calling thread; a simulation must not leave its
    count to whatever parallel code the caller runs next)."""
    before = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(before)


class Simulation:
    """A DEM simulation of bonded spheres between planar walls.

    Parameters
    ----------
    particles : Particles
        Initial state (see :func:`reference_dem.make_particles`); copied.
    contact : ContactParams, optional
    bond : BondParams, optional
        Defaults for the bonds made by :meth:`activate_bonds`.
    walls : sequence of Wall
    dt : float or None
        Time step, s. None: the critical step, recomputed when stiffnesses change. A value above
        :meth:`critical_time_step` is refused (``TimeStepError``, a ``ValueError``).
    dt_safety : float
        C in Δt_crit = C·min sqrt(m/k), in (0, 1].
    local_damping : float
        Cundall local damping coefficient α in [0, 1) (0 = off).
    gravity : 3 floats, m/s²
    threads : int
        Number of threads for the compiled kernels (numba prange, OpenMP layer); also a
        settable attribute. Results are bit-identical run to run for a given thread count;
        another count sums some forces in another order (differences at round-off level).
    skin : float or None
        Verlet skin, m (default 0.2 × the mean radius).
    domain : (lo, hi) or None
        Box outside which a particle counts as lost (default: the initial bounding box of
        particles and walls, enlarged by twice its largest extent on every side).
    """

    def __init__(self, particles: Particles, contact: ContactParams | None = None,
                 bond: BondParams | None = None, walls: Sequence[Wall] = (), dt=None,
                 dt_safety=0.2, local_damping=0.0, gravity=(0.0, 0.0, 0.0), threads=1,
                 skin=None, domain=None):
        if not isinstance(particles, Particles):
            raise ValueError(f"particles is a {type(particles).__name__}; need a Particles "
                             "(use make_particles)")
        check_particles(particles)
        self._contact = ContactParams() if contact is None else contact
        self._bond_params = BondParams() if bond is None else bond
        if not isinstance(self._contact, ContactParams):
            raise ValueError(f"contact is a {type(contact).__name__}; need ContactParams")
        if not isinstance(self._bond_params, BondParams):
            raise ValueError(f"bond is a {type(bond).__name__}; need BondParams")
        walls = list(walls)
        for k, w in enumerate(walls):
            if not isinstance(w, Wall):
                raise ValueError(f"walls[{k}] is a {type(w).__name__}; need Wall")
        c = float(dt_safety)
        if not (math.isfinite(c) and 0.0 < c <= 1.0):
            raise ValueError(f"dt_safety = {dt_safety!r}; allowed range (0, 1]")
        self._dt_safety = c
        a = float(local_damping)
        if not (math.isfinite(a) and 0.0 <= a < 1.0):
            raise ValueError(f"local_damping = {local_damping!r}; allowed range [0, 1)")
        self._local_damping = a
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"gravity = {gravity!r}; must be 3 finite numbers")
        self._gravity = g
        self._threads = self._check_threads(threads)

        p = particles
        n = p.n
        # internal order: along a Morton curve of cells one mean diameter wide
        order = spatial_order(p.positions, 2.0 * float(np.mean(p.radius)))
        self._order = order
        self._rank = np.empty(n, np.int64)  # user index -> internal index
        self._rank[order] = np.arange(n)
        r = np.ascontiguousarray(np.asarray(p.radius, dtype=float)[order])
        mass = np.ascontiguousarray(np.asarray(p.mass, dtype=float)[order])
        inertia = np.ascontiguousarray(np.asarray(p.inertia, dtype=float)[order])
        self._inertia = inertia.copy()
        self._group = np.asarray(p.group, dtype=np.int64).copy()  # user order

        def soa(a):
            return np.ascontiguousarray(np.asarray(a, dtype=float)[order].T)

        pos = soa(p.positions)
        self._P = ParticleArrays(
            pos, soa(p.velocities), soa(p.omega), np.zeros((3, n)), np.zeros((3, n)), r.copy(),
            mass.copy(), 1.0 / mass, 1.0 / inertia,
            np.asarray(p.fixed, bool)[order].astype(np.uint8), np.zeros(n), np.zeros(n),
            np.zeros(n), pos.copy(),
        )
        self._set_stiffness_arrays()
        nw = len(walls)
        self._W = WallArrays(
            np.array([w.point for w in walls], float).reshape(nw, 3).T.copy(),
            np.array([w.normal for w in walls], float).reshape(nw, 3).T.copy(),
            np.array([w.velocity for w in walls], float).reshape(nw, 3).T.copy(),
            np.array([w.active for w in walls], np.uint8).reshape(nw),
            np.zeros((3, nw)), np.zeros((3, nw)), np.zeros((3, nw)), np.zeros((nw, n)),
            np.zeros((nw, n)), np.zeros((nw, 3, n)), np.zeros((nw, n), np.uint8),
        )
        for k in range(nw):
            if walls[k].active:
                self._check_wall_side(k)
        if skin is None:
            skin = 0.2 * float(r.mean())
        skin = float(skin)
        if not (math.isfinite(skin) and skin > 0):
            raise ValueError(f"skin = {skin!r}; must be a finite length > 0 (m)")
        self._skin = skin
        self._domain = self._make_domain(domain)
        self._nch = self._threads  # one chunk per thread
        self._B = empty_bonds(n)
        self._bview = np.zeros(0, np.int64)  # user bond position -> internal bond index
        self._n_particle_bonds = 0
        self._damped = 0
        self._bonded = False
        # every compiled call of this simulation runs on its own thread count, the neighbour
        # search included: a threads=1 simulation never starts a second OpenMP thread (which
        # would then spin for its next region, reference_dem/__init__.py)
        with numba_threads(self._threads):
            self._C = build_contacts(self._P.pos, r, skin, None, self._nch)
        self._acc = np.zeros(A.N_ACC)
        self._dt_requested = None if dt is None else float(dt)
        if self._dt_requested is not None and not (
            math.isfinite(self._dt_requested) and self._dt_requested > 0
        ):
            raise ValueError(f"dt = {dt!r}; must be a finite time > 0 (s) or None")
        self._update_dt()
        self._forces_valid = False

    # ------------------------------------------------------------------ setup helpers
    @staticmethod
    def _check_threads(threads) -> int:
        nmax = numba.config.NUMBA_NUM_THREADS
        if not (isinstance(threads, int | np.integer) and 1 <= threads <= nmax):
            raise ValueError(f"threads = {threads!r}; allowed 1..{nmax}")
        return int(threads)

    @property
    def threads(self) -> int:
        """Threads of the compiled step (settable)."""
        return self._threads

    @threads.setter
    def threads(self, value):
        self._threads = self._check_threads(value)
        self._set_chunks(self._threads)

    def _set_chunks(self, nch: int):
        """Split the particles into ``nch`` chunks (one per thread; more also work)."""
        if nch != self._nch:
            self._nch = int(nch)
            self._C = partition_contacts(self._C, self._nch)
            self._B = bond_partition(self._B, self._P.radius.shape[0], self._n_particle_bonds,
                                     self._nch)

    def _set_stiffness_arrays(self):
        r = self._P.radius
        self._P.k_particle[:] = self._contact.E * 2.0 * r
        self._P.k_boundary[:] = self._contact.E_boundary * 2.0 * r
        self._P.inv_k_particle[:] = 1.0 / self._P.k_particle

    def _make_domain(self, domain):
        pts = self._P.pos
        if self._W.point.shape[1]:
            pts = np.concatenate([pts, self._W.point], axis=1)
        if domain is None:
            lo = pts.min(axis=1)
            hi = pts.max(axis=1)
            ext = max(float((hi - lo).max()), 10.0 * float(self._P.radius.max()))
            return lo - 2.0 * ext, hi + 2.0 * ext
        lo, hi = (np.asarray(v, dtype=float) for v in domain)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise ValueError(f"domain = {domain!r}; need ((x,y,z)_lo, (x,y,z)_hi) with lo < hi")
        outside = np.any((self._P.pos < lo[:, None]) | (self._P.pos > hi[:, None]), axis=0)
        if outside.any():
            k = int(np.flatnonzero(outside[self._rank])[0])  # first in the user's order
            raise ValueError(f"particle {k} at {self._P.pos[:, self._rank[k]].tolist()} lies "
                             f"outside domain {domain!r}")
        return lo, hi

    def _check_wall_side(self, k):
        dist = (self._P.pos - self._W.point[:, k : k + 1]).T @ self._W.normal[:, k]
        bad = dist <= 0.0
        if bad.any():
            q = int(np.argmin(dist))
            raise ValueError(
                f"wall {k} (point {self._W.point[:, k].tolist()}, normal "
                f"{self._W.normal[:, k].tolist()}): {int(bad.sum())} particle centre(s) lie on "
                f"or behind the plane (worst: particle {int(self._order[q])}, signed distance "
                f"{dist[q]:.6g} m); particle centres must be on the normal's side"
            )

    def _update_dt(self):
        crit = self.critical_time_step()
        if self._dt_requested is None:
            self._dt = crit
        elif self._dt_requested > crit:
            raise TimeStepError(
                f"requested dt = {self._dt_requested:.6g} s exceeds the critical time step "
                f"{crit:.6g} s (= dt_safety {self._dt_safety} x min sqrt(m/k) over contacts and "
                "bonds); use dt <= the critical step or dt=None"
            )
        else:
            self._dt = self._dt_requested

    def _params(self) -> StepParams:
        c = self._contact
        lo, hi = self._domain
        return StepParams(
            float(self._dt), float(self._gravity[0]), float(self._gravity[1]),
            float(self._gravity[2]), self._local_damping, 1.0 / c.restitution**2,
            c.tangential_ratio, c.mu_s, c.mu_d, c.mu_s_wall, c.mu_d_wall, c.tension_floor,
            c.rolling_friction,
            int(self._bond_params.moments), 0.5 * self._skin, float(lo[0]), float(lo[1]),
            float(lo[2]), float(hi[0]), float(hi[1]), float(hi[2]), int(self._n_particle_bonds),
            int(self._damped),
        )

    # ------------------------------------------------------------------ public properties
    @property
    def dt(self) -> float:
        """Time step in use, s."""
        return self._dt

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return float(self._acc[A.A_TIME])

    @property
    def step_count(self) -> int:
        """Steps done."""
        return int(round(self._acc[A.A_STEP]))

    @property
    def n_walls(self) -> int:
        return int(self._W.point.shape[1])

    @property
    def n_bonds(self) -> int:
        return int(self._B.i.shape[0])

    @property
    def n_contacts(self) -> int:
        """Touching particle pairs at the last evaluation (wall contacts not counted)."""
        return int(self._C.touch.sum())

    @property
    def n_neighbour_pairs(self) -> int:
        """Pairs in the Verlet list."""
        return int(self._C.pj.shape[0])

    @property
    def contact(self) -> ContactParams:
        return self._contact

    @property
    def bond_params(self) -> BondParams:
        return self._bond_params

    @property
    def particles(self) -> Particles:
        """Copy of the current state as :class:`Particles` ((N, 3) arrays)."""
        P = self._P
        u = self._rank
        return Particles(P.pos[:, u].T.copy(), P.vel[:, u].T.copy(), P.omega[:, u].T.copy(),
                         P.radius[u], P.mass[u], self._inertia[u], P.fixed[u].astype(bool),
                         self._group.copy())

    def critical_time_step(self) -> float:
        """C·min sqrt(m/k) over contacts (K_nu, K_t) and intact bonds (K_n A, K_t A, and
        K_n I, K_t J against the particle inertia when moments are on), s."""
        t_c = contact_time_scale(self._P.radius, self._P.mass, self._contact,
                                 self._W.point.shape[1] > 0)
        t_b = bond_time_scale(self._B, self._P.mass, self._inertia, self._bond_params.moments)
        return self._dt_safety * min(t_c, t_b)

    # ------------------------------------------------------------------ configuration
    def set_wall(self, i, velocity=None, active=None, point=None):
        """Change wall ``i``: prescribed velocity (m/s), active flag, or position (m).

        A wall made inactive exerts nothing (no contact, its wall bonds are idle) and forgets its
        contact history; activating or moving a wall checks that no particle centre is behind it.
        """
        if not (isinstance(i, int | np.integer) and 0 <= i < self.n_walls):
            raise ValueError(f"wall index {i!r}; allowed 0..{self.n_walls - 1}")
        W = self._W
        if velocity is not None:
            v = Wall(velocity=velocity).velocity
            W.vel[:, i] = v
        if point is not None:
            W.point[:, i] = Wall(point=point).point
            self._forces_valid = False
        if active is not None:
            active = bool(active)
            if not active and W.active[i]:
                reset_wall_history(W, i)
            W.active[i] = int(active)
            self._forces_valid = False
        if W.active[i] and (point is not None or active):
            self._check_wall_side(i)

    def set_local_damping(self, alpha):
        """Set the Cundall local damping coefficient α in [0, 1) (0 = off), e.g. off after
        sample preparation."""
        a = float(alpha)
        if not (math.isfinite(a) and 0.0 <= a < 1.0):
            raise ValueError(f"local_damping = {alpha!r}; allowed range [0, 1)")
        self._local_damping = a

    def set_dt_safety(self, dt_safety):
        """Set the time-step factor C (dt = C·min sqrt(m/k), see :meth:`critical_time_step`) in
        (0, 1] and recompute the step, e.g. a smaller step for a run that went unstable. A
        requested fixed ``dt`` above the new critical step is refused (the factor is kept)."""
        c = float(dt_safety)
        if not (math.isfinite(c) and 0.0 < c <= 1.0):
            raise ValueError(f"dt_safety = {dt_safety!r}; allowed range (0, 1]")
        old = self._dt_safety
        self._dt_safety = c
        try:
            self._update_dt()
        except ValueError:
            self._dt_safety = old
            raise

    @property
    def dt_safety(self) -> float:
        """Time-step factor C in use."""
        return self._dt_safety

    @property
    def local_damping(self) -> float:
        """Cundall local damping coefficient in use."""
        return self._local_damping

    def set_contact(self, contact: ContactParams):
        """Replace the contact parameters (history kept; dt re-checked)."""
        if not isinstance(contact, ContactParams):
            raise ValueError(f"contact is a {type(contact).__name__}; need ContactParams")
        old = self._contact
        self._contact = contact
        try:
            self._update_dt()
        except ValueError:
            self._contact = old
            raise
        self._set_stiffness_arrays()
        self._forces_valid = False

    def set_bond_params(self, bond: BondParams):
        """Replace the default bond parameters; only before :meth:`activate_bonds`."""
        if not isinstance(bond, BondParams):
            raise ValueError(f"bond is a {type(bond).__name__}; need BondParams")
        if self._bonded:
            raise ValueError("set_bond_params after activate_bonds; use bond_limits/"
                             "bond_stiffness for per-bond changes")
        self._bond_params = bond

    def set_particle_velocity(self, indices, velocity=None, omega=None):
        """Set velocity (m/s) and/or spin (rad/s) of particles (prescribed for fixed ones)."""
        idx = self._internal(indices)
        for name, arr, val in (("velocity", self._P.vel, velocity),
                               ("omega", self._P.omega, omega)):
            if val is None:
                continue
            v = np.broadcast_to(np.asarray(val, dtype=float), (idx.size, 3))
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{name} = {val!r}; must be finite")
            arr[:, idx] = v.T

    def set_fixed(self, indices, fixed=True):
        """Mark particles fixed (prescribed motion: they keep their velocity and spin) or free."""
        self._P.fixed[self._internal(indices)] = 1 if fixed else 0

    def _internal(self, indices) -> np.ndarray:
        """Internal indices of the user's particle ``indices`` (checked)."""
        idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        n = self._P.radius.shape[0]
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise ValueError(f"particle indices out of range 0..{n - 1}")
        return self._rank[idx]

    # ------------------------------------------------------------------ bonds
    def activate_bonds(self, f_ac=0.05, walls=()) -> dict:
        """Bond every pair with gap h < f_ac (r_i + r_j), and every particle whose gap to one of
        ``walls`` is below 2 f_ac r_p. Once only; bonds are never re-formed.

        Returns
        -------
        dict {"particle": n_particle_bonds, "wall": n_wall_bonds}
        """
        if self._bonded:
            raise ValueError("activate_bonds called twice; bonds are activated once only")
        f = float(f_ac)
        if not (math.isfinite(f) and f >= 0.0):
            raise ValueError(f"f_ac = {f_ac!r}; must be a finite number >= 0")
        walls = tuple(int(w) for w in walls)
        for w in walls:
            if not 0 <= w < self.n_walls:
                raise ValueError(f"walls contains {w}; allowed 0..{self.n_walls - 1}")
            if not self._W.active[w]:
                raise ValueError(f"walls contains {w}, which is inactive")
        P = self._P
        with numba_threads(self._threads):
            bi, bj, bw, rb, l0, npb = find_bonds(P.pos, P.radius, self._W.point,
                                                 self._W.normal, walls, f)
        B = make_bonds(P.radius.shape[0], self._bond_params, P.mass, P.radius, bi, bj, bw, rb,
                       l0, npb, self._nch)
        old_B, old_n = self._B, self._n_particle_bonds
        self._B, self._n_particle_bonds = B, npb
        try:
            self._update_dt()
        except ValueError:
            self._B, self._n_particle_bonds = old_B, old_n
            raise
        # the user's bond order: particle bonds by (lower, higher) user index, then wall bonds
        # by their wall's place in ``walls`` and the user index
        ui = self._order[bi]
        uj = self._order[np.maximum(bj, 0)]
        lo_u, hi_u = np.minimum(ui[:npb], uj[:npb]), np.maximum(ui[:npb], uj[:npb])
        place = {w: k for k, w in reversed(list(enumerate(walls)))}
        wplace = np.array([place[int(w)] for w in bw[npb:]], dtype=np.int64)
        self._bview = np.concatenate([np.lexsort((hi_u, lo_u)),
                                      npb + np.lexsort((ui[npb:], wplace))]).astype(np.int64)
        self._damped = int(bool(np.any(B.c_n > 0) or np.any(B.c_t > 0)))
        self._bonded = True
        self._forces_valid = False
        return {"particle": int(npb), "wall": int(bi.shape[0] - npb)}

    def __deepcopy__(self, memo):
        """An independent copy (the bond constants and history stay views of one array each, as
        the kernel needs)."""
        import copy

        from .bonds import rebind_views

        new = self.__class__.__new__(self.__class__)
        memo[id(self)] = new
        for k, v in self.__dict__.items():
            setattr(new, k, copy.deepcopy(v, memo))
        new._B = rebind_views(new._B)
        return new

    def __setstate__(self, state):
        """Unpickling: the bond constants and history made views of one array again."""
        from .bonds import rebind_views

        self.__dict__.update(state)
        self._B = rebind_views(self._B)

    def bond_limits(self, sigma_max=None, tau_max=None):
        """Per-bond stress limits (Pa), arrays of length n_bonds (or scalars), after activation."""
        self._require_bonds("bond_limits")
        nb = self.n_bonds
        v = self._bview
        if sigma_max is not None:
            self._B.sigma_max[v] = _positive_array("sigma_max", sigma_max, nb)
        if tau_max is not None:
            self._B.tau_max[v] = _positive_array("tau_max", tau_max, nb)
        self._forces_valid = False

    def bond_stiffness(self, k_n=None, k_t=None):
        """Per-bond stiffnesses per unit area (N/m3), arrays of length n_bonds or scalars."""
        self._require_bonds("bond_stiffness")
        nb = self.n_bonds
        B = self._B
        v = self._bview
        old = B.k_n.copy(), B.k_t.copy()
        if k_n is not None:
            B.k_n[v] = _positive_array("k_n", k_n, nb)
        if k_t is not None:
            B.k_t[v] = _positive_array("k_t", k_t, nb)
        try:
            self._update_dt()
        except ValueError:
            B.k_n[:], B.k_t[:] = old
            raise
        c_n, c_t = damping_coefficients(self._bond_params, B.k_n, B.k_t, B.radius, self._P.mass,
                                        B.i, B.j)
        B.c_n[:] = c_n
        B.c_t[:] = c_t
        bond_constants(B, self._P.radius)
        self._damped = int(bool(np.any(B.c_n > 0) or np.any(B.c_t > 0)))
        self._forces_valid = False

    def _require_bonds(self, what):
        if not self._bonded:
            raise ValueError(f"{what} before activate_bonds; there are no bonds yet")

    def bonds(self) -> BondView:
        """Copies of the bond arrays (see :class:`BondView`), in user particle indices with
        i < j, particle bonds sorted by (i, j), then the wall bonds."""
        B = self._B
        v = self._bview
        npb = self._n_particle_bonds
        ui = self._order[B.i]
        uj = np.where(B.j >= 0, self._order[np.maximum(B.j, 0)], -1)
        lo = ui.copy()
        lo[:npb] = np.minimum(ui[:npb], uj[:npb])
        uj[:npb] = np.maximum(ui[:npb], uj[:npb])
        n_f, s_f = self._bond_forces()
        return BondView(lo[v], uj[v], B.wall.astype(np.int64)[v], B.intact.astype(bool)[v],
                        B.mode.astype(np.int64)[v], B.break_time[v], B.break_pos.T[v], n_f[v],
                        s_f[v], B.radius[v], B.k_n[v], B.k_t[v], B.sigma_max[v], B.tau_max[v])

    def _bond_lengths(self) -> np.ndarray:
        """Current centre distance of each bond (distance to the plane for wall bonds), m."""
        B, P, W = self._B, self._P, self._W
        npb = self._n_particle_bonds
        d = np.empty(B.i.shape[0])
        d[:npb] = np.linalg.norm(P.pos[:, B.j[:npb]] - P.pos[:, B.i[:npb]], axis=0)
        if B.i.shape[0] > npb:
            wi = B.i[npb:]
            ww = B.wall[npb:]
            d[npb:] = ((P.pos[:, wi] - W.point[:, ww]) * W.normal[:, ww]).sum(axis=0)
        return d

    def _bond_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Elastic normal force K_n A (d - d_0) (tension > 0) and |K_t A s_t| of each bond at
        the last evaluation, N (0 for broken bonds and for bonds to inactive walls)."""
        B = self._B
        live = B.intact.astype(bool)
        live[self._n_particle_bonds:] &= self._W.active[B.wall[self._n_particle_bonds:]] > 0
        n_f = np.where(live, B.kna * (self._bond_lengths() - B.length0), 0.0)
        s_f = np.where(live, B.kta * np.sqrt((B.s_t**2).sum(axis=0)), 0.0)
        return n_f, s_f

    # ------------------------------------------------------------------ stepping
    def _evaluate(self):
        """Re-evaluate forces at the current state without advancing time.

        A contact that exists at this point (initial overlap, a wall moved into the sample)
        starts on the loading branch; the work of that jump is not physical work, so the
        dissipation counters are left unchanged by a re-evaluation.
        """
        with numba_threads(self._threads):
            self._evaluate_here()

    def _evaluate_here(self):
        P = self._P
        e = P.pos - P.x_ref
        if np.isfinite(e).all() and float((e * e).sum(axis=0).max()) > (0.5 * self._skin) ** 2:
            self._rebuild()  # the state was left mid-step by an error: the list may be stale
        self._acc[A.A_PHASE] = 0.0
        keep = self._acc[[A.A_HYST, A.A_FRICTION]].copy()
        ch_acc = np.zeros((self._nch, N_CH_ACC))
        wall_ch = np.zeros((self._nch, self.n_walls, 6))
        nan, _, _ = evaluate(self._P, self._C, self._B, self._W, self._params(), 0.0, False,
                             False, self._acc[A.A_TIME], self._acc, ch_acc, wall_ch)
        self._acc[[A.A_HYST, A.A_FRICTION]] = keep
        self._forces_valid = True
        if nan:
            raise_for_flags(Flag.NAN, self.step_count, self.time)

    def _rebuild(self):
        P = self._P
        self._C = build_contacts(P.pos, P.radius, self._skin, self._C, self._nch)
        P.x_ref[:] = P.pos
        self._acc[A.A_DRIFTS] = 0.0

    def step(self, n=1):
        """Advance ``n`` steps. Raises a :class:`DEMError` subclass on NaN, lost particle or
        instability (the state is left at the step where it happened; after a NaN or an
        instability the positions may be one drift further)."""
        if not (isinstance(n, int | np.integer) and n >= 0):
            raise ValueError(f"n = {n!r}; must be an integer >= 0")
        with numba_threads(self._threads):
            if not self._forces_valid:
                self._evaluate_here()
            self._step_here(n, self._params())

    def _step_here(self, n, prm):
        done = 0
        while done < n:
            flag, k = run_steps(self._P, self._C, self._B, self._W, prm, self._acc, n - done,
                                self._nch)
            done += k
            if flag == F_REBUILD:
                self._rebuild()
                continue
            if flag:
                self._acc[A.A_PHASE] = 0.0
                self._forces_valid = False
                raise_for_flags(flag, self.step_count, self.time)

    def run(self, n_steps, every=1) -> Iterator[Snapshot]:
        """Generator: advance ``n_steps`` steps, yielding a :class:`Snapshot` every ``every``
        steps (and after the last one)."""
        if not (isinstance(every, int | np.integer) and every >= 1):
            raise ValueError(f"every = {every!r}; must be an integer >= 1")
        if not (isinstance(n_steps, int | np.integer) and n_steps >= 0):
            raise ValueError(f"n_steps = {n_steps!r}; must be an integer >= 0")
        done = 0
        while done < n_steps:
            k = min(every, n_steps - done)
            self.step(k)
            done += k
            yield self.snapshot()

    # ------------------------------------------------------------------ observables
    def snapshot(self) -> Snapshot:
        """The current :class:`Snapshot`."""
        if not self._forces_valid:
            self._evaluate()
        intact = int(self._B.intact.sum())
        return Snapshot(self.step_count, self.time, self._W.force.T.copy(),
                        self._W.disp.T.copy(), intact, int(round(self._acc[A.A_BROKEN_T])),
                        int(round(self._acc[A.A_BROKEN_S])), self.energies())

    def wall_force(self, i) -> np.ndarray:
        """Force (3,) N exerted by the particles on wall ``i`` at the last evaluation."""
        if not self._forces_valid:
            self._evaluate()
        return self._W.force[:, i].copy()

    def wall_moment(self, i) -> np.ndarray:
        """Moment (3,) N m exerted by the particles on wall ``i`` about its current point."""
        if not self._forces_valid:
            self._evaluate()
        return self._W.moment[:, i].copy()

    def wall_displacement(self, i) -> np.ndarray:
        """Displacement (3,) m of wall ``i`` since the start."""
        return self._W.disp[:, i].copy()

    def wall_point(self, i) -> np.ndarray:
        """Current point (3,) m of wall ``i``."""
        return self._W.point[:, i].copy()

    def particle_forces(self) -> np.ndarray:
        """Total force (N, 3) N on each particle at the last evaluation (incl. gravity)."""
        if not self._forces_valid:
            self._evaluate()
        return self._P.force[:, self._rank].T.copy()

    def particle_torques(self) -> np.ndarray:
        """Total torque (N, 3) N m on each particle at the last evaluation."""
        if not self._forces_valid:
            self._evaluate()
        return self._P.torque[:, self._rank].T.copy()

    def group_force(self, group) -> np.ndarray:
        """Sum (3,) N of the forces on the particles whose group label is ``group``."""
        return self.particle_forces()[self._group == group].sum(axis=0)

    def energies(self) -> dict:
        """Energy bookkeeping, J.

        Stored: ``kinetic`` (translation + rotation, all particles), ``bond_elastic`` (intact
        bonds), ``contact_elastic`` (recoverable energy of the contact springs, F_n²/2K_nu +
        |F_t|²/2K_t). Dissipated (cumulative): ``hysteresis``, ``friction`` (sliding and
        rolling), ``damping``
        (Cundall), ``bond_viscous``; ``bond_released``: elastic energy of bonds when they broke.
        Work done on the particles (cumulative): ``work_walls``, ``work_gravity``,
        ``work_driven`` (by fixed particles), ``work_residual`` (by residual cohesion
        bridges). ``balance`` = stored + dissipated + released - work, constant up to the
        integration error.
        """
        if not self._forces_valid:
            self._evaluate()
        kin, ec, eb = stored_energies(self._P, self._C, self._B, self._W, self._inertia,
                                      self._contact.restitution**2,
                                      self._contact.tangential_ratio,
                                      int(self._bond_params.moments), self._n_particle_bonds)
        acc = self._acc
        out = {
            "kinetic": kin,
            "bond_elastic": eb,
            "contact_elastic": ec,
            "hysteresis": float(acc[A.A_HYST]),
            "friction": float(acc[A.A_FRICTION]),
            "damping": float(acc[A.A_DAMPING]),
            "bond_viscous": float(acc[A.A_BOND_VISCOUS]),
            "bond_released": float(acc[A.A_BOND_RELEASED]),
            "work_walls": float(acc[A.A_WORK_WALLS]),
            "work_gravity": float(acc[A.A_WORK_GRAVITY]),
            "work_driven": float(acc[A.A_WORK_DRIVEN]),
            "work_residual": float(acc[A.A_WORK_RESIDUAL]),
        }
        out["balance"] = (kin + eb + ec + out["hysteresis"] + out["friction"] + out["damping"]
                          + out["bond_viscous"] + out["bond_released"] - out["work_walls"]
                          - out["work_gravity"] - out["work_driven"] - out["work_residual"])
        return out
