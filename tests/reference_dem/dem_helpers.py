"""Small builders shared by the engine tests (two-particle set-ups in SI units)."""

import numpy as np

from reference_dem import BondParams, ContactParams, Simulation, make_particles

R = 1e-3  # m
RHO = 2650.0  # kg/m3


def pair(gap=0.0, v=0.0, r1=R, r2=R, contact=None, bond=None, dt=None, **kw):
    """Two spheres on the x axis, surface gap ``gap``, approaching each other at +-v."""
    pos = [[0.0, 0.0, 0.0], [r1 + r2 + gap, 0.0, 0.0]]
    vel = [[v, 0.0, 0.0], [-v, 0.0, 0.0]]
    p = make_particles(pos, [r1, r2], RHO, velocities=vel, **kw)
    return Simulation(p, contact=contact or ContactParams(), bond=bond or BondParams(), dt=dt)


def bonded_pair(gap=0.0, bond=None, contact=None, fixed=(True, True), dt_factor=0.25):
    """Two spheres bonded at gap ``gap``; both fixed (prescribed motion) by default."""
    pos = [[0.0, 0.0, 0.0], [2 * R + gap, 0.0, 0.0]]
    p = make_particles(pos, [R, R], RHO, fixed=np.array(fixed))
    sim = Simulation(p, contact=contact or ContactParams(), bond=bond or BondParams())
    counts = sim.activate_bonds(f_ac=0.05)
    assert counts == {"particle": 1, "wall": 0}
    return sim


def bond_constants(r1=R, r2=R):
    rb = r1 * r2 / (r1 + r2)
    area = np.pi * rb**2
    inertia = np.pi * rb**4 / 4
    return rb, area, inertia, 2 * inertia
