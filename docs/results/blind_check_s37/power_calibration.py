"""Session 37: is the blind check's predicted power calibrated against what the diagnosis saw?

For every in-library lab ("full" variant) of the stored K5 sets, the predicted power of the
diagnosis to see its effect (studies/blind_check.py ``predicted_power``) is recomputed with
three yardsticks and set beside the observed outcome (a gap found: verdict != no_gap):

  candidate  the candidate's own specimen scatter (the blind check's yardstick to session 36);
  pooled     the scatter the diagnosis's test judges by: the lab's variance (which is the true
             model's, the candidate's, K - 1 dof) pooled with the baseline's at PRIOR_DOF, as
             cohesion_sa.gap.calibrate pools it, floored;
  pooled_em  pooled, and the baseline emulator's own sd counted for K replicates.

Scores: mean predicted against observed rate in bins of predicted power, Brier score, and the
log loss. One JSON line per case into power_calibration.jsonl, a summary to stdout.

    python docs/results/blind_check_s37/power_calibration.py   (from the repository root)
"""

from __future__ import annotations

import glob
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from cohesion_sa.gap.calibrate import _pooled_sd
from cohesion_sa.gap.features import SD_FLOOR
from cohesion_sa.gap.identifiability import (
    _scatter,
    degrees_of_freedom,
    detection_power,
    separation,
)
from cohesion_sa.gap.pipeline import EmulatorLibrary

HERE = Path(__file__).parent
SETS = {  # stored set -> library it ran with
    **{s: "runs/gap_library/library_quick.joblib" for s in
       sorted(glob.glob("docs/results/blind_check_s3[234]/sets/*k5*"))
       + ["docs/results/blind_check_s36/sets/replay_2092_raw"]},
    **{s: "runs/gap_library/library_quick_level.joblib" for s in
       ["docs/results/blind_check_s36/sets/arb_2091", "docs/results/blind_check_s36/sets/arb_2092",
        "docs/results/blind_check_s36/sets/blind_2093_arb"]},
}
YARDSTICKS = ("candidate", "pooled", "pooled_em")


def yardstick(library, cand, k: int, which: str):
    s_c = _scatter(cand)
    if which == "candidate":
        return s_c, None
    # the lab's variance is the true model's (the candidate's) at K - 1 dof, pooled with the
    # baseline's as the calibration pools it (cohesion_sa.gap.calibrate._pooled_sd)
    s = _pooled_sd(s_c**2, library.baseline.replicate_sd, k, SD_FLOOR)
    s = np.where(np.isfinite(s_c), s, np.inf)
    return s, (k if which == "pooled_em" else None)


def power(library, effect, x, k, which):
    cand = library.candidates[effect]
    scatter, kk = yardstick(library, cand, k, which)
    d2 = float(separation(library.baseline, cand, np.array([x]), scatter=scatter, k=kk)[0])
    used = int(np.isfinite(scatter).sum())
    return float(detection_power(d2, k, degrees_of_freedom(library.baseline, used),
                                 library.gap_level))


def main():
    import pandas as pd

    warnings.filterwarnings("ignore")
    with open(HERE / "power_calibration.jsonl", "w") as out:
        rows = score_sets(out)
    summarise(pd.DataFrame(rows))


def score_sets(out) -> list[dict]:
    """One row per in-library lab of :data:`SETS` (also written to ``out``, a line each)."""
    import pandas as pd

    libs, rows = {}, []
    for s, libpath in SETS.items():
        lib = libs.setdefault(libpath, EmulatorLibrary.load(libpath))
        d = pd.read_csv(Path(s) / "cases.csv")
        d = d[(d.variant == "full") & (d.effect != "none")]
        for _, r in d.iterrows():
            cand = lib.candidates[r.effect]
            x = [r[n] if n in r else r.magnitude for n in cand.space.names]
            row = {"set": Path(s).name, "case": r.case, "effect": r.effect,
                   "magnitude": float(r.magnitude), "library": Path(libpath).name,
                   "stored_power": float(r.predicted_power),
                   "found": bool(r.verdict != "no_gap"),
                   "right": bool(r.verdict == "explained" and r.best == r.effect)}
            for w in YARDSTICKS:
                row[w] = power(lib, r.effect, x, 5, w)
            rows.append(row)
            out.write(json.dumps(row) + "\n")
            out.flush()
    return rows


def summarise(t):
    """Brier score, log loss and binned rates of each yardstick; printed and written."""
    print(f"{len(t)} in-library labs; stored power reproduced: "
          f"max |candidate - stored| = {np.abs(t.candidate - t.stored_power).max():.2e}")
    y = t.found.to_numpy(float)
    summary = {}
    for w in YARDSTICKS:
        p = np.clip(t[w].to_numpy(), 1e-6, 1 - 1e-6)
        bins = np.digitize(p, [0.5, 0.9])
        summary[w] = {
            "brier": float(np.mean((p - y) ** 2)),
            "log_loss": float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p))),
            "mean_predicted": float(p.mean()), "observed": float(y.mean()),
            "bins": {lab: {"n": int((bins == b).sum()),
                           "mean_predicted": float(p[bins == b].mean()) if (bins == b).any()
                           else None,
                           "found": float(y[bins == b].mean()) if (bins == b).any() else None,
                           "right": float(t.right[bins == b].mean()) if (bins == b).any()
                           else None}
                     for b, lab in enumerate(("<0.5", "0.5-0.9", ">=0.9"))},
            "by_effect": {e: {"mean_predicted": float(p[t.effect == e].mean()),
                              "found": float(y[t.effect == e].mean()),
                              "n": int((t.effect == e).sum())} for e in sorted(set(t.effect))},
        }
    json.dump(summary, sys.stdout, indent=1)
    (HERE / "power_calibration_summary.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
