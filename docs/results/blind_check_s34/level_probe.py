"""Session 34: the emulated gap test with the baseline emulator's level moved to the packings'.

The baseline emulator learned the model's mean over its eight training packings (0-7). At
Table 1's middle point its mean features stand off the mean of 492 baseline runs on other
packings (the model's 8-99, the old blind pool 1000-1039 and 360 specimens of sets 2087-2089:
pool_features.py); here that difference, ``c`` = population mean - emulator mean at the middle
point, is added to the baseline emulator's mean everywhere, and every full lab of the blind
sets 2077-2089 is calibrated and judged again (the emulated baseline misfit p, as the
diagnosis' first test) with the emulator as it is ("raw", which reproduces the stored p) and
shifted (cohesion_sa.gap.refine.BiasCorrected, the offset taken as exact). One JSON line a
lab; summarise with level_summary.py. The stored level_probe_all.jsonl was written by this
script's first draft (its own copy of the shift, the same numbers), whose set names are cut
to their last 12 characters.

    python docs/results/blind_check_s34/level_probe.py all > level_probe_all.jsonl
    (run from the repository root, with the blind sets' folders under out/s31..s33)
"""

from __future__ import annotations

import glob
import json
import sys
from pathlib import Path

import numpy as np

from cohesion_sa.gap.calibrate import LabFeatures, calibrate
from cohesion_sa.gap.diagnose import judge
from cohesion_sa.gap.features import FEATURES
from cohesion_sa.gap.pipeline import EmulatorLibrary
from cohesion_sa.gap.refine import BiasCorrected
from cohesion_sa.gap.synth import read_lab, read_lab_curves

POPULATIONS = ("model_8_67", "model_68_99", "pool_1000_1039", "own")
MIDDLE = np.array([[40.0, 1e9, 500.0]])


def main(which: str, features_npz="out/s34/pool_features.npz"):
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    d = np.load(features_npz)
    population = np.nanmean(np.vstack([d[k] for k in POPULATIONS]), axis=0)
    c = population - lib.baseline.predict_features(MIDDLE)[0][0]
    if which == "nofrac":
        c[-1] = 0.0
    print(json.dumps({"correction": c.round(4).tolist(), "features": list(FEATURES)}),
          flush=True)
    shifted = BiasCorrected(lib.baseline, c, np.zeros_like(c))  # the offset taken as exact
    sets = sorted(s for s in glob.glob("out/s3[123]/blind_s3*_20[78]*")
                  if any(str(x) in s for x in range(2077, 2090)))
    for s in sets:
        for f in sorted(glob.glob(s + "/diagnoses/*_full/diagnosis.json")):
            r = json.loads(Path(f).read_text())
            case = f.split("/")[-2].rsplit("_", 1)[0]
            label = json.loads((Path(s) / "cases" / f"{case}.json").read_text())
            path = Path(s) / "cases" / f"{case}.csv"
            curves, fr = (read_lab(path, None) if r.get("fractures_used")
                          else (read_lab_curves(path), None))
            lab = LabFeatures.from_curves(curves, fr)
            mask = np.array([ft in r["features_used"] for ft in FEATURES])
            out = {"set": Path(s).name, "case": case, "effect": label["effect"],
                   "magnitude": label["magnitude"], "stored_p": r["baseline"].get("p_value")}
            for name, em in (("raw", lib.baseline), ("shifted", shifted)):
                cal = calibrate(em, lab, seed=0, mask=mask)
                out[name] = judge("baseline", em, cal, lab, seed=0).p_value
            print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "all")
