"""Session 32: the directed test's shares of its level (cohesion_sa.gap.directed.miss_shares)
read on the stored sets 2077-2081 (twenty packings, equal shares as run), from each diagnosis
JSON's z's and detection limits (no DEM runs): which labs each rule sees, and the candidate it
points to. The rule was chosen after these sets were run, so this is in-sample; the fresh sets
2082+ are its test. Decided labs carry no detection limits (the record has them only for a final
"no gap"): their shares are taken equal, which changes nothing where equal shares already saw.

    python docs/results/blind_check_s32/shares_on_stored.py out/s31/blind_s31_20*_k5
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

from scipy.stats import t as student_t

from cohesion_sa.gap.directed import miss_shares, z_thresholds

BOUNDS = {"weibull": (0.0, 0.8), "weak_plane": (0.0, 0.9), "compliance": (0.0, 1.0),
          "viscosity": (0.0, 2.0), "residual": (0.0, 0.5)}
"""The effect parameters' ranges (reference_dem.effects' Parameter bounds)."""


def pointed(z: dict, shares: dict, level: float, dof: int):
    thr = z_thresholds(shares, level, dof)
    ratios = {c: student_t.sf(v, dof) / shares[c] for c, v in z.items() if v > thr[c]}
    return min(ratios, key=ratios.get) if ratios else None


def main(dirs):
    tally = {"equal": Counter(), "shared": Counter()}
    for d in map(Path, dirs):
        specs = {s["name"]: s for s in json.loads((d / "specs.json").read_text())}
        for f in sorted((d / "diagnoses").glob("*/diagnosis.json")):
            name, variant = f.parent.name.rsplit("_", 1)
            r = json.loads(f.read_text())
            aimed = r.get("dem_directed")
            if not aimed:
                continue
            z = {c: v for c, v in aimed["z"].items() if v is not None}
            lim = r.get("detection_limits") or {}
            shares = (miss_shares({c: (lim.get(c) or {}).get("limit") for c in z}, BOUNDS)
                      if lim else {c: 1 / len(z) for c in z})
            dof = len(aimed["seeds"]) - 1
            effect = specs[name]["effect"]
            row = {"set": d.name, "case": name, "variant": variant, "effect": effect}
            for rule, sh in (("equal", {c: 1 / len(z) for c in z}), ("shared", shares)):
                p = pointed(z, sh, aimed["level"], dof)
                row[rule] = p
                if p is not None:
                    kind = ("effect_free" if effect == "none" else
                            f"{variant}:{'right' if p == effect else 'other'}")
                    tally[rule][kind] += 1
            if row["equal"] or row["shared"]:
                row["z"] = {c: round(v, 2) for c, v in z.items()}
                row["shares"] = {c: round(v, 3) for c, v in shares.items()}
                print(json.dumps(row))
    print(json.dumps({k: dict(v) for k, v in tally.items()}))


if __name__ == "__main__":
    main(sys.argv[1:])
