"""Heterogeneous Weibull bond strength: the law, and a rigidly loaded fibre bundle."""

import math

import numpy as np
import pytest
from effect_scenes import bond_area, bundle
from scipy import stats

from reference_dem import BondParams
from reference_dem.effects import WeibullStrength, make_effect
from reference_dem.effects.weibull import weibull_cov, weibull_factors, weibull_modulus


def test_cov_closed_forms():
    # exponential law (m = 1): cov = 1; Rayleigh (m = 2): cov^2 = 4/pi - 1; exact up to rounding
    assert weibull_cov(1.0) == pytest.approx(1.0, rel=1e-12)
    assert weibull_cov(2.0) == pytest.approx(math.sqrt(4 / math.pi - 1), rel=1e-12)
    for c in (1e-3, 0.1, 0.3, 0.5, 0.8, 1.0):
        assert weibull_cov(weibull_modulus(c)) == pytest.approx(c, rel=1e-9)
    assert weibull_modulus(0.0) == math.inf
    with pytest.raises(ValueError, match="cov"):
        weibull_modulus(1.5)


def test_factors_follow_the_weibull_law_with_mean_one():
    n, cov = 200_000, 0.4
    w = weibull_factors(cov, n, np.random.default_rng(1))
    # sample mean and cov within 5 standard errors (SE of the mean = cov/sqrt(n) ~ 1e-3)
    assert abs(w.mean() - 1.0) < 5 * cov / math.sqrt(n)
    assert abs(w.std() / w.mean() - cov) < 0.01
    m = weibull_modulus(cov)
    ks = stats.kstest(w, stats.weibull_min(m, scale=1 / math.gamma(1 + 1 / m)).cdf)
    assert ks.pvalue > 1e-3  # fixed seed: a wrong law (e.g. wrong scale) gives p ~ 0
    assert np.all(weibull_factors(0.0, 10, np.random.default_rng(1)) == 1.0)


def test_zero_magnitude_is_the_identity():
    sim, _ = bundle(4)
    e = WeibullStrength()
    assert not e.active
    assert e.bond_limits(sim, np.random.default_rng(0)) is None


def test_same_seed_same_limits_and_grip_bonds_untouched():
    sim, _ = bundle(30)
    e = make_effect("weibull", 0.3)
    a = e.bond_limits(sim, np.random.default_rng(7))
    b = e.bond_limits(sim, np.random.default_rng(7))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    # one factor per bond for both modes: sigma / NSL == tau / TSL
    assert np.allclose(a[0] / 500e3, a[1] / 500e3, rtol=0, atol=0)


def test_rigid_bundle_peak_is_the_order_statistics_oracle():
    """Equal-load-sharing bundle under rigid (displacement) loading: with strengths s_(1) <= ...
    <= s_(N), the force at stretch u is K A u times the number of intact bonds, so the peak is
    exactly A max_k s_(k) (N - k + 1) -- the fibre-bundle model (Daniels 1945)."""
    n, k_n, nsl, cov = 400, 1e9, 500e3, 0.4
    bond = BondParams(k_n=k_n, k_t=k_n, sigma_max=nsl, tau_max=nsl)
    sim, moving = bundle(n, bond)
    u_max = 3.0 * nsl / k_n
    du = u_max / 1500  # stretch per step: 1,500 steps to three times the mean failure stretch
    sim.set_particle_velocity(np.flatnonzero(moving), velocity=(du / sim.dt, 0.0, 0.0))
    rng = np.random.default_rng(3)
    sigma, tau = make_effect("weibull", cov).bond_limits(sim, rng)
    sim.bond_limits(sigma_max=sigma, tau_max=tau)
    area = bond_area()
    forces = []
    for _ in sim.run(int(u_max / du), every=1):
        forces.append(-sim.particle_forces()[moving, 0].sum())
    s = np.sort(sigma)
    exact = area * np.max(s * (n - np.arange(n)))
    # the recorded peak is sampled every step: it lies below the exact one by at most the
    # force of one stretch increment on all bonds, K A du N (here ~1e-3 of the peak)
    assert exact - n * k_n * area * du <= max(forces) <= exact * (1 + 1e-9)
    # and it follows Daniels' law: peak / (N A) -> lam (m e)^(-1/m) with lam = NSL/Gamma(1+1/m);
    # the finite-N correction is O(N^(-2/3)) ~ 2 %, and the sampling error ~ 1/sqrt(N) ~ 2-3 %:
    m = weibull_modulus(cov)
    daniels = nsl / math.gamma(1 + 1 / m) * (m * math.e) ** (-1 / m) * n * area
    assert max(forces) == pytest.approx(daniels, rel=0.08)
    # the baseline bundle (all at NSL) is stronger: peak = N A NSL; heterogeneity weakens it
    assert max(forces) < 0.9 * n * area * nsl
