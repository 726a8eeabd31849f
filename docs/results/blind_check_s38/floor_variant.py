"""Session 38: the refit library with the feature GPs' length-scale floor at 0.35 instead of
0.2 (cohesion_sa.gap.emulators.FEATURE_LENGTH_SCALES patched for this process only), saved as
runs/gap_library/library_quick_level_refit_ls035.joblib for studies/emulator_holdout.py.

    python docs/results/blind_check_s38/floor_variant.py
"""

import warnings

import cohesion_sa.gap.emulators as E
from cohesion_sa.gap.level import level_library
from cohesion_sa.gap.pipeline import EmulatorLibrary

warnings.filterwarnings("ignore")
E.FEATURE_LENGTH_SCALES = (0.35, 100.0)

if __name__ == "__main__":
    raw = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    lib = level_library(raw, 100, store="runs/gap_library", backend="serial", progress=False,
                        refit=True)
    lib.save("runs/gap_library/library_quick_level_refit_ls035.joblib")
