"""Bond viscosity: a dashpot in parallel with every bond spring (loading-rate dependence).

The baseline bond is elastic--brittle, so a quasi-static test does not depend on the loading
rate; a moist clay bridge is viscous. The engine's bond carries an optional viscous force
-c_n v_n n - c_t v_t, with c = 2 beta sqrt(m_eff K A_b), beta the fraction of the bond spring's
critical damping (:class:`reference_dem.BondParams` ``damping``); this effect sets beta. The
viscous force adds to the grip force in proportion to the rate of deformation (so the curve
depends on the pull speed) and dissipates energy (``energies()["bond_viscous"]``); breakage is
judged on the elastic stress, so a faster pull carries more force at the same bond strain.

The stability of the explicit step bounds beta: with dt omega = C (the time-step safety factor,
0.2 by default) the central-difference scheme with a dashpot needs
C <= 2 (sqrt(1 + beta^2) - beta), i.e. beta <= (4 - C^2) / (4 C) = 4.95 at C = 0.2; the
parameter's upper bound is 4.

Magnitude ``bond_damping`` beta (-); 0 is the baseline (no viscous force, exactly).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from cohesion_sa.space import Parameter

from .base import Effect


@dataclass(frozen=True)
class BondViscosity(Effect):
    """Viscous bond damping at ``bond_damping`` times critical."""

    name = "viscosity"
    parameters = (Parameter("bond_damping", 0.0, 4.0, unit="-", description=(
        "viscous damping of the bonds as a fraction of critical")),)
    description = "bond viscosity (loading-rate dependence)"

    def adjust_bond_params(self, bond):
        if not self.active:
            return bond
        return dataclasses.replace(bond, damping=bond.damping + self.magnitude)
