"""Session 34: do the model's packings 8-99 and a blind set's own specimens differ along the
directed test's directions? The baseline at Table 1's middle point is run on every model
packing (8-99, data/packings) and on as many of the sets' own specimens (their packings
folders), and each candidate at its reference magnitude on the model packings (paired with
the baseline there: its direction). Printed: per feature the two pools' mean difference in sd
and, per candidate, the directed z of the one pool's mean against the other's (the test's
weights: the diagonal metric blind to the baseline emulator's jacobian; two-sample variance).

    python docs/results/blind_check_s34/pool_offset.py out/s33/blind_s33_208{7,8,9}_k5_own
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

PARAMS = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}
CANDIDATES = ("weibull", "weak_plane", "compliance", "viscosity", "residual")


def features(job):
    from cohesion_sa.gap.features import curve_features, run_fracture_offset
    from cohesion_sa.gap.synth import DEMRunner, _effects
    from reference_dem.tensile.packing import PackingCache

    cache_dir, seed, effect, magnitude = job
    runner = DEMRunner(cache=PackingCache(cache_dir) if cache_dir else None)
    eff = () if effect is None else _effects(effect, magnitude, None)
    curve = np.asarray(runner(PARAMS, "quick", seed, eff), dtype=float)
    return curve_features(curve, run_fracture_offset(runner.last_meta))


def main(set_dirs):
    from cohesion_sa.gap.directed import (
        baseline_jacobian,
        recalibration_metric,
        reference_magnitude,
    )
    from cohesion_sa.gap.features import FEATURES, SD_FLOOR
    from cohesion_sa.gap.pipeline import MODEL_PACKINGS, EmulatorLibrary, _space

    model_seeds = list(range(*MODEL_PACKINGS))
    own = []
    for d in map(Path, set_dirs):
        for f in sorted((d / "packings").glob("*.txt")):
            own.append((str(d / "packings"), int(f.name.split("_seed")[1].split("_")[0])))
    own = own[:len(model_seeds)]
    jobs = [(None, s, None, 0.0) for s in model_seeds] + [(c, s, None, 0.0) for c, s in own]
    mags = {c: reference_magnitude(_space(c)) for c in CANDIDATES}
    for c in CANDIDATES:
        jobs += [(None, s, c, mags[c]) for s in model_seeds]
    with ProcessPoolExecutor(2) as pool:
        F = list(pool.map(features, jobs, chunksize=4))
    n = len(model_seeds)
    M, Own = np.array(F[:n]), np.array(F[n:n + len(own)])
    E = {c: np.array(F[n + len(own) + i * n: n + len(own) + (i + 1) * n])
         for i, c in enumerate(CANDIDATES)}
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    J = baseline_jacobian(lib.baseline, PARAMS)
    cols = (np.all(np.isfinite(M), 0) & np.all(np.isfinite(Own), 0) & np.all(np.isfinite(J), 1))
    for c in CANDIDATES:
        cols &= np.all(np.isfinite(E[c]), 0)
    sd = np.sqrt(np.maximum(np.var(M, 0, ddof=1), SD_FLOOR ** 2))
    diff = np.nanmean(Own, 0) - np.nanmean(M, 0)
    out = {"model_packings": n, "own_specimens": len(own), "features": list(FEATURES),
           "own_minus_model_sd": [round(float(x), 3) for x in diff / sd],
           "se_sd": round(float(np.sqrt(1 / n + 1 / len(own))), 3)}
    S = np.cov(M[:, cols], rowvar=False) + np.diag(SD_FLOOR[cols] ** 2)
    A = recalibration_metric(np.diag(np.diag(S)), J[cols])
    z = {}
    for c in CANDIDATES:
        w = A @ np.mean(E[c][:, cols] - M[:, cols], 0)
        v = w @ (0.5 * (S + np.cov(Own[:, cols], rowvar=False))) @ w
        z[c] = round(float(diff[cols] @ w / np.sqrt(v * (1 / n + 1 / len(own)))), 2)
    out["directed_z_own_minus_model"] = z
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
