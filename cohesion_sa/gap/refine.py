"""A calibration corrected by the DEM runs made at it: one step of output space mapping.

The diagnosis calibrates each model through its emulator, and the DEM check then runs the
model at that point. Where the emulator is off there, the runs miss the lab by the emulator's
error as well as by the model's: a right effect calibrated through a biased emulator keeps a
gap it would not have at its DEM-best point, and the gap "after" overstates what is left.

The m DEM runs at the calibrated point x0 measure that error, b = F̄(x0) − μ(x0) per feature,
but b also carries the specimens' scatter (sd s/√m). How much of b is the emulator's error is
what the emulator itself says: a Gaussian-process emulator (:class:`cohesion_sa.gap.emulators.
GPFeatureEmulator`) is conditioned on the runs, its kernel and noise kept (``with_runs``), so
at x0 its mean moves by σ²/(σ² + s²/m) of b (σ its own sd there, s the specimen scatter it
fitted; 0.2 - 0.7 for the quick library's baseline at the centre of its space, m = 10) and
elsewhere by its posterior covariance with x0 over σ² times that (mostly less, as its length
scales say; more near a range bound or where its training runs are sparse, up to 2x seen
within 0.15 of a range there); its sd shrinks near x0 likewise. A feature not defined on some
runs is conditioned on the others. The updated emulator calibrated to the lab gives x1
(Bandler's output space mapping, one step, with the correction weighted as Kennedy & O'Hagan's
discrepancy would weight it). An emulator with no posterior to update (an analytic stand-in,
whose sd is zero) is shifted by the whole of b instead (:class:`BiasCorrected`: a constant
first-order correction, b's sd added to its variance). New DEM runs at x1, on packings other
than those b was measured on, then give the gap of the refined calibration without reusing that
scatter (on the same packings the refined point would have been tuned to their noise).

Why not the whole of b for the GP emulators too (the rule of sessions 14 - 16): b's scatter is
then taken for emulator error, and along a direction the lab barely constrains (YM against NSL)
the recalibration can follow it far (conditioning damps the shift; it does not know the
ridge): in blind set 2049 two effect-free labs went YM 35.5 → 24.7, NSL 653 → 784 (truth
32.6 / 700) and 45.1 → 33.2, 649 → 804 (43.7 / 678), and their refined runs missed the lab by
more than the first (gap 0.55 → 0.64, 0.47 → 0.52): two false alarms. Conditioned, the first
went to 31.8 / 707 and fitted (p 0.49): "no gap" for both (docs/STATUS.md, #6 session 17).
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


def correction_of(emulator) -> str:
    """How :func:`corrected_emulator` corrects ``emulator``: "conditioned" (a posterior updated
    by the runs) or "shifted" (the whole measured bias added); a diagnosis records it."""
    return "conditioned" if hasattr(emulator, "with_runs") else "shifted"


def corrected_emulator(emulator, cal: Calibration, runs):
    """``emulator`` corrected by the DEM ``runs`` ((m, p) features, m >= 2) made at ``cal``'s
    point (module docstring): conditioned on them where it has a posterior to update
    (``with_runs``; the features outside ``cal.mask`` are left out), else shifted by their
    measured bias (:class:`BiasCorrected`)."""
    F = np.atleast_2d(np.asarray(runs, float))
    if F.shape[0] < 2:
        raise ValueError(f"corrected_emulator needs at least 2 runs at the calibrated point, "
                         f"got {F.shape[0]}")
    if F.shape[1] != cal.features.size:
        raise ValueError(f"runs have {F.shape[1]} features, the calibration "
                         f"{cal.features.size}")
    if correction_of(emulator) == "conditioned":
        F = np.where(cal.mask, F, np.nan)
        return emulator.with_runs(np.tile(np.asarray(cal.x, float), (F.shape[0], 1)), F)
    bias, sd = measured_bias(cal, F)
    return BiasCorrected(emulator, bias, sd)


def refined_calibration(emulator, cal: Calibration, runs, lab: LabFeatures, *,
                        seed: int = 0) -> Calibration:
    """The calibration of ``emulator`` to ``lab`` corrected by the DEM ``runs`` made at
    ``cal`` (its calibration to the same lab; :func:`corrected_emulator`), judged on
    ``cal.mask``."""
    return calibrate(corrected_emulator(emulator, cal, runs), lab, seed=seed, mask=cal.mask)
