"""Cell-list neighbour search against the brute-force O(N^2) oracle; Verlet list upkeep."""

import numpy as np
import pytest

from reference_dem import ContactParams, Simulation, make_particles
from reference_dem.neighbours import pairs_brute_force, pairs_within


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("factor, skin", [(1.0, 0.0), (1.0, 2e-4), (1.05, 0.0)])
def test_cell_list_equals_brute_force(seed, factor, skin):
    rng = np.random.default_rng(seed)
    n = 1500
    # polydisperse (radii span a factor 3) in an elongated box, dense enough for many pairs
    pos = rng.uniform(0, 1, (n, 3)) * np.array([0.04, 0.015, 0.01])
    radii = rng.uniform(0.5e-3, 1.5e-3, n)
    start, pi, pj = pairs_within(pos, radii, factor, skin)
    got = np.stack([pi, pj], axis=1)
    want = pairs_brute_force(pos, radii, factor, skin)
    assert len(want) > 1000
    assert np.array_equal(got, want)  # same pairs, same (i, j ascending) order
    assert np.array_equal(np.diff(start), np.bincount(pi, minlength=n))


def test_degenerate_layouts():
    # all particles on a line (a 1-cell-thick grid) and one isolated particle
    x = np.zeros((50, 3))
    x[:, 0] = np.arange(50) * 1.9e-3
    r = np.full(50, 1e-3)
    _, pi, pj = pairs_within(x, r, 1.0, 0.0)
    assert np.array_equal(np.stack([pi, pj], 1), pairs_brute_force(x, r, 1.0, 0.0))
    _, pi, pj = pairs_within(np.zeros((1, 3)), np.ones(1), 1.0, 0.0)
    assert pi.size == 0


def test_verlet_list_is_rebuilt_and_keeps_history():
    # a dense random gas moving fast enough for several rebuilds: every touching pair must be
    # in the list at every step, checked against brute force after each block of steps
    rng = np.random.default_rng(5)
    n = 300
    pos = rng.uniform(0, 0.012, (n, 3))
    r = rng.uniform(0.4e-3, 0.6e-3, n)
    keep = np.ones(n, bool)
    # remove deep initial overlaps so the gas is well behaved
    for i in range(n):
        if keep[i]:
            d = np.linalg.norm(pos - pos[i], axis=1)
            clash = (d < 0.9 * (r + r[i])) & keep
            clash[i] = False
            keep[clash] = False
    p = make_particles(pos[keep], r[keep], 2650, velocities=rng.normal(0, 1.0, (keep.sum(), 3)))
    sim = Simulation(p, contact=ContactParams(E=40e6, restitution=0.8))
    rebuilds = 0
    orig = sim._rebuild

    def counting():
        nonlocal rebuilds
        rebuilds += 1
        orig()

    sim._rebuild = counting
    for _ in range(20):
        sim.step(50)
        x = sim.particles.positions
        touching = pairs_brute_force(x, sim.particles.radius, 1.0, 0.0)
        # the Verlet list holds internal indices: map them to the user's (order[k])
        ui, uj = sim._order[sim._C.pi], sim._order[sim._C.pj]
        listed = set(zip(np.minimum(ui, uj).tolist(), np.maximum(ui, uj).tolist(),
                         strict=True))
        assert all((int(i), int(j)) in listed for i, j in touching)
        # touching pairs (and only those) are flagged as contacts
        assert sim.n_contacts == len(touching)
    assert rebuilds >= 3
