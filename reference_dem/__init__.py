"""reference_dem: a compact, verified numba DEM of bonded spheres and the soil tensile test.

Public API::

    from reference_dem import (Particles, make_particles, ContactParams, BondParams, Wall,
                               Simulation, Snapshot, read_packing, write_packing, DEMError)
"""

import os

# the OpenMP layer: TBB slowed down over long runs here and workqueue was slower than serial
os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")

from .errors import (  # noqa: E402
    DEMError,
    LostParticleError,
    NaNError,
    NeighbourOverflowError,
    TimeStepError,
    UnstableError,
)
from .packing_io import read_packing, write_packing  # noqa: E402
from .params import BondParams, ContactParams, Wall  # noqa: E402
from .simulation import BondView, Simulation, Snapshot  # noqa: E402
from .state import Particles, make_particles  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "BondParams", "BondView", "ContactParams", "DEMError", "LostParticleError", "NaNError",
    "NeighbourOverflowError", "Particles", "Simulation", "Snapshot", "TimeStepError",
    "UnstableError", "Wall", "make_particles", "read_packing", "write_packing",
]
