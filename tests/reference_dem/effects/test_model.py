"""The extended tensile model: parameters, store key, validation (the DEM run is faked)."""

import numpy as np
import pytest

from cohesion_sa.model import Model
from cohesion_sa.space import paper_space
from reference_dem.effects import model as M
from reference_dem.tensile import test as T

PAPER = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}


def test_parameters_space_and_config():
    m = M.EffectTensileModel("quick", effects=("weibull", "weak_plane"),
                             settings={"weak_plane": {"position": 0.3}})
    assert isinstance(m, Model)
    assert m.parameters[-2:] == ("weibull_cov", "plane_reduction")
    space = M.effect_space(paper_space(), ("weibull",))
    assert space.names[-1] == "weibull_cov" and space.dim == paper_space().dim + 1
    cfg = m.config()
    assert cfg["effects"] == [{"effect": "weibull"},
                              {"effect": "weak_plane", "position": 0.3, "angle_deg": 0.0}]
    assert M.EffectTensileModel("quick").config()["effects"] == []
    with pytest.raises(ValueError, match="not among effects"):
        M.EffectTensileModel("quick", effects=("weibull",), settings={"weak_plane": {}})
    with pytest.raises(ValueError, match="unknown"):
        M.EffectTensileModel("quick", effects=("capillary",))


def test_evaluate_builds_the_effects_from_the_parameters(monkeypatch):
    seen = {}

    def fake_run(params, config, seed, *, cache=None, frames=True, effects=()):
        seen.update(params=params, seed=seed, effects=effects)
        return T.TensileResult(np.zeros((3, 2)), {"F_max": 1.0, "energy": 0.0, "stiffness": 1.0},
                               None, {})

    monkeypatch.setattr(T, "run_tensile_test", fake_run)
    m = M.EffectTensileModel("quick", effects=("compliance",))
    res = m.evaluate({**PAPER, "compliance": 0.2}, seed=5)
    assert res.responses["F_max"] == 1.0
    assert seen["params"] == PAPER and seen["seed"] == 5
    assert [e.settings() for e in seen["effects"]] == [{"effect": "compliance",
                                                        "compliance": 0.2}]
    with pytest.raises(ValueError, match="missing effect parameter"):
        m.evaluate(PAPER, seed=0)
    with pytest.raises(ValueError, match="unknown parameter"):
        m.evaluate({**PAPER, "compliance": 0.1, "weibull_cov": 0.1}, seed=0)
    with pytest.raises(ValueError, match="compliance"):
        m.evaluate({**PAPER, "compliance": 7.0}, seed=0)
