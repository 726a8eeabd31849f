"""Walton–Braun normal contact: restitution of binary and wall collisions (closed form ε)."""

import numpy as np
import pytest
from dem_helpers import RHO, R, pair

from reference_dem import ContactParams, Simulation, Wall, make_particles


def _collide(sim, steps=4000):
    sim.step(steps)
    return sim.particles.velocities


@pytest.mark.parametrize("eps", [0.3, 0.6, 0.9])
def test_binary_restitution_equals_epsilon(eps):
    # dt = critical/4 resolves the contact with ~100+ steps; the discrete restitution then
    # differs from the continuous-time value eps by O(dt/T_contact) < 1 % (issue 2's tolerance)
    c = ContactParams(E=40e6, restitution=eps)
    probe = pair(gap=1e-5, v=0.1, contact=c)
    sim = pair(gap=1e-5, v=0.1, contact=c, dt=probe.critical_time_step() / 4)
    v = _collide(sim)
    e = (v[1, 0] - v[0, 0]) / 0.2
    assert e == pytest.approx(eps, rel=0.01)
    # momentum exactly conserved (Newton's third law in the pair loop)
    assert abs(v[0, 0] + v[1, 0]) < 1e-12


def test_elastic_collision_conserves_kinetic_energy():
    c = ContactParams(E=40e6, restitution=1.0)
    probe = pair(gap=1e-5, v=0.1, contact=c)
    # dt = critical/8 (~250 steps per contact): the energy error of the contact onset inside a
    # step is then ~3e-5, well inside the 1e-3 of issue 2 (at critical/4 it is ~1e-3)
    sim = pair(gap=1e-5, v=0.1, contact=c, dt=probe.critical_time_step() / 8)
    ke0 = sim.energies()["kinetic"]
    sim.step(8000)
    e = sim.energies()
    assert e["kinetic"] == pytest.approx(ke0, rel=1e-3)
    assert e["hysteresis"] == pytest.approx(0.0, abs=1e-6 * ke0)


def test_dissipated_energy_matches_kinetic_loss():
    c = ContactParams(E=40e6, restitution=0.5)
    sim = pair(gap=1e-5, v=0.1, contact=c)
    ke0 = sim.energies()["kinetic"]
    sim.step(3000)
    e = sim.energies()
    # the energy the contact law dissipates is exactly the kinetic loss (1 - eps^2), up to
    # the O(dt) error of the discrete collision (1 %)
    assert e["hysteresis"] == pytest.approx(ke0 - e["kinetic"], rel=1e-2)
    assert e["hysteresis"] == pytest.approx((1 - 0.25) * ke0, rel=2e-2)


@pytest.mark.parametrize("eps", [0.3, 0.6, 0.9])
def test_wall_restitution_equals_epsilon(eps):
    c = ContactParams(E=40e6, E_boundary=200e6, restitution=eps)
    p = make_particles([[0, 0, R + 1e-5]], [R], RHO, velocities=[[0, 0, -0.1]])
    wall = Wall(point=(0, 0, 0), normal=(0, 0, 1))
    probe = Simulation(p, contact=c, walls=[wall])
    sim = Simulation(p, contact=c, walls=[wall], dt=probe.critical_time_step() / 4)
    sim.step(3000)
    vz = sim.particles.velocities[0, 2]
    assert vz / 0.1 == pytest.approx(eps, rel=0.01)


def test_wall_stiffness_is_series_of_particle_and_boundary():
    # quasi-static push: force/overlap equals K_nl = (E 2r)(E_b 2r)/(E 2r + E_b 2r)
    c = ContactParams(E=40e6, E_boundary=120e6, restitution=1.0)
    p = make_particles([[0, 0, R - 1e-6]], [R], RHO, fixed=[True])
    sim = Simulation(p, contact=c, walls=[Wall(point=(0, 0, 0), normal=(0, 0, 1))])
    f = sim.wall_force(0)
    k = (40e6 * 2 * R) * (120e6 * 2 * R) / (40e6 * 2 * R + 120e6 * 2 * R)
    # a single evaluation of a linear spring: exact up to rounding
    assert f[2] == pytest.approx(-k * 1e-6, rel=1e-9)
    assert np.allclose(f[:2], 0.0)


def test_pair_stiffness_is_series_and_unloading_is_stiffer():
    # polydisperse pair: loading slope K_nl = K1 K2/(K1+K2), K_i = E 2 r_i; unloading K_nl/eps^2
    r1, r2 = 1.2e-3, 0.8e-3
    c = ContactParams(E=40e6, restitution=0.5)
    sim = pair(gap=-2e-6, r1=r1, r2=r2, contact=c, fixed=np.array([True, True]))
    k1, k2 = 40e6 * 2 * r1, 40e6 * 2 * r2
    kl = k1 * k2 / (k1 + k2)
    f = sim.particle_forces()
    assert f[1, 0] == pytest.approx(kl * 2e-6, rel=1e-9)
    # unload by 0.25 um: F = F_prev - K_nu * 0.25 um (still above the floor 0)
    sim.set_particle_velocity([1], velocity=(0.25e-6 / (100 * sim.dt), 0, 0))
    sim.step(100)
    f2 = sim.particle_forces()
    assert f2[1, 0] == pytest.approx(kl * 2e-6 - kl / 0.25 * 0.25e-6, rel=1e-6)
