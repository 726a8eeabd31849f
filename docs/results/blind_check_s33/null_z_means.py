"""The directed test's z's on a blind set's effect-free labs: each candidate's mean over the
set's "no gap" full diagnoses that ran it, and pooled with its sd (a centred null: ~0, sd ~1.06).
Run: python docs/results/blind_check_s33/null_z_means.py OUT/blind_SET ... (output:
null_z_means.txt beside it, sets 2085-2088)."""

import glob
import json
import sys

import numpy as np


def effect_free_z(set_dir):
    """candidate -> the z's of the set's effect-free labs the directed test ran on."""
    specs = json.load(open(f"{set_dir}/specs.json"))
    specs = {s["name"]: s for s in (specs["cases"] if isinstance(specs, dict) else specs)}
    zs = {}
    for f in sorted(glob.glob(f"{set_dir}/diagnoses/*_full/diagnosis.json")):
        r = json.load(open(f))
        name = f.split("/")[-2][: -len("_full")]
        if specs[name]["effect"] != "none" or not r.get("dem_directed"):
            continue
        for c, z in r["dem_directed"]["z"].items():
            zs.setdefault(c, []).append(z)
    return zs


def main(set_dirs):
    pooled = {}
    for d in set_dirs:
        zs = effect_free_z(d)
        for c, v in zs.items():
            pooled.setdefault(c, []).extend(v)
        print(d.rstrip("/").split("/")[-1],
              {c: (round(float(np.mean(v)), 2), len(v)) for c, v in zs.items()})
    print("pooled", {c: (round(float(np.mean(v)), 2), round(float(np.std(v, ddof=1)), 2), len(v))
                     for c, v in pooled.items()})


if __name__ == "__main__":
    main(sys.argv[1:])
