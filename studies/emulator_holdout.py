"""The gap library's feature emulators against held-out DEM runs (issue #6).

The diagnosis calibrates and judges every model through its feature emulator, so an emulator's
error at the points the blind check draws is error of the diagnosis. This study draws points as
the blind check draws its in-library cases (the calibration parameters in the central part of
their ranges, :data:`blind_check.CENTRAL`; the effect's magnitude in
:data:`blind_check.MAGNITUDES`), runs the DEM at each on ``--packings`` fresh packings (never
the emulators' training packings), and compares the mean features of those runs with what each
library's emulator predicts there (each point on its own packings, :func:`holdout_seeds`).

Per library, effect and feature it prints (one JSON line per library and effect):

- ``rms_z``: root mean square of (emulated − DEM mean) / replicate sd over the points, the
  replicate sd measured on the held-out runs themselves (their within-point scatter pooled over
  the points, :func:`measured_sd`; an emulator's own noise fit can collapse towards zero);
- ``excess``: the emulator's own error in replicate sd, sqrt(max(mean z² − 1/m, 0)) with m
  packings a point (the DEM mean's own scatter taken out);
- ``bias``: the mean of z (a systematic offset);
- ``cover``: the share of points where |emulated − DEM mean| is within two standard errors of
  the emulator and of the DEM mean together (sqrt(gp sd² + replicate sd²/m)): about 0.95 if the
  emulator's stated uncertainty is honest;
- ``sd_ratio``: the emulator's replicate sd (its GP's fitted noise, what the diagnosis pools
  with a lab's scatter) over the measured one: about 1 when the noise fit is right.

A lab mean of K replicates has a standard error of 1/sqrt(K) replicate sd: an ``excess`` near
that (0.32 at K = 10) is as large as the scatter the diagnosis judges gaps against.

    python studies/emulator_holdout.py --libraries runs/gap_library/library_quick.joblib \
        --points 20 --packings 4 --seed 1 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from blind_check import CENTRAL, MAGNITUDES  # noqa: E402

HOLDOUT_PACKINGS = tuple(range(8, 68))
"""Packings of the held-out runs: never the emulators' training packings (0–7), and among the
quick preset's stored packings (data/packings, 0–67), so no run waits for a compaction. Point i
of an effect runs on m consecutive ones of them from 8 + m i (cyclically): points share few
packings, so a packing's own stiffness or strength does not pass for an emulator's bias (with
every point on the same four packings, session 24's first run, log stiffness came out biased
alike for all five effects and both libraries)."""


def holdout_seeds(point: int, m: int) -> list[int]:
    """The ``m`` packings of held-out point ``point`` (:data:`HOLDOUT_PACKINGS`)."""
    if m < 1 or m > len(HOLDOUT_PACKINGS):
        raise ValueError(f"packings = {m}; allowed 1..{len(HOLDOUT_PACKINGS)}")
    n = len(HOLDOUT_PACKINGS)
    return [HOLDOUT_PACKINGS[(m * point + r) % n] for r in range(m)]


def draw_points(effect: str, n: int, seed: int) -> list[dict]:
    """``n`` parameter points of ``effect``'s model drawn as the blind check draws a case."""
    from cohesion_sa.gap.pipeline import calibration_space
    from reference_dem.effects.model import effect_space

    if effect not in MAGNITUDES:
        raise ValueError(f"effect = {effect!r}; allowed: {', '.join(MAGNITUDES)}")
    if n < 2:
        raise ValueError(f"points = {n}; need at least 2")
    space = calibration_space()
    rng = np.random.default_rng([0x40D, int(seed), sorted(MAGNITUDES).index(effect)])
    name = effect_space(space, [effect]).names[-1]
    out = []
    for _ in range(n):
        u = rng.uniform(*CENTRAL, size=(1, space.dim))
        p = space.point(space.to_physical(space.from_unit(u))[0])
        p = {k: float(v) for k, v in p.items()}
        p[name] = float(rng.uniform(*MAGNITUDES[effect]))
        out.append(p)
    return out


def _features(job):
    from cohesion_sa.gap.features import feature_matrix
    from cohesion_sa.gap.pipeline import _dem_runs

    config, effect, params, seeds, store = job
    curves, fractures = _dem_runs(config, effect, params, seeds, store)
    return feature_matrix(curves, fractures)


def measured_sd(blocks) -> np.ndarray:
    """The DEM's own replicate sd of each feature: the within-point variances of the held-out
    runs (ddof 1) pooled over the points (``blocks``: one (m, p) array a point)."""
    var = [np.nanvar(b, axis=0, ddof=1) for b in blocks if b.shape[0] > 1]
    if not var:
        raise ValueError("the replicate sd needs at least 2 packings a point")
    return np.sqrt(np.nanmean(np.array(var), axis=0))


def score(pred_mean, pred_sd, dem_mean, rep_sd, m: int) -> dict:
    """The figures of the module docstring for one feature: arrays over the points."""
    z = (pred_mean - dem_mean) / rep_sd
    ok = np.isfinite(z)
    z = z[ok]
    se = np.sqrt(pred_sd[ok] ** 2 + rep_sd**2 / m)
    cover = np.abs(pred_mean[ok] - dem_mean[ok]) <= 2.0 * se
    return {"rms_z": float(np.sqrt(np.mean(z**2))),
            "excess": float(np.sqrt(max(np.mean(z**2) - 1.0 / m, 0.0))),
            "bias": float(np.mean(z)), "cover": float(np.mean(cover)), "points": int(ok.sum())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--libraries", nargs="+", required=True)
    ap.add_argument("--effects", default=",".join(MAGNITUDES))
    ap.add_argument("--points", type=int, default=20)
    ap.add_argument("--packings", type=int, default=4, help="runs a point (>= 2)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", default="quick", help="the libraries' DEM preset")
    ap.add_argument("--store", default="runs/gap_library",
                    help="run store of the DEM runs (reused and kept)")
    args = ap.parse_args(argv)
    from cohesion_sa.gap.features import FEATURES
    from cohesion_sa.gap.pipeline import EmulatorLibrary

    libs = {p: EmulatorLibrary.load(p) for p in args.libraries}
    other = {p: lib.config for p, lib in libs.items() if lib.config != args.config}
    if other:
        raise SystemExit(f"--config = {args.config!r}, but libraries {other} were trained on "
                         "another preset")
    effects = [e for e in args.effects.split(",") if e]
    lacking = {p: [e for e in effects if e not in lib.candidates] for p, lib in libs.items()}
    lacking = {p: v for p, v in lacking.items() if v}
    if lacking:
        raise SystemExit(f"--effects: libraries lack candidates {lacking}")
    points = {e: draw_points(e, args.points, args.seed) for e in effects}
    jobs = [(args.config, e, p, holdout_seeds(i, args.packings), Path(args.store))
            for e in effects for i, p in enumerate(points[e])]
    with ProcessPoolExecutor(args.workers) as pool:
        feats = list(pool.map(_features, jobs))
    k = 0
    dem, dem_sd = {}, {}
    for e in effects:
        block = feats[k:k + len(points[e])]
        dem[e] = np.array([np.nanmean(f, axis=0) for f in block])
        dem_sd[e] = measured_sd(block)
        k += len(points[e])
    for path, lib in libs.items():
        for e in effects:
            em = lib.candidates[e]
            names = em.space.names
            X = np.array([[p[n] for n in names] for p in points[e]])
            mean, sd = em.predict_features(X)
            rep = dem_sd[e]
            line = {"library": str(path), "effect": e,
                    "runs": lib.meta.get("runs", {}).get(e, {}).get("runs"),
                    "points": len(points[e]), "packings": args.packings, "seed": args.seed}
            for f, name in enumerate(FEATURES):
                line[name] = {kk: round(v, 3) if isinstance(v, float) else v
                              for kk, v in score(mean[:, f], sd[:, f], dem[e][:, f], rep[f],
                                                 args.packings).items()}
                # the emulator's own replicate sd (its GP's noise) against the measured one
                line[name]["sd_ratio"] = round(float(em.replicate_sd[f] / rep[f]), 3)
            print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
