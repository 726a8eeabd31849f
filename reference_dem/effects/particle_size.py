"""Particle size (resolution): the sample is built of larger or smaller spheres.

A DEM sample's spheres are not the soil's grains: the modeller picks a radius, and stiffness
and energy of a bonded packing depend on it (bond stiffness per length scales with r, strength
per area does not, see :mod:`reference_dem.tensile.config`). A lab curve is the continuum
limit; a model calibrated at one resolution may carry a resolution gap. This effect scales the
mean particle radius of the configuration by 1 + ``radius_change`` (spread, geometry and
preparation unchanged), so it needs its own packings (the packing cache key includes the
sizes). Negative values refine, positive coarsen; bounds -0.3..+0.25 keep at least two
diameters across the narrowest section of the quick preset (11 mm; the configuration refuses
coarser) and the quick preset below ~1,300 particles.

Magnitude ``radius_change`` (-); 0 returns the configuration unchanged (the same object).
"""

from __future__ import annotations

from dataclasses import dataclass

from cohesion_sa.space import Parameter

from .base import Effect


@dataclass(frozen=True)
class ParticleSize(Effect):
    """Mean particle radius scaled by 1 + radius_change."""

    name = "particle_size"
    parameters = (Parameter("radius_change", -0.3, 0.25, unit="-", description=(
        "relative change of the mean particle radius (resolution)")),)
    description = "particle size / resolution of the sample"

    def adjust_config(self, config):
        if not self.active:
            return config
        r = config.sizes.mean_radius * (1.0 + self.magnitude)
        return config.replace(name=f"{config.name}@r{r:.4g}mm", sizes__mean_radius=r)
