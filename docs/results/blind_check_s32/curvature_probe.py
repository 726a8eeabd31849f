"""Session 32: the directed test's offset under "no gap" against what its projection leaves.
The calibration's error is mostly in YM (refined_point_probe.jsonl: 0.2 - 0.5 of its unit
range on the replay's labs, NS and NSL within a few hundredths), and the projection A takes out
only the first derivatives J at the calibrated point. Here J is given more columns: each
parameter's second difference along its own axis (step ``h`` of its design range, the
emulator's), or secant columns over a longer step, and the replay's z's (session 30, ten
packings; runs read back from runs/gap_library) are read again: per candidate the mean and sd
over the effect-free labs, and the in-library labs seen / pointed right at 1 % over five
(t(9)).

    python docs/results/blind_check_s32/curvature_probe.py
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from weight_variants import seen_at  # noqa: E402

from cohesion_sa.gap.directed import baseline_jacobian, dem_features, directed_z  # noqa: E402
from cohesion_sa.gap.pipeline import EmulatorLibrary  # noqa: E402


def curvature_columns(emulator, params, h: float, which=None) -> np.ndarray:
    """(p, n) second differences of the emulator's mean features along each parameter's axis
    (step ``h`` of its design range), only the parameters ``which`` (default all)."""
    space = emulator.space
    u0 = space.to_design(np.array([[float(params[q.name]) for q in space.parameters]]))
    lo, hi = space.design_bounds.T
    cols = []
    for c, q in enumerate(space.parameters):
        if which is not None and q.name not in which:
            continue
        step = h * (hi[c] - lo[c])
        up, dn = u0.copy(), u0.copy()
        up[0, c] = min(up[0, c] + step, hi[c])
        dn[0, c] = max(dn[0, c] - step, lo[c])
        f = [emulator.predict_features(space.to_physical(x))[0][0] for x in (dn, u0, up)]
        cols.append(f[0] - 2 * f[1] + f[2])
    return np.column_stack(cols)


def main():
    rows = [json.loads(line) for line in dv.REPLAY.read_text().splitlines()]
    emulator = EmulatorLibrary.load(dv.STORE / "library_quick.joblib").baseline
    features_of = dem_features("quick", dv.STORE)
    variants = {}
    for r in rows:
        s = dv.SETS[r["set"]]
        d = json.loads((s / "diagnoses" / f"{r['case']}_full" / "diagnosis.json").read_text())
        base = {k: float(v) for k, v in d["baseline"]["params"].items()}
        lab, B, feats, J = dv.replay_runs(r, emulator, features_of)
        Js = {"first": J,
              "secant_0.15": baseline_jacobian(emulator, base, rel_step=0.15),
              "first+curv_YM_0.2": np.hstack([J, curvature_columns(emulator, base, 0.2,
                                                                     ("YM",))]),
              "first+curv_all_0.2": np.hstack([J, curvature_columns(emulator, base, 0.2)]),
              "first+secant_YM_0.3": np.hstack([J, baseline_jacobian(
                  emulator, base, rel_step=0.3)[:, :1]])}
        for name, JJ in Js.items():
            z = directed_z(lab, B, feats, JJ)
            variants.setdefault(name, []).append((r, z))
    thr = float(student_t.isf(0.01 / 5, 9))
    for name, res in variants.items():
        free = {}
        for r, z in res:
            if r["effect"] == "none":
                for c, v in z.items():
                    if np.isfinite(v):
                        free.setdefault(c, []).append(v)
        right_z = [z.get(r["effect"], np.nan) for r, z in res if r["effect"] != "none"]
        print(json.dumps({"jacobian": name, "effect_free_mean_sd": {
            c: [round(float(np.mean(v)), 2), round(float(np.std(v)), 2)]
            for c, v in free.items()},
            "level_0.01": seen_at(res, thr),
            "right_z_mean": round(float(np.nanmean(right_z)), 3)}))


if __name__ == "__main__":
    main()
