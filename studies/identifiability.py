"""Which candidate effects the quick tensile test can identify, and with how many replicates.

For every candidate of the emulator library and a grid of its magnitudes, the separation d² of
the effect from the nearest baseline imitation (:mod:`cohesion_sa.gap.identifiability`) at the
middle of the calibration space and at eight central points (the median over them is reported),
and the replicates a lab needs to see it with 90 % probability at the diagnosis's gap level.
With ``--cases DIR`` (a blind check's output) each case's predicted separation is listed beside
what the diagnosis found, which checks the prediction.

    python studies/identifiability.py [--library runs/gap_library/library_quick.joblib]
                                      [--cases out/blind3] [--out out/identifiability]
                                      [--fractures use|ignore]

Prints one JSON object; writes OUT/identifiability.json and OUT/replicates.png.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", default="runs/gap_library/library_quick.joblib")
    ap.add_argument("--cases", default=None, help="a blind check's output folder")
    ap.add_argument("--magnitudes", type=int, default=8)
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--out", default="out/identifiability")
    ap.add_argument("--fractures", choices=("use", "ignore"), default="use",
                    help="count where the specimens broke (default) or the curves alone")
    args = ap.parse_args(argv)

    from scipy.stats import qmc

    from cohesion_sa.gap.diagnose import GAP_LEVEL
    from cohesion_sa.gap.features import FEATURES, FRACTURE
    from cohesion_sa.gap.identifiability import (
        _scatter,
        compared_features,
        degrees_of_freedom,
        detection_power,
        replicates_needed,
        separation,
    )
    from cohesion_sa.gap.pipeline import EmulatorLibrary

    lib = EmulatorLibrary.load(args.library)
    base = lib.baseline
    space = base.space
    U = np.vstack([np.full((1, space.dim), 0.5),
                   0.2 + 0.6 * qmc.Sobol(space.dim, scramble=True, seed=0).random(args.points)])
    points = space.to_physical(space.from_unit(U))
    effects = {}
    scatters, dofs = {}, {}
    for name, cand in lib.candidates.items():
        # each candidate's own scatter, without the fracture feature for "--fractures ignore";
        # the test's degrees of freedom count the features compared
        sc = _scatter(cand)
        if args.fractures == "ignore":
            sc[FEATURES.index(FRACTURE)] = np.inf
        mu, _ = cand.predict_features(cand.space.to_physical(cand.space.from_unit(
            np.full((1, cand.space.dim), 0.5))))
        scatters[name] = sc
        dofs[name] = degrees_of_freedom(base, int(np.sum(np.isfinite(sc)
                                                         & compared_features(base, mu))))
    for name, cand in lib.candidates.items():
        sc, dof = scatters[name], dofs[name]
        par = cand.space[cand.space.names[-1]]
        mags = np.linspace(par.low, par.high, args.magnitudes + 1)[1:]
        d2 = np.array([separation(base, cand, np.column_stack([np.tile(x, (mags.size, 1)),
                                                               mags]), scatter=sc)
                       for x in points])                      # (points, magnitudes)
        med = np.median(d2, axis=0)
        effects[name] = {
            "parameter": par.name, "magnitudes": mags.tolist(),
            "separation_median": med.tolist(), "separation_middle": d2[0].tolist(),
            "replicates_needed": [None if not np.isfinite(k) else int(k)
                                  for k in replicates_needed(med, dof, GAP_LEVEL)],
            "power_with_5": detection_power(med, 5, dof, GAP_LEVEL).tolist(),
        }
        print(name, np.round(med, 2).tolist(), effects[name]["replicates_needed"],
              file=sys.stderr)

    cases = []
    if args.cases:
        import pandas as pd

        rows = pd.read_csv(Path(args.cases) / "cases.csv")
        rows = rows[rows["variant"] == "full"]
        for _, r in rows.iterrows():
            label = json.loads((Path(args.cases) / "cases" / f"{r['case']}.json").read_text())
            if label["effect"] == "none" or label["effect"] not in lib.candidates:
                continue
            cand = lib.candidates[label["effect"]]
            x = [label["params"][n] if n in label["params"] else label["magnitude"]
                 for n in cand.space.names]
            name = label["effect"]
            d2 = float(separation(base, cand, np.array([x]), scatter=scatters[name])[0])
            k = int(label["replicates"])
            cases.append({"case": r["case"], "effect": name,
                          "magnitude": label["magnitude"], "separation": d2,
                          "predicted_power": float(detection_power(d2, k, dofs[name],
                                                                   GAP_LEVEL)),
                          "gap_found": r["verdict"] != "no_gap",
                          "right": bool(r["verdict"] == "explained"
                                        and r["best"] == label["effect"])})

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for name, e in effects.items():
        m = np.array(e["magnitudes"]) / max(e["magnitudes"])
        k = np.array([np.nan if v is None else v for v in e["replicates_needed"]], float)
        ax.semilogy(m, np.where(np.isfinite(k), k, np.nan), "o-",
                    label=f"{name} ({e['parameter']} to {max(e['magnitudes']):g})")
    ax.axhline(5, color="k", ls=":", lw=1, label="5 replicates")
    ticks = [3, 5, 10, 20, 50, 100, 200]
    ax.set_yticks(ticks, [str(t) for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel("magnitude / top of its range")
    ax.set_ylabel("replicates for 90 % detection (3 at least)")
    ax.set_title(f"what the quick tensile test can identify (level {GAP_LEVEL:g}; "
                 + ("curves and where the specimens broke)" if args.fractures == "use"
                    else "curves alone)"), fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    result = {"library": args.library, "dof": dofs, "level": GAP_LEVEL, "points": len(points),
              "effects": effects, "cases": cases, "png": str(out / "replicates.png")}
    fig.savefig(result["png"], dpi=120)
    plt.close(fig)
    (out / "identifiability.json").write_text(json.dumps(result, indent=2, default=float))
    print(json.dumps(result, default=float))
    return result


if __name__ == "__main__":
    main()
