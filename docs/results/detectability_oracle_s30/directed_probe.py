"""Probe (session 30): a DEM test aimed at each candidate, at the diagnosis' own calibrated point.

For every lab of the oracle study (docs/results/detectability_oracle_s30/oracle_k5_m20.jsonl:
in-library labs and four effect-free labs a set, sets 2068-2076) this takes what a diagnosis
already has -- the DEM check's runs of the calibrated baseline (10 specimens, seeds 8-17, read
back from the library's run store, so no new DEM runs) -- and asks, for each of the five
candidates c, the test of :func:`detectability_oracle.calibrated_neyman_pearson` aimed at c's
direction: z_c = (lab mean - DEM baseline mean)' A delta_c / sqrt(delta_c' A delta_c (1/k +
1/m)), A the Sigma^-1 metric with the recalibration's directions (the baseline emulator's
derivatives at the calibrated point) projected out. A gap is seen when max_c z_c passes the
Bonferroni point of 1 % over five candidates (z > 2.878), and the candidate of the largest
z_c is named.

Directions delta_c and Sigma come from the oracle's paired runs (effect minus baseline on the
same 20 packings through the same rig noise, at a lab's true point): for the lab's own effect
its own runs, for every other candidate the runs of the in-library lab of that effect nearest
in design coordinates (a direction moves little across the space). What a pipeline stage would
do is the same with its own paired runs at the calibrated point; this probe spares the ~100 DEM
runs a lab that would cost, and is optimistic only in the true effect's direction being
measured at the true magnitude.

    python docs/results/detectability_oracle_s30/directed_probe.py > directed_probe.jsonl
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import norm

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "studies"))
import detectability_oracle as oracle  # noqa: E402

from cohesion_sa.gap.features import SD_FLOOR, feature_matrix  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary, _dem_runs  # noqa: E402

ORACLE = ROOT / "docs/results/detectability_oracle_s30/oracle_k5_m20.jsonl"
SETS = sorted(list((ROOT / "out/s28").glob("blind_*_k5"))
              + list((ROOT / "out/s29").glob("blind_*_k5")))
STORE = ROOT / "runs/gap_library"
CANDIDATES = ("weibull", "weak_plane", "compliance", "viscosity", "residual")
Z_SEEN = float(norm.isf(0.01 / len(CANDIDATES)))


def projector(S, J):
    Si = np.linalg.inv(S)
    norms = np.sqrt(np.einsum("pc,pq,qc->c", J, Si, J))
    keep = norms > 1e-3 * norms.max()
    J = J[:, keep] / norms[keep]
    G = Si @ J
    return Si - G @ np.linalg.solve(J.T @ G, G.T)


def main():
    rows = [json.loads(line) for line in ORACLE.read_text().splitlines()]
    sets = {s.name: s for s in SETS}
    baseline = EmulatorLibrary.load(STORE / "library_quick.joblib").baseline
    space = baseline.space
    inlib = [r for r in rows if r["effect"] != "none"]
    labels = {}
    for r in rows:
        labels[(r["set"], r["case"])] = json.loads(
            (sets[r["set"]] / "cases" / f"{r['case']}.json").read_text())

    def design(params):
        return space.to_unit(space.to_design(np.array([[params[n] for n in space.names]])))[0]

    def direction(r):
        B = np.array(r["baseline_features"], float)
        E = np.array(r["effect_features"], float)
        return B, np.nanmean(E - B, axis=0)

    for r in rows:
        key = (r["set"], r["case"])
        d = json.loads((sets[r["set"]] / "diagnoses" / f"{r['case']}_full" /
                        "diagnosis.json").read_text())
        cal = d["baseline"]["params"]
        seeds = d["dem_confirmation"]["seeds"]
        curves, fr = _dem_runs("quick", None, cal, seeds, STORE)
        F = feature_matrix(curves, fr)
        lab = oracle._lab_features(sets[r["set"]], r["case"])
        B_own = np.array(r["baseline_features"], float)
        cols = (np.all(np.isfinite(F), axis=0) & np.all(np.isfinite(lab), axis=0)
                & np.all(np.isfinite(B_own), axis=0))
        S = np.cov(B_own[:, cols], rowvar=False) + np.diag(SD_FLOOR[cols] ** 2)
        J = oracle.baseline_jacobian(baseline, cal)[cols]
        A = projector(S, J)
        res = lab[:, cols].mean(axis=0) - F[:, cols].mean(axis=0)
        here = design(labels[key]["params"])
        z = {}
        for c in CANDIDATES:
            if c == r["effect"]:
                src = r
            else:
                pool = [q for q in inlib if q["effect"] == c]
                src = min(pool, key=lambda q: float(np.sum(
                    (design(labels[(q["set"], q["case"])]["params"]) - here) ** 2)))
            _, delta = direction(src)
            delta = delta[cols]
            if not np.all(np.isfinite(delta)):
                z[c] = float("nan")
                continue
            s2 = float(delta @ A @ delta) * (1.0 / len(lab) + 1.0 / len(F))
            z[c] = float(res @ A @ delta / np.sqrt(max(s2, 1e-300)))
        best = max(z, key=lambda c: -np.inf if not np.isfinite(z[c]) else z[c])
        out = {"set": r["set"], "case": r["case"], "effect": r["effect"],
               "magnitude": r["magnitude"], "z": z, "seen": bool(z[best] > Z_SEEN),
               "named": best if z[best] > Z_SEEN else None,
               "verdict": d["verdict"], "best": d.get("best"),
               "dem_p_before": d["dem_confirmation"].get("p_before")}
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
