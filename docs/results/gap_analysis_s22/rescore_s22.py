# ruff: noqa: E501  (a recorded analysis script: long report strings kept whole)
# /tmp/s22/rescore_s22.py -- offline bounds for the three proposed rules, from docs/results cases.csv / scores.json
import json
import re

import numpy as np
import pandas as pd

B = "/work/main/docs/results/"
CUR = [
    "s17/blind_s17g_2049_k10",
    "s17/blind_s17g_2050_k5",
    "s17/blind_s17g_2051_k20",
    "s17/blind_s17g_2052_k5",
    "s17/blind_s17_2053_k10",
    "s17/blind_s17_2054_k5",
    "s19/blind_s19_2055_k20",
    "s19/blind_s19_2056_k10",
    "s20/blind_s20_2057_k10",
    "s21/blind_s21_2058_k10",
]
OLD = [
    "s14/blind_s14r_2043_k20",
    "s14/blind_s14d_2044_k10",
    "s15/blind_s15_2045_k5",
    "s15/blind_s15_2046_k20",
    "s15/blind_s15_2047_k10",
    "s15/blind_s15_2048_k20",
]


def load(sets):
    d = pd.concat(
        [
            pd.read_csv(B + "blind_check_" + s + "/cases.csv").assign(
                set=int(re.search(r"_(\d{4})_k", s).group(1))
            )
            for s in sets
        ],
        ignore_index=True,
    )
    for c in ("second_look",):
        d[c] = d[c] if c in d else np.nan
    d["answer"] = np.where(d.verdict == "explained", d.best, d.verdict)
    return d


def score(d):
    f, r = d[d.variant == "full"], d[d.variant == "removed"]
    e, n = f[f.effect != "none"], f[f.effect == "none"]
    return f"top-1 {(e.answer == e.effect).sum()}/{len(e)}, no FA {(n.answer == 'no_gap').sum()}/{len(n)}, removal {(r.answer == 'unexplained').sum()}/{len(r)}"


for name, sets in (("2049-2058", CUR), ("2043-2048", OLD)):
    d = load(sets)
    print(f"== {name} as diagnosed: {score(d)}")
    # R1: no candidate named for lack of support (no candidate DEM run), baseline fits emulated
    nocand = (d.baseline_p >= 0.01) & (
        (d.verdict == "no_gap")
        | ((d.verdict == "unexplained") & d.second_look.isna() & d.gap_after_dem.isna())
    )
    R1a = nocand & (d.evidence_p_top < 0.01)  # EXPLAIN_LEVEL where the baseline fits
    R1b = (
        nocand & (d.verdict == "unexplained") & (d.p_before_dem < 0.05) & (d.evidence_p_top < 0.02)
    )  # after a DEM detection
    for lab, m in (("R1a", R1a), ("R1b", R1b), ("R1a|R1b", R1a | R1b)):
        x = d[m]
        f, r = x[x.variant == "full"], x[x.variant == "removed"]
        print(
            f"{lab}: effect-free exposed {(f.effect == 'none').sum()}; in-library {len(f) - (f.effect == 'none').sum()} "
            f"(top-ranked = truth: up to +{(f.top_ranked == f.effect).sum()} top-1); removed: at risk "
            f"{(r.verdict == 'unexplained').sum()}, can gain {(r.verdict == 'no_gap').sum()}  {list(zip(x.set, x.case, x.variant, x.top_ranked, strict=False))}"
        )
    # R2: weak plane named only with a rupture gap, where the baseline's gap is located at all; the next candidate is not stored,
    # so a changed answer is scored as "unexplained" (a bound: top-1 loss exact, removal gain an upper bound)
    reg = d.gap_regions.fillna("")
    m = (
        (d.verdict == "explained")
        & (d.best == "weak_plane")
        & ~reg.str.contains("rupture")
        & (reg != "")
    )
    x = d.copy()
    x.loc[m, "answer"] = "unexplained"
    print(
        f"R2 changed {m.sum()} -> {score(x)}  {list(zip(d[m].set, d[m].case, d[m].variant, d[m].effect, strict=False))}"
    )
# R3: the veto off, as each set's scores.json level_sensitivity scored it (veto 'none' against the diagnosis' 0.1)
for lvl in ("0.1", "none"):
    t = np.zeros(3, int)
    for s in CUR:
        sc = json.load(open(B + "blind_check_" + s + "/scores.json"))
        v = sc["level_sensitivity"]["veto"][lvl]
        t += np.round(
            [
                v["top1_accuracy"] * sc["in_library"],
                v["no_false_alarm"] * sc["effect_free"],
                v["unexplained_when_removed"] * sc["in_library"],
            ]
        ).astype(int)
    print(f"R3 veto {lvl}: top-1 {t[0]}/160, no FA {t[1]}/80, removal {t[2]}/160")
