"""Session 32: is the directed test's offset under "no gap" the model packings' own? Every
diagnosis runs its baseline and candidates on the same packings (8 .. 27 at K5), so the finite
set's mean deviates from the packings' population by one fixed amount (sd ~ 1/sqrt(m) of a
specimen's scatter per feature), shared by every lab (and the blind pool, 40 packings, has its
own). If that is the offset, the z's read on the two halves of the test's packings (8-17, the
DEM check's; 18-27) have different means over the same effect-free labs, each half's the same
in every set. Runs read back from runs/gap_library (no new DEM runs).

    python docs/results/blind_check_s32/packing_block_offsets.py out/s31/blind_s31_20*_k5 \
        out/s32/blind_s32_20*_k5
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
from cohesion_sa.gap.pipeline import EmulatorLibrary

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dem_ym_column_probe import STORE, stored_directed  # noqa: E402


def main(dirs):
    lib = EmulatorLibrary.load(STORE / "library_quick.joblib")
    features_of = dem_features("quick", STORE)
    z = {"all": {}, "first": {}, "second": {}}
    per_set = {}
    for d in map(Path, dirs):
        specs = {s["name"]: s for s in json.loads((d / "specs.json").read_text())}
        for f in sorted((d / "diagnoses").glob("*_full/diagnosis.json")):
            name = f.parent.name.rsplit("_", 1)[0]
            r = json.loads(f.read_text())
            aimed = r.get("dem_directed")
            if specs[name]["effect"] != "none" or not aimed:
                continue
            base, seeds, B, E, lab, J = stored_directed(d, name, r, lib, features_of)
            half = len(seeds) // 2
            for part, sl in (("all", slice(None)), ("first", slice(0, half)),
                             ("second", slice(half, None))):
                zz = directed_z(lab, B[sl], {c: v[sl] for c, v in E.items()}, J)
                for c, v in zz.items():
                    z[part].setdefault(c, []).append(v)
                    per_set.setdefault((d.name, part, c), []).append(v)
    for part, by in z.items():
        print(json.dumps({"packings": part, "labs": len(next(iter(by.values()))), **{
            c: [round(float(np.mean(v)), 2), round(float(np.std(v)), 2)] for c, v in by.items()}}))
    for (s, part, c), v in sorted(per_set.items()):
        if c in ("residual", "viscosity"):
            print(json.dumps({"set": s, "packings": part, "candidate": c, "labs": len(v),
                              "mean": round(float(np.mean(v)), 2)}))


if __name__ == "__main__":
    main(sys.argv[1:])
