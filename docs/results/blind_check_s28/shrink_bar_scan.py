"""What the shrink bar (cohesion_sa.gap.pipeline.closes_enough) changes on the stored blind sets.

Reads every docs/results/**/cases.csv that keeps both DEM shrinks (the first check's
``shrink_dem`` and the refined runs' ``shrink_refined``: sets from session 14 on), applies the
bar at several levels to each "explained" row whose DEM check ran the named effect
(``gap_after_dem`` given), the verdict it would then get being pipeline.refuted_verdict's
(``baseline_p`` against the gap level, ``p_before_dem`` against the veto level), and prints, per
level, the labs it changes: right answers lost (top-1), imitators turned "unexplained" (an effect
named where the true one was left out: "unexplained when removed"), wrong names and false alarms
(neither score moves). A lab stored in several versions (rule replays) is counted once: "all" if
every version changes, "any" if one does (sets diagnosed with another library than the default are
left out). Then the per-set effect for the newest version of each
set. Run from the repository root: python docs/results/blind_check_s28/shrink_bar_scan.py
"""

import csv
import glob
import json
import math
import re
from collections import defaultdict

GAP_LEVEL, CONFIRM_LEVEL = 0.01, 0.1
LEVELS = (0.1, 0.15, 0.2, 0.25, 0.3)
# sets diagnosed with a library other than the default one (sessions 11, 24, 25 experiments)
OTHER_LIBRARY = re.compile(r"e256|p64|_het|_rs1|nofloor|baseline256")


def num(x):
    return float(x) if x not in (None, "") else math.nan


def kind_of(row):
    if row["variant"] == "full":
        return ("right" if row["best"] == row["effect"] else
                "false_alarm" if row["effect"] == "none" else "wrong_name")
    return "imitator"


def set_aside(row, level):
    """Whether the bar at ``level`` sets the row's named effect aside, and its new verdict."""
    if row["verdict"] != "explained" or row.get("gap_after_dem") in (None, ""):
        return False, row["verdict"]
    shrinks = [s for s in (num(row["shrink_dem"]), num(row.get("shrink_refined")))
               if not math.isnan(s)]
    if not shrinks or max(shrinks) >= level:
        return False, row["verdict"]
    gap = num(row["baseline_p"]) < GAP_LEVEL or num(row["p_before_dem"]) < CONFIRM_LEVEL
    return True, "unexplained" if gap else "no_gap"


def main():
    versions = defaultdict(list)  # (set, case, variant) -> [(file, row)]
    for f in sorted(glob.glob("docs/results/**/cases.csv", recursive=True)):
        rows = list(csv.DictReader(open(f)))
        if not rows or "shrink_refined" not in rows[0]:
            continue
        m = re.search(r"(20\d\d)", f)
        if m and not OTHER_LIBRARY.search(f):
            for r in rows:
                versions[(m.group(1), r["case"], r["variant"])].append((f, r))
    out = {"labs": len(versions), "levels": {}}
    for level in LEVELS:
        tally = defaultdict(lambda: {"explained": 0, "all": 0, "any": 0})
        changed = []
        for key, vs in sorted(versions.items()):
            explained = [(f, r) for f, r in vs if r["verdict"] == "explained"]
            if not explained:
                continue
            kind = kind_of(explained[-1][1])
            hits = [set_aside(r, level)[0] for _, r in explained]
            t = tally[kind]
            t["explained"] += 1
            t["all"] += all(hits)
            t["any"] += any(hits)
            if any(hits) and kind in ("right", "imitator"):
                r = explained[-1][1]
                changed.append(f"{kind} {key[0]} {key[1]} {key[2]} {r['effect']}->{r['best']} "
                               f"shrink {num(r['shrink_dem']):.2f} / "
                               f"{num(r.get('shrink_refined')):.2f}")
        out["levels"][str(level)] = {"by_kind": dict(tally), "right_and_imitators": changed}
    # per set, newest stored version (last file in sorted order that holds the set)
    newest = {}
    for (s, _case, _variant), vs in versions.items():
        newest.setdefault(s, vs[-1][0])
    per_set = {}
    for _s, f in sorted(newest.items()):
        rows = list(csv.DictReader(open(f)))
        full = [r for r in rows if r["variant"] == "full" and r["effect"] != "none"]
        removed = [r for r in rows if r["variant"] == "removed"]
        def top1(rs, lv):
            return sum((set_aside(r, lv)[1] if lv else r["verdict"]) == "explained"
                       and r["best"] == r["effect"] for r in rs)
        def unexpl(rs, lv):
            return sum((set_aside(r, lv)[1] if lv else r["verdict"]) == "unexplained"
                       for r in rs)
        per_set[f] = {"top1": [top1(full, None), top1(full, 0.2), len(full)],
                      "removal": [unexpl(removed, None), unexpl(removed, 0.2), len(removed)]}
    out["per_set_at_0.2"] = per_set
    tot = lambda k, i: sum(v[k][i] for v in per_set.values())  # noqa: E731
    out["pooled_at_0.2"] = {k: {"before": tot(k, 0), "after": tot(k, 1), "of": tot(k, 2)}
                            for k in ("top1", "removal")}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
