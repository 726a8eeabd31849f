"""Small engine scenes for the effect tests: rigid-loaded bundles and lattices of fixed spheres.

Every sphere is *fixed* (prescribed motion), so the bond deformations follow the prescribed
velocities exactly and the forces are known in closed form whatever the time step: these scenes
test the effects' physics, not the integrator.
"""

import numpy as np

from reference_dem import BondParams, ContactParams, Simulation, make_particles

R = 1e-3  # m, sphere radius
RHO = 2650.0  # kg/m^3
GAP = 0.02 * R  # surface gap of bonded neighbours, below f_ac (r_i + r_j) = 0.1 R


def bundle(n_pairs, bond=None, speed=0.05, pitch=4.0 * R):
    """``n_pairs`` bonded pairs along x, side by side in a square array in y--z; the left
    spheres are held, the right ones move at ``speed`` (m/s) along +x. Returns
    (sim, moving mask). Pairs are ``pitch`` apart: no contacts and no bonds between pairs."""
    side = int(np.ceil(np.sqrt(n_pairs)))
    yz = np.array([(a * pitch, b * pitch) for a in range(side) for b in range(side)])[:n_pairs]
    left = np.column_stack([np.zeros(n_pairs), yz])
    right = left + [2 * R + GAP, 0.0, 0.0]
    pos = np.vstack([left, right])
    moving = np.r_[np.zeros(n_pairs, bool), np.ones(n_pairs, bool)]
    p = make_particles(pos, np.full(2 * n_pairs, R), RHO, fixed=np.ones(2 * n_pairs, bool))
    sim = Simulation(p, contact=ContactParams(), bond=bond or BondParams())
    counts = sim.activate_bonds(f_ac=0.05)
    assert counts == {"particle": n_pairs, "wall": 0}
    sim.set_particle_velocity(np.flatnonzero(moving), velocity=(speed, 0.0, 0.0))
    return sim, moving


def lattice(nx, ny, nz, bond=None, strain_rate=1.0):
    """A simple-cubic block of bonded spheres (x-, y- and z-neighbours bonded, pitch 2R + GAP)
    under a prescribed uniaxial extension: sphere at x moves at ``strain_rate * x`` (1/s), so
    every x-bond stretches at the same rate and y-, z-bonds do not deform."""
    a = 2 * R + GAP
    grid = np.array([(i * a, j * a, k * a) for i in range(nx) for j in range(ny)
                     for k in range(nz)], dtype=float)
    p = make_particles(grid, np.full(len(grid), R), RHO, fixed=np.ones(len(grid), bool))
    sim = Simulation(p, contact=ContactParams(), bond=bond or BondParams())
    sim.activate_bonds(f_ac=0.05)
    for k, x in enumerate(grid[:, 0]):
        sim.set_particle_velocity([k], velocity=(strain_rate * x, 0.0, 0.0))
    return sim, grid


def bond_area(r1=R, r2=R):
    rb = r1 * r2 / (r1 + r2)
    return np.pi * rb**2
