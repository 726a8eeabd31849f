"""Session 38: the library variants scored by studies/emulator_holdout.py, built from the stored
runs of runs/gap_library: "cond" (the levelled emulators conditioned on their level runs, the
kernels kept) and "refit" (cohesion_sa.gap.level.refit_on_level; level_library(refit=True)
gives the same library, checked equal at 50 points a model).

    python docs/results/blind_check_s38/variants.py
"""

import time

import numpy as np

from cohesion_sa.gap.emulators import GPFeatureEmulator, ModelEmulator, _from_zero
from cohesion_sa.gap.features import FEATURES, feature_matrix
from cohesion_sa.gap.level import LEVEL_DESIGN_SEED, LEVEL_PACKINGS, level_design, level_of
from cohesion_sa.gap.pipeline import (
    N_BASELINE,
    N_TRAINING,
    EmulatorLibrary,
    design_runs,
    model_seed_offset,
    run_training,
)

STORE = "runs/gap_library"
RUN_OPTS = {"backend": "serial", "progress": False}
N_LEVEL = 100
SEED = 0


def main():
    lib = EmulatorLibrary.load(f"{STORE}/library_quick_level.joblib")
    models = {None: lib.baseline, **lib.candidates}
    cond, refit = {}, {}
    for effect, em in models.items():
        t0 = time.time()
        n = N_BASELINE if effect is None else N_TRAINING
        space, Xt, ct, ft = run_training("quick", effect, n, STORE, SEED, RUN_OPTS)
        Ft = feature_matrix([_from_zero(c) for c in ct], ft)
        design = level_design(em.space, N_LEVEL,
                              SEED + LEVEL_DESIGN_SEED + model_seed_offset(effect))
        Xl, cl, fl = design_runs("quick", effect, design, LEVEL_PACKINGS[:N_LEVEL], STORE,
                                 RUN_OPTS)
        Fl = feature_matrix([_from_zero(c) for c in cl], fl)
        bare = em.with_level(np.zeros(len(FEATURES)), np.zeros(len(FEATURES)))
        lv = level_of(bare, Xl, Fl, effect or "baseline")
        assert np.allclose(lv.bias, em.level), (lv.bias, em.level)
        cond[effect] = em.with_runs(Xl, Fl)
        feats = GPFeatureEmulator.fit_features(space, np.vstack([Xt, Xl]),
                                               np.vstack([Ft + lv.bias, Fl]), random_state=SEED)
        refit[effect] = ModelEmulator(feats, em.curves, np.zeros(len(FEATURES)), lv.bias_sd)
        print(effect, len(ct), len(cl), "replicate sd", np.round(em.replicate_sd, 3),
              "refit", np.round(feats.replicate_sd, 3), f"{time.time() - t0:.0f} s", flush=True)
    for tag, models in (("cond", cond), ("refit", refit)):
        models = dict(models)
        base = models.pop(None)
        out = EmulatorLibrary(lib.config, base, models, {**lib.meta, "variant": tag})
        out.save(f"{STORE}/library_quick_level_{tag}.joblib")


if __name__ == "__main__":
    main()
