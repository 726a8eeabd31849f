"""Compare two blind-set output dirs' diagnosis JSONs, ignoring timing/path fields."""
import json, sys
from pathlib import Path
a, b = Path(sys.argv[1]), Path(sys.argv[2])
SKIP = {"seconds", "overlay_png", "report_md", "lab", "elapsed_s", "wall_s"}
def strip(x):
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items() if k not in SKIP and not k.endswith("_seconds")}
    if isinstance(x, list):
        return [strip(v) for v in x]
    return x
def diff(x, y, path=""):
    out = []
    if type(x) != type(y):
        return [f"{path}: type {type(x).__name__} vs {type(y).__name__}"]
    if isinstance(x, dict):
        for k in sorted(set(x) | set(y)):
            if k not in x or k not in y:
                out.append(f"{path}.{k}: only in {'b' if k not in x else 'a'}")
            else:
                out += diff(x[k], y[k], f"{path}.{k}")
    elif isinstance(x, list):
        if len(x) != len(y):
            return [f"{path}: len {len(x)} vs {len(y)}"]
        for i, (u, v) in enumerate(zip(x, y)):
            out += diff(u, v, f"{path}[{i}]")
    elif x != y and not (isinstance(x, float) and x != x and y != y):
        out.append(f"{path}: {str(x)[:80]} vs {str(y)[:80]}")
    return out
n = same = 0
for d in sorted((a / "diagnoses").iterdir()):
    fa, fb = d / "diagnosis.json", b / "diagnoses" / d.name / "diagnosis.json"
    n += 1
    if not fb.exists():
        print(d.name, "missing in b"); continue
    ds = diff(strip(json.loads(fa.read_text())), strip(json.loads(fb.read_text())))
    if ds:
        print(d.name, len(ds), ds[:5])
    else:
        same += 1
print(f"{same}/{n} identical")
