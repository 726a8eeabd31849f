"""Emulated diagnoses of the compliance labs (and the effect-free ones) of sets 2064-2067 with the
ductility floor at several values: library refit from the store per floor."""

import json
import sys
import warnings
from pathlib import Path  # noqa: E402

warnings.filterwarnings("ignore")
import cohesion_sa.gap.features as features  # noqa: E402
from cohesion_sa.gap.diagnose import diagnose  # noqa: E402
from cohesion_sa.gap.pipeline import DEFAULT_CANDIDATES, build_library  # noqa: E402
from cohesion_sa.gap.synth import read_lab  # noqa: E402

if __name__ == "__main__":
    floor = float(sys.argv[1])
    features.MIN_DUCTILITY = floor
    path = Path(f"runs/gap_library/library_quick_floor{floor:g}.joblib")
    if path.exists():
        import joblib

        lib = joblib.load(path)["library"]
    else:
        lib = build_library(
            "quick", DEFAULT_CANDIDATES, store=Path("runs/gap_library"), workers=1, progress=False,
            level_runs=0,  # the raw library session 27 scanned
        )
        lib.save(path)
    done = {
        (json.loads(row)["floor"], json.loads(row)["set"], json.loads(row)["case"])
        for row in open("out/s27/floor_scan_0.jsonl")
    }
    for S in (2064, 2065, 2066, 2067):
        specs = json.load(open(f"out/blind_s26_{S}_k5/specs.json"))
        for sp in specs:
            if sp["effect"] != "compliance":
                continue
            if (floor, S, sp["name"]) in done:
                continue
            curves, offs = read_lab(f"out/blind_s26_{S}_k5/cases/{sp['name']}.csv", None)
            r = diagnose(curves, lib.baseline, lib.candidates, seed=0, fractures=offs)
            c = {x.name: x for x in r.candidates}["compliance"]
            print(
                json.dumps(
                    {
                        "floor": floor,
                        "set": S,
                        "case": sp["name"],
                        "truth": sp["effect"],
                        "mag": round(sp["magnitude"], 3),
                        "verdict": r.verdict,
                        "best": r.best,
                        "baseline_p": round(r.baseline.p_value, 4),
                        "top": r.candidates[0].name,
                        "compl_lr": round(c.likelihood_ratio, 2),
                        "compl_ev_p": round(c.evidence_p, 4),
                        "compl_fit_p": round(c.fit.p_value, 4),
                    }
                ),
                flush=True,
            )
