"""With the 1 % ductility floor only the compliance emulator changes (and brittle labs' features):
for every stored diagnosis of sets 2064-2067 whose lab is not a compliance lab and which tried
compliance, the compliance candidate alone under the new library, against the stored ranking:
could it now be named (supported and closing, or above the stored top's LR)?"""

import glob
import json
import os
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
warnings.filterwarnings("ignore")
from cohesion_sa.gap.diagnose import diagnose  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary  # noqa: E402
from cohesion_sa.gap.synth import read_lab, read_lab_curves  # noqa: E402

lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
for S in (2064, 2065, 2066, 2067):
    d0 = f"out/blind_s26_{S}_k5"
    specs = {x["name"]: x for x in json.load(open(f"{d0}/specs.json"))}
    for f in sorted(glob.glob(f"{d0}/diagnoses/*/diagnosis.json")):
        d = json.load(open(f))
        name = f.split("/")[-2]
        case = name.split("_")[0]
        if specs[case]["effect"] == "compliance" or "compliance" not in d["effects_tried"]:
            continue
        curves, offs = (
            read_lab(d["lab"], None) if d["fractures_used"] else (read_lab_curves(d["lab"]), None)
        )
        r = diagnose(
            curves,
            lib.baseline,
            {"compliance": lib.candidates["compliance"]},
            seed=0,
            fractures=offs,
        )
        c = r.candidates[0]
        old = {x["name"]: x for x in d["candidates"]}["compliance"]
        top = d["candidates"][0]
        flag = (c.supported and c.closes_gap) or c.likelihood_ratio > top["likelihood_ratio"]
        print(
            json.dumps(
                {
                    "set": S,
                    "diag": name,
                    "truth": specs[case]["effect"],
                    "stored": [d["verdict"], d["best"]],
                    "stored_top": [top["name"], round(top["likelihood_ratio"], 2)],
                    "compl_old": [
                        round(old["likelihood_ratio"], 2),
                        old["supported"],
                        old["closes_gap"],
                    ],
                    "compl_new": [
                        round(c.likelihood_ratio, 2),
                        bool(c.supported),
                        bool(c.closes_gap),
                    ],
                    "flag": bool(flag),
                }
            ),
            flush=True,
        )
