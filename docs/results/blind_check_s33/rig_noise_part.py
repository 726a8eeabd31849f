"""Session 33: how much of the directed test's residual/viscosity offset on effect-free labs
is the synthetic rig's. For each effect-free lab that the directed test ran on, its specimens
are pulled again at the lab's true parameters on the lab's own packings, and read with the
rig's noise off (gains, white noise, the fracture reading's error); the directed z's of those
clean features and of the lab as recorded are computed from the same stored directed runs
(the baseline's and the candidates', read back from the run store). Prints one JSON line a
lab (z recorded, z clean) and the mean difference per candidate.

    python docs/results/blind_check_s33/rig_noise_part.py out/s33/blind_s33_2087_k5_own ...
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "blind_check_s32"))

from dem_ym_column_probe import stored_directed  # noqa: E402

from cohesion_sa.gap.calibrate import LabFeatures  # noqa: E402
from cohesion_sa.gap.directed import dem_features, directed_z  # noqa: E402
from cohesion_sa.gap.features import FEATURES, run_fracture_offset  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary  # noqa: E402
from cohesion_sa.gap.synth import DEMRunner  # noqa: E402
from reference_dem.tensile.packing import PackingCache  # noqa: E402

STORE = Path("runs/gap_library")


def clean_lab(set_dir: Path, case: str, r: dict) -> np.ndarray:
    """The lab's specimens at its true parameters, no rig noise: its features, masked as the
    diagnosis judged them."""
    label = json.loads((set_dir / "cases" / f"{case}.json").read_text())
    runner = DEMRunner(cache=PackingCache(set_dir / "packings"))
    curves, fr = {}, {}
    for i, s in enumerate(label["packing_seeds"]):
        curves[f"R{i + 1}"] = np.asarray(runner(label["params"], label["config"], s, ()),
                                         dtype=float)
        fr[f"R{i + 1}"] = run_fracture_offset(runner.last_meta)  # the reading's error off
    values = LabFeatures.from_curves(curves, fr if r.get("fractures_used") else None).values
    used = np.array([f in r["features_used"] for f in FEATURES])
    return np.where(used, values, np.nan)


def main(set_dirs):
    lib = EmulatorLibrary.load(STORE / "library_quick.joblib")
    features_of = dem_features("quick", STORE)
    diffs = {}
    for d in map(Path, set_dirs):
        specs = json.loads((d / "specs.json").read_text())
        specs = specs["cases"] if isinstance(specs, dict) else specs
        for spec in specs:
            if spec["effect"] != "none":
                continue
            path = d / "diagnoses" / f"{spec['name']}_full" / "diagnosis.json"
            r = json.loads(path.read_text())
            if not r.get("dem_directed"):
                continue
            base, seeds, B, feats, lab, J = stored_directed(d, spec["name"], r, lib, features_of)
            z_rec = directed_z(lab, B, feats, J)
            z_clean = directed_z(clean_lab(d, spec["name"], r), B, feats, J)
            row = {"set": d.name, "case": spec["name"],
                   "z_recorded": {c: round(v, 3) for c, v in z_rec.items()},
                   "z_stored": {c: round(v, 3) for c, v in r["dem_directed"]["z"].items()},
                   "z_clean": {c: round(v, 3) for c, v in z_clean.items()}}
            print(json.dumps(row), flush=True)
            for c in z_rec:
                diffs.setdefault(c, []).append(z_rec[c] - z_clean[c])
    print(json.dumps({"labs": len(next(iter(diffs.values()))),
                      "recorded_minus_clean": {c: [round(float(np.mean(v)), 2),
                                                   round(float(np.std(v, ddof=1)), 2)]
                                               for c, v in diffs.items()}}))


if __name__ == "__main__":
    main(sys.argv[1:])
