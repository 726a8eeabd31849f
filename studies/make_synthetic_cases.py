"""Write the synthetic training set under data/synthetic/: every effect at one magnitude plus
two effect-free cases, K replicates each, the quick configuration.

Each case is ``NAME.csv`` (replicate curves) with ``NAME.json`` (its label) beside it, made by
:func:`cohesion_sa.gap.synth.synth_case`; one overlay PNG per effect (``NAME.png``: the effect's
replicates against the effect-free replicates of the same packings) and ``index.json`` (the
cases, their labels and the replicate-mean responses) are written too. Cases already on disk are
kept (delete a file to remake it), so an interrupted run resumes. All cases share the packing
seeds seed..seed+K-1, so the DEM prepares each sample once and the effects differ from the
baseline by the effect alone, not by other packings. The default seed 100 keeps every replicate
off packing seeds 0..7, on which the diagnosis's emulators are trained. Prints one JSON object.

    python studies/make_synthetic_cases.py [--out data/synthetic] [--replicates 5] [--seed 100]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cohesion_sa.gap.synth import DEMRunner, read_case, synth_case, write_case  # noqa: E402
from cohesion_sa.space import PAPER_MIDDLE  # noqa: E402
from reference_dem.tensile.responses import curve_responses  # noqa: E402

OTHER_POINT = {"YM": 30.0, "NS": 2e9, "NSL": 350.0, "TS": 1e9, "TSL": 700.0}
"""The second effect-free case sits away from Table 1's middle, so that a diagnosis must
calibrate rather than recognise the default point."""

CASES = (
    # name, effect, magnitude, params, settings; magnitudes chosen for a visible but not
    # absurd change of the quick bar's curve (see the PNGs)
    ("none_middle", "none", 0.0, PAPER_MIDDLE, None),
    ("weibull", "weibull", 0.35, PAPER_MIDDLE, None),
    ("weak_plane", "weak_plane", 0.5, PAPER_MIDDLE, None),
    ("compliance", "compliance", 0.1, PAPER_MIDDLE, None),
    ("viscosity", "viscosity", 2.0, PAPER_MIDDLE, None),
    ("particle_size", "particle_size", 0.25, PAPER_MIDDLE, None),
    ("residual", "residual", 0.3, PAPER_MIDDLE, None),
    ("rolling", "rolling", 0.2, PAPER_MIDDLE, None),
    ("none_other", "none", 0.0, OTHER_POINT, None),
)


def _overlay(path, name, curves, base, label):
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    for k, c in enumerate(base.values()):
        ax.plot(c[:, 0], c[:, 1], color="0.55", lw=1.0, label="baseline" if k == 0 else None)
    for k, c in enumerate(curves.values()):
        ax.plot(c[:, 0], c[:, 1], color="C3", lw=1.0, label=name if k == 0 else None)
    mag = f"{label['parameter']} = {label['magnitude']:g}" if label["parameter"] else ""
    ax.set_title(f"{name}: {mag} ({len(curves)} replicates, {label['config']})", fontsize=10)
    ax.set_xlabel("displacement (mm)")
    ax.set_ylabel("force (N)")
    ax.legend(frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _mean_responses(curves) -> dict:
    rs = [curve_responses(c).as_dict() for c in curves.values()]
    return {k: float(np.nanmean([r[k] for r in rs])) for k in ("F_max", "energy", "stiffness")}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="data/synthetic")
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--config", default="quick")
    ap.add_argument("--cases", default=",".join(c[0] for c in CASES),
                    help="comma-separated subset of the case names")
    ap.add_argument("--packings", default=None, help="packing cache folder (default data/packings)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = args.cases.split(",")
    unknown = sorted(set(wanted) - {c[0] for c in CASES})
    if unknown:
        raise SystemExit(f"unknown case(s) {', '.join(unknown)}")
    cache = None
    if args.packings:
        from reference_dem.tensile.packing import PackingCache

        cache = PackingCache(args.packings)
    # every prepared sample of the set stays in memory (a few MB each at the quick resolution)
    runner = DEMRunner(cache=cache, keep=64)
    summary = {"out": str(out), "replicates": args.replicates, "seed": args.seed, "cases": {}}
    t_all = time.perf_counter()
    for name, effect, mag, params, settings in CASES:
        if name not in wanted:
            continue
        path = out / f"{name}.csv"
        t0 = time.perf_counter()
        if path.is_file() and path.with_suffix(".json").is_file():
            curves, label = read_case(path)
            made = False
        else:
            case = synth_case(effect, mag, replicates=args.replicates, seed=args.seed,
                              config=args.config, params=params, settings=settings,
                              runner=runner)
            write_case(path, case)
            curves, label = case.curves, case.label
            made = True
        summary["cases"][name] = {"label": label, "made": made,
                                  "seconds": round(time.perf_counter() - t0, 1),
                                  "mean_responses": _mean_responses(curves)}
        print(f"{name}: {summary['cases'][name]['seconds']} s", flush=True)
    base_path = out / "none_middle.csv"
    if base_path.is_file():
        base, _ = read_case(base_path)
        for name, info in summary["cases"].items():
            if info["label"]["effect"] != "none":
                curves, label = read_case(out / f"{name}.csv")
                info["png"] = str(_overlay(out / f"{name}.png", name, curves, base, label))
    summary["seconds"] = round(time.perf_counter() - t_all, 1)
    (out / "index.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    print(json.dumps(summary, indent=2, sort_keys=True))
    return summary


if __name__ == "__main__":
    main()
