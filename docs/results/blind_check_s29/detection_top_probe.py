"""Would the DEM name the effect of a gap only the DEM saw? For every diagnosis of a set whose
gap came from the DEM detection (pipeline.dem_detection: the emulators saw none, the baseline's
first and refined runs missed the lab) and stayed "unexplained" because no candidate was
supported, the top-ranked candidate (by likelihood ratio) is run as the detection runs a
supported one -- its DEM check on the check's packings, judged by the arbiter's rule
(pipeline.dem_settles), and refined on the detection's third block of packings (the second
look). A lead's probe, not a rule; DEM runs go through the library's store. From the repository
root: python docs/results/blind_check_s29/detection_top_probe.py OUTDIR [OUTDIR ...]"""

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
from cohesion_sa.gap.pipeline import (  # noqa: E402
    EmulatorLibrary,
    confirm,
    dem_detected,
    dem_settles,
    refine,
    refine_seeds,
)
from cohesion_sa.gap.synth import read_lab, read_lab_curves  # noqa: E402


def _r(x, n=4):
    return None if x is None else round(float(x), n)


if __name__ == "__main__":
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    store = Path("runs/gap_library")
    for d0 in sys.argv[1:]:
        specs = {x["name"]: x for x in json.load(open(f"{d0}/specs.json"))}
        for f in sorted(Path(d0, "diagnoses").glob("*/diagnosis.json")):
            d = json.loads(f.read_text())
            det = d.get("dem_detection") or {}
            if not det.get("detects") or d["verdict"] != "unexplained" or det.get("candidate"):
                continue
            name = f.parent.name
            curves, offs = (read_lab(d["lab"], None) if d["fractures_used"]
                            else (read_lab_curves(d["lab"]), None))
            em = dem_detected(diagnose(curves, lib.baseline,
                                       {n: lib.candidates[n] for n in d["effects_tried"]},
                                       seed=0, fractures=offs))
            top = em.candidates[0]
            trial = dataclasses.replace(em, verdict="explained", best=top.name)
            seeds = tuple(d["dem_confirmation"]["seeds"])
            conf = confirm(trial, lib.config, seeds=seeds, model_sd=lib.baseline.replicate_sd,
                           seed=0, store=store)
            third = refine_seeds(seeds + tuple(det["seeds"]), len(seeds))
            ref = refine(trial, conf, lib, model_sd=lib.baseline.replicate_sd, seed=0,
                         store=store, seeds=third)
            print(json.dumps({
                "set": Path(d0).name, "diag": name, "truth": specs[name.split("_")[0]]["effect"],
                "top": top.name, "supported": bool(top.supported),
                "evidence_p": _r(top.evidence_p), "lr": _r(top.likelihood_ratio, 2),
                "emulated_misfit_p": _r(top.fit.p_value),
                "settles": {"check": dem_settles(conf.gap_before, conf.gap_after, conf.p_after),
                            "refined": dem_settles(ref.gap_before, ref.gap_after, ref.p_after)},
                "check": {"gap_before": _r(conf.gap_before, 3), "p_before": _r(conf.p_before),
                          "gap_after": _r(conf.gap_after, 3), "p_after": _r(conf.p_after),
                          "shrink": _r(conf.shrink, 3)},
                "refined": {"gap_before": _r(ref.gap_before, 3), "p_before": _r(ref.p_before),
                            "gap_after": _r(ref.gap_after, 3), "p_after": _r(ref.p_after),
                            "shrink": _r(ref.shrink, 3)}}), flush=True)
