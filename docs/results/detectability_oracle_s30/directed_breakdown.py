"""Breakdown (session 30) of the directed replay under cohesion_sa.gap.directed as it stands
(the variance from the baseline's runs): for each in-library "no gap" lab whether the test sees
a gap at 1 % over the five candidates and points to the right one, what its removed twin's test
(four candidates) points to, and the effect-free labs seen. Same runs as the replay (read back
from the store).

    python docs/results/detectability_oracle_s30/directed_breakdown.py > directed_breakdown.txt
"""

from __future__ import annotations

import collections
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import t as student_t

sys.path.insert(0, str(Path(__file__).resolve().parent))
import directed_variants as dv  # noqa: E402

from cohesion_sa.gap.directed import dem_features, directed_z  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary  # noqa: E402


def main():
    rows = [json.loads(line) for line in dv.REPLAY.read_text().splitlines()]
    emulator = EmulatorLibrary.load(dv.STORE / "library_quick.joblib").baseline
    features_of = dem_features("quick", dv.STORE)
    thr5 = float(student_t.isf(0.01 / 5, 9))
    thr4 = float(student_t.isf(0.01 / 4, 9))
    full, removed, seen_labs = collections.Counter(), collections.Counter(), []
    for r in rows:
        z = directed_z(*dv.replay_runs(r, emulator, features_of))
        z = {c: v for c, v in z.items() if np.isfinite(v)}
        best = max(z, key=z.get)
        if r["effect"] == "none":
            full["effect_free_seen"] += int(z[best] > thr5)
            full["effect_free_labs"] += 1
            continue
        seen = z[best] > thr5
        kind = "seen, right" if seen and best == r["effect"] else "seen, wrong" if seen else "not"
        full[f"{r['effect']}: {kind}"] += 1
        rest = {c: v for c, v in z.items() if c != r["effect"]}
        b2 = max(rest, key=rest.get)
        removed[f"{r.get('removed_verdict')} -> "
                + (f"pointed {b2}" if rest[b2] > thr4 else "not seen")] += 1
        if seen:
            seen_labs.append([r["set"], r["case"], r["effect"], best, round(z[best], 2)])
    print(json.dumps({"full": dict(full), "removed_twins": dict(removed),
                      "threshold_5": thr5, "threshold_4": thr4, "seen": seen_labs}, indent=1))


if __name__ == "__main__":
    main()
