"""Start a design of 5 s runs on 2 workers and press Ctrl-C (SIGINT) after 1.5 s.

Prints the seconds until KeyboardInterrupt reached the caller and the worker pids, one line each.
"""

import os
import signal
import sys
import threading
import time

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami
from cohesion_sa.execution import run_design
from cohesion_sa.models import Delayed

if __name__ == "__main__":
    store = sys.argv[1]
    threading.Timer(1.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    t0 = time.perf_counter()
    try:
        run_design(Delayed(5.0), designs.lhs(Ishigami().space(), 6), store, workers=2,
                   progress=False)
    except KeyboardInterrupt:
        print(f"interrupted {time.perf_counter() - t0:.2f}")
