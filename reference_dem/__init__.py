"""reference_dem: a compact, verified numba DEM of bonded spheres and the soil tensile test.

Public API::

    from reference_dem import (Particles, make_particles, ContactParams, BondParams, Wall,
                               Simulation, Snapshot, read_packing, write_packing, DEMError)
"""

import os
from pathlib import Path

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


def _kernel_sources(package: Path) -> list[Path]:
    """What the on-disk cache was compiled from, in a fixed order: every module of the package,
    since a kernel also freezes the constants it reads from other modules (arrays.py's rows,
    say) into its code."""
    return sorted(f for f in package.rglob("*.py") if "__pycache__" not in f.parts)


def _invalidate_stale_numba_cache(package: Path | None = None) -> bool:
    """Drop numba's on-disk cache of this package when any of its modules changed; returns
    whether it did.

    numba keys a cached function on its own file only, and a kernel carries the compiled code
    of the kernels it calls from other modules, so after an edit of one module the others'
    cached kernels would silently run the old code (session 22 measured a stale integrator
    running a contact kernel 2.7x slower than its source). A hash of every module,
    kept beside the cache in ``__pycache__``, guards against it: when it differs, every
    ``*.nbi``/``*.nbc`` under the package goes and the next call compiles afresh (~3 min).
    A read-only install (numba then caches in the user's directory) is left alone: pip
    rewrites all of a package's files, so every index is renewed by its file's time stamp.
    """
    import hashlib

    here = Path(__file__).parent if package is None else Path(package)
    digest = hashlib.sha256()
    for f in _kernel_sources(here):
        digest.update(f.relative_to(here).as_posix().encode())
        digest.update(f.read_bytes())
    stamp = here / "__pycache__" / "numba_sources.sha256"
    new = digest.hexdigest()
    try:
        if stamp.exists() and stamp.read_text() == new:
            return False
        stamp.parent.mkdir(exist_ok=True)
        for pattern in ("*.nbi", "*.nbc"):
            for f in here.rglob(pattern):
                if f.parent.name == "__pycache__":
                    f.unlink(missing_ok=True)
        stamp.write_text(new)
    except OSError:  # read-only install: nothing to invalidate
        return False
    return True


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
