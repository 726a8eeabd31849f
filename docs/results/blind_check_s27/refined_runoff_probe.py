"""Would a refined runoff name differently? For each stored diagnosis with a DEM runoff (sets
2063-replay and 2064-2067), every runner (the named one and its rivals) is refined as the
refinement does for the winner (emulators corrected by the check's runs, recalibrated, run on
the refined packings) and its refined gap after and p printed with the stored answer and truth.
DEM runs go through the library's store (the check's and the winner's refinement are reused)."""

import dataclasses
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

from cohesion_sa.gap.diagnose import diagnose  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary, confirm, refine  # noqa: E402
from cohesion_sa.gap.synth import read_lab, read_lab_curves  # noqa: E402

if __name__ == "__main__":
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    store = Path("runs/gap_library")
    for d0 in sys.argv[1:]:
        specs = {x["name"]: x for x in json.load(open(f"{d0}/specs.json"))}
        for f in sorted(glob.glob(f"{d0}/diagnoses/*/diagnosis.json")):
            d = json.load(open(f))
            if "dem_runoff" not in d:
                continue
            t = time.time()
            name = f.split("/")[-2]
            case = name.split("_")[0]
            curves, offs = (
                read_lab(d["lab"], None)
                if d["fractures_used"]
                else (read_lab_curves(d["lab"]), None)
            )
            em = diagnose(
                curves,
                lib.baseline,
                {n: lib.candidates[n] for n in d["effects_tried"]},
                seed=0,
                fractures=offs,
            )
            seeds = tuple(d["dem_confirmation"]["seeds"])
            out = []
            for r in d["dem_runoff"]["runs"]:
                trial = dataclasses.replace(em, verdict="explained", best=r["candidate"])
                conf = confirm(
                    trial,
                    lib.config,
                    seeds=seeds,
                    model_sd=lib.baseline.replicate_sd,
                    seed=0,
                    store=store,
                )
                ref = refine(
                    trial, conf, lib, model_sd=lib.baseline.replicate_sd, seed=0, store=store
                )
                out.append(
                    {
                        "candidate": r["candidate"],
                        "check_gap_after": round(conf.gap_after, 3),
                        "check_p": round(conf.p_after, 4),
                        "stored_check_p": round(r["p_after"], 4),
                        "refined_gap_before": round(ref.gap_before, 3),
                        "refined_p_before": round(ref.p_before, 4),
                        "refined_gap_after": round(ref.gap_after, 3),
                        "refined_p_after": round(ref.p_after, 4),
                    }
                )
            print(
                json.dumps(
                    {
                        "set": d0.split("/")[-1],
                        "diag": name,
                        "truth": specs[case]["effect"],
                        "mag": round(specs[case]["magnitude"], 3),
                        "answer": [d["verdict"], d["best"]],
                        "winner": d["dem_runoff"]["winner"],
                        "runners": out,
                        "s": round(time.time() - t),
                    }
                ),
                flush=True,
            )
