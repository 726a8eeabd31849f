"""The effect registry and the protocol: names, parameters, identity at magnitude 0."""

import json

import numpy as np
import pytest
from effect_scenes import bundle

from reference_dem import BondParams, ContactParams
from reference_dem.effects import EFFECTS, Effect, effect_parameter, make_effect
from reference_dem.effects.run import _check_effects, effective_setup, preparation_key
from reference_dem.tensile.config import CONFIGS
from reference_dem.tensile.preparation import micro_params

PAPER = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}


def test_at_least_five_effects_with_unique_parameters():
    assert len(EFFECTS) >= 5
    names = [effect_parameter(n).name for n in EFFECTS]
    assert len(set(names)) == len(names)
    assert not set(names) & set(PAPER)
    for n in EFFECTS:
        p = effect_parameter(n)
        assert p.low <= 0.0 <= p.high and p.unit


def test_unknown_effect_is_refused():
    with pytest.raises(ValueError, match="allowed: weibull"):
        make_effect("capillary", 0.1)


@pytest.mark.parametrize("name", list(EFFECTS))
def test_every_hook_is_the_identity_at_zero(name):
    e = make_effect(name, 0.0)
    assert isinstance(e, Effect) and not e.active
    cfg, micro, bond = CONFIGS["quick"], micro_params(PAPER), BondParams()
    curve = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 0.1]])
    assert e.adjust_config(cfg) is cfg
    assert e.adjust_micro(micro) is micro
    assert e.adjust_bond_params(bond) is bond
    contact = ContactParams()
    assert e.adjust_contact_params(contact) is contact
    assert e.transform_curve(curve) is curve
    sim, _ = bundle(2)
    assert e.bond_limits(sim, np.random.default_rng(0)) is None
    json.dumps(e.settings())


def test_preparation_is_shared_exactly_when_it_can_be():
    base = preparation_key(PAPER, "quick", 0)
    for name in ("weibull", "weak_plane", "compliance"):  # act after activation
        assert preparation_key(PAPER, "quick", 0, [make_effect(name, 0.3)]) == base
    for name, mag in (("viscosity", 1.0), ("particle_size", 0.2), ("residual", 0.2),
                      ("rolling", 0.1)):
        assert preparation_key(PAPER, "quick", 0, [make_effect(name, mag)]) != base
        assert preparation_key(PAPER, "quick", 0, [make_effect(name, 0.0)]) == base
    assert preparation_key(PAPER, "quick", 1) != base
    cfg, micro, bond, contact = effective_setup(PAPER, "quick", [make_effect("viscosity", 1.5)])
    assert contact.E == micro.E == 40e6
    assert bond.damping == 1.5 and bond.sigma_max == micro.sigma_max == 500e3


def test_effects_must_be_effects_and_distinct():
    with pytest.raises(ValueError, match="effects\\[0\\]"):
        _check_effects(["weibull"])
    with pytest.raises(ValueError, match="given twice"):
        _check_effects([make_effect("weibull", 0.1), make_effect("weibull", 0.2)])


def test_prepare_sample_hands_the_adjusted_bond_parameters_to_the_preparation(monkeypatch):
    """The viscosity effect reaches the bonds made inside the tensile preparation."""
    from reference_dem.effects import run
    from reference_dem.tensile import test as tensile_test

    seen = {}

    def fake_prepare(config, micro, seed, cache=None, *, bond=None, contact=None):
        seen["bond"] = bond
        return "prepared"

    monkeypatch.setattr(tensile_test, "prepare", fake_prepare)
    s = run.prepare_sample(PAPER, "quick", 3, [make_effect("viscosity", 1.5)])
    assert seen["bond"].damping == 1.5 and seen["bond"].k_n == 1e9
    assert s.bond == seen["bond"] and s.seed == 3 and s.params == PAPER
    run.prepare_sample(PAPER, "quick", 3)
    assert seen["bond"] == BondParams(k_n=1e9, k_t=1e9, sigma_max=500e3, tau_max=500e3)


def test_pull_sample_refuses_effects_that_change_the_preparation():
    from reference_dem.tensile.config import get_config
    from reference_dem.tensile.preparation import micro_params
    from reference_dem.tensile.test import PreparedSample, pull_sample

    cfg = get_config("quick")
    micro = micro_params(PAPER)
    bond = BondParams(k_n=1e9, k_t=1e9, sigma_max=500e3, tau_max=500e3)
    sample = PreparedSample(None, cfg, micro, bond, 0, dict(PAPER), cfg, ContactParams(E=40e6))
    with pytest.raises(ValueError, match="prepare it with them"):
        pull_sample(sample, [make_effect("viscosity", 1.0)])
    with pytest.raises(ValueError, match="prepare it with them"):
        pull_sample(sample, [make_effect("particle_size", 0.1)])
    with pytest.raises(ValueError, match="prepare it with them"):
        pull_sample(sample, [make_effect("rolling", 0.1)])
