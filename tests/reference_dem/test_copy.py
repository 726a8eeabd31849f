"""A deep-copied simulation is independent and complete: it evolves as the original does, and
its setters (per-bond limits, which live in the bond kernel's constant rows) take effect."""

import copy

import numpy as np

from reference_dem import BondParams, ContactParams, Simulation, make_particles


def _chain(n=6, r=1e-3):
    pos = np.column_stack([np.arange(n) * 2.02 * r, np.zeros(n), np.zeros(n)])
    fixed = np.zeros(n, bool)
    fixed[[0, -1]] = True
    sim = Simulation(make_particles(pos, np.full(n, r), 2650.0, fixed=fixed),
                     contact=ContactParams(), bond=BondParams(sigma_max=500e3, tau_max=500e3))
    sim.activate_bonds(0.05)
    sim.set_particle_velocity([n - 1], velocity=(0.05, 0.0, 0.0))
    return sim


def test_copy_evolves_bit_for_bit_like_the_original():
    a = _chain()
    a.step(50)
    b = copy.deepcopy(a)
    a.step(200)
    b.step(200)
    np.testing.assert_array_equal(a.particles.positions, b.particles.positions)
    np.testing.assert_array_equal(a.bonds().intact, b.bonds().intact)


def test_bond_limits_set_on_a_copy_act_on_the_copy_only():
    a = _chain()
    a.step(20)
    b = copy.deepcopy(a)
    b.bond_limits(sigma_max=1.0, tau_max=1.0)  # 1 Pa: every stretched bond breaks
    a.step(50)
    b.step(50)
    assert a.bonds().intact.all()
    assert not b.bonds().intact.all()
    np.testing.assert_array_equal(np.asarray(a.bonds().sigma_max), 500e3)
