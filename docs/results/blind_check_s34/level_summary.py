"""Counts of level_probe.py's labs whose emulated baseline p falls below 1, 2 and 5 %, by the
true effect: [labs, raw, shifted]. ``python level_summary.py level_probe_all.jsonl``"""

import collections
import json
import sys

rows = [json.loads(line) for line in open(sys.argv[1]) if '"case"' in line]
out = {"labs": len(rows)}
for level in (0.01, 0.02, 0.05):
    t = collections.defaultdict(lambda: [0, 0, 0])
    for r in rows:
        t[r["effect"]][0] += 1
        t[r["effect"]][1] += r["raw"] < level
        t[r["effect"]][2] += r["shifted"] < level
    out[f"below_{level}"] = dict(sorted(t.items()))
print(json.dumps(out))
