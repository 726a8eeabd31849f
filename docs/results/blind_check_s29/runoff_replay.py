"""Replay the stored diagnoses with a DEM runoff under the current rules (the refined runoff of
session 29): each such lab diagnosed again as the blind check does (same effects, the library's
store, so the check's runs are reused), old and new answer printed beside the truth.
With --detection first, the diagnoses replayed are those whose gap the DEM detection found and
left "unexplained" (the detection's top-ranked candidate, session 29), not the runoffs.
With --overrule first, those answered "no gap" after a named effect's DEM runs (the veto or
the refined clearance took it away; the overrule of session 29).
Usage: python runoff_replay.py [--detection|--overrule] OUTDIR [OUTDIR ...]  (blind-check
folders)."""

import glob
import json
import os
import sys
import time
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
warnings.filterwarnings("ignore")
from pathlib import Path  # noqa: E402

from cohesion_sa.gap.pipeline import EmulatorLibrary, diagnose_lab  # noqa: E402

if __name__ == "__main__":
    lib_path = Path("runs/gap_library/library_quick.joblib")
    lib = EmulatorLibrary.load(lib_path)
    args = sys.argv[1:]
    mode = args[0] if args[:1] in (["--detection"], ["--overrule"]) else "--runoff"
    detection = mode == "--detection"
    for d0 in args if mode == "--runoff" else args[1:]:
        specs = {x["name"]: x for x in json.load(open(f"{d0}/specs.json"))}
        for f in sorted(glob.glob(f"{d0}/diagnoses/*/diagnosis.json")):
            old = json.load(open(f))
            det = old.get("dem_detection") or {}
            if detection and not (det.get("detects") and old["verdict"] == "unexplained"):
                continue
            named_runs = (old.get("dem_confirmation") or {}).get("gap_after") is not None
            if mode == "--overrule" and not (old["verdict"] == "no_gap" and named_runs):
                continue
            if mode == "--runoff" and "dem_runoff" not in old:
                continue
            t = time.time()
            name = f.split("/")[-2]
            case = name.split("_")[0]
            new = diagnose_lab(old["lab"], lib, effects=old["effects_tried"], confirm_runs=True,
                               store=lib_path.parent,
                               use_fractures=bool(old.get("fractures_used", False)),
                               directed="off")  # as session 29 ran it
            run = new.get("dem_runoff") or {}
            print(json.dumps({
                "set": d0.rstrip("/").split("/")[-1], "diag": name,
                "truth": specs[case]["effect"], "mag": round(specs[case]["magnitude"], 3),
                "old": [old["verdict"], old["best"]], "new": [new["verdict"], new["best"]],
                "decided_by": run.get("decided_by"), "winner": run.get("winner"),
                "detection": {k: new.get("dem_detection", {}).get(k)
                              for k in ("candidate", "unsupported", "explains")},
                "overrule": new.get("dem_overrule"),
                "second_look": {k: new.get("dem_second_look", {}).get(k)
                                for k in ("candidate", "p_after", "overturns")},
                "refined_gap_before": run.get("refined_gap_before"),
                "runs": [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}
                         for r in run.get("runs", [])],
                "s": round(time.time() - t)}), flush=True)
