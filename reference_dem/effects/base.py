"""The effect protocol: an optional, parameterised physics extension of the tensile test.

An *effect* is something real soil samples (or the rigs that test them) do and the baseline DEM
does not. Each effect is a small frozen dataclass with

* ``name`` -- its registry name (:data:`reference_dem.effects.EFFECTS`);
* ``parameters`` -- its calibratable parameter(s) as :class:`cohesion_sa.space.Parameter`
  (bounds, unit); the first is the *magnitude*, and magnitude 0 is the baseline, exactly;
* ``magnitude`` -- the value of that first parameter; other fields are fixed settings
  (e.g. where a weak plane lies) that are not calibrated;
* hooks, called in this order by the tensile test (``run_tensile_test(..., effects=...)``), each the
  identity by default:

  ``adjust_config(config) -> config``
      before the packing is made (resolution, geometry);
  ``adjust_micro(micro) -> micro``
      the five micro-parameters (SI, :class:`~reference_dem.tensile.preparation.MicroParams`);
  ``adjust_bond_params(bond) -> bond``
      the engine's :class:`~reference_dem.BondParams` given to every bond at activation;
  ``adjust_contact_params(contact) -> contact``
      the engine's :class:`~reference_dem.ContactParams` (from preparation on);
  ``bond_limits(sim, rng) -> (sigma_max, tau_max) or None``
      per-bond stress limits (Pa, arrays of length ``sim.n_bonds``) set right after activation
      through ``sim.bond_limits``; ``rng`` is a ``numpy.random.Generator`` seeded explicitly by
      the caller; None leaves the limits alone;
  ``transform_curve(curve) -> curve``
      the recorded (n, 2) curve (mm, N), e.g. what the testing machine adds.

Several effects compose in the order given (their bond limits multiply, their curve transforms
chain). With magnitude 0 every hook returns its input unchanged (the object itself, or None for
``bond_limits``), so a run with a zero-magnitude effect is bit-identical to the baseline run --
each effect's tests check this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from cohesion_sa.space import Parameter


@dataclass(frozen=True)
class Effect:
    """Base class of the effects: identity hooks and the magnitude check.

    Subclasses set the class attributes ``name``, ``parameters`` and ``description``, declare
    their settings as dataclass fields after ``magnitude``, validate them in
    ``_check_settings`` and override the hooks they need.
    """

    name: ClassVar[str] = "effect"
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    description: ClassVar[str] = ""
    magnitude: float = 0.0

    def __post_init__(self):
        p = self.parameters[0]
        try:
            m = float(self.magnitude)
        except (TypeError, ValueError):
            raise ValueError(f"effect {self.name}: {p.name} = {self.magnitude!r} is not a "
                             "number") from None
        if not (math.isfinite(m) and p.low <= m <= p.high):
            raise ValueError(f"effect {self.name}: {p.name} = {self.magnitude!r} {p.unit}; "
                             f"allowed: {p.low:g} to {p.high:g} {p.unit} (0 = off)")
        object.__setattr__(self, "magnitude", m)
        self._check_settings()

    def _check_settings(self) -> None:
        """Validate the settings (subclasses); raise ValueError naming the field."""

    @property
    def active(self) -> bool:
        """False at magnitude 0 (every hook is then the identity)."""
        return self.magnitude != 0.0

    @property
    def parameter_name(self) -> str:
        """Name of the magnitude parameter (unique across the library)."""
        return self.parameters[0].name

    def settings(self) -> dict:
        """JSON-able description: name, magnitude and the settings (part of store keys)."""
        from dataclasses import fields

        out = {"effect": self.name, self.parameter_name: self.magnitude}
        for f in fields(self):
            if f.name != "magnitude":
                out[f.name] = getattr(self, f.name)
        return out

    # ------------------------------------------------------------------ hooks (identity)
    def adjust_config(self, config):
        return config

    def adjust_micro(self, micro):
        return micro

    def adjust_bond_params(self, bond):
        return bond

    def adjust_contact_params(self, contact):
        return contact

    def bond_limits(self, sim, rng: np.random.Generator):
        return None

    def transform_curve(self, curve: np.ndarray) -> np.ndarray:
        return curve


def particle_bond_mask(sim) -> np.ndarray:
    """True for particle--particle bonds, False for particle--grip bonds (length n_bonds)."""
    return np.asarray(sim.bonds().j) >= 0
