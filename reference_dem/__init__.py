"""reference_dem: a compact, verified numba DEM of bonded spheres and the soil tensile test.

Public API::

    from reference_dem import (Particles, make_particles, ContactParams, BondParams, Wall,
                               Simulation, Snapshot, read_packing, write_packing, DEMError)
"""

import os

# the OpenMP layer: TBB slowed down over long runs here and workqueue was slower than serial
os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
# GNU OpenMP's waiting between parallel regions (two per step, two per neighbour search; only
# a Simulation with threads > 1 has any; process-wide, and read only when the OpenMP runtime
# loads, so it holds for what runs after this import -- README). Measured at N2000 in
# alternating processes (docs/STATUS.md, #2 session 18): the active policy, the worker
# spinning for its next region, gave the second thread 1.64x / 1.57x over one (medians of 14
# and 10 pairs) against 1.49x / 1.37x with the passive policy of sessions 9 - 17 (a spin of
# 10,000 rounds, then sleep), whose long spin alone (1e7 rounds, passive) did not help
# (1.31x); with a busy loop on the other core 0.41 - 0.54x against 0.27 - 0.38x (two threads
# there are slower than one either way). A round is ~24 ns here, so 1e7 rounds bound the spin
# after the last region of a call to ~0.25 s of one core, after which the worker sleeps.
os.environ.setdefault("OMP_WAIT_POLICY", "ACTIVE")
os.environ.setdefault("GOMP_SPINCOUNT", "10000000")


_KERNEL_MODULES = ("arrays.py", "laws.py", "contacts.py", "bondforce.py", "integrator.py",
                   "neighbours.py", "verlet.py")


def _invalidate_stale_numba_cache() -> None:
    """Drop numba's on-disk cache when any module of this package changed.

    numba keys a cached function on its own file only, so a kernel that calls a changed function
    in another module would silently run the old code. A hash of all sources guards against it.
    """
    import hashlib
    from pathlib import Path

    here = Path(__file__).parent
    digest = hashlib.sha256()
    for f in sorted(here / m for m in _KERNEL_MODULES):
        digest.update(f.name.encode())
        digest.update(f.read_bytes())
    stamp_dir = here / "__pycache__"
    stamp = stamp_dir / "numba_sources.sha256"
    new = digest.hexdigest()
    try:
        if stamp.exists() and stamp.read_text() == new:
            return
        stamp_dir.mkdir(exist_ok=True)
        for pattern in ("*.nbi", "*.nbc"):
            for f in stamp_dir.glob(pattern):
                f.unlink(missing_ok=True)
        stamp.write_text(new)
    except OSError:  # read-only install: nothing to invalidate
        pass


_invalidate_stale_numba_cache()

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
