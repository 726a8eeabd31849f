"""Weak plane: which bonds cross it (brute-force oracle) and that they, and only they, break
first under a uniform extension."""

import numpy as np
import pytest
from effect_scenes import GAP, R, lattice

from reference_dem import BondParams
from reference_dem.effects import WeakPlane, make_effect
from reference_dem.effects.weak_plane import crossing_bonds, plane_normal


def test_crossing_bonds_against_brute_force():
    rng = np.random.default_rng(0)
    pos = rng.uniform(-1, 1, (60, 3))
    pos[:5, 0] = 0.0  # centres exactly on the plane x = 0 cross nothing (strict sides)
    bi = rng.integers(0, 60, 300)
    bj = rng.integers(-1, 60, 300)  # -1: grip bonds, never crossing
    for angle in (0.0, 30.0, -45.0):
        n = plane_normal(angle)
        got = crossing_bonds(pos, bi, bj, np.zeros(3), n)
        want = [j >= 0 and (pos[i] @ n) * (pos[j] @ n) < 0 for i, j in zip(bi, bj, strict=True)]
        assert np.array_equal(got, np.array(want))


def test_settings_are_validated():
    with pytest.raises(ValueError, match="position"):
        make_effect("weak_plane", 0.5, position=0.0)
    with pytest.raises(ValueError, match="angle_deg"):
        make_effect("weak_plane", 0.5, angle_deg=80)
    with pytest.raises(ValueError, match="plane_reduction"):
        make_effect("weak_plane", 1.0)


def test_zero_magnitude_is_the_identity():
    sim, _ = lattice(3, 1, 1)
    assert WeakPlane().bond_limits(sim, np.random.default_rng(0)) is None


def test_the_bonds_across_the_plane_and_only_they_break_first():
    """Every x-bond of the block stretches alike, so at a bond strain between (1 - d) eps_f and
    eps_f (eps_f = NSL / (NS d_0)) the broken bonds are exactly those across the plane."""
    nx, ny, nz = 8, 3, 2
    k_n, nsl, d = 1e9, 500e3, 0.5
    bond = BondParams(k_n=k_n, k_t=k_n, sigma_max=nsl, tau_max=nsl)
    rate = 500.0  # 1/s; the spheres are fixed, so the rate only sets the step count
    sim, grid = lattice(nx, ny, nz, bond, strain_rate=rate)
    effect = make_effect("weak_plane", d, position=0.45)
    sigma, tau = effect.bond_limits(sim, np.random.default_rng(0))
    sim.bond_limits(sigma_max=sigma, tau_max=tau)
    b = sim.bonds()
    d0 = 2 * R + GAP
    x_plane = grid[:, 0].min() + 0.45 * np.ptp(grid[:, 0])
    across = (grid[b.i, 0] - x_plane) * (grid[b.j, 0] - x_plane) < 0
    assert across.sum() == ny * nz  # one layer of x-bonds spans the plane
    assert np.allclose(sigma[across], (1 - d) * nsl) and np.all(sigma[~across] == nsl)
    # bond strain rate = rate (the centre distance grows at rate * d0); elastic stress
    # K_n * s_n = K_n * rate * d0 * t reaches (1 - d) NSL at t1 and NSL at t2
    t1 = (1 - d) * nsl / (k_n * rate * d0)
    t2 = nsl / (k_n * rate * d0)
    sim.step(int(0.5 * (t1 + t2) / sim.dt))
    broken = ~sim.bonds().intact
    assert np.array_equal(broken, across)
    assert np.all(sim.bonds().mode[broken] == 1)  # in tension
    sim.step(int(0.6 * t2 / sim.dt))
    x_bonds = np.abs(grid[b.j, 0] - grid[b.i, 0]) > 0.5 * d0
    assert np.array_equal(~sim.bonds().intact, x_bonds)  # y-, z-bonds never deform
