"""Session 34: the baseline's features at Table 1's middle point on each packing population
the diagnosis meets -- the model's packings 8-67 (compacted before session 33) and 68-99
(session 33), the blind check's old pool 1000-1039, and blind sets' own specimens (their
packings folders) -- saved per run (npz) and summarised per population against the model's
8-99: mean difference in sd of 8-99 and its standard error, per feature (JSON).

    python docs/results/blind_check_s34/pool_features.py OUT.npz out/s33/blind_s33_208{7,8,9}_k5_own
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

PARAMS = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}


def features(job):
    from cohesion_sa.gap.features import curve_features, run_fracture_offset
    from cohesion_sa.gap.synth import DEMRunner
    from reference_dem.tensile.packing import PackingCache

    cache_dir, seed = job
    runner = DEMRunner(cache=PackingCache(cache_dir) if cache_dir else None)
    curve = np.asarray(runner(PARAMS, "quick", seed, ()), dtype=float)
    return curve_features(curve, run_fracture_offset(runner.last_meta))


def main(out, set_dirs, workers=1):
    from cohesion_sa.gap.features import FEATURES, SD_FLOOR

    groups = {"model_8_67": [(None, s) for s in range(8, 68)],
              "model_68_99": [(None, s) for s in range(68, 100)],
              "pool_1000_1039": [(None, s) for s in range(1000, 1040)]}
    own = []
    for d in map(Path, set_dirs):
        own += [(str(d / "packings"), int(f.name.split("_seed")[1].split("_")[0]))
                for f in sorted((d / "packings").glob("*.txt"))]
    groups["own"] = own
    jobs = [j for g in groups.values() for j in g]
    with ProcessPoolExecutor(workers) as pool:
        F = np.array(list(pool.map(features, jobs, chunksize=4)))
    arrays, i = {}, 0
    for name, g in groups.items():
        arrays[name] = F[i:i + len(g)]
        i += len(g)
    np.savez(out, features=np.array(FEATURES), **arrays)
    ref = np.vstack([arrays["model_8_67"], arrays["model_68_99"]])
    sd = np.sqrt(np.maximum(np.nanvar(ref, 0, ddof=1), SD_FLOOR ** 2))
    for name, A in arrays.items():
        diff = (np.nanmean(A, 0) - np.nanmean(ref, 0)) / sd
        print(json.dumps({"population": name, "runs": len(A), "features": list(FEATURES),
                          "minus_model_8_99_sd": [round(float(x), 3) for x in diff],
                          "se_sd": round(float(np.sqrt(1 / len(A) + 1 / len(ref))), 3),
                          "mean": [round(float(x), 4) for x in np.nanmean(A, 0)]}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
