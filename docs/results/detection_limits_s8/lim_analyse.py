import json, pandas as pd, numpy as np
rows = [json.loads(l) for f in ("/tmp/s8/lim_a.jsonl", "/tmp/s8/lim_b.jsonl") for l in open(f)]
df = pd.DataFrame(rows)
df["detected"] = df.verdict != "no_gap"
df["right"] = df.best == df.effect
for col in ("limit_old", "limit_new"):
    df[col + "_claims"] = df[col].notna() & (df.mag >= df[col])
print(len(df), "cases")
for col in ("limit_old", "limit_new"):
    c = df[df[col + "_claims"]]
    nogap = df[~df.detected]
    wrong = nogap[nogap[col + "_claims"]]
    print(f"{col}: cases above their limit {len(c)}, detected among them {c.detected.mean():.2f} ({c.detected.sum()}/{len(c)}); "
          f"'no gap' answers whose truth was above the stated limit {len(wrong)}/{len(nogap)}")
    print("   by effect:", c.groupby("effect").detected.agg(["size", "sum"]).to_dict())
print("limit none old/new:", df.limit_old.isna().sum(), df.limit_new.isna().sum())
print(df.groupby("effect")[["limit_old", "limit_new"]].median())
sc = np.array(df.scatter_pooled.tolist()) / np.array(df.scatter_cand.tolist())
print("pooled / candidate scatter, median by feature:", np.round(np.median(sc, axis=0), 2))
