"""Session 34: are the model packings' few pre-peak drops a property of small seeds? Forty new
packings of seeds 200-239 (compacted here, into a scratch cache) run as pool_features.py runs
the others (the baseline at Table 1's middle point); prints their share of runs with a drop.

    python docs/results/blind_check_s34/small_seed_drops.py out/s34/packings_small
"""

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pool_features import features  # noqa: E402

if __name__ == "__main__":
    cache = sys.argv[1]
    seeds = list(range(200, 240))
    with ProcessPoolExecutor(2) as pool:
        F = np.array(list(pool.map(features, [(cache, s) for s in seeds])))
    drops = np.round(np.expm1(F[:, 2])).astype(int)
    print(json.dumps({"seeds": "200-239", "runs": len(seeds),
                      "share_with_a_drop": round(float(np.mean(drops > 0)), 3),
                      "counts": np.bincount(drops).tolist(),
                      "mean_features": [round(float(x), 4) for x in np.nanmean(F, 0)]}))
