"""Start a design of 5 s runs on 2 workers and press Ctrl-C (SIGINT) once the runs are in flight.

The SIGINT is sent 1 s after the first worker process is alive (not at a fixed time after the
start: on a loaded machine the workers can take longer than that to spawn, and a SIGINT that
lands before the pool exists is not what this checks). Prints ``interrupted SECONDS`` -- from the
SIGINT to KeyboardInterrupt reaching the caller -- or ``completed`` if the design ran to the end.
"""

import multiprocessing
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
    # a process started in the background by a non-interactive shell inherits SIGINT ignored,
    # and Python then installs no KeyboardInterrupt handler: install it, as a terminal would have
    signal.signal(signal.SIGINT, signal.default_int_handler)
    store = sys.argv[1]
    sent = {}

    def press_ctrl_c():
        t_end = time.perf_counter() + 30.0
        while not multiprocessing.active_children() and time.perf_counter() < t_end:
            time.sleep(0.05)
        time.sleep(1.0)  # the first runs (5 s each) are now in flight
        sent["t"] = time.perf_counter()
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=press_ctrl_c, daemon=True).start()
    try:
        run_design(Delayed(5.0), designs.lhs(Ishigami().space(), 6), store, workers=2,
                   progress=False)
        print("completed")
    except KeyboardInterrupt:
        print(f"interrupted {time.perf_counter() - sent['t']:.2f}")
