"""Session 35: each model's residuals on its level runs (the runs of
cohesion_sa.gap.level.measure_level, reused from the library's store), mean and median per
feature, saved for level_huber.py.

    python docs/results/blind_check_s35/level_residuals.py   # writes out/s35/level_residuals.npz
"""

import numpy as np

from cohesion_sa.gap.emulators import _from_zero
from cohesion_sa.gap.features import feature_matrix
from cohesion_sa.gap.level import LEVEL_DESIGN_SEED, LEVEL_PACKINGS, level_design
from cohesion_sa.gap.pipeline import EmulatorLibrary, design_runs, model_seed_offset

if __name__ == "__main__":
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    out = {}
    for eff, em in {None: lib.baseline, **lib.candidates}.items():
        d = level_design(em.space, 100, LEVEL_DESIGN_SEED + model_seed_offset(eff))
        X, c, f = design_runs("quick", eff, d, LEVEL_PACKINGS, "runs/gap_library",
                              {"backend": "serial", "progress": False})
        F = feature_matrix([_from_zero(x) for x in c], f)
        mu, sd = em.predict_features(X)
        R = F - mu
        out[eff or "baseline"] = {"X": X, "F": F, "mu": mu, "sd": sd}
        print(eff, "mean", np.nanmean(R, 0).round(3), "median", np.nanmedian(R, 0).round(3))
    np.savez("out/s35/level_residuals.npz",
             **{f"{k}_{a}": v[a] for k, v in out.items() for a in v})
