"""Session 24's offline look at a rule lead (not adopted): turn an "explained" verdict into
"unexplained" where the named effect's own DEM runs shrank the gap by less than THR and still
miss the lab at p < PLEV. Counts, over the stored sets given (default: the thirteen sets under
the current rules with the 128-run library), the explained verdicts such a rule would turn:
right answers lost (top-1), imitators of a removed effect caught (unexplained when removed),
wrong in-library names and effect-free labs (a false alarm either way).

    python docs/results/blind_check_s24/rule_lead_s24.py [cases.csv ...]
"""
import csv
import glob
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = sorted(glob.glob(str(ROOT / "blind_check_s1[79]" / "*" / "cases.csv"))
                 + glob.glob(str(ROOT / "blind_check_s2[013]" / "*" / "cases.csv"))
                 + [str(ROOT / "blind_check_s24" / "blind_s24_2061_k5" / "cases.csv")])


def fl(x):
    try:
        return float(x)
    except ValueError:
        return math.nan


def main(files):
    rows = [r for f in files for r in csv.DictReader(open(f))]
    print(f"{len(files)} sets, {len(rows)} diagnoses")
    for thr in (0.1, 0.2, 0.3, 0.4):
        for plev in (0.01, 0.02, 0.05):
            c = {"right_lost": 0, "wrong_in_library": 0, "imitators_caught": 0,
                 "effect_free": 0}
            for r in rows:
                if r["verdict"] != "explained":
                    continue
                if not (fl(r["shrink_dem"]) < thr and fl(r["p_after_dem"]) < plev):
                    continue
                key = ("effect_free" if r["effect"] == "none" else "imitators_caught"
                       if r["variant"] == "removed" else "right_lost"
                       if r["best"] == r["effect"] else "wrong_in_library")
                c[key] += 1
            print(f"shrink < {thr}, p_after < {plev}: {c}")


if __name__ == "__main__":
    main(sys.argv[1:] or DEFAULT)
