"""Session 32: does the directed test's offset under "no gap" go when the projection takes out
the DEM's own YM response instead of the emulator's? YM is the parameter the labs barely
identify (refined_point_probe.jsonl: its calibration error sd 0.34 of its range, NS and NSL
within a few hundredths), and reading a lab against the baseline at its true parameters
centres the z's (null_offset_sources.txt), while the emulator's curvature does not
(curvature_probe.txt). Here, per case of the blind sets with a directed record (its runs read
back from runs/gap_library), the baseline runs again at YM +- H of its range on the first
``--packings`` of the test's packings (paired: the same packings; 2 x that many new runs, kept
in the store), and the z's are read with J's YM column replaced by that secant (``dem_ym``) and
with it added (``both``), beside the record's (``emulator``). Per case one JSON line; then per
variant and candidate the mean and sd over the effect-free labs, and the labs past each
candidate's point at the record's shares.

    python docs/results/blind_check_s32/dem_ym_column_probe.py out/s31/blind_s31_20*_k5 \
        out/s32/blind_s32_20*_k5 [--packings 10] [--workers 2] [--out FILE.jsonl]
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from cohesion_sa.gap.directed import (
    baseline_jacobian,
    dem_features,
    directed_z,
    miss_shares,
    reference_magnitude,
    z_thresholds,
)
from cohesion_sa.gap.pipeline import EmulatorLibrary, _space

STORE = Path("runs/gap_library")
H = 0.15
"""Half-step of the secant, as a fraction of YM's range."""


def jobs_of(set_dirs):
    for d in map(Path, set_dirs):
        specs = {s["name"]: s for s in json.loads((d / "specs.json").read_text())}
        for f in sorted((d / "diagnoses").glob("*_full/diagnosis.json")):
            r = json.loads(f.read_text())
            if r.get("dem_directed"):
                name = f.parent.name.rsplit("_", 1)[0]
                yield {"set": str(d), "case": name, "effect": specs[name]["effect"]}


def one(job, packings):
    d = Path(job["set"])
    features_of = dem_features("quick", STORE)
    lib = EmulatorLibrary.load(STORE / "library_quick.joblib")
    out = {"set": d.name, "case": job["case"], "effect": job["effect"], "variants": {}}
    for variant in ("full", "removed"):
        f = d / "diagnoses" / f"{job['case']}_{variant}" / "diagnosis.json"
        if not f.is_file():
            continue
        r = json.loads(f.read_text())
        aimed = r.get("dem_directed")
        if not aimed:
            continue
        base, seeds, B, feats, lab, J = stored_directed(d, job["case"], r, lib, features_of)
        lo, hi = 20.0, 60.0
        step = H * (hi - lo)
        up = {**base, "YM": min(base["YM"] + step, hi)}
        dn = {**base, "YM": max(base["YM"] - step, lo)}
        few = seeds[:packings]
        secant = ((features_of(None, up, few) - features_of(None, dn, few)).mean(axis=0)
                  / (up["YM"] - dn["YM"]) * (hi - lo))
        Js = {"emulator": J, "dem_ym": np.column_stack([secant, J[:, 1:]]),
              "both": np.column_stack([J, secant])}
        limits = r.get("detection_limits") or {}
        bounds = {c: (_space(c).parameters[-1].low, _space(c).parameters[-1].high)
                  for c in aimed["z"]}
        shares = (aimed.get("shares") or
                  (miss_shares({c: (limits.get(c) or {}).get("limit") for c in aimed["z"]},
                               bounds) if limits else None)
                  or {c: 1 / len(aimed["z"]) for c in aimed["z"]})
        thr = z_thresholds(shares, aimed["level"], len(seeds) - 1)
        out["variants"][variant] = {
            "thresholds": thr,
            "z": {k: directed_z(lab, B, feats, JJ) for k, JJ in Js.items()},
            "recorded_z": aimed["z"]}
    return out


def stored_directed(set_dir: Path, case: str, r: dict, lib, features_of):
    """(calibrated point, packings, baseline runs, candidates' runs, lab, jacobian) of the
    directed test of diagnosis record ``r``, its runs read back through ``features_of`` (from
    the store: the blind check keeps them there)."""
    aimed = r["dem_directed"]
    base = {k: float(v) for k, v in r["baseline"]["params"].items()}
    seeds = tuple(aimed["seeds"])
    feats = {c: features_of(c, {**base, _space(c).parameters[-1].name:
                                reference_magnitude(_space(c))}, seeds) for c in aimed["z"]}
    return (base, seeds, features_of(None, base, seeds), feats, _lab_of(set_dir, case, r),
            baseline_jacobian(lib.baseline, base))


def _lab_of(set_dir: Path, case: str, r: dict) -> np.ndarray:
    """The lab's features as the diagnosis judged them (those it left out NaN)."""
    from cohesion_sa.gap.calibrate import LabFeatures
    from cohesion_sa.gap.features import FEATURES
    from cohesion_sa.gap.synth import read_lab, read_lab_curves

    path = set_dir / "cases" / f"{case}.csv"
    curves, fr = read_lab(path, None) if r.get("fractures_used") else (read_lab_curves(path),
                                                                       None)
    values = LabFeatures.from_curves(curves, fr).values
    used = np.array([f in r["features_used"] for f in FEATURES])
    return np.where(used, values, np.nan)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("sets", nargs="+")
    ap.add_argument("--packings", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    jobs = sorted(jobs_of(args.sets), key=lambda j: j["effect"] != "none")
    done = {}
    if args.out is not None and args.out.is_file():
        for line in args.out.read_text().splitlines():
            row = json.loads(line)
            if "case" in row:
                done[(row["set"], row["case"])] = row
    todo = [j for j in jobs if (Path(j["set"]).name, j["case"]) not in done]
    with ProcessPoolExecutor(args.workers) as pool:
        for row in pool.map(one, todo, [args.packings] * len(todo)):
            done[(row["set"], row["case"])] = row
            print(json.dumps(row, default=float), flush=True)
            if args.out is not None:
                with args.out.open("a") as fh:
                    fh.write(json.dumps(row, default=float) + "\n")
    summary = {}
    for row in done.values():
        for variant, v in row["variants"].items():
            for kind, z in v["z"].items():
                s = summary.setdefault(kind, {"free": {}, "past": {}})
                for c, val in z.items():
                    if row["effect"] == "none" and variant == "full" and np.isfinite(val):
                        s["free"].setdefault(c, []).append(val)
                past = [c for c, val in z.items() if np.isfinite(val) and val > v["thresholds"][c]]
                if past:
                    key = ("effect_free" if row["effect"] == "none" else
                           f"{variant}:{'right' if row['effect'] in past else 'other'}")
                    s["past"][key] = s["past"].get(key, 0) + 1
    print(json.dumps({k: {"effect_free_mean_sd": {
        c: [round(float(np.mean(x)), 2), round(float(np.std(x)), 2), len(x)]
        for c, x in s["free"].items()}, "labs_past_a_point": s["past"]}
        for k, s in summary.items()}))


if __name__ == "__main__":
    main()
