"""The effect library: optional, parameterised physics extensions of the tensile test.

Each effect (protocol in :mod:`.base`) is off at magnitude 0 and extends the baseline model by
one calibratable parameter:

==============  ==================  =====================================================
name            parameter           what it adds
==============  ==================  =====================================================
weibull         weibull_cov (-)     per-bond strength scatter (Weibull, mean NSL/TSL)
weak_plane      plane_reduction     weaker bonds across a plane (a flaw)
compliance      compliance (mm/N)   testing-machine spring in series with the sample
viscosity       bond_damping (-)    viscous bonds (loading-rate dependence)
particle_size   radius_change (-)   a different particle radius (resolution)
residual        residual_fraction   capillary bridges left by broken bonds (x NSL)
rolling         rolling_friction    rolling resistance at grain contacts (mu_r)
==============  ==================  =====================================================

``make_effect("weibull", 0.3)`` builds one; ``run_tensile_test(..., effects=[...])`` runs the
tensile test with a sequence of them.
"""

from __future__ import annotations

from dataclasses import fields

from .base import Effect
from .compliance import MachineCompliance
from .particle_size import ParticleSize
from .residual import ResidualCohesion
from .rolling import RollingResistance
from .viscosity import BondViscosity
from .weak_plane import WeakPlane
from .weibull import WeibullStrength

EFFECTS: dict[str, type[Effect]] = {
    cls.name: cls
    for cls in (WeibullStrength, WeakPlane, MachineCompliance, BondViscosity, ParticleSize,
                ResidualCohesion, RollingResistance)
}
"""Registry: effect name -> class."""


def make_effect(name: str, magnitude: float = 0.0, **settings) -> Effect:
    """The effect ``name`` at ``magnitude`` with optional settings (e.g. ``position`` of a weak
    plane); raises ValueError for an unknown name or a bad value."""
    try:
        cls = EFFECTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"effect {name!r} is unknown; allowed: {', '.join(EFFECTS)}") from None
    try:
        return cls(magnitude, **settings)
    except TypeError:
        known = [f.name for f in fields(cls) if f.name != "magnitude"]
        raise ValueError(f"effect {name!r}: unknown setting(s) {', '.join(sorted(settings))}; "
                         f"allowed: {', '.join(known) or 'none'}") from None


def effect_parameter(name: str):
    """The magnitude :class:`~cohesion_sa.space.Parameter` of effect ``name``."""
    return make_effect(name).parameters[0]


__all__ = ["EFFECTS", "BondViscosity", "Effect", "MachineCompliance", "ParticleSize",
           "ResidualCohesion", "RollingResistance", "WeakPlane", "WeibullStrength",
           "effect_parameter", "make_effect"]
