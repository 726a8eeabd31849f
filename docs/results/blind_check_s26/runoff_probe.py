"""Probe: DEM check of every closing candidate within AMB of the emulated best (session 26)."""

import dataclasses
import json
import sys
from pathlib import Path

from cohesion_sa.gap.diagnose import diagnose
from cohesion_sa.gap.pipeline import DEFAULT_CANDIDATES, EmulatorLibrary, confirm
from cohesion_sa.gap.synth import read_lab


def main():
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    store = Path("runs/gap_library")
    for item in sys.argv[1:]:
        setdir, case, variant = item.split(":")
        spec = [s for s in json.load(open(f"{setdir}/specs.json")) if s["name"] == case][0]
        names = [
            n for n in DEFAULT_CANDIDATES if not (variant == "removed" and n == spec["effect"])
        ]
        curves, offs = read_lab(f"{setdir}/cases/{case}.csv", None)
        em = diagnose(
            curves, lib.baseline, {n: lib.candidates[n] for n in names}, seed=0, fractures=offs
        )
        best = next((c for c in em.candidates if c.supported and c.fit.p_value >= 0.05), None)
        if best is None:
            print(item, "no closing supported best")
            continue
        tied = [
            c
            for c in em.candidates
            if c.fit.p_value >= 0.05 and c.likelihood_ratio >= best.likelihood_ratio - 2.0
        ]
        out = []
        for c in tied:
            trial = dataclasses.replace(em, verdict="explained", best=c.name)
            conf = confirm(
                trial, lib.config, model_sd=lib.baseline.replicate_sd, seed=0, store=store
            )
            out.append(
                (
                    c.name,
                    round(c.likelihood_ratio, 2),
                    c.supported,
                    round(conf.gap_before, 3),
                    round(conf.gap_after, 3),
                    round(conf.p_after, 4),
                    round(conf.shrink, 2),
                )
            )
        print(item, "truth", spec["effect"], round(spec["magnitude"], 3), out, flush=True)


if __name__ == "__main__":
    main()
