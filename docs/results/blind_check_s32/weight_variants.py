"""Session 32: the directed test's weights w_c = A delta_c with A built from other metrics than
the pooled covariance's diagonal (SHRINK = 1, the module's), on session 30's replay of the stored
"no gap" labs of 2068-2076 (ten packings; the runs read back from runs/gap_library, no new DEM
runs). The variance of r' w is always the baseline runs' (w' S_B w), so every variant is a valid
test for its own fixed w; what changes is how near w comes to the most powerful direction
(Sigma^-1 delta with the true Sigma). Prints per variant the sd of z over the effect-free labs'
candidates and, at 1 % and 5 % over five candidates (t(9)), the in-library labs seen, pointed
right, and the effect-free labs seen.

    python docs/results/blind_check_s32/weight_variants.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import t as student_t

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "docs/results/detectability_oracle_s30"))
import directed_variants as dv  # noqa: E402

from cohesion_sa.gap.directed import dem_features, recalibration_metric  # noqa: E402
from cohesion_sa.gap.features import SD_FLOOR  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary  # noqa: E402


def variants(lab, B, feats, J):
    cols = np.all(np.isfinite(lab), axis=0) & np.all(np.isfinite(B), axis=0)
    cols &= np.all(np.isfinite(J), axis=1)
    for E in feats.values():
        cols &= np.all(np.isfinite(E), axis=0)
    groups = [B[:, cols]] + [E[:, cols] for E in feats.values()]
    centred = np.vstack([g - g.mean(axis=0) for g in groups])
    dof = sum(len(g) - 1 for g in groups)
    floor = np.diag(SD_FLOOR[cols] ** 2)
    S = centred.T @ centred / dof + floor
    S_B = np.cov(B[:, cols], rowvar=False) + floor
    d = np.sqrt(np.diag(S))
    R = S / np.outer(d, d)
    metrics = {"diag": np.diag(np.diag(S))}
    for lam in (0.5, 0.25, 0.0):
        metrics[f"corr_shrunk_{lam:g}"] = np.outer(d, d) * (lam * np.eye(len(d)) + (1 - lam) * R)
    k, m = len(lab), len(B)
    r = lab[:, cols].mean(axis=0) - B[:, cols].mean(axis=0)
    out = {}
    for name, Sw in metrics.items():
        A = recalibration_metric(Sw, J[cols])
        out[name] = {}
        for c, E in feats.items():
            w = A @ (E[:, cols] - B[:, cols]).mean(axis=0)
            s2 = float(w @ S_B @ w) * (1.0 / k + 1.0 / m)
            out[name][c] = float(r @ w / np.sqrt(s2)) if s2 > 1e-300 else float("nan")
    return out


def seen_at(results, threshold: float) -> dict:
    """Over (replay row, {candidate: z}) pairs: the in-library labs whose largest z passes
    ``threshold``, those of them pointing to the lab's own effect, and the effect-free labs
    passing it."""
    seen = right = fa = 0
    for r, z in results:
        zz = {c: v for c, v in z.items() if np.isfinite(v)}
        best = max(zz, key=zz.get) if zz else None
        if best is None or zz[best] <= threshold:
            continue
        if r["effect"] == "none":
            fa += 1
        else:
            seen += 1
            right += best == r["effect"]
    return {"in_library_seen": seen, "pointed_right": right, "effect_free_seen": fa}


def main():
    rows = [json.loads(line) for line in dv.REPLAY.read_text().splitlines()]
    emulator = EmulatorLibrary.load(dv.STORE / "library_quick.joblib").baseline
    features_of = dem_features("quick", dv.STORE)
    results = [(r, variants(*dv.replay_runs(r, emulator, features_of))) for r in rows]
    for name in results[0][1]:
        free = np.array([list(z[name].values()) for r, z in results if r["effect"] == "none"])
        line = {"weights": name, "effect_free_labs": len(free),
                "null_sd": round(float(np.nanstd(free)), 3)}
        for level in (0.01, 0.05):
            line[f"level_{level:g}"] = seen_at(((r, z[name]) for r, z in results),
                                               float(student_t.isf(level / 5, 9)))
        # the right candidate's mean z over the in-library labs (its direction's power)
        line["right_z_mean"] = round(float(np.nanmean(
            [z[name].get(r["effect"], np.nan) for r, z in results if r["effect"] != "none"])), 3)
        print(json.dumps(line))


if __name__ == "__main__":
    main()
