"""Suite-wide settings.

BLAS is limited to one thread: the suite runs on 2 cores, and scikit-learn's GP fits with
multi-threaded BLAS fought over them (a 200-point fit took 20-30 s instead of 1.5 s). numba's own
threads (OpenMP layer) are not affected.
"""

import os

os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
os.environ.setdefault("MPLBACKEND", "Agg")

from threadpoolctl import threadpool_limits  # noqa: E402

threadpool_limits(limits=1, user_api="blas")
