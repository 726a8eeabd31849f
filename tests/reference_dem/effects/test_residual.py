"""Residual capillary cohesion: the bridge a broken bond leaves, in closed form."""

import numpy as np
import pytest
from effect_scenes import GAP, R, bond_area, bundle

from reference_dem import BondParams
from reference_dem.effects import ResidualCohesion, make_effect

NSL = 500e3


def _bond(fraction, reach=0.1):
    return make_effect("residual", fraction, reach=reach).adjust_bond_params(
        BondParams(k_n=1e9, k_t=1e9, sigma_max=NSL, tau_max=1e12))


def test_zero_magnitude_is_the_identity_and_settings_are_checked():
    bond = BondParams()
    assert ResidualCohesion().adjust_bond_params(bond) is bond
    b = _bond(0.2, reach=0.05)
    assert b.residual_stress == pytest.approx(0.2 * NSL) and b.residual_range == 0.05
    with pytest.raises(ValueError, match="reach = 0"):
        make_effect("residual", 0.2, reach=0)
    with pytest.raises(ValueError, match="residual_fraction = 0.9"):
        make_effect("residual", 0.9)


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.3])
def test_broken_bonds_pull_with_fraction_nsl_area_until_out_of_reach(fraction):
    """Three pairs stretched at constant speed: after the break each pulls back with
    fraction x NSL x A_b (exact: fixed spheres), gone once stretched reach x 2R further; the
    bridge's work is -F x reach x 2R per pair."""
    v, reach, n = 0.5, 0.1, 3
    sim, moving = bundle(n, _bond(fraction, reach), speed=v)
    while sim.bonds().intact.any():
        sim.step(1)
    x_break = sim.particles.positions[moving, 0].copy()
    sim.step(1)
    pull = -sim.particle_forces()[moving, 0]
    assert pull == pytest.approx(np.full(n, fraction * NSL * bond_area()), rel=1e-12, abs=1e-30)
    steps = int(np.ceil(reach * 2 * R / (v * sim.dt))) + 2
    sim.step(steps)
    assert np.all(sim.particles.positions[moving, 0] > x_break + reach * 2 * R)
    assert np.all(sim.particle_forces()[moving, 0] == 0.0)
    work = sim.energies()["work_residual"]
    assert work == pytest.approx(-n * fraction * NSL * bond_area() * reach * 2 * R, rel=0.02,
                                 abs=1e-30)  # 2 %: the first and last steps are partial
    assert GAP < reach * 2 * R  # the scene's bonded gap is well inside the bridge's reach
