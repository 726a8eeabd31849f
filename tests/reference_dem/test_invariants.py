"""Invariants: momentum, angular momentum, Newton's third law, objectivity, energy balance,
and identical results for 1 and 2 threads."""

import numpy as np
import pytest
from dem_helpers import RHO, R

from reference_dem import BondParams, ContactParams, Simulation, make_particles


def _cluster(seed, n_side=4, **kw):
    """A bonded, slightly overlapping polydisperse cubic cluster with random motion."""
    rng = np.random.default_rng(seed)
    g = np.arange(n_side) * 2.0 * R * 0.999
    pos = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    pos += rng.normal(0, 0.01 * R, pos.shape)
    radii = R * rng.uniform(0.95, 1.05, len(pos))
    vel = rng.normal(0, 0.05, pos.shape)
    om = rng.normal(0, 50.0, pos.shape)
    p = make_particles(pos, radii, RHO, velocities=vel, omega=om)
    sim = Simulation(p, contact=ContactParams(E=40e6, restitution=0.5),
                     bond=BondParams(k_n=1e10, k_t=1e10, sigma_max=2e5, tau_max=2e5), **kw)
    sim.activate_bonds(0.05)
    return sim


def _momenta(sim):
    p = sim.particles
    lin = (p.mass[:, None] * p.velocities).sum(axis=0)
    ang = (np.cross(p.positions, p.mass[:, None] * p.velocities)
           + p.inertia[:, None] * p.omega).sum(axis=0)
    return lin, ang


def test_momentum_and_angular_momentum_conserved():
    sim = _cluster(1)
    lin0, ang0 = _momenta(sim)
    sim.step(2000)
    lin, ang = _momenta(sim)
    snap = sim.snapshot()
    # the run is violent enough to break bonds and make contacts (so every law is exercised)
    assert snap.n_broken_tension + snap.n_broken_shear > 0
    p_scale = np.abs(sim.particles.mass[:, None] * sim.particles.velocities).sum()
    r_scale = 8 * R * p_scale
    # pair forces are equal and opposite and a_i + a_j = d: conserved to rounding
    assert np.allclose(lin, lin0, rtol=0, atol=1e-12 * p_scale)
    assert np.allclose(ang, ang0, rtol=0, atol=1e-10 * r_scale)


def test_newtons_third_law_forces_and_moments_sum_to_zero():
    sim = _cluster(2)
    sim.step(300)
    f = sim.particle_forces()
    t = sim.particle_torques()
    x = sim.particles.positions
    fs = np.abs(f).sum()
    assert np.allclose(f.sum(axis=0), 0.0, atol=1e-12 * fs)
    assert np.allclose((np.cross(x, f) + t).sum(axis=0), 0.0, atol=1e-10 * fs * 8 * R)


def test_energy_balance_closes():
    sim = _cluster(3)
    e0 = sim.energies()["balance"]
    sim.step(3000)
    e = sim.energies()
    assert e["hysteresis"] > 0 and e["friction"] > 0
    # stored + dissipated + released - work stays constant up to the Verlet error (1 %)
    assert e["balance"] == pytest.approx(e0, rel=1e-2)


def test_same_input_same_numbers_and_threads_agree():
    a = _cluster(4, threads=1)
    b = _cluster(4, threads=1)
    c = _cluster(4, threads=2)
    for s in (a, b, c):
        s.step(50)
    # deterministic: a fixed chunking orders every sum the same way on every run
    assert np.array_equal(a.particles.positions, b.particles.positions)
    assert np.array_equal(a.particle_forces(), b.particle_forces())
    # two threads split the particles into two chunks, which adds some forces in another
    # order: they agree to rounding, amplified over 50 steps of a chaotic collision
    assert np.allclose(a.particles.positions, c.particles.positions, rtol=0, atol=1e-12)
    assert np.array_equal(a.bonds().intact, c.bonds().intact)


BRIDGE_CASES = {
    "bridges hold": (1e5, 0.1),
    "bridges expire": (1e5, 0.002),  # a reach of 0.2 % of r_i + r_j: gone within steps
    "no bridges": (0.0, 0.05),
}


@pytest.mark.parametrize("case", list(BRIDGE_CASES))
def test_threads_agree_where_broken_bonds_and_bridges_cross_the_chunks(case):
    """Two threads hand the forces of bonds that cross into the other chunk over as deferred
    shares (reference_dem/arrays.py): bonds that break, the residual-cohesion bridges they
    leave, and bridges stretched past their reach must hand over the same forces (zero once
    broken without a bridge or past its reach, the bridge's while it holds) as one thread adds
    in place; the gather reads the shares without looking at the bond's state, so a stale share
    would show. Agreement to rounding (1e-12 m, as the test above), the same bonds broken; each
    case checks that its path was taken across the chunk boundary."""
    stress, reach = BRIDGE_CASES[case]
    a, c = (_bridged(t, stress, reach) for t in (1, 2))
    seen = 0
    for _ in range(6):
        a.step(100)
        c.step(100)
        B = c._B
        broken = B.intact[B.dbond] == 0
        bridged = B.residual[B.dbond] == 1
        # holding: bridges live across the boundary; expire / none: broken bonds without one
        now = broken & bridged if case == "bridges hold" else broken & ~bridged
        seen = max(seen, int(now.sum()))
        assert np.allclose(a.particles.positions, c.particles.positions, rtol=0, atol=1e-12)
    assert seen > 0, case  # the path was exercised across the chunk boundary
    assert np.array_equal(a.bonds().intact, c.bonds().intact)
    assert not a.bonds().intact.all()


def test_a_simulation_gives_the_callers_thread_count_back():
    """A simulation runs its compiled calls on its own thread count (numba's count belongs to
    the calling thread) and leaves the caller's as it found it, whichever call ran: the
    constructor's neighbour search, the bond search, a force evaluation, the steps."""
    import numba

    before = numba.get_num_threads()
    for threads in (1, 2):
        sim = _bridged(threads)  # constructor and activate_bonds
        assert numba.get_num_threads() == before
        sim.snapshot()  # a force evaluation
        sim.step(5)
        assert numba.get_num_threads() == before
    numba.set_num_threads(1)
    try:
        _bridged(2).step(5)
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(before)


def _bridged(threads, residual_stress=1e5, residual_range=0.1):
    rng = np.random.default_rng(5)
    g = np.arange(5) * 2.0 * R * 0.999
    pos = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    pos += rng.normal(0, 0.01 * R, pos.shape)
    vel = 0.1 * (pos - pos.mean(axis=0)) / (5 * R)  # the cluster flies apart: bonds break
    p = make_particles(pos, R * rng.uniform(0.95, 1.05, len(pos)), RHO, velocities=vel,
                       omega=rng.normal(0, 5.0, pos.shape))
    sim = Simulation(p, contact=ContactParams(E=40e6, restitution=0.5),
                     bond=BondParams(k_n=1e10, k_t=1e10, sigma_max=3e5, tau_max=3e5,
                                     residual_stress=residual_stress,
                                     residual_range=residual_range),
                     threads=threads)
    sim.activate_bonds(0.05)
    return sim


def test_rigid_rotation_gives_no_bond_force():
    """Objectivity: a pre-sheared bonded pair turned rigidly by 90 degrees keeps its bond force
    magnitudes and the force turns with the pair."""
    gap = 2e-5
    pos = np.array([[0.0, 0.0, 0.0], [2 * R + gap, 0.0, 0.0]])
    p = make_particles(pos, [R, R], RHO, fixed=[True, True])
    sim = Simulation(p, bond=BondParams(sigma_max=1e12, tau_max=1e12))
    sim.activate_bonds(0.05)
    # shear the bond a little (particle 1 moves along y), then stop
    sim.set_particle_velocity([1], velocity=(0, 1e-3, 0))
    sim.step(100)
    sim.set_particle_velocity([1], velocity=(0, 0, 0))
    sim.step(1)
    b0 = sim.bonds()
    f0 = sim.particle_forces()[1].copy()
    assert b0.shear_force[0] > 0
    # rotate both particles rigidly about the z axis through the centre by 90 degrees,
    # prescribing the exact chord velocity each step (positions stay exactly rigid)
    x = sim.particles.positions
    c = x.mean(axis=0)
    n_steps = 2000
    dphi = 0.5 * np.pi / n_steps
    # spin sin(dphi)/dt: the rigid chord motion then leaves the bond centre exactly at rest
    w = np.sin(dphi) / sim.dt
    rot = np.array([[np.cos(dphi), -np.sin(dphi), 0], [np.sin(dphi), np.cos(dphi), 0], [0, 0, 1]])
    for _ in range(n_steps):
        x = sim.particles.positions
        target = (x - c) @ rot.T + c
        sim.set_particle_velocity([0, 1], velocity=(target - x) / sim.dt, omega=(0, 0, w))
        sim.step(1)
    b1 = sim.bonds()
    f1 = sim.particle_forces()[1]
    # magnitudes unchanged to rounding over 2000 steps
    assert b1.shear_force[0] == pytest.approx(b0.shear_force[0], rel=1e-6)
    assert abs(b1.normal_force[0] - b0.normal_force[0]) < 1e-6 * b0.shear_force[0]
    # and the force has turned with the pair: R(90 deg) f0
    r90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    assert np.allclose(f1, r90 @ f0, rtol=0, atol=1e-5 * np.linalg.norm(f0))
