"""Would the DEM rescue an "unexplained" whose best-ranked supported candidate the emulators say
misses (misfit p < 0.01, below the arbiter's grey band)? For the named diagnoses of a set
(CASE_VARIANT ...; "all": every "unexplained" without an arbiter), that candidate is run as the
arbiter runs one (its DEM check at its emulated calibration on the check's packings) and refined
as the second look does; printed: the first and refined gap after and p against the baseline's,
and whether either settles the gap by the arbiter's rule (pipeline.dem_settles). A lead's probe,
not a rule: DEM runs go through the library's store. Run from the repository root:
python docs/results/blind_check_s28/top_candidate_probe.py out/s28/blind_s28_2068_k5 all
"""

import dataclasses
import json
import os
import sys
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
warnings.filterwarnings("ignore")
from pathlib import Path  # noqa: E402

from cohesion_sa.gap.diagnose import diagnose  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary, confirm, dem_settles, refine  # noqa: E402
from cohesion_sa.gap.synth import read_lab, read_lab_curves  # noqa: E402

if __name__ == "__main__":
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    store = Path("runs/gap_library")
    d0 = sys.argv[1]
    names = sys.argv[2:]
    if names == ["all"]:
        names = sorted(p.parent.name for p in Path(d0, "diagnoses").glob("*/diagnosis.json"))
    specs = {x["name"]: x for x in json.load(open(f"{d0}/specs.json"))}
    for name in names:
        d = json.load(open(f"{d0}/diagnoses/{name}/diagnosis.json"))
        if d["verdict"] != "unexplained" or "dem_arbiter" in d:
            continue
        curves, offs = (read_lab(d["lab"], None) if d["fractures_used"]
                        else (read_lab_curves(d["lab"]), None))
        em = diagnose(curves, lib.baseline, {n: lib.candidates[n] for n in d["effects_tried"]},
                      seed=0, fractures=offs)
        top = next((c for c in em.candidates if c.supported), None)
        if top is None:
            print(json.dumps({"set": Path(d0).name, "diag": name, "supported": None}), flush=True)
            continue
        trial = dataclasses.replace(em, verdict="explained", best=top.name)
        seeds = tuple(d["dem_confirmation"]["seeds"])
        conf = confirm(trial, lib.config, seeds=seeds, model_sd=lib.baseline.replicate_sd,
                       seed=0, store=store)
        ref = refine(trial, conf, lib, model_sd=lib.baseline.replicate_sd, seed=0, store=store)
        print(json.dumps({
            "set": Path(d0).name, "diag": name, "truth": specs[name.split("_")[0]]["effect"],
            "verdict": d["verdict"], "top": top.name,
            "settles": {"check": dem_settles(conf.gap_before, conf.gap_after, conf.p_after),
                        "refined": dem_settles(ref.gap_before, ref.gap_after, ref.p_after)},
            "emulated_misfit_p": round(top.fit.p_value, 4),
            "check": {"gap_before": round(conf.gap_before, 3), "p_before": round(conf.p_before, 4),
                      "gap_after": round(conf.gap_after, 3), "p_after": round(conf.p_after, 4)},
            "refined": {"gap_before": round(ref.gap_before, 3),
                        "p_before": round(ref.p_before, 4),
                        "gap_after": round(ref.gap_after, 3), "p_after": round(ref.p_after, 4),
                        "params": {k: round(v, 3) if v < 1e5 else float(f"{v:.3g}")
                                   for k, v in ref.extended_params.items()}}}), flush=True)
