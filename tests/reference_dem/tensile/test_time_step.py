"""The tensile test's time step: the factor C = Preparation.dt_safety (0.5) is used, converged
and keeps the energy books closed; viscous effects lower it.

Measured on the quick preset (seed 0, the full 40-transit pull), the figures behind the
tolerances (reference_dem/tensile/config.py, Preparation):
- middle levels, C = 0.2 / 0.4 / 0.5: F_max 16.090 / 16.075 / 16.078 N, stiffness 4.764 /
  4.761 / 4.765 N/mm, energy 0.02951 / 0.02952 / 0.02949 J; changing C by 0.1 % moves F_max
  by up to 0.1 % here (the brittle rupture's own sensitivity), so 1 % on F_max and 2 % on
  energy leave room for that and for another platform's rounding, and would catch a step
  that biases the responses.
- all stiff and strong (YM 60, NS = TS = 1e10, NSL = TSL = 1000): the energy balance drifts by
  0.17 / 0.36 / 0.46 / 0.57 / 0.95 / 2.6 % of the grip work at C = 0.2 / 0.4 / 0.5 / 0.6 /
  0.8 / 1.0; the test allows 0.75 %, which fails for C >= ~0.7.
"""

import copy

import numpy as np
import pytest

from cohesion_sa.space import PAPER_MIDDLE
from reference_dem.effects import make_effect
from reference_dem.effects.viscosity import BETA_DT_LIMIT
from reference_dem.tensile.config import Preparation, get_config
from reference_dem.tensile.test import prepare_sample, pull_sample
from reference_dem.timestep import bond_time_scale, contact_time_scale

STIFF_STRONG = {"YM": 60.0, "NS": 1e10, "NSL": 1000.0, "TS": 1e10, "TSL": 1000.0}


def _scale(sim):
    """min sqrt(m/k) over contacts and bonds (the step is C times it)."""
    t_c = contact_time_scale(sim._P.radius, sim._P.mass, sim._contact,
                             sim._W.point.shape[1] > 0)
    t_b = bond_time_scale(sim._B, sim._P.mass, sim._inertia, sim._bond_params.moments)
    return min(t_c, t_b)


def _pull_at(sample, safety):
    """Pull a copy of ``sample`` at time-step factor ``safety``; (result, energy drift / grip
    work)."""
    sim = copy.deepcopy(sample.prepared.sim)
    sim.set_dt_safety(safety)
    s = sample._replace(prepared=sample.prepared._replace(sim=sim))
    e0 = sim.energies()
    r = pull_sample(s, copy=False, frames=False)
    e1 = sim.energies()
    work = (e1["work_walls"] - e0["work_walls"]) + (e1["work_driven"] - e0["work_driven"])
    return r, (e1["balance"] - e0["balance"]) / abs(work)


@pytest.fixture(scope="module")
def middle():
    return prepare_sample(PAPER_MIDDLE, "quick", 0)


def test_the_run_uses_the_configured_factor(middle):
    assert get_config("quick").preparation.dt_safety == 0.5
    sim = middle.prepared.sim
    assert sim.dt == pytest.approx(0.5 * _scale(sim), rel=1e-12)


def test_responses_are_converged_in_the_time_step(middle):
    r_fine, _ = _pull_at(middle, 0.2)
    r_run, _ = _pull_at(middle, middle.config.preparation.dt_safety)
    a, b = r_fine.responses, r_run.responses
    assert b["F_max"] == pytest.approx(a["F_max"], rel=0.01)
    assert b["stiffness"] == pytest.approx(a["stiffness"], rel=0.005)
    assert b["energy"] == pytest.approx(a["energy"], rel=0.02)


def test_energy_books_close_at_the_run_step_in_the_stiffest_corner():
    sample = prepare_sample(STIFF_STRONG, "quick", 0)
    r, drift = _pull_at(sample, sample.config.preparation.dt_safety)
    assert r.meta["stopped"] == "rupture"
    assert abs(drift) < 0.0075


def test_viscosity_lowers_the_factor():
    cfg = get_config("quick")
    for beta, want in ((0.5, 0.5), (0.8, 0.5), (1.0, 0.4), (2.0, 0.2)):
        got = make_effect("viscosity", beta).adjust_config(cfg).preparation.dt_safety
        assert got == pytest.approx(want, rel=1e-12)
        assert beta * got <= BETA_DT_LIMIT + 1e-12
    assert make_effect("viscosity", 0.0).adjust_config(cfg) is cfg


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, float("nan")])
def test_bad_factor(bad):
    with pytest.raises(ValueError,
                       match=r"Preparation.dt_safety = .*allowed: a number in \(0, 1\]"):
        Preparation(dt_safety=bad)


def test_viscous_run_at_the_bound_stays_bounded():
    """beta = 2 (the parameter's upper bound) at the lowered factor: the record never rings
    below -1 % of its peak (measured -0.5 %; unstable runs rang to 4-5 x the peak)."""
    from reference_dem.tensile.test import run_tensile_test

    r = run_tensile_test(PAPER_MIDDLE, "quick", 0, effects=[make_effect("viscosity", 2.0)],
                         frames=False)
    f = r.curve[:, 1]
    assert np.all(np.isfinite(f))
    assert f.min() > -0.01 * f.max()
    assert r.meta["stopped"] == "rupture"


@pytest.mark.parametrize("error", ["UnstableError", "NaNError", "LostParticleError"])
def test_an_unstable_pull_is_retried_at_half_the_step(middle, monkeypatch, error):
    import reference_dem.errors
    import reference_dem.tensile.test as tensile_test

    real, seen = tensile_test._pull, []
    exc = getattr(reference_dem.errors, error)

    def flaky(prepared, *args, fail=1):
        seen.append((prepared.sim.dt_safety, prepared.sim.dt, prepared.sim.step_count,
                     prepared.sim.time))
        if len(seen) <= fail:
            prepared.sim.step(5)  # a failed pull leaves its sample part-way: the retry must not
            raise exc("reduce dt")
        return real(prepared, *args)

    plain = pull_sample(middle, frames=False)
    monkeypatch.setattr(tensile_test, "_pull", flaky)
    r = pull_sample(middle, frames=False)
    c = middle.config.preparation.dt_safety
    assert [s[0] for s in seen] == [c, c / 2]
    assert seen[1][1] == pytest.approx(seen[0][1] / 2, rel=1e-12)
    # the retry started from the prepared sample, not from where the failed pull stopped
    assert seen[1][2:] == seen[0][2:]
    assert r.meta["unstable_retries"] == 1 and r.meta["dt_safety_pull"] == c / 2
    assert r.meta["unstable_error"] == f"{error}: reduce dt"
    assert r.meta["dt_s"] == pytest.approx(plain.meta["dt_s"] / 2, rel=1e-12)
    assert "unstable_retries" not in plain.meta  # a stable pull is untouched
    assert r.meta["pull_steps"] > 1.5 * plain.meta["pull_steps"]  # at half the step
    assert r.responses["F_max"] == pytest.approx(plain.responses["F_max"], rel=0.02)
    # every retry unstable too: the error reaches the caller after PULL_RETRIES + 1 tries
    seen.clear()
    monkeypatch.setattr(tensile_test, "_pull",
                        lambda p, *a: flaky(p, *a, fail=tensile_test.PULL_RETRIES + 1))
    with pytest.raises(exc):
        pull_sample(middle, frames=False)
    assert len(seen) == tensile_test.PULL_RETRIES + 1


@pytest.mark.slow
def test_a_pull_unstable_at_the_run_step_finishes_with_the_retry():
    """The standard run that failed in the library training (seed 0; 'a particle moved more
    than half the Verlet skin' after the peak at C = 0.5 and 0.4): with the retry it reaches
    rupture at C = 0.25 (about 90 s on one core)."""
    from reference_dem.effects.model import EffectTensileModel

    params = {"YM": 21.364675391136917, "NS": 174087072.40753075, "NSL": 926.2912991011765,
              "weibull_cov": 0.624774567887585, "TS": 1e9, "TSL": 500.0}
    r = EffectTensileModel("standard", effects=("weibull",)).evaluate(params, 0)
    assert r.meta["unstable_retries"] == 1 and r.meta["dt_safety_pull"] == 0.25
    assert r.meta["stopped"].startswith("rupture")
    assert 5.0 < r.responses["F_max"] < 30.0  # a whole curve, not a fragment of one
