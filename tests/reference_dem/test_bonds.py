"""A single bond: stiffnesses K_n A_b, K_t A_b, K_n I, K_t J and breakage at NSL / TSL.

Both particles are fixed (prescribed motion), so the bond deformation is exactly the imposed
one and the closed forms hold to rounding, apart from the stated discretisation of breakage.
"""

import numpy as np
import pytest
from dem_helpers import RHO, R, bond_constants, bonded_pair

from reference_dem import BondParams, ContactParams, Simulation, make_particles

GAP = 2e-5  # m: bonded (gap < 0.05 * 2R) but not touching, so no contact force in parallel


def _move(sim, velocity=None, omega=None, steps=100, which=1):
    sim.set_particle_velocity([which], velocity=velocity, omega=omega)
    sim.step(steps)


def test_pulled_bond_slope_is_kn_area():
    sim = bonded_pair(GAP, bond=BondParams(k_n=1e9, k_t=1e9, sigma_max=1e9, tau_max=1e9))
    rb, area, _, _ = bond_constants()
    v = 1e-3
    _move(sim, velocity=(v, 0, 0), steps=200)
    u = 200 * sim.dt * v
    f = sim.particle_forces()
    # s_n = d - d_0 exactly, F = K_n A_b s_n: linear, exact up to rounding
    assert f[1, 0] == pytest.approx(-1e9 * area * u, rel=1e-9)
    assert f[0, 0] == pytest.approx(1e9 * area * u, rel=1e-9)
    b = sim.bonds()
    assert b.radius[0] == pytest.approx(rb)
    assert b.normal_force[0] == pytest.approx(1e9 * area * u, rel=1e-9)


def test_pulled_bond_breaks_at_normal_stress_limit():
    nsl = 500e3
    sim = bonded_pair(GAP, bond=BondParams(k_n=1e9, sigma_max=nsl, tau_max=1e12))
    _, area, _, _ = bond_constants()
    v = 0.1
    # elongation at failure: NSL / K_n = 0.5 mm, reached in ~4000 steps
    sim.set_particle_velocity([1], velocity=(v, 0, 0))
    peak = 0.0
    for _ in range(4000):
        sim.step(10)
        b = sim.bonds()
        if not b.intact[0]:
            break
        peak = max(peak, b.normal_force[0])
    assert not b.intact[0] and b.mode[0] == 1
    # the last recorded intact force is within 10 step increments (10 K_n v dt = 0.25 % of
    # NSL) of NSL*A: inside the 0.5 % of issue 2
    assert peak == pytest.approx(nsl * area, rel=5e-3)
    assert peak <= nsl * area
    snap = sim.snapshot()
    assert (snap.n_intact, snap.n_broken_tension, snap.n_broken_shear) == (0, 1, 0)
    # broken: no force, never re-formed even when pushed back
    sim.set_particle_velocity([1], velocity=(-v, 0, 0))
    sim.step(2000)
    assert sim.bonds().intact[0] == 0
    pos = sim.bonds().break_position[0]
    assert 0 < pos[0] < 3 * R and np.isfinite(sim.bonds().break_time[0])


def test_sheared_bond_tangential_stiffness_and_breaks_at_tsl():
    tsl = 300e3
    sim = bonded_pair(GAP, bond=BondParams(k_t=2e9, sigma_max=1e12, tau_max=tsl, moments=False))
    _, area, _, _ = bond_constants()
    v = 0.1  # failure after TSL/K_t = 0.15 mm, ~1250 steps; 5 steps = 0.2 % of TSL
    sim.set_particle_velocity([1], velocity=(0, v, 0))
    sim.step(100)
    u = 100 * sim.dt * v
    f = sim.particle_forces()
    # the axis turns by u/d = 6e-3 rad: the force is K_t A u along -y to O((u/d)^2) = 4e-5
    assert f[1, 1] == pytest.approx(-2e9 * area * u, rel=1e-4)
    peak = 0.0
    while sim.bonds().intact[0]:
        peak = max(peak, sim.bonds().shear_force[0])
        sim.step(5)
    b = sim.bonds()
    assert b.mode[0] == 2
    assert peak == pytest.approx(tsl * area, rel=5e-3)


def test_bending_and_twisting_stiffness():
    sim = bonded_pair(GAP, bond=BondParams(k_n=1e9, k_t=3e9, sigma_max=1e12, tau_max=1e12))
    _, _, inertia, polar = bond_constants()
    w = 1.0  # rad/s
    # twist: spin particle 1 about the bond axis x
    _move(sim, omega=(w, 0, 0), steps=100)
    theta = 100 * sim.dt * w
    t = sim.particle_torques()
    assert t[1, 0] == pytest.approx(-3e9 * polar * theta, rel=1e-9)
    assert t[0, 0] == pytest.approx(3e9 * polar * theta, rel=1e-9)
    # bending: a second bonded pair, rotate particle 1 about z
    sim = bonded_pair(GAP, bond=BondParams(k_n=1e9, k_t=3e9, sigma_max=1e12, tau_max=1e12))
    _move(sim, omega=(0, 0, w), steps=100)
    theta = 100 * sim.dt * w
    t = sim.particle_torques()
    # rotating one particle also shears the bond centre (v = w x a_j): its tangential force
    # adds a_j n x F_t to the torque, so compare with the bending moment plus that term
    _, area, _, _ = bond_constants()
    lever = (2 * R + GAP) / 2  # a_j: the bond centre is midway for equal radii
    # shear at the centre s_t = a_j theta, its force K_t A a_j theta, its torque a_j times that
    shear_term = 3e9 * area * lever**2 * theta
    assert t[1, 2] == pytest.approx(-(1e9 * inertia * theta + shear_term), rel=1e-9)
    assert sim.bonds().shear_force[0] == pytest.approx(3e9 * area * lever * theta, rel=1e-9)


def test_moments_off_gives_no_bending_moment():
    sim = bonded_pair(GAP, bond=BondParams(moments=False))
    _move(sim, omega=(1.0, 0, 0), steps=50)  # pure twist: no force, no moment without moments
    assert np.allclose(sim.particle_torques(), 0.0, atol=1e-18)


def test_bond_acts_in_parallel_with_contact():
    # an overlapping bonded pair pushed together feels bond + Walton-Braun contact
    c = ContactParams(E=40e6, restitution=1.0)
    sim = bonded_pair(-1e-6, bond=BondParams(k_n=1e9), contact=c)
    _, area, _, _ = bond_constants()
    f0 = sim.particle_forces()[1, 0]
    kl = 40e6 * 2 * R / 2
    assert f0 == pytest.approx(kl * 1e-6, rel=1e-9)  # bond undeformed at activation
    _move(sim, velocity=(-1e-3, 0, 0), steps=100)
    u = 100 * sim.dt * 1e-3
    f = sim.particle_forces()[1, 0]
    assert f == pytest.approx(kl * (1e-6 + u) + 1e9 * area * u, rel=1e-9)


def test_viscous_bond_damping_dissipates():
    sim = bonded_pair(GAP, bond=BondParams(damping=0.5), fixed=(True, False))
    sim.set_particle_velocity([1], velocity=(1e-3, 0, 0))
    sim.step(20000)
    e = sim.energies()
    assert e["bond_viscous"] > 0
    # free particle on a damped spring: kinetic + elastic far below the injected energy
    assert e["kinetic"] + e["bond_elastic"] < 0.05 * (e["bond_viscous"] + e["kinetic"])
    # energy balance holds (stored + dissipated = initial kinetic), O(dt) integration error
    ke0 = 0.5 * sim.particles.mass[1] * 1e-6
    assert e["balance"] == pytest.approx(ke0, rel=1e-2)


def _free_damped_pair(damping, dt_safety, **kick):
    p = make_particles([[0.0, 0.0, 0.0], [2 * R, 0.0, 0.0]], [R, R], RHO,
                       fixed=np.array([False, False]))
    sim = Simulation(p, bond=BondParams(damping=damping), dt_safety=dt_safety)
    sim.activate_bonds(f_ac=0.05)
    sim.set_particle_velocity([1], **kick)
    return sim


def _books_drift(damping, dt_safety, **kick):
    """Balance drift over the ring-down of a free damped pair, per initial kinetic energy. The
    run pauses twice; at the first pause the velocities are changed and the forces re-evaluated
    (set_contact), so the books must follow a kick from a state they did not step to."""
    sim = _free_damped_pair(damping, dt_safety, **kick)
    e0 = sim.energies()
    steps = int(round(20000 * 0.2 / dt_safety))
    sim.step(int(0.3 * steps))
    v, w = sim.particles.velocities, sim.particles.omega
    e_mid = sim.energies()
    sim.set_particle_velocity([0, 1], velocity=0.9 * v, omega=0.9 * w)
    sim.set_contact(ContactParams())  # the same parameters: a re-evaluation of the forces
    jump = sim.energies()["kinetic"] - e_mid["kinetic"]  # put in by hand, not by the books
    sim.step(int(0.4 * steps))
    sim.step(steps - int(0.3 * steps) - int(0.4 * steps))
    e = sim.energies()
    assert e["bond_viscous"] > 0.1 * e0["kinetic"]  # the damper did take energy out
    return (e["balance"] - e0["balance"] - jump) / e0["kinetic"]


@pytest.mark.parametrize("kick", [{"velocity": (1e-3, 0, 0)}, {"velocity": (0, 1e-3, 0)},
                                  {"omega": (0, 0, 1.0)}], ids=["normal", "shear", "spin"])
def test_viscous_books_close_to_second_order_in_dt(kick):
    # The viscous work is booked at the half kicks that do it (integrator.book_viscous,
    # bondforce.viscous_kick_work). Measured at damping 0.5, C = 0.2 / 0.1 (without the pause
    # and re-evaluation): drift 7e-5 / 2e-5 of the kinetic energy (normal), 3e-6 / 3e-7
    # (shear), 7e-6 / 1e-6 (spin); the half-step booking it replaces drifted by 5e-3 / 2.5e-3,
    # 4.6e-3 / 2.4e-3, 1.1e-2 / 6e-3 -- first order. Bounds: 3e-4 (a tenth of the old drift at
    # C = 0.2, four times the worst measured) and a drop by at least 3x when dt halves (second
    # order gives 4x).
    coarse = _books_drift(0.5, 0.2, **kick)
    fine = _books_drift(0.5, 0.1, **kick)
    assert abs(coarse) < 3e-4 and abs(fine) < 3e-4
    if "velocity" in kick and kick["velocity"][0]:
        assert abs(fine) < abs(coarse) / 3


@pytest.mark.parametrize("threads", [1, 2])
def test_viscous_books_with_wall_bonds_and_a_driven_particle(threads):
    # a damped chain bonded to a wall at one end and pulled by a driven particle at the other:
    # the books close (stored + dissipated = work of the driver and the walls) to 3e-4 of the
    # energy put in (measured 4.8e-5 on 1 and 2 threads; the first-order booking missed 5.5e-3)
    from reference_dem import Wall

    pos = [[0.0, 0.0, R + 1e-6 + 2 * R * k] for k in range(6)]
    p = make_particles(pos, [R] * 6, RHO, fixed=np.array([False] * 5 + [True]))
    sim = Simulation(p, bond=BondParams(damping=0.5), walls=[Wall(normal=(0, 0, 1))],
                     threads=threads)
    assert sim.activate_bonds(0.05, walls=(0,)) == {"particle": 5, "wall": 1}
    rng = np.random.default_rng(3)
    sim.set_particle_velocity(np.arange(5), velocity=rng.normal(0, 1e-3, (5, 3)),
                              omega=rng.normal(0, 1.0, (5, 3)))
    sim.set_particle_velocity([5], velocity=(0, 0, 1e-4))
    e0 = sim.energies()
    for n in (3000, 5000, 4000):
        sim.step(n)
    e = sim.energies()
    put_in = e0["kinetic"] + abs(e["work_driven"] - e0["work_driven"])
    assert e["bond_viscous"] > 0.1 * put_in
    assert abs(e["balance"] - e0["balance"]) < 3e-4 * put_in


def test_residual_cohesion_after_breakage_is_optional():
    nsl, res = 500e3, 20e3
    for residual in (0.0, res):
        sim = bonded_pair(GAP, bond=BondParams(k_n=1e9, sigma_max=nsl, tau_max=1e12,
                                               residual_stress=residual, residual_range=0.05))
        _, area, _, _ = bond_constants()
        v = 0.1
        sim.set_particle_velocity([1], velocity=(v, 0, 0))
        while sim.bonds().intact[0]:
            sim.step(5)
        d_break = sim.particles.positions[1, 0]
        sim.step(1)
        f = sim.particle_forces()[1, 0]
        # the bridge pulls back with residual_stress * A_b exactly (0 when the effect is off)
        assert f == pytest.approx(-residual * area, rel=1e-12, abs=1e-30)
        # ... until the pair has separated by residual_range * (r_i + r_j) = 0.1 mm more
        steps = int(np.ceil(0.05 * 2 * R / (v * sim.dt))) + 2
        sim.step(steps)
        assert sim.particles.positions[1, 0] > d_break + 0.1e-3
        assert sim.particle_forces()[1, 0] == 0.0
        sim.set_particle_velocity([1], velocity=(-v, 0, 0))
        sim.step(steps // 2)  # back within reach: the bridge does not re-form
        assert sim.particle_forces()[1, 0] == 0.0
        e = sim.energies()
        if residual:
            # work of the bridge on the driven pair: -F * range (it resisted the separation)
            assert e["work_residual"] == pytest.approx(-res * area * 0.05 * 2 * R, rel=0.02)
