"""The tensile test with effects: the hooks' order, the effects' random stream.

The tensile test itself takes the effects (``run_tensile_test(..., effects=...)``, and its two
stages :func:`reference_dem.tensile.test.prepare_sample` / ``pull_sample``); this module holds
what the stages share: the order of the hooks of :mod:`.base` -- ``adjust_config`` and
``adjust_micro`` before preparation, ``adjust_bond_params`` for the bonds made at activation
(:func:`effective_setup`), ``bond_limits`` right after preparation, before the pull
(:func:`apply_bond_limits`), ``transform_curve`` on the recorded curve -- the key that says when two
runs can share a prepared sample (:func:`preparation_key`), and the effects' random stream
(:func:`effect_rng`). The responses are computed on the transformed curve by the same rules as
every curve (:func:`reference_dem.tensile.responses.curve_responses`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from .base import Effect

EFFECT_STREAM = 0x5EFFEC7
"""Fixed entropy word of the effects' random stream (independent of the packing's)."""


def check_effects(effects) -> tuple[Effect, ...]:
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


class Setup(NamedTuple):
    """What a run is prepared with, after the effects' pre-preparation hooks."""

    config: object  # TensileConfig
    micro: object  # MicroParams
    bond: object  # reference_dem.BondParams
    contact: object  # reference_dem.ContactParams


def effective_setup(params: Mapping[str, float], config, effects: Sequence[Effect] = ()) -> Setup:
    """(config, micro, bond params, contact params) after the pre-preparation hooks, in the
    order given."""
    from reference_dem import BondParams, ContactParams
    from reference_dem.tensile.config import get_config
    from reference_dem.tensile.preparation import micro_params

    effects = check_effects(effects)
    config = get_config(config)
    micro = micro_params(params)
    for e in effects:
        config = e.adjust_config(config)
        micro = e.adjust_micro(micro)
    bond = BondParams(k_n=micro.k_n, k_t=micro.k_t, sigma_max=micro.sigma_max,
                      tau_max=micro.tau_max)
    contact = ContactParams(E=micro.E)
    for e in effects:
        bond = e.adjust_bond_params(bond)
        contact = e.adjust_contact_params(contact)
    return Setup(config, micro, bond, contact)


def preparation_key(params, config, seed: int, effects: Sequence[Effect] = ()) -> str:
    """A string that is equal for two runs exactly when they can share a prepared sample."""
    from dataclasses import asdict

    s = effective_setup(params, config, effects)
    return json.dumps({"config": s.config.to_dict(), "micro": list(s.micro), "seed": int(seed),
                       "bond": asdict(s.bond), "contact": asdict(s.contact)}, sort_keys=True)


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


def run_with_effects(params: Mapping[str, float], config="quick", seed: int = 0,
                     effects: Sequence[Effect] = (), *, cache=None, effect_seed: int = 0,
                     frames: bool = False):
    """``run_tensile_test`` with ``effects`` (kept for callers of the effects package)."""
    from reference_dem.tensile.test import run_tensile_test

    return run_tensile_test(params, config, seed, cache=cache, frames=frames,
                            effects=effects, effect_seed=effect_seed)


def prepare_sample(*args, **kwargs):
    """:func:`reference_dem.tensile.test.prepare_sample` (kept importable from here)."""
    from reference_dem.tensile.test import prepare_sample as _prepare

    return _prepare(*args, **kwargs)


def pull_sample(*args, **kwargs):
    """:func:`reference_dem.tensile.test.pull_sample` (kept importable from here)."""
    from reference_dem.tensile.test import pull_sample as _pull

    return _pull(*args, **kwargs)


_check_effects = check_effects  # the name the tests used first
