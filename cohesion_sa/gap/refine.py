"""A calibration corrected by the DEM runs made at it: one step of output space mapping.

The diagnosis calibrates each model through its emulator, and the DEM check then runs the
model at that point. Where the emulator is off there, the runs miss the lab by the emulator's
error as well as by the model's: a right effect calibrated through a biased emulator keeps a
gap it would not have at its DEM-best point, and the gap "after" overstates what is left.

The DEM runs at the calibrated point x0 measure that error: b = F̄(x0) − μ(x0), the mean of the
m specimens' features minus the emulated means (per feature). Taking it as constant near x0,
the model is μ(x) + b, and calibrating that to the lab gives x1, the point the emulator would
have chosen had it been right at x0 (Bandler's output space mapping, one step; a first-order
bias correction of the emulator, as in Kennedy & O'Hagan's discrepancy with a constant term).
b carries the specimens' scatter, sd s/√m per feature, which is added to the emulator's own
variance wherever the corrected model is judged. New DEM runs at x1, on packings other than
those b was measured on, then give the gap of the refined calibration without reusing that
scatter (on the same packings the refined point would have been tuned to their noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .calibrate import Calibration, LabFeatures, calibrate
from .features import SD_FLOOR


@dataclass(frozen=True)
class BiasCorrected:
    """``emulator`` plus a constant feature offset ``bias`` (p,), whose own uncertainty
    ``bias_sd`` (p,) adds to the emulator's variance (sd in quadrature); the space and specimen
    scatter are the emulator's."""

    emulator: object
    bias: np.ndarray
    bias_sd: np.ndarray

    @property
    def space(self):
        return self.emulator.space

    @property
    def replicate_sd(self):
        return self.emulator.replicate_sd

    def predict_features(self, X):
        mu, sd = self.emulator.predict_features(X)
        return (np.asarray(mu, float) + self.bias,
                np.sqrt(np.asarray(sd, float) ** 2 + self.bias_sd ** 2))


def measured_bias(cal: Calibration, runs) -> tuple[np.ndarray, np.ndarray]:
    """(bias, bias_sd), each (p,): the runs' mean features (``runs``, (m, p), the model at
    ``cal.params``) minus the emulated means there (``cal.features``), and the sd of that mean
    (the runs' sample sd, floored at :data:`cohesion_sa.gap.features.SD_FLOOR`, over √m); 0
    for a feature outside ``cal.mask`` or not defined on every run."""
    F = np.atleast_2d(np.asarray(runs, float))
    m = F.shape[0]
    if m < 2:
        raise ValueError(f"measured_bias needs at least 2 runs at the calibrated point, got {m}")
    if F.shape[1] != cal.features.size:
        raise ValueError(f"runs have {F.shape[1]} features, the calibration "
                         f"{cal.features.size}")
    use = cal.mask & np.all(np.isfinite(F), axis=0)
    bias = np.zeros(F.shape[1])
    sd = np.zeros(F.shape[1])
    bias[use] = F[:, use].mean(axis=0) - cal.features[use]
    sd[use] = np.maximum(F[:, use].std(axis=0, ddof=1), SD_FLOOR[use]) / np.sqrt(m)
    return bias, sd


def refined_calibration(emulator, cal: Calibration, runs, lab: LabFeatures, *,
                        seed: int = 0) -> Calibration:
    """The calibration of ``emulator`` to ``lab`` corrected by the DEM ``runs`` made at
    ``cal`` (its calibration to the same lab; module docstring), judged on ``cal.mask``."""
    bias, sd = measured_bias(cal, runs)
    return calibrate(BiasCorrected(emulator, bias, sd), lab, seed=seed, mask=cal.mask)
