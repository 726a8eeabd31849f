"""The 128-run library's feature GPs refitted with another optimiser seed (same runs, same
floor): how far the blind answers move with the GP fit alone (session 25).

    python docs/results/blind_check_s25/refit_rs.py SEED

writes runs/gap_library/library_quick_rsSEED.joblib.
"""
import dataclasses
import sys
import time
from pathlib import Path

from cohesion_sa.gap.emulators import GPFeatureEmulator
from cohesion_sa.gap.pipeline import N_BASELINE, N_TRAINING, EmulatorLibrary, run_training

if __name__ == "__main__":
    rs = int(sys.argv[1])
    t = time.time()
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    opts = {"backend": "local", "workers": 2, "progress": False, "retry_failed": False}
    def refit(effect, n, model):
        space, X, curves, fr = run_training("quick", effect, n, Path("runs/gap_library"), 0, opts)
        fe = GPFeatureEmulator.fit(space, X, curves, fr, random_state=rs)
        return dataclasses.replace(model, features=fe)
    lib.baseline = refit(None, N_BASELINE, lib.baseline)
    lib.candidates = {k: refit(k, N_TRAINING, v) for k, v in lib.candidates.items()}
    lib.save(f"runs/gap_library/library_quick_rs{rs}.joblib")
    print("refit", rs, f"{time.time() - t:.0f} s", flush=True)
