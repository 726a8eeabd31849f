"""Detection-limit claims against the blind checks' outcomes: the limit from the candidate's own
scatter (as in main) and from the diagnosis's pooled scatter (lab + model)."""
import sys, json, glob, os, warnings, time
warnings.filterwarnings("ignore")
sys.path.insert(0, "/work/main")
import numpy as np
import pandas as pd
import cohesion_sa.gap.identifiability as idf
from cohesion_sa.gap.pipeline import EmulatorLibrary
from cohesion_sa.gap.synth import read_lab_curves
from cohesion_sa.gap.diagnose import diagnose, GAP_LEVEL
from cohesion_sa.gap.features import SD_FLOOR

sets = sys.argv[1].split(",")
out_rows = []
libs = {}
orig_scatter = idf._scatter
for d in sets:
    cfg = "standard" if "std" in d else "quick"
    if cfg not in libs:
        libs[cfg] = EmulatorLibrary.load(f"/work/main/runs/gap_library/library_{cfg}.joblib")
    lib = libs[cfg]
    specs = {s["name"]: s for s in json.load(open(f"/work/main/out/{d}/specs.json"))}
    cases = pd.read_csv(f"/work/main/out/{d}/cases.csv")
    cases = cases[cases.variant == "full"].set_index("case")
    for name, s in specs.items():
        if s["effect"] == "none" or s["effect"] not in lib.candidates:
            continue
        t0 = time.time()
        csv = f"/work/main/out/{d}/cases/{name}.csv"
        curves = read_lab_curves(csv)
        dg = diagnose(curves, lib.baseline, lib.candidates, seed=0)
        cal = dg.baseline.calibration
        params = cal.params
        cand = lib.candidates[s["effect"]]
        k = dg.lab.k
        old = idf.detection_limit(lib.baseline, cand, params, k, level=GAP_LEVEL,
                                  scatter=orig_scatter(cand))
        pooled = np.where(cal.mask, np.sqrt(np.diag(cal.covariance)), np.inf)
        new = idf.detection_limit(lib.baseline, cand, params, k, level=GAP_LEVEL, scatter=pooled)
        c = cases.loc[name]
        out_rows.append({"set": d, "case": name, "effect": s["effect"], "mag": s["magnitude"], "K": k,
                         "verdict": c.verdict, "best": c.best if isinstance(c.best, str) else "",
                         "limit_old": old["limit"], "limit_new": new["limit"], "params": params,
                         "scatter_cand": orig_scatter(cand).tolist(), "scatter_pooled": [float(v) for v in pooled],
                         "sec": round(time.time() - t0, 1)})
        print(json.dumps(out_rows[-1]), flush=True)
