"""Tangential contact: elastic K_t below the Coulomb limit, μ_d F_n while sliding."""

import numpy as np
import pytest
from dem_helpers import RHO, R

from reference_dem import ContactParams, Simulation, Wall, make_particles

OVERLAP = 2e-6  # m


def _pressed_pair(contact):
    # particle 0 fixed, particle 1 fixed too: prescribed kinematics, exact displacements
    pos = [[0, 0, 0], [2 * R - OVERLAP, 0, 0]]
    p = make_particles(pos, [R, R], RHO, fixed=[True, True])
    return Simulation(p, contact=contact)


def test_tangential_elastic_stiffness_below_limit():
    c = ContactParams(E=40e6, restitution=0.5, tangential_ratio=0.7, mu_s=0.7, mu_d=0.6)
    sim = _pressed_pair(c)
    kl = 40e6 * 2 * R / 2
    fn = kl * OVERLAP
    v = 1e-4
    sim.set_particle_velocity([1], velocity=(0, v, 0))
    sim.step(50)
    u = 50 * sim.dt * v
    f = sim.particle_forces()[1]
    assert 0.7 * kl * u < 0.7 * fn  # still below the static limit
    n = np.array([2 * R - OVERLAP, u, 0.0])
    n /= np.linalg.norm(n)
    f_n = f @ n  # particle 1 is pushed along +n
    f_t = f - f_n * n
    # K_t = r_t K_nl on the tangential displacement u (the normal turned by u/d = 3e-6 rad;
    # the history is rotated with it, so the tangential part is exact to rounding)
    assert np.linalg.norm(f_t) == pytest.approx(0.7 * kl * u, rel=1e-9)
    assert f_t[1] < 0
    assert f_n == pytest.approx(fn, rel=1e-6)


def test_sliding_force_is_mu_d_times_normal_force():
    c = ContactParams(E=40e6, restitution=0.5, tangential_ratio=1.0, mu_s=0.7, mu_d=0.4)
    sim = _pressed_pair(c)
    kl = 40e6 * 2 * R / 2
    fn = kl * OVERLAP
    v = 1e-2
    sim.set_particle_velocity([1], velocity=(0, v, 0))
    peak = 0.0
    for _ in range(100):
        sim.step(5)
        ft = abs(sim.particle_forces()[1, 1])
        peak = max(peak, ft)
    f = sim.particle_forces()[1]
    # the axis has turned by u/d: F_n measured along the current normal
    n = np.array([2 * R - OVERLAP, 100 * 5 * sim.dt * v, 0.0])
    n /= np.linalg.norm(n)
    f_n = f @ n  # particle 1 is pushed along +n
    f_t = np.linalg.norm(f - f_n * n)
    assert f_t == pytest.approx(0.4 * f_n, rel=1e-9)
    # before sliding it held up to the static limit (within one step increment K_t v dt)
    assert peak <= 0.7 * fn * (1 + 1e-9)
    assert peak > 0.7 * fn - kl * v * sim.dt * 5
    assert sim.energies()["friction"] > 0


def test_wall_friction_uses_wall_coefficients():
    c = ContactParams(E=40e6, restitution=0.5, mu_s_wall=0.4, mu_d_wall=0.3)
    p = make_particles([[0, 0, R - OVERLAP]], [R], RHO, fixed=[True])
    sim = Simulation(p, contact=c, walls=[Wall(point=(0, 0, 0), normal=(0, 0, 1))])
    sim.set_particle_velocity([0], velocity=(1e-2, 0, 0))
    sim.step(400)
    f = sim.particle_forces()[0]
    assert f[0] == pytest.approx(-0.3 * f[2], rel=1e-9)
    # the wall feels the opposite force (Newton's third law)
    assert np.allclose(sim.wall_force(0), -f, rtol=1e-12, atol=0)


def test_rolling_resistance_torque_and_off_by_default():
    # pressed fixed pair, particle 1 spun about z (rolling): torque -mu_r R_eff F_n on it
    for mu_r in (0.0, 0.05):
        c = ContactParams(E=40e6, restitution=0.5, rolling_friction=mu_r, mu_s=0.0, mu_d=0.0)
        sim = _pressed_pair(c)
        sim.set_particle_velocity([1], omega=(0, 0, 2.0))
        sim.step(3)
        fn = np.linalg.norm(sim.particle_forces()[1])  # no friction: the normal force only
        t = sim.particle_torques()
        # R_eff = R/2; exact for a constant-torque law (the cap |w| I_red/dt is far higher)
        assert t[1, 2] == pytest.approx(-mu_r * (R / 2) * fn, rel=1e-9, abs=1e-30)
        assert t[0, 2] == pytest.approx(mu_r * (R / 2) * fn, rel=1e-9, abs=1e-30)
    with pytest.raises(ValueError, match="rolling_friction = -1"):
        ContactParams(rolling_friction=-1)
