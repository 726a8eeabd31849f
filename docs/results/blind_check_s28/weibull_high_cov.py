"""Is the Weibull emulator biased at high bond-strength scatter? At random points of the
calibration space with weibull_cov in a high band [0.65, 0.8] (where the blind sets' Weibull labs
went "unexplained": 2064 case014 0.70, 2066 case014 0.76, 2067 case018 0.70, 2068 case006 0.70)
and in a control band [0.3, 0.5], the library's Weibull emulator is compared with DEM runs on
fresh packings (1200 ..): per feature the emulator's mean minus the DEM mean, in units of the
DEM specimens' sd, and the DEM sd over the emulator's (constant) replicate sd. Run from the
repository root (the library built): python docs/results/blind_check_s28/weibull_high_cov.py
"""

import json
import os
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
warnings.filterwarnings("ignore")
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from cohesion_sa.gap.features import FEATURES, feature_matrix  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary, _dem_runs  # noqa: E402

POINTS, SPECIMENS = 6, 6
BANDS = {"high": (0.65, 0.8), "control": (0.3, 0.5)}

if __name__ == "__main__":
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    em = lib.candidates["weibull"]
    space = em.space
    rng = np.random.default_rng(28)
    seeds = list(range(1200, 1200 + SPECIMENS))
    out = {}
    for band, (lo, hi) in BANDS.items():
        bias, ratio = [], []
        for _ in range(POINTS):
            u = rng.random((1, len(space.names)))
            x = space.to_physical(space.from_unit(u))[0]
            params = dict(zip(space.names, map(float, x), strict=True))
            params["weibull_cov"] = lo + (hi - lo) * rng.random()
            params.update(space.fixed)
            X = np.array([[params[n] for n in space.names]])
            mu, _ = em.predict_features(X)
            curves, offs = _dem_runs("quick", "weibull", params, seeds,
                                     store=Path("runs/gap_library"))
            F = feature_matrix(curves, offs)
            sd = np.nanstd(F, axis=0, ddof=1)
            bias.append((mu[0] - np.nanmean(F, axis=0)) / sd)
            ratio.append(sd / em.replicate_sd)
            print(band, {k: round(float(v), 3) if v < 1e5 else f"{v:.3g}"
                         for k, v in params.items()},
                  "bias/sd", np.round(bias[-1], 2), flush=True)
        bias, ratio = np.array(bias), np.array(ratio)
        out[band] = {f: {"mean_bias_in_dem_sd": round(float(np.nanmean(bias[:, i])), 3),
                         "rms_bias_in_dem_sd": round(float(np.sqrt(np.nanmean(bias[:, i] ** 2))),
                                                     3),
                         "dem_sd_over_emulator_sd": round(float(np.nanmedian(ratio[:, i])), 3)}
                     for i, f in enumerate(FEATURES)}
    print(json.dumps(out, indent=1))
