"""A deep-copied or pickled simulation is independent and complete: it evolves as the original
does, its setters (per-bond limits, which live in the bond kernel's constant rows) take effect,
and what it reports of its bonds' deformation history (which lives in the kernel's history
rows) is what its kernel updates."""

import copy
import pickle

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


def test_a_copy_and_an_unpickled_simulation_report_the_history_their_kernel_updates():
    """s_t, theta_t and theta_n are views of the kernel's history rows (BondArrays.hist); a
    deep copy or a pickle makes them arrays of their own unless they are bound again, and
    then the shear force and the bond energy would stay at the copy's first values."""
    a = _chain()
    a.set_particle_velocity([3], velocity=(0.0, 0.02, 0.01))  # shear, bend and twist the chain
    a.set_particle_velocity([2], omega=(5.0, 0.0, 0.0))
    a.step(30)
    copies = [copy.deepcopy(a), pickle.loads(pickle.dumps(a))]
    before = a.bonds().shear_force.copy()
    for sim in (a, *copies):
        sim.step(60)
    after = a.bonds().shear_force
    assert np.abs(after - before).max() > 0.1 * np.abs(after).max() > 0.0
    for b in copies:
        np.testing.assert_array_equal(b.bonds().shear_force, after)
        assert b.energies()["bond_elastic"] == a.energies()["bond_elastic"]
        assert np.shares_memory(b._B.s_t, b._B.hist) and np.shares_memory(b._B.theta_n, b._B.hist)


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
