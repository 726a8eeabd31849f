"""Session 32: where the directed test's offset under "no gap" comes from. On the blind sets'
effect-free labs its z's are not centred: residual +1.00, viscosity +0.73, the other three
-0.5 .. -0.9 (45 labs of 2077-2082; each sd 0.75 - 1.03). The lab differs from the diagnosis'
model runs in two ways besides the calibration: its specimens come from the blind pool (seeds
1000+, the set's own packings folder) and carry the synthetic rig's measurement noise
(cohesion_sa.gap.synth.Noise), while the model runs are noise-free on packings 8+. Here, at a
few parameter points, the same pool specimens are read with the rig's noise (A) and without
(B), against baseline runs on packings 8 .. 27 (C), all at the same parameters (no
calibration): each feature's mean difference in units of its pooled specimen sd, A - C, B - C,
A - B.

    python docs/results/blind_check_s32/null_offset_probe.py out/s32/blind_s32_2082_k5/packings
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from cohesion_sa.gap.features import FEATURES, SD_FLOOR, feature_matrix
from cohesion_sa.gap.pipeline import _dem_runs
from cohesion_sa.gap.synth import (
    FRACTURE_STREAM,
    NOISE_STREAM,
    DEMRunner,
    Noise,
    add_noise,
    read_fracture,
)
from reference_dem.tensile.packing import PackingCache

POINTS = [{"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0},
          {"YM": 30.0, "NS": 5e8, "NSL": 700.0, "TS": 1e9, "TSL": 500.0},
          {"YM": 50.0, "NS": 2e9, "NSL": 350.0, "TS": 1e9, "TSL": 500.0}]
POOL = list(range(1000, 1020))
MODEL = list(range(8, 28))


def main(packings: str):
    runner = DEMRunner(cache=PackingCache(Path(packings)))
    zero = Noise(force_gain=0.0, disp_gain=0.0, force_noise=0.0, disp_noise=0.0,
                 fracture_noise=0.0)
    for i, params in enumerate(POINTS):
        noisy, clean, fn, fc = [], [], [], []
        for r, s in enumerate(POOL):
            curve = np.asarray(runner(params, "quick", s, ()), dtype=float)
            meta = runner.last_meta
            noisy.append(add_noise(curve, Noise(), np.random.default_rng([NOISE_STREAM, i, r])))
            clean.append(add_noise(curve, zero, np.random.default_rng([NOISE_STREAM, i, r])))
            fn.append(read_fracture(meta, Noise(), np.random.default_rng([FRACTURE_STREAM, i, r])))
            fc.append(read_fracture(meta, zero, np.random.default_rng([FRACTURE_STREAM, i, r])))
        A, B = feature_matrix(noisy, fn), feature_matrix(clean, fc)
        curves, fr = _dem_runs("quick", None, params, MODEL)
        C = feature_matrix(curves, fr)
        sd = np.sqrt((np.nanvar(A, axis=0, ddof=1) + np.nanvar(C, axis=0, ddof=1)) / 2
                     + SD_FLOOR ** 2)
        row = {"point": params}
        for name, (X, Y) in {"A-C": (A, C), "B-C": (B, C), "A-B": (A, B)}.items():
            d = (np.nanmean(X, axis=0) - np.nanmean(Y, axis=0)) / sd
            row[name] = {f: round(float(v), 2) for f, v in zip(FEATURES, d, strict=True)}
        row["se_of_a_difference"] = round(float(np.sqrt(2 / len(POOL))), 2)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
