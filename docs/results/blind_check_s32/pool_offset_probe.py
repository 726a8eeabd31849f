"""Session 32: is the directed test's residual / viscosity offset under "no gap" the blind
pool's? Every lab of every blind set draws its specimens from one pool of 40 packings (seeds
1000 - 1039), so that pool's finite-sample mean is shared by all labs. Here, for effect-free
labs of the given sets, the baseline runs at the lab's calibrated point on the first 20
packings of the pool (new runs, kept in runs/gap_library), without and with the synthetic rig's
noise, and their mean is read along the test's stored directions against the test's baseline
runs (packings 8 - 27): z in the units of a five-replicate lab (r' w / sqrt(w' S_B w
(1/5 + 1/20))), beside the lab's own z. If the pool at the calibrated point shows the lab's
offset, the offset is the pool's (a property of the blind check, shared by its labs), not the
calibration's nor the rig noise's.

    python docs/results/blind_check_s32/pool_offset_probe.py out/s32/blind_s32_2082_k5 ...
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from cohesion_sa.gap.directed import (
    dem_features,
    directed_z,
)
from cohesion_sa.gap.features import feature_matrix
from cohesion_sa.gap.pipeline import EmulatorLibrary, _dem_runs
from cohesion_sa.gap.synth import FRACTURE_STREAM, NOISE_STREAM, Noise, add_noise

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dem_ym_column_probe import STORE, stored_directed  # noqa: E402

POOL = tuple(range(1000, 1020))
K = 5


def main(dirs):
    lib = EmulatorLibrary.load(STORE / "library_quick.joblib")
    features_of = dem_features("quick", STORE)
    acc = {"lab": {}, "pool": {}, "pool_noisy": {}}
    for d in map(Path, dirs):
        specs = {s["name"]: s for s in json.loads((d / "specs.json").read_text())}
        for f in sorted((d / "diagnoses").glob("*_full/diagnosis.json")):
            name = f.parent.name.rsplit("_", 1)[0]
            r = json.loads(f.read_text())
            aimed = r.get("dem_directed")
            if specs[name]["effect"] != "none" or not aimed:
                continue
            base, seeds, B, E, lab, J = stored_directed(d, name, r, lib, features_of)
            used = np.isfinite(lab).all(axis=0)
            curves, fr = _dem_runs("quick", None, base, POOL, STORE)
            P = np.where(used, feature_matrix(curves, fr), np.nan)
            noisy = [add_noise(c, Noise(), np.random.default_rng([NOISE_STREAM, 99, i]))
                     for i, c in enumerate(curves)]
            # the rig's reading of where each broke: the position read with N(0, 1 mm) error,
            # the unsigned distance from mid-length again (offset + e, its sign lost)
            rng = np.random.default_rng([FRACTURE_STREAM, 99])
            meta_fr = [abs(v + Noise().fracture_noise * rng.standard_normal())
                       if np.isfinite(v) else np.nan for v in fr]
            Pn = np.where(used, feature_matrix(noisy, meta_fr), np.nan)
            scale = np.sqrt((1 / len(POOL) + 1 / len(B)) / (1 / K + 1 / len(B)))
            zs = {"lab": directed_z(lab, B, E, J),
                  "pool": {c: v * scale for c, v in directed_z(P, B, E, J).items()},
                  "pool_noisy": {c: v * scale for c, v in directed_z(Pn, B, E, J).items()}}
            print(json.dumps({"set": d.name, "case": name,
                              **{k: {c: round(v, 2) for c, v in z.items()}
                                 for k, z in zs.items()}}), flush=True)
            for k, z in zs.items():
                for c, v in z.items():
                    acc[k].setdefault(c, []).append(v)
    print(json.dumps({k: {c: [round(float(np.mean(v)), 2), round(float(np.std(v)), 2), len(v)]
                          for c, v in by.items()} for k, by in acc.items()}))


if __name__ == "__main__":
    main(sys.argv[1:])
