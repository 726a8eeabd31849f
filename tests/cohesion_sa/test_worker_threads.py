"""A local worker limits numba's threads without breaking a later compilation.

Spawned workers re-import the calling script, so numba is often imported (and its thread pool
launched) before the worker sets its thread count. Changing NUMBA_NUM_THREADS then makes the
next compilation in that worker -- any run on a cold numba cache -- fail with "Cannot set
NUMBA_NUM_THREADS to a different value once the threads have been launched": every run of a
design failed that way once (a study script importing cohesion_sa at the top, fresh cache).
"""

import os
import subprocess
import sys

SCRIPT = r"""
import pickle
import numba
import numpy as np
from numba import njit, prange

@njit(parallel=True)
def warm(x):
    s = 0.0
    for i in prange(x.size):
        s += x[i]
    return s

warm(np.ones(16))  # the thread pool is launched with 2 threads

from cohesion_sa.execution import _worker_init
_worker_init(pickle.dumps(None), None, 1)

@njit(parallel=True)
def fresh(x):  # compiled after the worker set its threads: a cold-cache run
    s = 0.0
    for i in prange(x.size):
        s += 2.0 * x[i]
    return s

print(fresh(np.ones(16)), numba.get_num_threads())
"""


def test_worker_thread_limit_survives_a_fresh_compilation():
    env = {**os.environ, "NUMBA_NUM_THREADS": "2", "NUMBA_THREADING_LAYER": "omp"}
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["32.0", "1"]
