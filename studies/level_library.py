"""Level-correct an emulator library (issue #6; cohesion_sa/gap/level.py) and save it beside.

Runs each model of ``--library`` ``--runs`` times on the level packings (200 .. 299, one a run,
a Latin hypercube over its space; runs reused from the library's store), and writes the
library with every emulator moved to those runs' level to ``--out`` (``--refit``: every
emulator fitted again on its training runs, moved by the correction, and the level runs
together). Prints one JSON line per
model: the correction per feature, its standard error and the correction in units of the
model's specimen scatter.

    python studies/level_library.py --library runs/gap_library/library_quick.joblib \
        --out runs/gap_library/library_quick_level.joblib --runs 100 --workers 2
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from cohesion_sa.gap.level import LEVEL_RUNS, level_library
from cohesion_sa.gap.pipeline import EmulatorLibrary


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", type=Path, default=Path("runs/gap_library/library_quick.joblib"))
    ap.add_argument("--out", type=Path, default=None,
                    help="default: the library's name with _level before .joblib")
    ap.add_argument("--runs", type=int, default=LEVEL_RUNS)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--store", type=Path, default=None, help="default: the library's folder")
    ap.add_argument("--refit", action="store_true",
                    help="refit each emulator on its training runs (moved by the correction) "
                         "and the level runs together (cohesion_sa.gap.level.refit_on_level)")
    args = ap.parse_args(argv)
    lib = EmulatorLibrary.load(args.library)
    out = args.out or args.library.with_name(args.library.stem + "_level.joblib")
    t0 = time.perf_counter()
    levelled = level_library(lib, args.runs, store=args.store or args.library.parent,
                             workers=args.workers, progress=False, refit=args.refit)
    levelled.save(out)
    for name, rec in levelled.meta["level"].items():
        if isinstance(rec, dict):
            print(json.dumps({"model": name, **{k: rec[k] for k in
                                                ("bias", "bias_sd", "bias_in_sd", "used")}}))
    print(json.dumps({"library": str(out), "runs_per_model": args.runs, "refit": args.refit,
                      "seconds": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()
