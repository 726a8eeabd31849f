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

Interim composition: until the tensile test takes ``effects=`` itself, the stages call the
tensile engineer's own code so that nothing of the preparation or the pull is repeated here:
:func:`prepare_sample` calls :func:`reference_dem.tensile.preparation.prepare` (with the bond
parameters of ``adjust_bond_params`` substituted for the engine's ``BondParams`` during the
call), and :func:`pull_sample` calls :func:`reference_dem.tensile.test.run_tensile_test` with
its ``prepare`` substituted by one that hands over a deep copy of the prepared sample with the
bond limits applied. Both substitutions last for the call only (not thread-safe).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping, Sequence
from contextlib import contextmanager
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
    params: dict  # the paper-unit parameters (YM MPa, NS, NSL kPa, TS, TSL kPa)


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
    import reference_dem
    from reference_dem.tensile.packing import _check_seed
    from reference_dem.tensile.preparation import prepare

    seed = _check_seed(seed)
    effects = _check_effects(effects)
    cfg, micro, bond = effective_setup(params, config, effects)

    def bond_params(**kw):
        b = reference_dem.params.BondParams(**kw)
        for e in effects:
            b = e.adjust_bond_params(b)
        return b

    with _substitute(reference_dem, "BondParams", bond_params):
        prepared = prepare(cfg, micro, seed, cache)
    return PreparedSample(prepared, cfg, micro, bond, seed, dict(params))


@contextmanager
def _substitute(owner, name, value):
    old = getattr(owner, name)
    setattr(owner, name, value)
    try:
        yield
    finally:
        setattr(owner, name, old)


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
                effect_seed: int = 0, frames: bool = False) -> EffectRun:
    """Pull a deep copy of a prepared sample with the post-activation hooks applied."""
    from reference_dem.tensile import test as tensile_test
    from reference_dem.tensile.preparation import micro_params
    from reference_dem.tensile.responses import curve_responses

    effects = _check_effects(effects)
    if micro_params(sample.params) != sample.micro:
        raise ValueError("an effect changed the micro-parameters; the tensile test needs its "
                         "effects hook for that")
    counted = {}

    def prepared_copy(config, micro, seed, cache=None):
        p = sample.prepared
        sim = copy.deepcopy(p.sim)
        counted["n"] = apply_bond_limits(sim, effects, effect_rng(sample.seed, effect_seed))
        return p._replace(sim=sim)

    with _substitute(tensile_test, "prepare", prepared_copy):
        r = tensile_test.run_tensile_test(sample.params, sample.config, sample.seed,
                                          frames=frames)
    curve = r.curve
    for e in effects:
        curve = e.transform_curve(curve)
    resp = curve_responses(curve).as_dict() if curve is not r.curve else dict(r.responses)
    meta = {**r.meta, "effects": [e.settings() for e in effects],
            "effect_seed": int(effect_seed), "bond_limit_effects": counted.get("n", 0),
            "sample_responses": dict(r.responses)}
    return EffectRun(curve, resp, meta)


def run_with_effects(params: Mapping[str, float], config="quick", seed: int = 0,
                     effects: Sequence[Effect] = (), *, cache=None,
                     effect_seed: int = 0) -> EffectRun:
    """Prepare and pull one sample with ``effects`` (see the module docstring)."""
    sample = prepare_sample(params, config, seed, effects, cache=cache)
    return pull_sample(sample, effects, effect_seed=effect_seed)
