"""Replay (session 30) of diagnose_lab(..., directed="decide") on every stored diagnosis of the
sets 2068-2076 whose directed test sees a gap (directed_breakdown.txt: twelve in-library full
labs) and their removed twins (the three whose four-candidate test points to an imitator are
among them). Every other
stored "no gap" lab is left as it was by construction (the rule acts only where the test sees a
gap; none of the 54 effect-free labs does). Same library, store and packings as the sets, so
the earlier stages reproduce the stored verdicts. One JSON line per diagnosis.

    python docs/results/detectability_oracle_s30/directed_decide_replay.py \
        > docs/results/detectability_oracle_s30/directed_decide_replay.jsonl
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
STORE = ROOT / "runs/gap_library"
SETS = {p.name: p for p in list((ROOT / "out/s28").glob("blind_*_k5"))
        + list((ROOT / "out/s29").glob("blind_*_k5"))}
CANDIDATES = ("weibull", "weak_plane", "compliance", "viscosity", "residual")


def job(args):
    set_name, case, variant = args
    from cohesion_sa.gap.pipeline import EmulatorLibrary, diagnose_lab

    s = SETS[set_name]
    effect = json.loads((s / "cases" / f"{case}.json").read_text())["effect"]
    effects = [c for c in CANDIDATES if variant == "full" or c != effect]
    stored = json.loads((s / "diagnoses" / f"{case}_{variant}" / "diagnosis.json").read_text())
    res = diagnose_lab(s / "cases" / f"{case}.csv", EmulatorLibrary.load(
        STORE / "library_quick.joblib"), effects=effects, confirm_runs=True, store=STORE,
        directed="decide")
    aimed = res.get("dem_directed") or {}
    return {"set": set_name, "case": case, "variant": variant, "effect": effect,
            "stored_verdict": stored["verdict"], "verdict": res["verdict"], "best": res["best"],
            "pointed": aimed.get("pointed"), "decision": aimed.get("decision"),
            "summary_last": res["summary"].splitlines()[-1]}


def main():
    seen = json.loads((ROOT / "docs/results/detectability_oracle_s30/"
                       "directed_breakdown.txt").read_text())["seen"]
    jobs = [(s, c, "full") for s, c, *_ in seen]
    jobs += [(s, c, "removed") for s, c, *_ in seen]
    with ProcessPoolExecutor(max_workers=2) as ex:
        for row in ex.map(job, jobs):
            print(json.dumps(row, default=float), flush=True)


if __name__ == "__main__":
    sys.exit(main())
