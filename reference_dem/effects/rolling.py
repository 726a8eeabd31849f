"""Rolling resistance between grains.

Real soil grains are angular and rough; spheres roll on each other far too easily, so a packing
of spheres is weaker in shear and more mobile after bond breakage than the soil it stands for.
The usual remedy is a rolling-resistance torque: the engine's optional law
(:class:`reference_dem.ContactParams` ``rolling_friction``; Ai et al. 2011, model A) applies
M = -mu_r R_eff F_n w_roll / |w_roll| at every compressive contact, R_eff = r_i r_j / (r_i + r_j),
capped so that it stops the relative rolling within a step instead of reversing it. In the
tensile test contacts carry little load before the peak (the bonds do), so the effect acts mostly
where the broken halves slide and roll over each other: the softening, the tail and the energy.

Magnitude ``rolling_friction`` mu_r (-); 0 is the baseline exactly. Typical values for sands and
silts: 0.05--0.3.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from cohesion_sa.space import Parameter

from .base import Effect


@dataclass(frozen=True)
class RollingResistance(Effect):
    """Rolling-resistance torque mu_r R_eff F_n at particle contacts."""

    name = "rolling"
    parameters = (Parameter("rolling_friction", 0.0, 0.5, unit="-", description=(
        "rolling-resistance coefficient mu_r of the particle contacts")),)
    description = "rolling resistance between grains (angularity)"

    def adjust_contact_params(self, contact):
        if not self.active:
            return contact
        return dataclasses.replace(contact, rolling_friction=contact.rolling_friction
                                   + self.magnitude)
