"""How far the mean features of a few packings stand from those of many (issue #6).

The gap library's emulators learn a model's mean over the packings its training runs used
(:data:`cohesion_sa.gap.pipeline.TRAINING_SEEDS`). If those few packings are stiffer, weaker or
break in more bursts than packings at large, every emulator carries that offset as bias, and a
lab made on other specimens shows a gap of that size against it. This study runs one model at
one parameter point on every packing of ``--packings`` and prints, per feature (one JSON line),
the mean of the group ``--group`` minus the mean of the rest, in units of the packings'
standard deviation, beside the standard error such a group mean has by chance (1/sqrt(n) of
them, the rest's mean taken as exact).

    python studies/packing_bias.py --packings 0-67 --group 0-7     # the training packings
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def seed_range(text: str) -> list[int]:
    """``"a-b"`` (inclusive) or ``"a,b,c"`` as a list of packing seeds."""
    try:
        if "-" in text:
            lo, hi = (int(t) for t in text.split("-"))
            seeds = list(range(lo, hi + 1))
        else:
            seeds = [int(t) for t in text.split(",") if t]
    except ValueError:
        raise ValueError(f"packings = {text!r}; allowed: 'a-b' or 'a,b,c' (integers)") from None
    if not seeds:
        raise ValueError(f"packings = {text!r}; names no packing")
    return seeds


def group_offsets(F: np.ndarray, in_group: np.ndarray) -> dict:
    """Per feature (columns of ``F``, one row a packing): (group mean − rest mean) / sd of all,
    and the chance level 1/sqrt(group size)."""
    in_group = np.asarray(in_group, bool)
    n_g, n_r = int(in_group.sum()), int((~in_group).sum())
    if n_g < 1 or n_r < 2:
        raise ValueError(f"group of {n_g} and rest of {n_r} packings; need >= 1 and >= 2")
    sd = np.nanstd(F, axis=0, ddof=1)
    off = (np.nanmean(F[in_group], axis=0) - np.nanmean(F[~in_group], axis=0)) / sd
    return {"offset_sd": off, "sd": sd, "chance_sd": 1.0 / np.sqrt(n_g), "group": n_g,
            "rest": n_r}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packings", default="0-67")
    ap.add_argument("--group", default="0-7")
    ap.add_argument("--effect", default="none", help="an effect of the library, or none")
    ap.add_argument("-p", "--param", action="append", default=[],
                    help="NAME=VALUE (default: YM=40 NS=1e9 NSL=500 TS=1e9 TSL=500)")
    ap.add_argument("--config", default="quick", help="DEM preset")
    ap.add_argument("--store", default="runs/gap_library")
    args = ap.parse_args(argv)
    from cohesion_sa.cli.analysis import _pairs
    from cohesion_sa.gap.features import FEATURES, feature_matrix
    from cohesion_sa.gap.pipeline import _dem_runs

    params = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0,
              **_pairs(args.param, "--param")}
    seeds = seed_range(args.packings)
    group = set(seed_range(args.group))
    effect = None if args.effect == "none" else args.effect
    curves, fractures = _dem_runs(args.config, effect, params, seeds, Path(args.store))
    F = feature_matrix(curves, fractures)
    res = group_offsets(F, np.array([s in group for s in seeds]))
    for f, name in enumerate(FEATURES):
        print(json.dumps({"feature": name, "effect": args.effect, "params": params,
                          "config": args.config, "group": args.group, "packings": args.packings,
                          "offset_sd": round(float(res["offset_sd"][f]), 3),
                          "chance_sd": round(float(res["chance_sd"]), 3),
                          "sd": float(res["sd"][f])}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
