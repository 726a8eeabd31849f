import json, pandas as pd
first = pd.DataFrame([json.loads(l) for f in ("/tmp/s8/lim_a.jsonl", "/tmp/s8/lim_b.jsonl") for l in open(f)])
second = pd.DataFrame([json.loads(l) for f in ("/tmp/s8/lim2_a.jsonl", "/tmp/s8/lim2_b.jsonl") for l in open(f)])
m = second.merge(first[["set", "case", "limit_old", "limit_new"]].rename(columns={"limit_old": "lim_cand", "limit_new": "lim_pooled"}), on=["set", "case"])
m = m.rename(columns={"limit_old": "lim_cand_em", "limit_new": "lim_pooled_em"})
m["detected"] = m.verdict != "no_gap"
print(len(m), "cases (sets", sorted(m.set.unique()), ")")
for col in ("lim_cand", "lim_pooled", "lim_cand_em", "lim_pooled_em"):
    above = m[m[col].notna() & (m.mag >= m[col])]
    below = m[m[col].isna() | (m.mag < m[col])]
    print(f"{col:14s} above limit {len(above):2d}, detected {above.detected.sum():2d} ({above.detected.mean():.0%}); "
          f"no-gap answers above the limit {(~above.detected).sum()}; at/below limit detected {below.detected.sum()}/{len(below)}; "
          f"by effect above (n/detected): " + ", ".join(f"{e} {len(g)}/{g.detected.sum()}" for e, g in above.groupby("effect")))
