"""Session 32: would a calibration corrected by the DEM check's runs (cohesion_sa.gap.refine,
one step of output space mapping) move the directed test's baseline point towards the lab's
true parameters? On session 30's replay (the stored "no gap" labs of 2068-2076, the check's ten
runs at the calibrated point read back from runs/gap_library; no new DEM runs): per lab, the
distance in the calibration's unit cube from the first calibration (x0, recomputed here as the
diagnosis did it) and from the refined one (x1) to the truth, and each parameter's error.

    python docs/results/blind_check_s32/refined_point_probe.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "docs/results/detectability_oracle_s30"))
import directed_variants as dv  # noqa: E402

from cohesion_sa.gap.calibrate import LabFeatures, calibrate  # noqa: E402
from cohesion_sa.gap.directed import dem_features  # noqa: E402
from cohesion_sa.gap.features import FEATURES  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary  # noqa: E402
from cohesion_sa.gap.refine import refined_calibration  # noqa: E402


def main():
    rows = [json.loads(line) for line in dv.REPLAY.read_text().splitlines()]
    emulator = EmulatorLibrary.load(dv.STORE / "library_quick.joblib").baseline
    features_of = dem_features("quick", dv.STORE)
    space = emulator.space
    d0s, d1s = [], []
    for r in rows:
        s = dv.SETS[r["set"]]
        label = json.loads((s / "cases" / f"{r['case']}.json").read_text())
        lab_values, B, _, _ = dv.replay_runs(r, emulator, features_of)
        lab = LabFeatures(lab_values, tuple(f"R{i}" for i in range(len(lab_values))))
        d = json.loads((s / "diagnoses" / f"{r['case']}_full" / "diagnosis.json").read_text())
        mask = np.array([f in d["features_used"] for f in FEATURES])
        cal0 = calibrate(emulator, lab, seed=0, mask=mask)
        cal1 = refined_calibration(emulator, cal0, B, lab, seed=0)
        true = np.array([[float(label["params"][n]) for n in space.names]])
        u = {k: space.to_unit(space.to_design(np.array([[c.params[n] for n in space.names]])))[0]
             for k, c in (("x0", cal0), ("x1", cal1))}
        ut = space.to_unit(space.to_design(true))[0]
        d0, d1 = float(np.linalg.norm(u["x0"] - ut)), float(np.linalg.norm(u["x1"] - ut))
        stored = np.array([d["baseline"]["params"][n] for n in space.names])
        d0s.append(d0)
        d1s.append(d1)
        print(json.dumps({"set": r["set"], "case": r["case"], "effect": r["effect"],
                          "d0": round(d0, 3), "d1": round(d1, 3),
                          "x0_matches_stored": bool(np.allclose(
                              [cal0.params[n] for n in space.names], stored, rtol=1e-6)),
                          "err0": dict(zip(space.names, np.round(u["x0"] - ut, 3).tolist(),
                                           strict=True)),
                          "err1": dict(zip(space.names, np.round(u["x1"] - ut, 3).tolist(),
                                           strict=True))}), flush=True)
    d0s, d1s = np.array(d0s), np.array(d1s)
    print(json.dumps({"labs": len(d0s), "median_d0": round(float(np.median(d0s)), 3),
                      "median_d1": round(float(np.median(d1s)), 3),
                      "closer": int(np.sum(d1s < d0s))}))


if __name__ == "__main__":
    main()
