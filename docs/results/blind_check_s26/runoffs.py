import glob
import json
import sys

for s in sys.argv[1:]:
    specs = {x["name"]: x for x in json.load(open(f"{s}/specs.json"))}
    for f in sorted(glob.glob(f"{s}/diagnoses/*/diagnosis.json")):
        d = json.load(open(f))
        r = d.get("dem_runoff")
        if not r:
            continue
        case, variant = f.split("/")[-2].rsplit("_", 1)
        sp = specs[case]
        print(
            s.split("/")[-1],
            case,
            variant,
            "truth",
            sp["effect"],
            round(sp["magnitude"], 3),
            "| emul",
            r["emulated_best"],
            "winner",
            r["winner"],
            [
                (
                    x["candidate"],
                    round(x["likelihood_ratio"], 1),
                    round(x["gap_after"], 3),
                    round(x["p_after"], 4),
                )
                for x in r["runs"]
            ],
            "| final",
            d["verdict"],
            d["best"],
        )
