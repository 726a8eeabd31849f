"""Bad input: clear ValueErrors naming the parameter, its value and what is allowed; runtime
flags turned into DEMError subclasses."""

import numpy as np
import pytest
from dem_helpers import RHO, R, pair

from reference_dem import (
    BondParams,
    ContactParams,
    DEMError,
    Simulation,
    TimeStepError,
    Wall,
    make_particles,
)
from reference_dem.errors import LostParticleError, NaNError


@pytest.mark.parametrize("radius, match", [(0.0, r"radii\[1\] = 0.0"), (-1e-3, r"radii\[1\]"),
                                           (np.nan, r"radii\[1\]")])
def test_bad_radii(radius, match):
    with pytest.raises(ValueError, match=match):
        make_particles([[0, 0, 0], [1, 0, 0]], [1e-3, radius], RHO)


def test_bad_density_positions_shapes():
    with pytest.raises(ValueError, match=r"density\[0\] = 0.0"):
        make_particles([[0, 0, 0]], [1e-3], 0.0)
    with pytest.raises(ValueError, match=r"positions\[1\] = .*nan"):
        make_particles([[0, 0, 0], [np.nan, 0, 0]], [1e-3, 1e-3], RHO)
    with pytest.raises(ValueError, match=r"positions has shape \(2, 2\)"):
        make_particles([[0, 0], [1, 0]], [1e-3, 1e-3], RHO)


def test_bad_masses_in_a_hand_made_particles():
    p = make_particles([[0, 0, 0]], [1e-3], RHO)
    bad = p._replace(mass=np.array([-1.0]))
    with pytest.raises(ValueError, match=r"mass\[0\] = -1.0"):
        Simulation(bad)


@pytest.mark.parametrize("kw, match", [
    ({"E": 0}, r"ContactParams.E = 0; must be a finite number > 0"),
    ({"E_boundary": -5.0}, r"E_boundary = -5.0"),
    ({"restitution": 0.0}, r"restitution = 0.0; allowed range \(0, 1\]"),
    ({"restitution": 1.2}, r"restitution = 1.2"),
    ({"mu_s": -0.1}, r"mu_s = -0.1; must be a finite number >= 0"),
    ({"mu_d": 0.8}, r"mu_d = 0.8 exceeds mu_s = 0.7"),
    ({"mu_d_wall": -1}, r"mu_d_wall = -1"),
    ({"tangential_ratio": 0}, r"tangential_ratio = 0"),
    ({"tension_floor": 2.0}, r"tension_floor = 2.0; allowed range \[0, 1\]"),
])
def test_bad_contact_params(kw, match):
    with pytest.raises(ValueError, match=match):
        ContactParams(**kw)


@pytest.mark.parametrize("kw, match", [
    ({"k_n": 0}, r"BondParams.k_n = 0"), ({"k_t": -1e9}, r"BondParams.k_t = -1000000000.0"),
    ({"sigma_max": 0}, r"sigma_max = 0"), ({"tau_max": np.inf}, r"tau_max = inf"),
    ({"damping": -0.1}, r"damping = -0.1"),
])
def test_bad_bond_params(kw, match):
    with pytest.raises(ValueError, match=match):
        BondParams(**kw)


def test_dt_above_critical_names_both():
    probe = pair()
    crit = probe.critical_time_step()
    with pytest.raises(TimeStepError, match=r"requested dt = .* exceeds the critical time step"):
        pair(dt=1.01 * crit)
    assert issubclass(TimeStepError, ValueError)
    sim = pair(dt=0.99 * crit)
    assert sim.dt == 0.99 * crit
    # activating stiff bonds lowers the critical step below a requested dt: refused
    p = make_particles([[0, 0, 0], [2 * R, 0, 0]], [R, R], RHO)
    sim = Simulation(p, bond=BondParams(k_n=1e14, k_t=1e14), dt=0.9 * crit)
    with pytest.raises(TimeStepError, match="critical"):
        sim.activate_bonds(0.05)
    assert sim.n_bonds == 0  # refused cleanly, nothing activated


def test_critical_step_includes_bonds():
    p = make_particles([[0, 0, 0], [2 * R, 0, 0]], [R, R], RHO)
    sim = Simulation(p, bond=BondParams(k_n=1e13, k_t=1e13))
    before = sim.critical_time_step()
    sim.activate_bonds(0.05)
    m = p.mass[0]
    kb = 1e13 * np.pi * (R / 2) ** 2
    assert sim.critical_time_step() == pytest.approx(0.2 * np.sqrt(m / kb), rel=1e-12)
    assert sim.critical_time_step() < before
    assert sim.dt == sim.critical_time_step()  # dt=None follows the critical step


def test_wall_behind_particles_is_refused():
    p = make_particles([[0, 0, 0], [0, 0, 5e-3]], [R, R], RHO)
    with pytest.raises(ValueError, match=r"wall 0 .* 1 particle centre\(s\) lie on or behind"):
        Simulation(p, walls=[Wall(point=(0, 0, 1e-3), normal=(0, 0, 1))])
    sim = Simulation(p, walls=[Wall(point=(0, 0, 1e-3), normal=(0, 0, 1), active=False)])
    with pytest.raises(ValueError, match="behind"):
        sim.set_wall(0, active=True)
    with pytest.raises(ValueError, match="normal"):
        Wall(normal=(0, 0, 0))


def test_other_arguments():
    p = make_particles([[0, 0, 0]], [R], RHO)
    with pytest.raises(ValueError, match=r"dt_safety = 1.5; allowed range \(0, 1\]"):
        Simulation(p, dt_safety=1.5)
    with pytest.raises(ValueError, match=r"local_damping = 1.0"):
        Simulation(p, local_damping=1.0)
    with pytest.raises(ValueError, match="threads = 0"):
        Simulation(p, threads=0)
    sim = Simulation(p)
    with pytest.raises(ValueError, match=r"f_ac = -0.1"):
        sim.activate_bonds(-0.1)
    with pytest.raises(ValueError, match="before activate_bonds"):
        sim.bond_limits(sigma_max=np.ones(0))
    sim.activate_bonds(0.05)
    with pytest.raises(ValueError, match="twice"):
        sim.activate_bonds(0.05)
    with pytest.raises(ValueError, match="set_bond_params after activate_bonds"):
        sim.set_bond_params(BondParams())


def test_bond_limits_per_bond():
    p = make_particles([[0, 0, 0], [2 * R, 0, 0], [4 * R, 0, 0]], [R, R, R], RHO)
    sim = Simulation(p)
    assert sim.activate_bonds(0.05) == {"particle": 2, "wall": 0}
    with pytest.raises(ValueError, match=r"sigma_max\[1\] = 0.0"):
        sim.bond_limits(sigma_max=np.array([1e5, 0.0]))
    with pytest.raises(ValueError):
        sim.bond_limits(sigma_max=np.ones(3))
    sim.bond_limits(sigma_max=np.array([1e5, 2e5]), tau_max=3e5)
    b = sim.bonds()
    assert b.sigma_max.tolist() == [1e5, 2e5] and b.tau_max.tolist() == [3e5, 3e5]


def test_nan_and_lost_particle_flags_raise():
    p = make_particles([[0, 0, 0], [2 * R, 0, 0]], [R, R], RHO, velocities=[[0, 0, 0], [50, 0, 0]])
    sim = Simulation(p, domain=((-0.01, -0.01, -0.01), (0.01, 0.01, 0.01)), skin=1e-2)
    with pytest.raises(LostParticleError, match="left the simulation domain"):
        sim.step(1000)
    assert issubclass(LostParticleError, DEMError)
    # a state made non-finite behind the shell's back is caught by the kernel's flag
    sim = pair(gap=1e-5)
    sim._P.vel[0, 0] = np.nan
    with pytest.raises(NaNError, match="NaN"):
        sim.step(2)


def test_set_dt_safety_rescales_the_step_and_refuses_bad_factors():
    sim = pair()
    before, c = sim.dt, sim.dt_safety
    sim.set_dt_safety(c / 2)
    assert sim.dt_safety == c / 2
    assert sim.dt == pytest.approx(before / 2, rel=1e-12)  # dt = C · min sqrt(m/k)
    for bad in (0.0, -0.1, 1.5, np.nan):
        with pytest.raises(ValueError, match=r"dt_safety = .*allowed range \(0, 1\]"):
            sim.set_dt_safety(bad)
    assert sim.dt_safety == c / 2  # a refused factor changes nothing
    # a requested fixed dt above the new critical step is refused, the factor kept
    probe = pair()
    fixed = pair(dt=0.9 * probe.critical_time_step())
    with pytest.raises(TimeStepError, match="critical"):
        fixed.set_dt_safety(probe.dt_safety / 2)
    assert fixed.dt_safety == probe.dt_safety
