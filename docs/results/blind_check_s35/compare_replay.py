"""Session 35: a stored blind set against its replay (the same cases diagnosed again, here with
the level-corrected library): verdict per case and variant, and the scores.

    python docs/results/blind_check_s35/compare_replay.py out/s34/blind_s34_2091_k5_own \
        out/s35/replay_2091_level > replay_2091_vs_stored.txt
"""

import json
import sys

import pandas as pd

SCORES = ("top1_accuracy", "no_false_alarm", "unexplained_when_removed", "median_shrink_dem")


def answer(verdict, best) -> str:
    return f"{verdict}:{best}" if verdict == "explained" else verdict


def main(old: str, new: str) -> None:
    a = pd.read_csv(f"{old}/cases.csv")
    b = pd.read_csv(f"{new}/cases.csv")
    m = a.merge(b, on=["case", "variant"], suffixes=("_old", "_new"))
    for _, r in m.iterrows():
        vo, vn = answer(r.verdict_old, r.best_old), answer(r.verdict_new, r.best_new)
        print(f"{r.case} {r.variant:8s} {r.effect_old:11s} {r.magnitude_old:.3f}  {vo:24s} "
              f"{vn:24s} p {r.baseline_p_old:.4f}->{r.baseline_p_new:.4f}"
              + ("" if vo == vn else "  <-- changed"))
    for d in (old, new):
        s = json.loads(open(f"{d}/scores.json").read())
        print(d, {k: s[k] for k in SCORES})


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
