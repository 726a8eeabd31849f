"""reference_dem: a compact, verified numba DEM of bonded spheres and the soil tensile test."""

__version__ = "0.1.0"
