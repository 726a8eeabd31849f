"""Session 32: the directed test's offset under "no gap", taken apart on session 30's replay
(the stored "no gap" labs of 2068-2076, ten packings; runs read back from runs/gap_library, no
new DEM runs). For each effect-free lab, each candidate's z three ways, all along the replay's
directions (weights from the replay's runs):

* lab      -- the lab's five replicates against the baseline's runs at the calibrated point
              (what the test reads);
* oracle   -- the oracle's twenty specimens of the same lab (studies/detectability_oracle.py,
              session 30: the baseline at the lab's TRUE parameters on unused pool packings,
              through the same rig noise) read as a lab against the same runs: the part of the
              offset a calibration error (calibrated point against true) and the pool / rig
              noise make;
* lab_vs_oracle -- the lab against the oracle's specimens as the reference: what is left once
              the model sits at the true parameters (~N(0, 1) if the offset is the
              calibration's and the pool's).

Prints each candidate's mean and sd of the three over the effect-free labs.

    python docs/results/blind_check_s32/null_offset_sources.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "docs/results/detectability_oracle_s30"))
import directed_variants as dv  # noqa: E402

from cohesion_sa.gap.directed import dem_features, directed_z  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary  # noqa: E402

ORACLE = ROOT / "docs/results/detectability_oracle_s30/oracle_k5_m20.jsonl"


def main():
    rows = [json.loads(line) for line in dv.REPLAY.read_text().splitlines()]
    oracle = {(r["set"], r["case"]): r for r in map(json.loads, ORACLE.read_text().splitlines())
              if "baseline_features" in r}
    emulator = EmulatorLibrary.load(dv.STORE / "library_quick.joblib").baseline
    features_of = dem_features("quick", dv.STORE)
    out = {}
    for r in rows:
        if r["effect"] != "none" or (r["set"], r["case"]) not in oracle:
            continue
        lab, B, feats, J = dv.replay_runs(r, emulator, features_of)
        truth = np.array(oracle[(r["set"], r["case"])]["baseline_features"], dtype=float)
        z = {"lab": directed_z(lab, B, feats, J), "oracle": directed_z(truth, B, feats, J),
             "lab_vs_oracle": directed_z(lab, B, feats, J, reference=truth)}
        for kind, zz in z.items():
            for c, v in zz.items():
                out.setdefault(c, {}).setdefault(kind, []).append(v)
    for c, kinds in out.items():
        print(json.dumps({"candidate": c, "labs": len(kinds["lab"]), **{
            k: {"mean": round(float(np.nanmean(v)), 2), "sd": round(float(np.nanstd(v)), 2)}
            for k, v in kinds.items()}}))


if __name__ == "__main__":
    main()
