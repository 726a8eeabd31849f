"""The 128-run library's feature GPs refitted with another optimiser seed (same runs, same
floor): how far the blind answers move with the GP fit alone."""
import dataclasses, sys, time
from pathlib import Path
from cohesion_sa.gap.emulators import GPFeatureEmulator
from cohesion_sa.gap.pipeline import EmulatorLibrary, run_training, N_BASELINE, N_TRAINING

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
