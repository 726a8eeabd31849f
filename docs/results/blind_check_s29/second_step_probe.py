"""Would a second refinement step settle what the second look turned down? For every diagnosis
of a set whose second look did not overturn its rule (``dem_second_look.overturns`` False: the
candidate's refined runs missed the lab), the candidate is refined once more: its emulator,
conditioned on the check's runs at the emulated point (the second look's correction), is
conditioned also on the second look's runs at the refined point, recalibrated to the lab and
run on the next block of packings; printed with the truth: the first, refined and twice-refined
gap after and p (on the baseline's yardstick), and whether the twice-refined runs fit the lab
at the second look's level. A lead's probe, not a rule; DEM runs go through the library's
store. From the repository root:
python docs/results/blind_check_s29/second_step_probe.py OUTDIR [OUTDIR ...]"""

import json
import os
import sys
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
warnings.filterwarnings("ignore")
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from cohesion_sa.gap.calibrate import calibrate  # noqa: E402
from cohesion_sa.gap.dem_check import _dem_check  # noqa: E402
from cohesion_sa.gap.diagnose import diagnose  # noqa: E402
from cohesion_sa.gap.pipeline import (  # noqa: E402
    SECOND_LOOK_LEVEL,
    EmulatorLibrary,
    dem_detected,
    refine_seeds,
)
from cohesion_sa.gap.refine import corrected_emulator  # noqa: E402
from cohesion_sa.gap.synth import read_lab, read_lab_curves  # noqa: E402


def _r(x, n=4):
    return None if x is None else round(float(x), n)


def _conditioned(emulator, cal, F):
    """``emulator`` conditioned on runs F at ``cal``'s point (masked as the refinement masks)."""
    F = np.where(cal.mask, np.atleast_2d(F), np.nan)
    return emulator.with_runs(np.tile(np.asarray(cal.x, float), (F.shape[0], 1)), F)


if __name__ == "__main__":
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    store = Path("runs/gap_library")
    sd = lib.baseline.replicate_sd
    for d0 in sys.argv[1:]:
        specs = {x["name"]: x for x in json.load(open(f"{d0}/specs.json"))}
        for f in sorted(Path(d0, "diagnoses").glob("*/diagnosis.json")):
            d = json.loads(f.read_text())
            look = d.get("dem_second_look") or {}
            if not look or look.get("overturns"):
                continue
            name = f.parent.name
            curves, offs = (read_lab(d["lab"], None) if d["fractures_used"]
                            else (read_lab_curves(d["lab"]), None))
            em = diagnose(curves, lib.baseline, {n: lib.candidates[n] for n in d["effects_tried"]},
                          seed=0, fractures=offs)
            if look["rule"] == "detection":
                em = dem_detected(em)
            lab, base = em.lab, em.baseline.calibration
            cand = next(c for c in em.candidates if c.name == look["candidate"])
            emu = lib.candidates[cand.name]
            check = tuple(d["dem_confirmation"]["seeds"])
            second = tuple(look["seeds"])
            third = refine_seeds(check + second, len(check))
            if set(third) & set(check + second):
                raise SystemExit(f"{name}: blocks overlap")
            cal0 = cand.calibration
            _, g0, F0, p0 = _dem_check(lib.config, cand.name, cal0.params, check, lab, base, sd,
                                       0, store)
            one = corrected_emulator(emu, cal0, F0)
            cal1 = calibrate(one, lab, seed=0, mask=cal0.mask)
            _, g1, F1, p1 = _dem_check(lib.config, cand.name, cal1.params, second, lab, base, sd,
                                       0, store)
            two = _conditioned(one, cal1, F1)
            cal2 = calibrate(two, lab, seed=0, mask=cal0.mask)
            _, g2, _, p2 = _dem_check(lib.config, cand.name, cal2.params, third, lab, base, sd,
                                      0, store)
            _, gb, _, pb = _dem_check(lib.config, None, base.params, third, lab, base, sd, 0,
                                      store)
            print(json.dumps({
                "set": Path(d0).name, "diag": name, "truth": specs[name.split("_")[0]]["effect"],
                "mag": _r(specs[name.split("_")[0]]["magnitude"], 3), "rule": look["rule"],
                "candidate": cand.name, "stored_refined_p": _r(look["p_after"]),
                "first": [_r(g0, 3), _r(p0)], "refined": [_r(g1, 3), _r(p1)],
                "twice": [_r(g2, 3), _r(p2)], "baseline_third_block": [_r(gb, 3), _r(pb)],
                "twice_fits": bool(p2 >= SECOND_LOOK_LEVEL),
                "params": {k: _r(v, 3) if abs(v) < 1e5 else float(f"{v:.3g}")
                           for k, v in cal2.params.items()}}), flush=True)
