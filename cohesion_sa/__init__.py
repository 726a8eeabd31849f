"""cohesion-sa: sensitivity analysis, surrogates and sim-to-real gap diagnosis for bonded-particle
DEM models of cohesive soil."""

__version__ = "0.1.0"
