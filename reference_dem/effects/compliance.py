"""Testing-machine compliance: a spring in series with the sample.

A lab rig is not rigid: load cell, frame and grips deform under load, and the displacement the
rig records is its crosshead travel, not the sample's. With the machine a linear spring of
compliance C = 1 / k_machine (mm/N) in series with the sample, the force is the same in both
and, in a quasi-static test, the recorded displacement is

    U = u + C F(u),

u the sample's own (grip) displacement -- the baseline DEM's displacement. Pre-peak this lowers
the apparent stiffness to 1 / (1/k_sample + C) and stretches the curve; post-peak, where the
sample softens faster than the machine unloads (dU/du < 0), a displacement-controlled machine
cannot follow the sample's branch: the crosshead holds at the largest U reached and the force
drops at constant U (a snap-back). The recorded curve is therefore (max_{j<=i} U_j, F_i): the
running maximum of U, which keeps the recorded displacement non-decreasing as a rig's is. The
sample's own states are unchanged by the machine wherever the test is stable (quasi-static
approximation; the dynamic overshoot of a snap is not modelled).

Magnitude ``compliance`` C in mm/N; 0 is a rigid machine, exactly the baseline curve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cohesion_sa.space import Parameter

from .base import Effect


def series_curve(curve, compliance: float) -> np.ndarray:
    """The curve recorded through a machine of ``compliance`` (mm/N), see module docstring.

    curve : (n, 2) array, displacement mm (non-decreasing), force N.
    """
    from reference_dem.tensile.responses import check_curve

    c = check_curve(curve, min_points=1)
    u_rec = np.maximum.accumulate(c[:, 0] + compliance * c[:, 1])
    return np.column_stack([u_rec, c[:, 1]])


@dataclass(frozen=True)
class MachineCompliance(Effect):
    """The recorded displacement includes the deformation F / k_machine of the rig."""

    name = "compliance"
    parameters = (Parameter("compliance", 0.0, 1.0, unit="mm/N", description=(
        "compliance 1/k_machine of the testing machine in series with the sample")),)
    description = "testing-machine compliance (a spring in series with the sample)"

    @property
    def machine_stiffness(self) -> float:
        """k_machine in N/mm (inf when off)."""
        return np.inf if self.magnitude == 0 else 1.0 / self.magnitude

    def transform_curve(self, curve):
        if not self.active:
            return curve
        return series_curve(curve, self.magnitude)
