"""The tensile test with effects: prepare, apply the effects' hooks, pull, transform.

``run_with_effects(params, config, seed, effects)`` is ``run_tensile_test`` with the hooks of
:mod:`.base` called in order: ``adjust_config`` and ``adjust_micro`` before preparation,
``adjust_bond_params`` for the bonds made at activation, ``bond_limits`` right after
preparation (before the pull), ``transform_curve`` on the recorded curve; the responses are
computed on the transformed curve by the same rules as every curve
(:func:`reference_dem.tensile.responses.curve_responses`).

Two stages, so that a study can prepare a sample once and pull it with several effects:
:func:`prepare_sample` (the expensive part: re-equilibration, bonding, release) and
:func:`pull_sample` (which pulls a deep copy, so the prepared sample can be reused). Effects
that act after activation (``bond_limits``, ``transform_curve``) share the baseline's prepared
sample; those that change the configuration, the micro-parameters or the bond parameters get
their own (:func:`preparation_key`).

Interim composition: until the tensile test takes ``effects=`` itself, the stages are composed
here from the tensile building blocks; :func:`_prepare_bonded` repeats the preparation of
:func:`reference_dem.tensile.preparation.prepare` with the bond parameters as an argument, and
:func:`pull_sample` the pull loop of :func:`reference_dem.tensile.test.run_tensile_test` (same
speed rule, recording and stopping rules).
"""

from __future__ import annotations

import copy
import json
import math
import time
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from .base import Effect

EFFECT_STREAM = 0x5EFFEC7
"""Fixed entropy word of the effects' random stream (independent of the packing's)."""


class EffectRun(NamedTuple):
    """Result of :func:`run_with_effects` / :func:`pull_sample`.

    curve : (n, 2) mm, N (transformed); responses : dict (F_max N, energy J, stiffness N/mm);
    meta : JSON-able dict (as the tensile test's, plus ``effects``).
    """

    curve: np.ndarray
    responses: dict
    meta: dict


class PreparedSample(NamedTuple):
    """A bonded, released sample and what it was prepared with."""

    prepared: object  # reference_dem.tensile.preparation.Prepared
    config: object  # TensileConfig after adjust_config
    micro: object  # MicroParams after adjust_micro
    bond: object  # BondParams after adjust_bond_params
    seed: int


def _check_effects(effects) -> tuple[Effect, ...]:
    effects = tuple(effects)
    for k, e in enumerate(effects):
        if not isinstance(e, Effect):
            raise ValueError(f"effects[{k}] is a {type(e).__name__}; need an Effect "
                             "(reference_dem.effects.make_effect)")
    names = [e.name for e in effects]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"effect(s) given twice: {', '.join(dupes)}")
    return effects


def effective_setup(params: Mapping[str, float], config, effects: Sequence[Effect] = ()):
    """(config, micro, bond params) after the pre-preparation hooks, in the order given."""
    from reference_dem import BondParams
    from reference_dem.tensile.config import get_config
    from reference_dem.tensile.preparation import micro_params

    effects = _check_effects(effects)
    config = get_config(config)
    micro = micro_params(params)
    for e in effects:
        config = e.adjust_config(config)
        micro = e.adjust_micro(micro)
    bond = BondParams(k_n=micro.k_n, k_t=micro.k_t, sigma_max=micro.sigma_max,
                      tau_max=micro.tau_max)
    for e in effects:
        bond = e.adjust_bond_params(bond)
    return config, micro, bond


def preparation_key(params, config, seed: int, effects: Sequence[Effect] = ()) -> str:
    """A string that is equal for two runs exactly when they can share a prepared sample."""
    cfg, micro, bond = effective_setup(params, config, effects)
    return json.dumps({"config": cfg.to_dict(), "micro": list(micro), "seed": int(seed),
                       "bond": [bond.k_n, bond.k_t, bond.sigma_max, bond.tau_max,
                                bond.moments, bond.damping]}, sort_keys=True)


def prepare_sample(params: Mapping[str, float], config="quick", seed: int = 0,
                   effects: Sequence[Effect] = (), *, cache=None) -> PreparedSample:
    """Prepare the sample of ``seed`` for ``params`` with the pre-preparation hooks applied."""
    from reference_dem.tensile.packing import _check_seed
    from reference_dem.tensile.preparation import prepare

    seed = _check_seed(seed)
    cfg, micro, bond = effective_setup(params, config, effects)
    default = (bond.damping == 0.0 and bond.moments
               and (bond.k_n, bond.k_t, bond.sigma_max, bond.tau_max)
               == (micro.k_n, micro.k_t, micro.sigma_max, micro.tau_max))
    prepared = (prepare(cfg, micro, seed, cache) if default
                else _prepare_bonded(cfg, micro, bond, seed, cache))
    return PreparedSample(prepared, cfg, micro, bond, seed)


def _prepare_bonded(config, micro, bond, seed, cache):
    """:func:`reference_dem.tensile.preparation.prepare` with given bond parameters."""
    from reference_dem import ContactParams, Simulation, make_particles
    from reference_dem.tensile.packing import PackingCache, carve
    from reference_dem.tensile.preparation import (
        FIXED_GRIP, MOVING_GRIP, SIDE_WALLS, Prepared, compact, mould_walls, servo_grips)

    prep = config.preparation
    cache = cache or PackingCache()
    t0 = time.perf_counter()
    packing, cached = cache.get(config, seed, compact)
    length = float(packing.box[0, 1] - packing.box[0, 0])
    keep = carve(packing.positions, config.geometry, length)
    pos, rad = packing.positions[keep], packing.radii[keep]
    area = float((packing.box[1, 1] - packing.box[1, 0]) * (packing.box[2, 1] - packing.box[2, 0]))
    sim = Simulation(make_particles(pos, rad, prep.density), contact=ContactParams(E=micro.E),
                     bond=bond, walls=mould_walls(packing.box), local_damping=prep.damping)
    equil = servo_grips(sim, prep.prestress * 1e3, area, speed=0.01, chunk=100)
    t_ac = float(sim.time)
    counts = sim.activate_bonds(f_ac=prep.f_ac, walls=(FIXED_GRIP, MOVING_GRIP))
    for w in SIDE_WALLS:
        sim.set_wall(w, active=False)
    release = servo_grips(sim, 0.0, area, speed=0.01, chunk=100,
                          tol=0.02 * prep.prestress * 1e3 / 1e3, move_fixed=False)
    meta = {
        "packing": cache.path(config, seed).name, "packing_cached": cached,
        "n_particles": int(len(rad)), "length_m": length, "t_ac_s": t_ac,
        "prestress_Pa_at_bonding": equil["stress_Pa"],
        "bonds": {k: int(v) for k, v in counts.items()},
        "release_stress_Pa": release["stress_Pa"], "preparation_steps": int(sim.step_count),
        "preparation_seconds": round(time.perf_counter() - t0, 3),
    }
    return Prepared(sim, packing, keep, meta)


def effect_rng(seed: int, effect_seed: int = 0) -> np.random.Generator:
    """The effects' random stream of a run: seeded by the packing seed and ``effect_seed``."""
    return np.random.default_rng([EFFECT_STREAM, int(seed), int(effect_seed)])


def apply_bond_limits(sim, effects: Sequence[Effect], rng: np.random.Generator) -> int:
    """Call each effect's ``bond_limits`` in order and set the limits; returns how many did."""
    n = 0
    for e in effects:
        limits = e.bond_limits(sim, rng)
        if limits is not None:
            sim.bond_limits(sigma_max=limits[0], tau_max=limits[1])
            n += 1
    return n


def pull_sample(sample: PreparedSample, effects: Sequence[Effect] = (), *,
                effect_seed: int = 0) -> EffectRun:
    """Pull a deep copy of a prepared sample with the post-activation hooks applied."""
    from reference_dem.tensile.preparation import MOVING_GRIP, set_local_damping
    from reference_dem.tensile.responses import curve_responses
    from reference_dem.tensile.test import _breaks, _fracture_x, _tension, _tension_now
    from reference_dem.tensile.test import failure_strain, pull_speed

    effects = _check_effects(effects)
    t_wall = time.perf_counter()
    prepared = sample.prepared
    sim = copy.deepcopy(prepared.sim)
    config, micro = sample.config, sample.micro
    n_limits = apply_bond_limits(sim, effects, effect_rng(sample.seed, effect_seed))
    pull = config.pull
    set_local_damping(sim, pull.damping)
    length = prepared.meta["length_m"]
    v = pull_speed(micro, config)
    t_est = failure_strain(micro, config) * length / v
    dt = float(sim.dt)
    every = max(1, int(round(t_est / dt / pull.points)))
    max_steps = int(math.ceil(pull.max_strain * t_est / dt))
    t0, step0 = float(sim.time), int(sim.step_count)
    x0 = float(sim.wall_displacement(MOVING_GRIP)[0])
    sim.set_wall(MOVING_GRIP, velocity=(v, 0.0, 0.0))
    rows = [(0.0, _tension_now(sim)[0])]
    peak, below, stopped = -np.inf, 0, "max_strain"
    for snap in sim.run(max_steps, every=every):
        f = _tension(snap)[0]
        u = (float(np.asarray(snap.wall_displacement)[MOVING_GRIP, 0]) - x0) * 1e3
        rows.append((u, f))
        if f > peak:
            peak, below = f, 0
        elif f < pull.stop_fraction * peak:
            below += 1
            if below >= pull.stop_points:
                stopped = "rupture"
                break
        else:
            below = 0
    sim.set_wall(MOVING_GRIP, velocity=(0.0, 0.0, 0.0))
    raw = np.array(rows, dtype=float)
    curve = raw
    for e in effects:
        curve = e.transform_curve(curve)
    resp = curve_responses(curve)
    breaks = _breaks(sim, t0, v, x0)
    raw_resp = curve_responses(raw)
    meta = {
        "config": config.name, "seed": sample.seed, "effect_seed": int(effect_seed),
        "effects": [e.settings() for e in effects], "bond_limit_effects": n_limits,
        "speed_m_s": v, "dt_s": dt, "record_every": every,
        "pull_steps": int(sim.step_count) - step0, "stopped": stopped,
        "failed": bool(resp.failed), "u_peak_mm": resp.u_peak,
        "sample_u_peak_mm": raw_resp.u_peak, "breaks": breaks.counts(),
        "fracture_x_mm": _fracture_x(breaks, raw_resp.u_peak),
        "energies_end": {k: float(x) for k, x in sim.energies().items()},
        **prepared.meta,
        "pull_seconds": round(time.perf_counter() - t_wall, 3),
    }
    return EffectRun(curve, resp.as_dict(), meta)


def run_with_effects(params: Mapping[str, float], config="quick", seed: int = 0,
                     effects: Sequence[Effect] = (), *, cache=None,
                     effect_seed: int = 0) -> EffectRun:
    """Prepare and pull one sample with ``effects`` (see the module docstring)."""
    sample = prepare_sample(params, config, seed, effects, cache=cache)
    return pull_sample(sample, effects, effect_seed=effect_seed)
