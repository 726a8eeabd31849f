"""Run a 20-point design of the slow :class:`Logged` model into a store (crash test driver).

Usage: python _crash_driver.py STORE LOG WORKERS
"""

import sys

from _exec_models import Logged

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami
from cohesion_sa.execution import run_design

N_POINTS = 20

if __name__ == "__main__":
    store, log, workers = sys.argv[1], sys.argv[2], int(sys.argv[3])
    design = designs.lhs(Ishigami().space(), N_POINTS, seed=5)
    frame = run_design(Logged(log), design, store, backend="local", workers=workers,
                       progress=False)
    print(f"done {int((frame.status == 'ok').sum())} computed {int((~frame.cached).sum())}")
