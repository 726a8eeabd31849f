"""The tensile test: pull a prepared sample, record the curve, compute the responses.

``run_tensile_test(params, config, seed[, effects=...]) -> TensileResult``; in two stages,
``prepare_sample`` (re-equilibration, bonding, release) and ``pull_sample`` (the pull, on a deep
copy, so that one prepared sample serves several pulls -- e.g. effects that act after bonding).

The pull speed rule (:func:`pull_speed`). Quasi-static loading means that the loading time is
many elastic-wave transits of the bar. In tension only the bonds carry load, so the bar's wave
speed is about that of a chain of spheres joined by bond springs,
c = d sqrt(k_n A_b / m) = sqrt(3 NS r / (4 rho)) (r the mean radius, A_b = pi r^2 / 4), and the
strain at failure is about the bond's breaking stretch over its length, eps_f = NSL / (NS d).
The grip speed v = eps_f c / transits loads the bar to eps_f in ``transits`` transit times,
whatever the parameters: soft, strong bonds (NS = 1e8, NSL = 1000 kPa) stretch far and are
pulled fast, stiff, weak ones slowly, and every run costs about the same number of steps
(~ transits L / (c dt)). The speed is constant within a run. ``Pull.transits`` is shown to be
converged by studies/convergence_tensile.py (halving the speed changes F_max by < 2 %).

Force and displacement: the tension on the moving grip (N, the minus x-force the particles
exert on it) against its displacement (mm) since the release.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from reference_dem.errors import LostParticleError, NaNError, UnstableError

from .config import TensileConfig, get_config
from .frames import frame_from_simulation
from .packing import MM, PackingCache, _check_seed
from .preparation import (
    FIXED_GRIP,
    MOVING_GRIP,
    MicroParams,
    prepare,
    set_local_damping,
)
from .responses import curve_responses

TENSILE_VERSION = "6"
"""Bumped whenever the test's numbers can change (with PACKING_VERSION and the engine's). 5: the
contact pairs are evaluated by the vectorised kernel (reference_dem/contact_block.py), the same
laws rounded differently, so every curve moves as with another rounding (session 21). 6: a bond
whose history turns by a large angle in one step is evaluated by the scalar bond law instead of
the vectorised one (the same law rounded differently, where it happens; session 22)."""

PULL_RETRIES = 2
"""Times a pull that goes numerically unstable is started again from the prepared sample with the
time step halved: :class:`reference_dem.errors.UnstableError` (a particle moved more than half
the Verlet skin in one step), :class:`~reference_dem.errors.NaNError`, or a
:class:`~reference_dem.errors.LostParticleError` while the bar still carries load (after the
rupture an ejected particle ends the test instead, see :func:`_pull`) -- each says "reduce
dt". The step factor C = ``Preparation.dt_safety`` (0.5) was
checked at the corners of the quick preset and the middle of the standard one; a standard run
with soft contacts and soft, strong bonds (YM 21 MPa, NS 1.7e8 N/m^3, NSL 926 kPa, Weibull cov
0.62) went unstable after its peak at C = 0.5 and 0.4 and ran to rupture at 0.25. Only runs that
would have failed take the retry, so every finished run keeps its numbers; the record's meta
says when one was needed (``unstable_retries``, ``dt_safety_pull``)."""


class Breaks(NamedTuple):
    """Broken bonds of a run.

    Attributes
    ----------
    time : ndarray (n,)
        Break time since the start of the pull (s).
    displacement : ndarray (n,)
        Grip displacement at the break (mm).
    position : ndarray (n, 3)
        Where the bond broke (mm).
    mode : ndarray (n,) int
        1 tension, 2 shear.
    grip : ndarray (n,) bool
        True for particle--grip bonds.
    """

    time: np.ndarray
    displacement: np.ndarray
    position: np.ndarray
    mode: np.ndarray
    grip: np.ndarray

    def counts(self) -> dict:
        return {"tension": int(np.sum(self.mode == 1)), "shear": int(np.sum(self.mode == 2)),
                "grip": int(np.sum(self.grip))}


class TensileResult(NamedTuple):
    """Result of :func:`run_tensile_test`.

    Attributes
    ----------
    curve : ndarray (n, 2)
        Grip displacement (mm), force (N, tension positive).
    responses : dict
        ``F_max`` (N), ``energy`` (J), ``stiffness`` (N/mm) by :func:`.responses.curve_responses`.
    breaks : Breaks
    meta : dict
        JSON-able: speed, time step, steps, particles, bonds, fracture position, energies, ...
    frames : tuple of Frame
        The sample at the peak and at the end (for pictures and VTK).
    """

    curve: np.ndarray
    responses: dict
    breaks: Breaks
    meta: dict
    frames: tuple = ()


def wave_speed(micro: MicroParams, config: TensileConfig) -> float:
    """Bond-chain wave speed sqrt(3 NS r / (4 rho)) (m/s) -- see the module docstring."""
    r = config.sizes.mean_radius * MM
    return math.sqrt(3.0 * micro.k_n * r / (4.0 * config.preparation.density))


def failure_strain(micro: MicroParams, config: TensileConfig) -> float:
    """Estimated strain at failure NSL / (NS d)."""
    return micro.sigma_max / (micro.k_n * 2.0 * config.sizes.mean_radius * MM)


def pull_speed(micro: MicroParams, config: TensileConfig) -> float:
    """Grip speed (m/s) loading the bar to the estimated failure strain in ``transits`` transits."""
    return failure_strain(micro, config) * wave_speed(micro, config) / config.pull.transits


def _tension(snap) -> tuple[float, float]:
    """(tension on the moving grip, tension on the fixed grip) in N from a snapshot."""
    wf = np.asarray(snap.wall_force)
    return float(-wf[MOVING_GRIP, 0]), float(wf[FIXED_GRIP, 0])


class PreparedSample(NamedTuple):
    """A bonded, released sample (:func:`prepare_sample`) and what it was prepared with.

    ``config``, ``micro``, ``bond`` and ``contact`` are after the effects' pre-preparation hooks;
    ``base_config`` and ``params`` (paper units) as given.
    """

    prepared: object  # reference_dem.tensile.preparation.Prepared
    config: TensileConfig
    micro: MicroParams
    bond: object  # reference_dem.BondParams
    seed: int
    params: dict
    base_config: TensileConfig
    contact: object  # reference_dem.ContactParams


def prepare_sample(params: Mapping[str, float], config: str | TensileConfig = "quick",
                   seed: int = 0, effects: Sequence = (), *,
                   cache: PackingCache | None = None) -> PreparedSample:
    """Prepare the sample of ``seed`` for ``params`` with the effects' pre-preparation hooks
    (``adjust_config``, ``adjust_micro``, ``adjust_bond_params``; :mod:`reference_dem.effects`)."""
    from reference_dem.effects.run import effective_setup

    seed = _check_seed(seed)
    base = get_config(config)
    setup = effective_setup(params, base, effects)
    prepared = prepare(setup.config, setup.micro, seed, cache, bond=setup.bond,
                       contact=setup.contact)
    return PreparedSample(prepared, setup.config, setup.micro, setup.bond, seed, dict(params),
                          base, setup.contact)


def run_tensile_test(params: Mapping[str, float], config: str | TensileConfig = "quick",
                     seed: int = 0, *, cache: PackingCache | None = None,
                     frames: bool = True, effects: Sequence = (),
                     effect_seed: int = 0) -> TensileResult:
    """Prepare a sample and pull it to rupture.

    Parameters
    ----------
    params : mapping
        ``YM`` (MPa), ``NS`` (N/m^3), ``NSL`` (kPa), ``TS`` (N/m^3), ``TSL`` (kPa).
    config : str or TensileConfig
        ``"quick"``, ``"standard"``, ``"fine"`` or a configuration.
    seed : int
        Fixes the packing (and so the whole run: the DEM itself is deterministic).
    cache : PackingCache, optional
        Where packings are cached (default ``data/packings``).
    frames : bool
        Capture the sample at the peak and at the end.
    effects : sequence of reference_dem.effects.Effect
        Physics the baseline lacks (:func:`reference_dem.effects.make_effect`), applied in
        order: pre-preparation hooks, per-bond limits after the release, the curve transform
        of the recorded curve; the responses are those of the transformed curve.
    effect_seed : int
        Seed of the effects' random stream (with ``seed``), e.g. Weibull bond strengths.
    """
    sample = prepare_sample(params, config, seed, effects, cache=cache)
    return pull_sample(sample, effects, effect_seed=effect_seed, frames=frames, copy=False)


def pull_sample(sample: PreparedSample, effects: Sequence = (), *, effect_seed: int = 0,
                frames: bool = True, copy: bool = True) -> TensileResult:
    """Pull a prepared sample (a deep copy unless ``copy=False``) with ``effects``.

    A pull that goes unstable is started again from the prepared state with half the time step,
    up to :data:`PULL_RETRIES` times (the result's meta then has ``unstable_retries``); with
    ``copy=False`` the sample's own simulation is the one pulled unless a retry was needed.

    ``effects`` must be the ones the sample was prepared with, up to effects that act after
    bonding only (bond limits, curve transforms): one prepared sample serves those.
    """
    import copy as _copy

    from reference_dem.effects.run import (
        apply_bond_limits,
        check_effects,
        effect_rng,
        effective_setup,
    )

    effects = check_effects(effects)
    if tuple(effective_setup(sample.params, sample.base_config, effects)) != (
            sample.config, sample.micro, sample.bond, sample.contact):
        raise ValueError("effects change the preparation of this sample (configuration, "
                         "micro-parameters or bond parameters): prepare it with them")
    prepared = sample.prepared
    if copy:
        prepared = prepared._replace(sim=_copy.deepcopy(prepared.sim))
    n_limits = apply_bond_limits(prepared.sim, effects, effect_rng(sample.seed, effect_seed))
    c0, dt0 = prepared.sim.dt_safety, prepared.sim.dt
    # the pull consumes its sample: a retry starts again from a copy taken before the first try
    backup = _copy.deepcopy(prepared.sim)
    t_all = time.perf_counter()
    unstable = None
    for attempt in range(PULL_RETRIES + 1):
        this = prepared
        if attempt:
            this = prepared._replace(sim=_copy.deepcopy(backup) if attempt < PULL_RETRIES
                                     else backup)
            this.sim.set_dt_safety(c0 * 0.5**attempt)
            if not this.sim.dt < dt0:  # a fixed requested dt: the same pull again would fail
                raise unstable
        try:
            r = _pull(this, sample.micro, sample.config, sample.seed, frames)
            break
        except (UnstableError, NaNError, LostParticleError) as exc:
            if attempt == PULL_RETRIES:
                raise
            unstable = exc
    if attempt:
        r = r._replace(meta={**r.meta, "unstable_retries": attempt,
                             "unstable_error": f"{type(unstable).__name__}: {unstable}",
                             "dt_safety_pull": c0 * 0.5**attempt,
                             "pull_seconds_all_tries": round(time.perf_counter() - t_all, 3)})
    curve = r.curve
    for e in effects:
        curve = e.transform_curve(curve)
    if curve is r.curve:
        resp = r.responses
    else:
        resp = curve_responses(curve).as_dict()
    meta = r.meta
    if effects:
        meta = {**meta, "effects": [e.settings() for e in effects],
                "effect_seed": int(effect_seed), "bond_limit_effects": n_limits,
                "sample_responses": dict(r.responses)}
    return TensileResult(curve, resp, r.breaks, meta, r.frames)


def _pull(prepared, micro: MicroParams, config: TensileConfig, seed: int,
          frames: bool) -> TensileResult:
    """Pull ``prepared`` to rupture (the tensile test proper, see the module docstring)."""
    sim = prepared.sim
    pull = config.pull
    set_local_damping(sim, pull.damping)
    length = prepared.meta["length_m"]
    v = pull_speed(micro, config)
    eps_f = failure_strain(micro, config)
    u_est = eps_f * length
    t_est = u_est / v
    dt = float(sim.dt)
    every = max(1, int(round(t_est / dt / pull.points)))
    travel = min(pull.max_strain * eps_f, pull.max_travel) * length
    max_steps = int(math.ceil(travel / v / dt))
    t0, step0 = float(sim.time), int(sim.step_count)
    x0 = float(sim.wall_displacement(MOVING_GRIP)[0])
    t_ramp = pull.ramp * length / wave_speed(micro, config)
    max_steps += int(math.ceil(0.5 * t_ramp / dt))  # the ramp loses half its duration
    t_wall = time.perf_counter()

    e_start = sim.energies()
    rows = [(0.0, *_tension_now(sim))]
    times = [0.0]
    peak, peak_frame, below, stopped = -np.inf, None, 0, "max_strain"
    energies = []
    sim.set_wall(MOVING_GRIP, velocity=(_ramped(v, 0.5 * every * dt, t_ramp), 0.0, 0.0))
    fine_every = max(1, every // pull.drop_refine)
    u_armed = pull.detect_from * u_est / MM  # mm: the break detection's arming travel
    interval, done = every, 0
    try:
        while done < max_steps:
            k = min(interval, max_steps - done)
            sim.step(k)
            done += k
            snap = sim.snapshot()
            f_move, f_fix = _tension(snap)
            u = (float(np.asarray(snap.wall_displacement)[MOVING_GRIP, 0]) - x0) / MM
            # the next interval: fine while the force is down from its peak (Pull.drop_fraction)
            dropping = u >= u_armed and f_move < pull.drop_fraction * peak
            interval = fine_every if dropping else every
            # velocity for the next interval: the ramp evaluated at the interval's midpoint
            t_next = float(snap.time) - t0 + 0.5 * interval * dt
            sim.set_wall(MOVING_GRIP, velocity=(_ramped(v, t_next, t_ramp), 0.0, 0.0))
            rows.append((u, f_move, f_fix))
            times.append(float(snap.time) - t0)
            if f_move > peak:
                peak = f_move
                below = 0
                if frames:
                    label = f"peak: {f_move:.3g} N at {u:.3g} mm"
                    peak_frame = frame_from_simulation(sim, label=label, keep=prepared.keep)
            elif u >= u_armed and f_move < pull.stop_fraction * peak:
                below += 1
                if below >= pull.stop_points:
                    stopped = "rupture"
                    break
            else:
                below = 0
            energies.append(dict(snap.energies))
    except LostParticleError:
        # After rupture the broken halves recoil; with soft, strong bonds (e.g. NS 1e8 N/m^3,
        # NSL 1000 kPa: bonds stretch by about a diameter before they break) a recoiling particle
        # can leave the domain. Once the force has fallen below half its peak that ends the test
        # as a rupture; earlier it is a failed run.
        if not (np.isfinite(peak) and rows[-1][1] < 0.5 * peak):
            raise
        stopped = "rupture (particle ejected)"
    sim.set_wall(MOVING_GRIP, velocity=(0.0, 0.0, 0.0))
    data = np.array(rows, dtype=float)
    curve = data[:, :2].copy()
    resp = curve_responses(curve)
    breaks = _breaks(sim, t0, np.array(times), curve[:, 0])
    end_label = "after rupture" if stopped.startswith("rupture") else "end (no rupture)"
    end_frame = (frame_from_simulation(sim, label=end_label, keep=prepared.keep)
                 if frames else None)
    work = float(np.sum(0.5 * (curve[1:, 1] + curve[:-1, 1]) * np.diff(curve[:, 0]))) * 1e-3
    meta = {
        "version": TENSILE_VERSION,
        "config": config.name,
        "seed": seed,
        "speed_m_s": v,
        "estimated_failure_strain": eps_f,
        "wave_speed_m_s": wave_speed(micro, config),
        "dt_s": dt,
        "record_every": every,
        "pull_steps": int(sim.step_count) - step0,
        "pull_time_s": float(sim.time) - t0,
        "stopped": stopped,
        "failed": bool(resp.failed),
        "u_peak_mm": resp.u_peak,
        "u_failure_mm": resp.u_failure,
        "fixed_grip_peak_N": float(np.max(data[:, 2])),
        "breaks": breaks.counts(),
        "fracture_x_mm": _fracture_x(breaks, curve),
        "external_work_J": work,
        "energies_pull": {k: float(x) - e_start[k] for k, x in
                          (energies[-1] if energies else e_start).items()},
        "notes": resp.notes,
        **prepared.meta,
        "pull_seconds": round(time.perf_counter() - t_wall, 3),
    }
    meta["wall_seconds"] = round(meta["pull_seconds"] + prepared.meta["preparation_seconds"], 3)
    kept = tuple(f for f in (peak_frame, end_frame) if f is not None)
    return TensileResult(curve, resp.as_dict(), breaks, meta, kept)


def _ramped(v: float, t: float, t_ramp: float) -> float:
    return v if t >= t_ramp else v * t / t_ramp


def _tension_now(sim) -> tuple[float, float]:
    return float(-sim.wall_force(MOVING_GRIP)[0]), float(sim.wall_force(FIXED_GRIP)[0])


def _breaks(sim, t0: float, times: np.ndarray, disp: np.ndarray) -> Breaks:
    """Broken bonds since ``t0``; displacement at the break interpolated in the record."""
    b = sim.bonds()
    broken = ~np.asarray(b.intact, dtype=bool)
    bt = np.asarray(b.break_time, dtype=float)[broken]
    during = bt >= t0  # bonds lost during release are not part of the test
    sel = np.flatnonzero(broken)[during]
    t = np.asarray(b.break_time, dtype=float)[sel] - t0
    return Breaks(time=t, displacement=np.interp(t, times, disp),
                  position=np.asarray(b.break_position, dtype=float)[sel] / MM,
                  mode=np.asarray(b.mode, dtype=np.int64)[sel],
                  grip=np.asarray(b.j, dtype=np.int64)[sel] < 0)


def _fracture_x(breaks: Breaks, curve: np.ndarray) -> float | None:
    """Median x (mm) of the bonds broken after the peak: where the fracture ran.

    The grip force can peak after the last bond broke (the unloading wave from the crack takes
    a while to reach the grip): then the crack is the last burst before the peak, the bonds
    broken since the force last rose through 0.9 F_max. None when no bond broke there either
    (a record that never failed). Runs with a bond broken after the peak (all but ~2 in 1,000
    quick runs) get the same value as under the first rule alone, so the fallback did not bump
    the run version: a stored run from before it may hold None where a new one holds a value.
    """
    if breaks.displacement.size == 0 or curve.shape[0] == 0:
        return None
    i_peak = int(np.argmax(curve[:, 1]))
    u_peak, f_peak = float(curve[i_peak, 0]), float(curve[i_peak, 1])
    after = breaks.displacement >= u_peak
    if not after.any():
        below = np.flatnonzero(curve[: i_peak + 1, 1] < 0.9 * f_peak)
        u_rise = float(curve[below[-1], 0]) if below.size else 0.0
        after = breaks.displacement >= u_rise
        if not after.any():
            return None
    return float(np.median(breaks.position[after, 0]))
