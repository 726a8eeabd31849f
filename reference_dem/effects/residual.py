"""Residual (capillary) cohesion after bond breakage.

A moist soil does not lose all cohesion where its cement bridges break: water menisci between
the separated grains keep pulling them together until they are drawn far enough apart for the
meniscus to snap. The baseline bond is brittle -- once broken, a pair interacts only through
contact -- so its post-peak curve drops to zero as soon as the crack opens. Here every broken
particle--particle bond leaves a bridge that pulls the pair together with a constant force

    F_res = residual_fraction x NSL x A_b,

A_b the bond's area, while the centre distance stays below d_break + ``reach`` (r_i + r_j);
stretched beyond, it is gone for good (the engine's optional law, :class:`reference_dem.BondParams`
``residual_stress`` / ``residual_range``; its closed forms are tested in
``tests/reference_dem/effects/test_residual.py``). The bridges carry load across an opening
crack, so the effect shows in the softening and the tail of the curve and in the energy, while
the peak and the pre-peak stiffness stay the baseline's. Grip bonds keep the baseline's
brittle law: they stand for the rig's glue.

Magnitude ``residual_fraction`` (-), the bridge stress as a fraction of NSL; 0 is the baseline
exactly. ``reach`` (fraction of r_i + r_j, default 0.1: a meniscus spans ~ a tenth of a grain
size) is a fixed setting.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from cohesion_sa.space import Parameter

from .base import Effect


@dataclass(frozen=True)
class ResidualCohesion(Effect):
    """Broken bonds leave a capillary bridge of stress residual_fraction x NSL."""

    name = "residual"
    parameters = (Parameter("residual_fraction", 0.0, 0.5, unit="-", description=(
        "stress of the capillary bridge a broken bond leaves, as a fraction of NSL")),)
    description = "residual capillary cohesion after bond breakage"
    reach: float = 0.1

    def _check_settings(self):
        r = self.reach
        if not (isinstance(r, int | float) and math.isfinite(r) and 0.0 < r <= 1.0):
            raise ValueError(f"effect residual: reach = {r!r}; allowed: a number in (0, 1] "
                             "(fraction of r_i + r_j)")

    def adjust_bond_params(self, bond):
        if not self.active:
            return bond
        return dataclasses.replace(bond, residual_stress=self.magnitude * bond.sigma_max,
                                   residual_range=float(self.reach))
