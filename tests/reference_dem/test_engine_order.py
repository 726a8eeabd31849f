"""The engine's internal particle order and chunked step are invisible through the public API.

The engine stores particles along a Morton curve and splits them into one chunk per thread
(pairs and bonds crossing chunks are deferred to the partner's chunk). These tests check that
user indices, bond listings and results do not depend on that order, that thread counts agree,
and the Verlet-list guard (rebuild after a drift, instability error).
"""

import warnings

import numpy as np
import pytest
from dem_helpers import RHO, R

from reference_dem import (
    BondParams,
    ContactParams,
    Simulation,
    UnstableError,
    Wall,
    make_particles,
)
from reference_dem.neighbours import pairs_brute_force

F_AC = 0.05


def _block(seed, nx=6, ny=4, nz=4, shuffle=True):
    """A bonded polydisperse block (about 1 % overlaps), listed in a random order."""
    rng = np.random.default_rng(seed)
    g = [np.arange(k) * 2.0 * R * 0.999 for k in (nx, ny, nz)]
    pos = np.array(np.meshgrid(*g, indexing="ij")).reshape(3, -1).T
    pos += rng.normal(0, 0.01 * R, pos.shape)
    radii = R * rng.uniform(0.95, 1.05, len(pos))
    if shuffle:
        perm = rng.permutation(len(pos))
        pos, radii = pos[perm], radii[perm]
    return pos, radii


def _walls(pos, radii):
    lo = (pos[:, 0] - radii).min()
    hi = (pos[:, 0] + radii).max()
    return [Wall(point=(lo + 0.3 * R, 0, 0), normal=(1, 0, 0)),
            Wall(point=(hi - 0.3 * R, 0, 0), normal=(-1, 0, 0), velocity=(0.02, 0, 0))]


def _pulled(pos, radii, threads=1, damping=0.0, perm=None):
    """The block between two walls, bonded to both; the +x wall pulls."""
    if perm is not None:
        pos, radii = pos[perm], radii[perm]
    p = make_particles(pos, radii, RHO)
    sim = Simulation(p, contact=ContactParams(E=40e6), walls=_walls(pos, radii),
                     bond=BondParams(k_n=1e10, k_t=1e10, sigma_max=1e6, tau_max=1e6,
                                     damping=damping), threads=threads)
    sim.activate_bonds(F_AC, walls=(0, 1))
    return sim


def test_user_indices_and_bond_listing():
    pos, radii = _block(1)
    p = make_particles(pos, radii, RHO)
    sim = Simulation(p, walls=_walls(pos, radii))
    # the block is listed in a random order, so the internal order really differs
    assert not np.array_equal(sim._order, np.arange(len(radii)))
    assert np.array_equal(sim.particles.positions, pos)
    assert np.array_equal(sim.particles.radius, radii)
    counts = sim.activate_bonds(F_AC, walls=(1, 0))
    b = sim.bonds()
    npb = counts["particle"]
    # particle bonds: exactly the pairs within f_ac, as (i < j) user indices sorted by (i, j)
    expect = pairs_brute_force(pos, radii, 1.0 + F_AC, 0.0)
    got = np.stack([b.i[:npb], b.j[:npb]], axis=1)
    assert np.array_equal(got, expect)
    assert np.all(b.wall[:npb] == -1)
    # wall bonds: grouped by the place of their wall in ``walls``, then by particle
    wi, ww = b.i[npb:], b.wall[npb:]
    assert np.all(b.j[npb:] == -1)
    assert np.array_equal(ww, np.sort(ww)[::-1])  # walls=(1, 0): wall 1 first
    for w in (0, 1):
        sel = wi[ww == w]
        assert np.array_equal(sel, np.sort(sel)) and sel.size > 0
        dist = (pos[sel] - sim.wall_point(w)) @ np.array([1.0, 0, 0] if w == 0 else [-1.0, 0, 0])
        assert np.all(dist - radii[sel] < 2 * F_AC * radii[sel])
    # the bond radius belongs to the listed pair
    rb = radii[b.i[:npb]] * radii[b.j[:npb]] / (radii[b.i[:npb]] + radii[b.j[:npb]])
    assert np.array_equal(b.radius[:npb], rb)
    # per-bond setters take arrays in the listed order
    lim = np.linspace(1e5, 2e5, sim.n_bonds)
    sim.bond_limits(sigma_max=lim)
    assert np.array_equal(sim.bonds().sigma_max, lim)
    # setters act on the user's particle
    k = 7
    sim.set_particle_velocity([k], velocity=(1.0, 2.0, 3.0))
    v = sim.particles.velocities
    assert v[k].tolist() == [1.0, 2.0, 3.0] and np.count_nonzero(v) == 3
    sim.set_fixed([k, 3])
    assert np.flatnonzero(sim.particles.fixed).tolist() == [3, k]
    with pytest.raises(ValueError, match="particle indices out of range"):
        sim.set_fixed([len(radii)])


def test_results_do_not_depend_on_the_input_order():
    pos, radii = _block(2, shuffle=False)
    perm = np.random.default_rng(3).permutation(len(radii))
    a = _pulled(pos, radii)
    b = _pulled(pos, radii, perm=perm)
    for s in (a, b):
        s.step(400)
    # b lists particle k of a at position inv[k]
    inv = np.argsort(perm)
    scale = 2 * R
    # different input orders give different internal orders (ties within a Morton cell):
    # sums change order, so agreement is to rounding (1e-12 of a diameter after 400 steps)
    assert np.allclose(a.particles.positions, b.particles.positions[inv], rtol=0,
                       atol=1e-12 * scale)
    fa, fb = a.particle_forces(), b.particle_forces()[inv]
    assert np.allclose(fa, fb, rtol=0, atol=1e-9 * np.abs(fa).max())
    ba, bb = a.bonds(), b.bonds()
    key_a = set(zip(ba.i.tolist(), ba.j.tolist(), ba.wall.tolist(), strict=True))
    # b's particle q is a's particle perm[q]
    key_b = set(zip(perm[bb.i].tolist(),
                    np.where(bb.j >= 0, perm[np.maximum(bb.j, 0)], -1).tolist(),
                    bb.wall.tolist(), strict=True))
    norm = {(min(i, j) if j >= 0 else i, max(i, j) if j >= 0 else -1, w) for i, j, w in key_b}
    assert key_a == norm
    assert np.allclose(a.wall_force(1), b.wall_force(1), rtol=1e-9)
    assert np.abs(a.wall_force(1)).max() > 0


@pytest.mark.parametrize("damping", [0.0, 0.2])
def test_thread_counts_agree_and_repeat(damping):
    pos, radii = _block(4)
    runs = {}
    for th in (1, 2, 3, 2):
        # 3 chunks (a middle chunk defers both ways) run on 2 threads: this machine may have 2
        sim = _pulled(pos, radii, threads=min(th, 2), damping=damping)
        sim._set_chunks(th)
        if th > 1:
            # the chunk split really defers some pairs and bonds to a partner's chunk
            assert sim._B.dbond.size > 0 and sim._C.dpair.size > 0
        sim.step(300)
        runs.setdefault(th, []).append(sim)
    # same thread count: bit-identical
    a, b = runs[2]
    assert np.array_equal(a.particles.positions, b.particles.positions)
    assert np.array_equal(a.particle_forces(), b.particle_forces())
    assert a.energies() == b.energies()
    # other counts sum some forces in another order: rounding only
    ref = runs[1][0]
    for th in (2, 3):
        s = runs[th][0]
        assert np.allclose(ref.particles.positions, s.particles.positions, rtol=0,
                           atol=1e-12 * 2 * R)
        assert np.array_equal(ref.bonds().intact, s.bonds().intact)
        assert np.allclose(ref.wall_force(1), s.wall_force(1), rtol=1e-9)
        assert np.allclose(ref.wall_moment(1), s.wall_moment(1), rtol=1e-7,
                           atol=1e-12 * np.abs(ref.wall_force(1)).max() * R)
        e_r, e_s = ref.energies(), s.energies()
        assert e_s["balance"] == pytest.approx(e_r["balance"], rel=1e-9, abs=1e-15)
    # changing the attribute re-splits the particles
    s = runs[3][0]
    s.threads = 1
    assert s._nch == 1
    assert s._B.dbond.size == 0 and s._C.dpair.size == 0
    s.step(10)


def test_wall_bond_damping_without_invalid_values():
    pos, radii = _block(5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the wall-bond m_eff was once inf/inf
        sim = _pulled(pos, radii, damping=0.3)
    b = sim.bonds()
    wall = b.j == -1
    assert wall.any()
    c_n = sim._B.c_n[sim._bview]
    mass = sim.particles.mass[b.i[wall]]
    area = np.pi * b.radius[wall] ** 2
    assert np.allclose(c_n[wall], 2 * 0.3 * np.sqrt(mass * b.k_n[wall] * area), rtol=1e-14)
    assert np.all(np.isfinite(sim._B.c_n)) and np.all(np.isfinite(sim._B.c_t))


def test_fast_particle_rebuilds_and_too_fast_raises():
    # particle 1 flies at particle 0 (off-centre hit): the list must follow it, rebuilt after
    # the drifts that take it beyond half the skin, and the collision must be seen
    skin = 0.2 * R
    pos = [[0.0, 0.0, 0.0], [-20 * R, 0.5 * R, 0.0]]
    p = make_particles(pos, [R, R], RHO)
    sim = Simulation(p, contact=ContactParams(E=40e6, restitution=1.0, mu_s=0.0, mu_d=0.0),
                     skin=skin)
    rebuilds = 0
    orig = sim._rebuild

    def counting():
        nonlocal rebuilds
        rebuilds += 1
        orig()

    sim._rebuild = counting
    v = 0.05 * skin / sim.dt  # a tenth of the half skin per step
    sim.set_particle_velocity([1], velocity=(v, 0, 0))
    e0 = sim.energies()["kinetic"]
    sim.step(int(25 * R / (v * sim.dt)))
    assert rebuilds >= 100
    u = sim.particles.velocities
    m = sim.particles.mass
    # the hit happened (particle 0 moves), momentum and energy (elastic, frictionless) kept
    assert np.linalg.norm(u[0]) > 0.1 * v
    assert np.allclose(m @ u, [m[1] * v, 0, 0], rtol=0, atol=1e-12 * m[1] * v)
    assert sim.energies()["kinetic"] == pytest.approx(e0, rel=1e-3)
    # more than half the skin in one step: refused
    sim.set_particle_velocity([1], velocity=(0.6 * skin / sim.dt, 0, 0))
    with pytest.raises(UnstableError, match="half the Verlet skin"):
        sim.step(5)
