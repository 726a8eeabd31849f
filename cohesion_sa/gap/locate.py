"""Where does a model curve miss the lab band? Gap by curve region, against replicate scatter.

Regions are cut on the lab mean curve F̄(u) with peak F_p at u_p:

``pre_peak``   0 ≤ u < u_a, with u_a the first grid point where F̄ ≥ 0.8 F_p (the loading branch)
``peak``       u_a ≤ u ≤ u_b, with u_b the last point after u_p with F̄ ≥ 0.8 F_p
``softening``  u_b < u ≤ u_c, with u_c the last point after u_b with F̄ ≥ 0.1 F_p
``tail``       u > u_c (residual force after rupture)

The score of a model curve F_m in a region is the RMS of the standardised residual

    z(u) = (F_m(u) − F̄(u)) / (s(u) · sqrt(1 + 1/K)),

with s the replicate scatter (floored, see :mod:`cohesion_sa.gap.band`) and K replicates. For a
model that behaves like one more replicate, z has unit variance, so the score is about 1. The
threshold of a region is the larger of :data:`MIN_THRESHOLD` and the largest leave-one-out score of
the replicates themselves (each replicate scored against the band of the others, with K − 1): a
model whose gap exceeds what the lab's own replicates show is off in that region.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .band import Band, resample

REGIONS = ("pre_peak", "peak", "softening", "tail")
PEAK_LEVEL = 0.8
"""Fraction of the peak force bounding the peak region."""
TAIL_LEVEL = 0.1
"""Fraction of the peak force below which the post-peak curve is the tail."""
MIN_THRESHOLD = 2.0
"""A region's RMS standardised residual must exceed this to count as a gap: twice the scatter
expected of one more replicate. It guards against leave-one-out thresholds from few replicates
that happen to agree unusually well."""


def region_masks(band: Band) -> dict[str, np.ndarray]:
    """Boolean masks over ``band.grid`` for each of :data:`REGIONS`."""
    mean = np.nan_to_num(band.mean)
    peak = mean.max()
    i_peak = int(np.argmax(mean))
    above = mean >= PEAK_LEVEL * peak
    i_a = int(np.argmax(above))  # first point at 80 % of peak (at or before the peak)
    i_b = i_peak
    while i_b + 1 < mean.size and mean[i_b + 1] >= PEAK_LEVEL * peak:
        i_b += 1
    i_c = i_b
    while i_c + 1 < mean.size and mean[i_c + 1] >= TAIL_LEVEL * peak:
        i_c += 1
    idx = np.arange(mean.size)
    return {
        "pre_peak": idx < i_a,
        "peak": (idx >= i_a) & (idx <= i_b),
        "softening": (idx > i_b) & (idx <= i_c),
        "tail": idx > i_c,
    }


def standardised_residual(model_force: np.ndarray, band: Band,
                          model_std: np.ndarray | None = None) -> np.ndarray:
    """z(u) on the band's grid (NaN where the band or the model is unobserved).

    ``model_std`` (an emulator's own uncertainty on the grid) is added in quadrature to the
    replicate term, so that an emulated curve is not blamed for its emulator's error.
    """
    var = band.scatter**2 * (1.0 + 1.0 / band.k)
    if model_std is not None:
        var = var + np.asarray(model_std, dtype=float) ** 2
    return (model_force - band.mean) / np.sqrt(var)


def region_scores(z: np.ndarray, masks: dict[str, np.ndarray]) -> dict[str, float]:
    """RMS of z over each region (NaN for an empty or unobserved region)."""
    out = {}
    for name in REGIONS:
        zz = z[masks[name] & np.isfinite(z)]
        out[name] = float(np.sqrt(np.mean(zz**2))) if zz.size else float("nan")
    return out


@dataclass(frozen=True)
class RegionGap:
    """The gap of one curve in one region."""

    region: str
    score: float
    threshold: float
    mean_residual_N: float

    @property
    def significant(self) -> bool:
        return bool(np.isfinite(self.score) and self.score > self.threshold)


@dataclass(frozen=True)
class CurveGap:
    """The gap of a model curve against a lab band, by region and overall.

    Attributes
    ----------
    regions : dict of str to RegionGap
    relative_rms : float
        RMS of (F_m − F̄) over the whole grid divided by the band's peak force; the size of the gap
        used for "before" and "after" (shrink = 1 − after/before).
    overall_score : float
        RMS of z over the whole grid.
    """

    regions: dict
    relative_rms: float
    overall_score: float

    @property
    def significant_regions(self) -> tuple[str, ...]:
        return tuple(r for r, g in self.regions.items() if g.significant)

    @property
    def significant(self) -> bool:
        return bool(self.significant_regions)

    def to_dict(self) -> dict:
        return {
            "relative_rms": self.relative_rms,
            "overall_score": self.overall_score,
            "significant_regions": list(self.significant_regions),
            "regions": {
                r: {"score": g.score, "threshold": g.threshold, "significant": g.significant,
                    "mean_residual_N": g.mean_residual_N}
                for r, g in self.regions.items()
            },
        }


def leave_one_out_thresholds(band: Band) -> dict[str, float]:
    """Per region, max(MIN_THRESHOLD, the largest replicate-vs-others score)."""
    masks = region_masks(band)
    worst = dict.fromkeys(REGIONS, 0.0)
    if band.k >= 3:
        for i in range(band.k):
            z = standardised_residual(band.forces[i], band.without(i))
            for r, s in region_scores(z, masks).items():
                if np.isfinite(s):
                    worst[r] = max(worst[r], s)
    return {r: max(MIN_THRESHOLD, worst[r]) for r in REGIONS}


def locate_gap(model_curve, band: Band, thresholds: dict[str, float] | None = None, *,
               model_std: np.ndarray | None = None) -> CurveGap:
    """Score a model curve ((n, 2): mm, N) against a lab band region by region.

    ``model_std``: an emulated curve's standard deviation on ``band.grid`` (see
    :func:`standardised_residual`); leave it out for a simulated (DEM) curve.
    """
    f_model = resample(model_curve, band.grid)
    masks = region_masks(band)
    z = standardised_residual(f_model, band, model_std)
    scores = region_scores(z, masks)
    thresholds = thresholds or leave_one_out_thresholds(band)
    resid = f_model - band.mean
    regions = {}
    for r in REGIONS:
        sel = masks[r] & np.isfinite(resid)
        regions[r] = RegionGap(r, scores[r], thresholds[r],
                               float(np.mean(resid[sel])) if sel.any() else float("nan"))
    ok = np.isfinite(resid)
    rel = float(np.sqrt(np.mean(resid[ok] ** 2)) / band.peak)
    zz = z[np.isfinite(z)]
    return CurveGap(regions, rel, float(np.sqrt(np.mean(zz**2))))
