"""Bond viscosity: closed-form viscous force and dissipation, rate dependence, stability."""

import dataclasses

import numpy as np
import pytest
from effect_scenes import RHO, R, bond_area, bundle

from reference_dem import BondParams, ContactParams, Simulation, make_particles
from reference_dem.effects import BondViscosity, make_effect

K_N, NSL = 1e9, 500e3
MASS = RHO * 4 / 3 * np.pi * R**3


def _pair(beta, speed):
    bond = make_effect("viscosity", beta).adjust_bond_params(
        BondParams(k_n=K_N, k_t=K_N, sigma_max=NSL, tau_max=NSL))
    return bundle(1, bond, speed=speed)


def test_zero_magnitude_is_the_identity():
    bond = BondParams()
    assert BondViscosity().adjust_bond_params(bond) is bond
    assert make_effect("viscosity", 2.0).adjust_bond_params(bond) == dataclasses.replace(
        bond, damping=2.0)


@pytest.mark.parametrize("beta", [0.0, 0.5, 2.0])
def test_viscous_force_and_dissipation_in_closed_form(beta):
    """A bond stretched at constant speed v carries K A v t + c_n v, c_n = 2 beta sqrt(m_eff K A),
    and dissipates c_n v^2 t."""
    v = 0.02
    sim, moving = _pair(beta, v)
    n = 400
    sim.step(n)
    t = n * sim.dt
    area = bond_area()
    c_n = 2 * beta * np.sqrt(0.5 * MASS * K_N * area)
    tension = -sim.particle_forces()[moving, 0].sum()
    # fixed spheres follow their prescribed motion exactly: only rounding separates the two
    assert tension == pytest.approx(K_N * area * v * t + c_n * v, rel=1e-9, abs=1e-12)
    assert sim.energies()["bond_viscous"] == pytest.approx(c_n * v**2 * t, rel=1e-6, abs=1e-15)


def test_rate_dependence_appears_only_with_viscosity():
    """At the same bond stretch, doubling the speed adds c_n v to the force when beta > 0 and
    nothing when beta = 0; breakage follows the elastic stress, so the stretch at break is the
    same at both speeds (to one step)."""
    area = bond_area()
    out = {}
    for beta in (0.0, 2.0):
        for v in (1.0, 2.0):
            sim, moving = _pair(beta, v)
            stretch, force = [], []
            while sim.bonds().intact[0]:
                sim.step(1)
                stretch.append(sim.step_count * sim.dt * v)
                force.append(-sim.particle_forces()[moving, 0].sum())
            out[beta, v] = (np.array(stretch), np.array(force), v * sim.dt)
    c_n = 2 * 2.0 * np.sqrt(0.5 * MASS * K_N * area)
    for beta in (0.0, 2.0):
        (s1, f1, ds1), (s2, f2, ds2) = out[beta, 1.0], out[beta, 2.0]
        s_ref = 0.5 * NSL / K_N
        g1 = np.interp(s_ref, s1, f1)
        g2 = np.interp(s_ref, s2, f2)
        want = c_n * 1.0 if beta else 0.0
        assert g2 - g1 == pytest.approx(want, rel=1e-6, abs=1e-9)
        for s, ds in ((s1, ds1), (s2, ds2)):  # the last step is the one that broke it
            assert NSL / K_N <= s[-1] < NSL / K_N + ds + 1e-15
    assert out[2.0, 2.0][1].max() > out[0.0, 2.0][1].max() + 0.9 * c_n * 2.0


def test_upper_bound_is_stable_and_overdamped():
    """beta at the parameter's upper bound with the bond setting the time step (soft
    contacts): a free sphere kicked away from a held one creeps back without oscillating, and
    viscosity takes up all the kinetic energy it was given (it comes to rest)."""
    beta = make_effect("viscosity").parameters[0].high
    bond = BondParams(k_n=K_N, k_t=K_N, sigma_max=1e9, tau_max=1e9, damping=beta)
    p = make_particles([[0, 0, 0], [2 * R + 0.02 * R, 0, 0]], [R, R], RHO,
                       fixed=np.array([True, False]), velocities=[[0, 0, 0], [0.01, 0, 0]])
    sim = Simulation(p, contact=ContactParams(E=1e5), bond=bond)
    sim.activate_bonds(f_ac=0.05)
    assert sim.dt == pytest.approx(0.2 * np.sqrt(MASS / (K_N * bond_area())), rel=1e-9)
    e0 = 0.5 * MASS * 0.01**2
    s = []
    for _snap in sim.run(4000, every=10):
        s.append(sim.bonds().normal_force[0])
    s = np.array(s)
    assert np.all(np.isfinite(s))
    k = int(np.argmax(s))
    assert np.all(np.diff(s[k:]) <= 1e-15)  # monotone decay after the peak: no ringing
    assert np.all(s > -1e-12)  # never overshoots into compression
    e = sim.energies()
    # slow overdamped mode: rate omega (beta' - sqrt(beta'^2 - 1)) with beta' = beta/sqrt(2) for
    # a sphere held on one side; 4,000 steps are ~20 of its time constants
    assert e["kinetic"] + e["bond_elastic"] < 1e-6 * e0
    assert e["bond_viscous"] > 0
