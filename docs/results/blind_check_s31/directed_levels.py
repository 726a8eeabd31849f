"""Session 31: the directed test (twenty packings, --directed decide) on the fresh blind sets, lab
by lab, read from each set's diagnosis JSONs (no DEM runs): where it ran (the labs the verdict
left at "no gap"), its largest z and the candidate of that z, what it decided, what the check's
ten packings alone pointed to, and how many labs it would see at family-wise levels 1 %, 5 % and
10 % over the candidates (the Bonferroni point of t(19)): seen, pointed right, effect-free.

    python docs/results/blind_check_s31/directed_levels.py out/s31/blind_s31_20*_k5
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from scipy.stats import t as student_t


def rows_of(set_dir: Path):
    specs = {s["name"]: s for s in json.loads((set_dir / "specs.json").read_text())}
    for f in sorted((set_dir / "diagnoses").glob("*/diagnosis.json")):
        name, variant = f.parent.name.rsplit("_", 1)
        r = json.loads(f.read_text())
        aimed = r.get("dem_directed")
        if not aimed:
            continue
        z = {c: v for c, v in aimed["z"].items() if v is not None and np.isfinite(v)}
        top = max(z, key=z.get) if z else None
        yield {"set": set_dir.name, "case": name, "variant": variant,
               "effect": specs[name]["effect"], "magnitude": round(specs[name]["magnitude"], 3),
               "candidates": len(aimed["z"]), "packings": len(aimed["seeds"]),
               "z_max": round(z[top], 3) if top else None, "top": top,
               "pointed": aimed["pointed"],
               "block_pointed": (aimed.get("check_block") or {}).get("pointed"),
               "decision": (None if not aimed.get("decision") else
                            ("explained:" + aimed["decision"]["candidate"])
                            if aimed["decision"]["explains"] else "unexplained"),
               "verdict": r["verdict"] + (f":{r['best']}" if r.get("best") else "")}


def main(dirs):
    rows = [row for d in map(Path, dirs) for row in rows_of(d)]
    for row in rows:
        print(json.dumps(row))
    out = {}
    for level in (0.01, 0.05, 0.1):
        seen = Counter()
        for row in rows:
            if row["z_max"] is None:
                continue
            thr = student_t.isf(level / row["candidates"], row["packings"] - 1)
            if row["z_max"] <= thr:
                continue
            kind = ("effect_free" if row["effect"] == "none" else
                    f"{row['variant']}:{'right' if row['top'] == row['effect'] else 'other'}")
            seen[kind] += 1
        out[f"level_{level:g}"] = dict(seen)
    out["ran"] = dict(Counter(("effect_free" if r["effect"] == "none" else r["variant"])
                              for r in rows))
    out["decisions"] = dict(Counter(f"{r['variant']}:{r['effect']}->{r['decision']}"
                                    for r in rows if r["decision"]))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
