"""Session 38: the viscosity model's nonlinearity GP against held-out DEM runs, by the feature
GPs' length-scale floor (cohesion_sa.gap.emulators.FEATURE_LENGTH_SCALES is (0.2, 100)).

Fitted as the refit fits it (the 128 training runs moved by the level correction and the 100
level runs), scored on the 20 held-out points of studies/emulator_holdout.py --seed 1 (four
packings each, in the store). Run from the repository root:

    python docs/results/blind_check_s38/viscosity_length_scale.py
"""

import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, "studies")

from emulator_holdout import draw_points, holdout_seeds  # noqa: E402

from cohesion_sa.gap.emulators import NOISE_FLOOR, _from_zero, noise_bounds  # noqa: E402
from cohesion_sa.gap.features import feature_matrix  # noqa: E402
from cohesion_sa.gap.level import level_of, level_runs  # noqa: E402
from cohesion_sa.gap.pipeline import (  # noqa: E402
    N_TRAINING,
    EmulatorLibrary,
    _dem_runs,
    run_training,
)
from cohesion_sa.surrogates import GPSurrogate  # noqa: E402

STORE = Path("runs/gap_library")
RUN_OPTS = {"backend": "serial", "progress": False}
NONLINEARITY = 1


def main():
    warnings.filterwarnings("ignore")
    em = EmulatorLibrary.load(STORE / "library_quick.joblib").candidates["viscosity"]
    space = em.space
    _, Xt, ct, ft = run_training("quick", "viscosity", N_TRAINING, STORE, 0, RUN_OPTS)
    Ft = feature_matrix([_from_zero(c) for c in ct], ft)
    Xl, Fl, _ = level_runs("quick", "viscosity", space, 100, store=STORE, seed=0,
                           run_opts=RUN_OPTS)
    lv = level_of(em.with_level(np.zeros(7), np.zeros(7)), Xl, Fl)
    j = NONLINEARITY
    X = space.to_design(np.vstack([Xt, Xl]))
    y = np.r_[Ft[:, j] + lv.bias[j], Fl[:, j]]
    points = draw_points("viscosity", 20, 1)
    held = []
    for i, p in enumerate(points):
        curves, fr = _dem_runs("quick", "viscosity", p, holdout_seeds(i, 4), STORE)
        held.append(np.nanmean(feature_matrix([_from_zero(c) for c in curves], fr)[:, j]))
    held = np.array(held)
    XH = space.to_design(np.array([[p[n] for n in space.names] for p in points]))
    for floor in (0.2, 0.35, 0.5, 1.0):
        gp = GPSurrogate(bounds=space.design_bounds, noise=True,
                         noise_bounds=noise_bounds(y, NOISE_FLOOR[j]),
                         length_scale_bounds=(floor, 100.0), n_restarts_optimizer=2,
                         random_state=0).fit(X, y)
        mean, _ = gp.latent(XH)
        print(f"floor {floor}: rms error {np.sqrt(np.mean((mean - held) ** 2)):.4f}, "
              f"bias {np.mean(mean - held):+.4f}, noise sd {np.sqrt(gp.noise_variance_):.4f}")


if __name__ == "__main__":
    main()
