"""The sim-to-real gap: where a model misses the lab curve, which unmodelled effect causes it,
and how far the gap shrinks once that effect is added."""

from .band import Band, resample
from .locate import REGIONS, CurveGap, RegionGap, locate_gap, region_masks

__all__ = ["Band", "CurveGap", "REGIONS", "RegionGap", "locate_gap", "region_masks", "resample"]
