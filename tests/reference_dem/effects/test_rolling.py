"""Rolling resistance: the effect sets mu_r of the contact law, and the torque follows."""

import numpy as np
import pytest

from reference_dem import ContactParams, Simulation, make_particles
from reference_dem.effects import RollingResistance, make_effect

R = 1e-3


def _pressed_pair(contact):
    """Two fixed spheres overlapping by 2 um (a steady normal force of ~0.08 N)."""
    pos = np.array([[0.0, 0.0, 0.0], [2 * R - 2e-6, 0.0, 0.0]])
    p = make_particles(pos, np.full(2, R), 2650.0, fixed=np.ones(2, bool))
    return Simulation(p, contact=contact)


def test_zero_magnitude_is_the_identity():
    c = ContactParams()
    assert RollingResistance().adjust_contact_params(c) is c
    assert make_effect("rolling", 0.2).adjust_contact_params(c).rolling_friction == 0.2
    with pytest.raises(ValueError, match="rolling_friction = -0.1"):
        make_effect("rolling", -0.1)


@pytest.mark.parametrize("mu_r", [0.0, 0.1, 0.3])
def test_rolling_torque_is_mu_r_reff_fn(mu_r):
    base = ContactParams(E=40e6, mu_s=0.0, mu_d=0.0)
    sim = _pressed_pair(make_effect("rolling", mu_r).adjust_contact_params(base))
    # rolls about z, fast enough that the cap |w| I_red / dt (~ 2e-5 N m at 10 rad/s) stays
    # above mu_r R_eff F_n (1.2e-5 N m at mu_r = 0.3)
    sim.set_particle_velocity([1], omega=(0.0, 0.0, 20.0))
    sim.step(3)
    fn = np.linalg.norm(sim.particle_forces()[1])  # frictionless: the normal force only
    t = sim.particle_torques()
    # R_eff = R/2; exact for the constant-torque law
    assert t[1, 2] == pytest.approx(-mu_r * (R / 2) * fn, rel=1e-9, abs=1e-30)
    assert t[0, 2] == pytest.approx(mu_r * (R / 2) * fn, rel=1e-9, abs=1e-30)
