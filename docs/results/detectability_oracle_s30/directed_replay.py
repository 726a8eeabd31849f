"""Replay (session 30): cohesion_sa.gap.directed.run_directed on the stored diagnoses' "no gap"
labs, as a pipeline stage would run it.

For each lab of the sets 2068-2076 whose full diagnosis said ``no_gap`` (all in-library ones,
and the first six effect-free ones of each set): the baseline at the diagnosis' calibrated
point on the DEM check's packings (seeds 8-17, read back from the library's store), each of
the five candidates at its reference magnitude on the same packings (new runs, kept in the
store), the directed test at 1 % over the five. The removed twin's test is the same numbers
without the true effect (its baseline calibration is the full one's: the baseline does not
depend on the candidates), Bonferroni over four. One JSON line per lab.

    python docs/results/detectability_oracle_s30/directed_replay.py > directed_replay.jsonl
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SETS = sorted(list((ROOT / "out/s28").glob("blind_*_k5"))
              + list((ROOT / "out/s29").glob("blind_*_k5")))
STORE = ROOT / "runs/gap_library"
CANDIDATES = ("weibull", "weak_plane", "compliance", "viscosity", "residual")
FREE_PER_SET = 6


def job(args):
    set_dir, case = args
    sys.path.insert(0, str(ROOT / "studies"))
    import detectability_oracle as oracle

    from cohesion_sa.gap.directed import dem_features, run_directed, z_threshold
    from cohesion_sa.gap.pipeline import EmulatorLibrary, _space

    set_dir = Path(set_dir)
    d = json.loads((set_dir / "diagnoses" / f"{case}_full" / "diagnosis.json").read_text())
    label = json.loads((set_dir / "cases" / f"{case}.json").read_text())
    lab = oracle._lab_features(set_dir, case)
    emulator = EmulatorLibrary.load(STORE / "library_quick.joblib").baseline
    det = run_directed(lab, d["baseline"]["params"], d["dem_confirmation"]["seeds"],
                       {c: _space(c) for c in CANDIDATES}, emulator,
                       dem_features("quick", STORE))
    out = {"set": set_dir.name, "case": case, "effect": label["effect"],
           "magnitude": label["magnitude"], **det.to_dict()}
    if label["effect"] != "none":
        rest = {c: v for c, v in det.z.items() if c != label["effect"]}
        thr = z_threshold(len(rest), 0.01, len(det.seeds) - 1)
        best = max(rest, key=lambda c: rest[c] if rest[c] == rest[c] else -1e300)
        out["removed_pointed"] = best if rest[best] > thr else None
        rem = set_dir / "diagnoses" / f"{case}_removed" / "diagnosis.json"
        if rem.is_file():
            out["removed_verdict"] = json.loads(rem.read_text())["verdict"]
    return out


def main():
    jobs = []
    for s in SETS:
        free = 0
        for f in sorted((s / "diagnoses").glob("case*_full/diagnosis.json")):
            case = f.parent.name.rsplit("_", 1)[0]
            d = json.loads(f.read_text())
            if d["verdict"] != "no_gap":
                continue
            effect = json.loads((s / "cases" / f"{case}.json").read_text())["effect"]
            if effect == "none":
                free += 1
                if free > FREE_PER_SET:
                    continue
            jobs.append((str(s), case))
    with ProcessPoolExecutor(max_workers=2) as ex:
        for row in ex.map(job, jobs):
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
