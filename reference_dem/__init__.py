"""reference_dem: a compact, verified numba DEM of bonded spheres and the soil tensile test.

Public API::

    from reference_dem import (Particles, make_particles, ContactParams, BondParams, Wall,
                               Simulation, Snapshot, read_packing, write_packing, DEMError)
"""

import os

# the OpenMP layer: TBB slowed down over long runs here and workqueue was slower than serial
os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
# GNU OpenMP's waiting between parallel regions (two per step). Its default spin-then-sleep
# made a region cost ~1-8 ms on a loaded 2-core machine (numba's pool plus the main thread are
# more threads than cores, so libgomp throttles the spin to 1000 rounds); pure passive waiting
# costs ~40 us a region, which at N ~ 2,000 (a 240 us step) made 2 threads slower than 1.
# A bounded spin of 10,000 rounds before sleeping: 2 threads 1.34x / 1.72x over 1 at N2000 /
# N8000 with the other core busy, against 0.84x / 0.78x passive (studies/benchmark_dem.py).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("GOMP_SPINCOUNT", "10000")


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
