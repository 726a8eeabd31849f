"""Heterogeneous bond strength: per-bond stress limits from a Weibull law.

Real cement bridges between soil grains differ in size and flaws, so their strengths scatter;
the baseline gives every bond the same NSL and TSL. Here each particle--particle bond b gets a
strength factor w_b drawn from a Weibull law with mean 1,

    P(w <= x) = 1 - exp(-(x / lam)^m),    lam = 1 / Gamma(1 + 1/m),

and its limits become sigma_max,b = w_b NSL, tau_max,b = w_b TSL: one factor per bond for both
modes (a bridge that is weak is weak in tension and in shear). The baseline value is the mean.
Grip bonds (particle--grip) stand for the glue of the rig and keep the baseline limits.

The magnitude is the coefficient of variation c of the strength (``weibull_cov``), not the
Weibull modulus m itself, so that magnitude 0 is the baseline exactly (c = 0 <=> m = infinity);
m follows from c by c^2 = Gamma(1 + 2/m) / Gamma(1 + 1/m)^2 - 1 (:func:`weibull_modulus`);
c = 0.2 is m ~ 5.8, c = 0.5 is m ~ 2.1, c = 1 is m = 1 (exponential).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq
from scipy.special import gammaln

from cohesion_sa.space import Parameter

from .base import Effect, particle_bond_mask


def weibull_cov(m: float) -> float:
    """Coefficient of variation of a Weibull law of modulus ``m`` (> 0)."""
    return math.sqrt(math.expm1(gammaln(1 + 2 / m) - 2 * gammaln(1 + 1 / m)))


def weibull_modulus(cov: float) -> float:
    """The Weibull modulus whose coefficient of variation is ``cov`` (in (0, 1]; inf at 0)."""
    c = float(cov)
    if c == 0.0:
        return math.inf
    if not (0.0 < c <= 1.0):
        raise ValueError(f"cov = {cov!r}; allowed: 0 <= cov <= 1 (Weibull modulus >= 1)")
    if c == 1.0:
        return 1.0
    # cov(m) falls monotonically from 1 at m = 1 to 0; m ~ 1.28 / cov for small cov
    return float(brentq(lambda m: weibull_cov(m) - c, 1.0, 10.0 / c, xtol=1e-12, rtol=1e-14))


def weibull_factors(cov: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` strength factors with mean 1 and coefficient of variation ``cov``."""
    m = weibull_modulus(cov)
    if math.isinf(m):
        return np.ones(n)
    return rng.weibull(m, size=n) / math.gamma(1 + 1 / m)


@dataclass(frozen=True)
class WeibullStrength(Effect):
    """Per-bond NSL and TSL scaled by one Weibull factor of mean 1 (see module docstring)."""

    name = "weibull"
    parameters = (Parameter("weibull_cov", 0.0, 0.8, unit="-", description=(
        "coefficient of variation of the bond strength (Weibull law, mean = NSL, TSL)")),)
    description = "heterogeneous bond strength (Weibull law around NSL and TSL)"

    @property
    def modulus(self) -> float:
        """Weibull modulus m of the strength law (inf when off)."""
        return weibull_modulus(self.magnitude)

    def bond_limits(self, sim, rng):
        if not self.active:
            return None
        b = sim.bonds()
        inner = particle_bond_mask(sim)
        w = np.ones(inner.shape[0])
        w[inner] = weibull_factors(self.magnitude, int(inner.sum()), rng)
        return np.asarray(b.sigma_max) * w, np.asarray(b.tau_max) * w
