"""The sim-to-real gap: where a model misses the lab curve, which unmodelled effect causes it,
and how far the gap shrinks once that effect is added."""

from .diagnose import Diagnosis, diagnose
from .features import FEATURES, REGION_OF, REGIONS, curve_features

__all__ = ["Diagnosis", "FEATURES", "REGIONS", "REGION_OF", "curve_features", "diagnose"]
