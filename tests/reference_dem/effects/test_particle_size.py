"""Particle size: an exact configuration change."""

import pytest

from reference_dem.effects import ParticleSize, make_effect
from reference_dem.tensile.config import CONFIGS


def test_zero_magnitude_returns_the_same_configuration():
    cfg = CONFIGS["quick"]
    assert ParticleSize().adjust_config(cfg) is cfg


@pytest.mark.parametrize("change", [-0.3, 0.1, 0.25])
def test_only_the_mean_radius_changes(change):
    cfg = CONFIGS["quick"]
    new = make_effect("particle_size", change).adjust_config(cfg)
    assert new.sizes.mean_radius == pytest.approx(cfg.sizes.mean_radius * (1 + change), rel=1e-15)
    assert new.sizes.spread == cfg.sizes.spread
    assert (new.geometry, new.preparation, new.pull) == (cfg.geometry, cfg.preparation, cfg.pull)
    assert new.name != cfg.name  # a different run configuration, so a different store key
    # particle count at the same solid fraction scales as (1 + change)^-3 (rounding: +- 1)
    want = cfg.expected_particles() / (1 + change) ** 3
    assert abs(new.expected_particles() - want) <= 1.0


def test_out_of_range_is_refused():
    with pytest.raises(ValueError, match="radius_change"):
        make_effect("particle_size", 0.3)
