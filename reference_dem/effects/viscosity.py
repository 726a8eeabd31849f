"""Bond viscosity: a dashpot in parallel with every bond spring (loading-rate dependence).

The baseline bond is elastic--brittle, so a quasi-static test does not depend on the loading
rate; a moist clay bridge is viscous. The engine's bond carries an optional viscous force
-c_n v_n n - c_t v_t, with c = 2 beta sqrt(m_eff K A_b), beta the fraction of the bond spring's
critical damping (:class:`reference_dem.BondParams` ``damping``); this effect sets beta. The
viscous force adds to the grip force in proportion to the rate of deformation (so the curve
depends on the pull speed) and dissipates energy (``energies()["bond_viscous"]``); breakage is
judged on the elastic stress, so a faster pull carries more force at the same bond strain.

The stability of the explicit step bounds beta. For one bond with dt omega = C (omega =
sqrt(K A / m_eff)) the central-difference scheme with a dashpot needs
C <= 2 (sqrt(1 + beta^2) - beta), beta <= 4.95 at C = 0.2. A bonded packing is stricter: its
highest mode has a frequency and a damping ratio several times the single bond's (each sphere
has ~6 bonds), so the admissible beta shrinks with the coordination. Measured on the quick bar at
Table 1's middle levels (contact-limited step, dt omega ~ 0.02): beta = 3 ran clean, beta = 4
went unstable (grip force ringing to 4-5 x the peak), both at the time-step factor C = 0.2. The
parameter's upper bound is therefore 2. The test runs at C = 0.5 (``Preparation.dt_safety``); the
dashpot's limit scales as beta C, so this effect lowers the factor to min(C, 0.4 / beta): beta C
<= 0.4, half the product that went unstable (C stays 0.5 up to beta = 0.8, and beta = 2 runs at
the 0.2 where beta = 3 ran clean).
At the quasi-static pull speed of the tensile test the effect is mild: beta = 3 raised the work to
failure by ~13 % and left F_max and the stiffness within 1 % (data/synthetic).

Magnitude ``bond_damping`` beta (-); 0 is the baseline (no viscous force, exactly).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from cohesion_sa.space import Parameter

from .base import Effect

BETA_DT_LIMIT = 0.4
"""The largest beta x dt_safety a viscous run is given (see the module docstring)."""


@dataclass(frozen=True)
class BondViscosity(Effect):
    """Viscous bond damping at ``bond_damping`` times critical."""

    name = "viscosity"
    parameters = (Parameter("bond_damping", 0.0, 2.0, unit="-", description=(
        "viscous damping of the bonds as a fraction of critical")),)
    description = "bond viscosity (loading-rate dependence)"

    def adjust_config(self, config):
        if not self.active:
            return config
        c = min(config.preparation.dt_safety, BETA_DT_LIMIT / self.magnitude)
        return config.replace(preparation__dt_safety=c)

    def adjust_bond_params(self, bond):
        if not self.active:
            return bond
        return dataclasses.replace(bond, damping=bond.damping + self.magnitude)
