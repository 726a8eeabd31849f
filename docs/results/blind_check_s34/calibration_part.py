"""Session 34: how much of the directed test's offset on effect-free labs is the calibration's.

The directed test reads a lab against the baseline's DEM runs at the point the emulators
calibrated it to. On an effect-free lab of a blind set the lab's true parameters are known, so
the baseline can be run there too, on the same packings: the lab read against those runs
(``reference``; the candidates' directions, their runs and the jacobian as the test had them)
is the test with a perfect calibration. The difference of the two z's per candidate is the
calibration's part of the offset (the emulators' bias carried into the calibrated point, and
whatever of it the jacobian's projection does not take out). Prints one JSON line a lab and
the mean z per candidate both ways.

    python docs/results/blind_check_s34/calibration_part.py out/s33/blind_s33_208{7,8,9}_k5_own
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "blind_check_s32"))

from dem_ym_column_probe import stored_directed  # noqa: E402

from cohesion_sa.gap.directed import dem_features, directed_z  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary  # noqa: E402

STORE = Path("runs/gap_library")
PROBE_STORE = Path(os.environ.get("PROBE_STORE", "runs/s34_true_point"))


def main(set_dirs):
    lib = EmulatorLibrary.load(STORE / "library_quick.joblib")
    features_of = dem_features("quick", STORE)
    true_features_of = dem_features("quick", PROBE_STORE)
    zs = {"calibrated": {}, "true": {}}
    for d in map(Path, set_dirs):
        specs = json.loads((d / "specs.json").read_text())
        specs = specs["cases"] if isinstance(specs, dict) else specs
        for spec in specs:
            if spec["effect"] != "none":
                continue
            r = json.loads((d / "diagnoses" / f"{spec['name']}_full" /
                            "diagnosis.json").read_text())
            if not r.get("dem_directed"):
                continue
            label = json.loads((d / "cases" / f"{spec['name']}.json").read_text())
            base, seeds, B, feats, lab, J = stored_directed(d, spec["name"], r, lib, features_of)
            truth = {k: float(v) for k, v in label["params"].items()}
            B_true = true_features_of(None, truth, seeds)
            z_cal = directed_z(lab, B, feats, J)
            z_true = directed_z(lab, B, feats, J, reference=B_true)
            row = {"set": d.name, "case": spec["name"],
                   "true": {k: round(truth[k], 4) for k in ("YM", "NS", "NSL")},
                   "calibrated": {k: round(base[k], 4) for k in ("YM", "NS", "NSL")},
                   "z_calibrated": {c: round(v, 3) for c, v in z_cal.items()},
                   "z_true_point": {c: round(v, 3) for c, v in z_true.items()},
                   "mean_shift_sd": [round(float(x), 3) for x in
                                     (np.nanmean(B, 0) - np.nanmean(B_true, 0))
                                     / np.nanstd(B_true, 0, ddof=1)]}
            print(json.dumps(row), flush=True)
            for c in z_cal:
                zs["calibrated"].setdefault(c, []).append(z_cal[c])
                zs["true"].setdefault(c, []).append(z_true[c])
    out = {"labs": len(next(iter(zs["true"].values())))}
    for kind, per in zs.items():
        out[f"z_mean_{kind}"] = {c: [round(float(np.nanmean(v)), 2),
                                     round(float(np.nanstd(v, ddof=1) / np.sqrt(len(v))), 2)]
                                 for c, v in per.items()}
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
