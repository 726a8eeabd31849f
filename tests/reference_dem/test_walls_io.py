"""Walls (moving, deactivated, bonded) and the packing text format."""

import numpy as np
import pytest
from dem_helpers import RHO, R

from reference_dem import (
    BondParams,
    ContactParams,
    Simulation,
    Wall,
    make_particles,
    read_packing,
    write_packing,
)

PEER_PACK = "../shared/peers/packs/N2000.spheres"


def test_packing_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    pos = rng.uniform(-1, 1, (20, 3))
    r = rng.uniform(1e-4, 1e-3, 20)
    f = tmp_path / "p.spheres"
    write_packing(f, pos, r, tags=-np.ones(20, int))
    pos2, r2, tags = read_packing(f)
    assert np.array_equal(pos, pos2) and np.array_equal(r, r2)  # repr: exact round trip
    assert tags.tolist() == [-1] * 20
    write_packing(f, pos, r)
    assert read_packing(f)[2] is None


def test_reads_the_peer_packings():
    import os

    if not os.path.exists(PEER_PACK):
        pytest.skip("peer packings not present")
    pos, r, tags = read_packing(PEER_PACK)
    assert pos.shape == (1996, 3) and np.all((r > 0.7e-3) & (r < 1.3e-3))


def test_bad_packing_files(tmp_path):
    f = tmp_path / "bad.txt"
    f.write_text("1 2 3\n")
    with pytest.raises(ValueError, match="line 1 has 3 columns"):
        read_packing(f)
    f.write_text("0 0 0 -1e-3\n")
    with pytest.raises(ValueError, match="radius"):
        read_packing(f)
    with pytest.raises(FileNotFoundError):
        read_packing(tmp_path / "none.txt")


def test_moving_wall_force_and_displacement():
    # a particle resting on a wall that moves up quasi-statically: the wall pushes it; the force
    # the particle exerts on the wall is -F on the particle and the displacement is v t
    c = ContactParams(E=40e6, restitution=1.0)
    p = make_particles([[0, 0, R - 1e-6]], [R], RHO, fixed=[True])
    sim = Simulation(p, contact=c, walls=[Wall(point=(0, 0, 0), normal=(0, 0, 1),
                                               velocity=(0, 0, 1e-3))])
    sim.step(200)
    u = 200 * sim.dt * 1e-3
    kl = 40e6 * 2 * R / 2
    assert sim.wall_displacement(0)[2] == pytest.approx(u, rel=1e-9)
    assert sim.wall_force(0)[2] == pytest.approx(-kl * (1e-6 + u), rel=1e-9)
    assert np.allclose(sim.wall_force(0), -sim.particle_forces()[0])
    # stop, then deactivate: no force, history forgotten
    sim.set_wall(0, velocity=(0, 0, 0), active=False)
    sim.step(10)
    assert np.allclose(sim.wall_force(0), 0) and np.allclose(sim.particle_forces(), 0)
    snap = sim.snapshot()
    assert snap.wall_force.shape == (1, 3) and snap.wall_displacement[0, 2] == pytest.approx(u)


def test_wall_bond_pull_slope_and_break():
    # particle-boundary bond: r_b = r_p, activation gap < 2 f_ac r_p, K_n A_b with A = pi r_p^2
    gap = 5e-5  # < 2 * 0.05 * R = 1e-4
    p = make_particles([[0, 0, R + gap]], [R], RHO, fixed=[True])
    sim = Simulation(p, bond=BondParams(k_n=1e9, sigma_max=200e3, tau_max=1e12, moments=False),
                     walls=[Wall(point=(0, 0, 0), normal=(0, 0, 1))])
    assert sim.activate_bonds(0.05, walls=(0,)) == {"particle": 0, "wall": 1}
    b = sim.bonds()
    assert b.j[0] == -1 and b.wall[0] == 0 and b.radius[0] == R
    area = np.pi * R**2
    v = 0.05
    sim.set_particle_velocity([0], velocity=(0, 0, v))
    sim.step(100)
    u = 100 * sim.dt * v
    # the particle pulls the wall up (+z) with K_n A u
    assert sim.wall_force(0)[2] == pytest.approx(1e9 * area * u, rel=1e-9)
    peak = 0.0
    while sim.bonds().intact[0]:
        peak = max(peak, sim.wall_force(0)[2])
        sim.step(5)
    # 5 steps of K_n v dt = 0.15 % of NSL
    assert peak == pytest.approx(200e3 * area, rel=3e-3)
    assert sim.bonds().mode[0] == 1
    assert sim.bonds().break_position[0][2] == pytest.approx(0.0, abs=1e-12)  # on the wall


def test_wall_bond_not_formed_beyond_activation_gap():
    p = make_particles([[0, 0, R + 1.5e-4]], [R], RHO)  # gap 1.5e-4 > 2 f_ac r = 1e-4
    sim = Simulation(p, walls=[Wall(point=(0, 0, 0), normal=(0, 0, 1))])
    assert sim.activate_bonds(0.05, walls=(0,)) == {"particle": 0, "wall": 0}


def test_gravity_settles_onto_wall_with_damping():
    p = make_particles([[0, 0, 3 * R]], [R], RHO)
    sim = Simulation(p, walls=[Wall(point=(0, 0, 0), normal=(0, 0, 1))], gravity=(0, 0, -9.81),
                     local_damping=0.7)
    sim.step(30000)
    m = p.mass[0]
    # at rest the wall carries the weight; Cundall damping removed the energy
    assert sim.wall_force(0)[2] == pytest.approx(-m * 9.81, rel=1e-3)
    e = sim.energies()
    assert e["damping"] > 0 and e["work_gravity"] > 0
    assert e["balance"] == pytest.approx(0.0, abs=1e-2 * e["work_gravity"])


def test_run_generator_yields_snapshots():
    p = make_particles([[0, 0, 0], [2 * R, 0, 0]], [R, R], RHO)
    sim = Simulation(p)
    sim.activate_bonds(0.05)
    snaps = list(sim.run(25, every=10))
    assert [s.step for s in snaps] == [10, 20, 25]
    assert snaps[-1].time == pytest.approx(25 * sim.dt)
    assert snaps[-1].n_intact == 1 and set(snaps[-1].energies) >= {"kinetic", "bond_elastic",
                                                                    "hysteresis", "friction",
                                                                    "damping"}
