"""Re-analysis (session 30) of directed_replay.jsonl: the same runs (read back from the store,
no new DEM runs), two ways to normalise the directed statistic.

* pooled -- cohesion_sa.gap.directed as the replay ran it: the variance w' S w from the covariance
  pooled over the baseline's and the five candidates' runs (each about its own mean);
* baseline -- w' S_B w from the baseline's ten runs alone, the model the lab is under "no gap"
  (the candidates' runs at their reference magnitudes scatter more: Weibull's at cov 0.4 most);
  what the module does since this re-analysis (checked here, lab by lab).

Prints, for each: the sd of z over the effect-free labs' five candidates (1 for a statistic
that is N(0, 1) under "no gap"), and at family-wise levels 1 % and 5 % over five candidates
(t with 9 degrees of freedom) the labs seen and pointed right, and the effect-free labs seen.

    python docs/results/detectability_oracle_s30/directed_variants.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import t as student_t

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "studies"))
import detectability_oracle as oracle  # noqa: E402

from cohesion_sa.gap.directed import (  # noqa: E402
    baseline_jacobian,
    dem_features,
    directed_z,
    recalibration_metric,
    reference_magnitude,
)
from cohesion_sa.gap.features import SD_FLOOR  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary, _space  # noqa: E402

REPLAY = ROOT / "docs/results/detectability_oracle_s30/directed_replay.jsonl"
STORE = ROOT / "runs/gap_library"
SETS = {p.name: p for p in list((ROOT / "out/s28").glob("blind_*_k5"))
        + list((ROOT / "out/s29").glob("blind_*_k5"))}


def z_both(lab, B, feats, J):
    cols = np.all(np.isfinite(lab), axis=0) & np.all(np.isfinite(B), axis=0)
    for E in feats.values():
        cols &= np.all(np.isfinite(E), axis=0)
    groups = [B[:, cols]] + [E[:, cols] for E in feats.values()]
    centred = np.vstack([g - g.mean(axis=0) for g in groups])
    floor = np.diag(SD_FLOOR[cols] ** 2)
    S = centred.T @ centred / sum(len(g) - 1 for g in groups) + floor
    S_B = np.cov(B[:, cols], rowvar=False) + floor
    A = recalibration_metric(np.diag(np.diag(S)), J[cols])
    k, m = len(lab), len(B)
    r = lab[:, cols].mean(axis=0) - B[:, cols].mean(axis=0)
    out = {"pooled": {}, "baseline": {}}
    for c, E in feats.items():
        w = A @ (E[:, cols] - B[:, cols]).mean(axis=0)
        for name, Sv in (("pooled", S), ("baseline", S_B)):
            s2 = float(w @ Sv @ w) * (1.0 / k + 1.0 / m)
            out[name][c] = float(r @ w / np.sqrt(s2)) if s2 > 0 else float("nan")
    return out


def replay_runs(r: dict, emulator, features_of):
    """(lab, baseline runs, candidates' runs, jacobian) of one replay row, the runs read back
    from the store at the stored diagnosis' calibrated point."""
    s = SETS[r["set"]]
    d = json.loads((s / "diagnoses" / f"{r['case']}_full" / "diagnosis.json").read_text())
    base = {k: float(v) for k, v in d["baseline"]["params"].items()}
    seeds = tuple(r["seeds"])
    feats = {}
    for c in r["z"]:
        sp = _space(c)
        feats[c] = features_of(c, {**base, sp.parameters[-1].name: reference_magnitude(sp)},
                               seeds)
    return (oracle._lab_features(s, r["case"]), features_of(None, base, seeds), feats,
            baseline_jacobian(emulator, base))


def main():
    rows = [json.loads(line) for line in REPLAY.read_text().splitlines()]
    emulator = EmulatorLibrary.load(STORE / "library_quick.joblib").baseline
    features_of = dem_features("quick", STORE)
    results = []
    for r in rows:
        lab, B, feats, J = replay_runs(r, emulator, features_of)
        z = z_both(lab, B, feats, J)
        # the module as it stands now is the "baseline" variant
        now = directed_z(lab, B, feats, J)
        assert all(np.isclose(now[c], z["baseline"][c], rtol=1e-9, equal_nan=True) for c in now)
        results.append((r, z))
    for name in ("pooled", "baseline"):
        free = np.array([[v for v in z[name].values()] for r, z in results
                         if r["effect"] == "none"])
        line = {"variance": name, "effect_free_labs": len(free),
                "null_sd": float(np.nanstd(free)), "null_mean": float(np.nanmean(free))}
        for level in (0.01, 0.05):
            thr = float(student_t.isf(level / 5, 9))
            seen = right = fa = 0
            for r, z in results:
                zz = {c: v for c, v in z[name].items() if np.isfinite(v)}
                best = max(zz, key=zz.get)
                if zz[best] <= thr:
                    continue
                if r["effect"] == "none":
                    fa += 1
                else:
                    seen += 1
                    right += best == r["effect"]
            line[f"level_{level:g}"] = {"threshold": thr, "in_library_seen": seen,
                                        "pointed_right": right, "effect_free_seen": fa}
        line["in_library_labs"] = sum(r["effect"] != "none" for r, _ in results)
        print(json.dumps(line))


if __name__ == "__main__":
    main()
