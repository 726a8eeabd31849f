"""The blind check of the gap diagnosis (issue #6): fresh synthetic cases, hidden labels, scores.

Every case is drawn from a seeded stream and made by the DEM (:func:`cohesion_sa.gap.synth.
synth_case`: K replicates of different packings plus rig noise), written as a lab CSV with its
label in a JSON file beside it; the diagnosis (:func:`cohesion_sa.gap.pipeline.diagnose_lab`)
reads the CSV only. Three kinds of case:

* **effect-free** -- the baseline at a drawn parameter point: the right answer is ``no_gap``;
* **in-library** -- one candidate effect at a drawn magnitude: the right answer is that effect
  (verdict ``explained``, top-ranked); the DEM confirmation gives the gap before and after;
* **outside the library** -- the same in-library cases diagnosed again with the true effect
  removed from the candidates: the right answer is ``unexplained`` (or ``no_gap`` when the
  effect left no significant gap in the first place, which is counted separately).

Draws. Parameter points: YM, NS, NSL uniform in the central 60 % of Table 1's ranges (NS on its
log scale; the emulators are least certain at the edges, and a lab soil is calibrated inside the
space, not at its corners), TS and TSL at the middle levels (what the diagnosis holds them at).
Magnitudes: uniform over the upper part of each effect's range (:data:`MAGNITUDES`): the check
asks whether a clear effect is found, not where the detection limit lies (the scores list each
case's magnitude, so the limit can be read off). That range is not clear everywhere: residual
cohesion at 0.15 - 0.4 and a bond viscosity at 1 - 2 leave, at most points of the space, no gap
that K <= 20 replicates can show (docs/STATUS.md, #6 sessions 13-14). ``--draw resolvable``
keeps an in-library draw only where the emulated power of the test to see its effect with these
K replicates, the emulators' own error counted, is at least 0.9 (:func:`predicted_power`,
:data:`RESOLVABLE_POWER`), drawing point and magnitude again otherwise; ``draw_acceptance`` in
the scores says how often each effect passed. It tests the emulators' belief, not the effect's
visibility: selecting the draws where an emulator says an effect shows picks the points where it
overstates the effect (blind check 2044, K = 10: three residual cases accepted at emulated power
0.997 - 1.0, each one passed by about 1 draw in 10, none showed a gap). So the default stays
``--draw range``, every draw kept (the check of sessions 1 - 13, and the one the issue's targets
are scored on).

Packing seeds: case c uses seeds B + 10 c .., B the set's own base (:func:`set_specimen_base`,
100000 + 1000 (seed - 2000), since session 33; ``--specimen-base B`` to choose), never the
model's packings 0..99 (the emulators' training runs 0..7, the diagnosis' DEM runs 8..99), so
no replicate is a model run. Every set to 2084 used B = 1000, so all their labs drew on
the same packings -- with a pool, the same 40 -- and that pool's finite-sample mean is an
offset every lab shares (session 32: on the effect-free labs of 2077-2082 the directed test's
residual and viscosity z's lie +1.00 and +0.73 from 0, most of it this pool's against the
model's packings 8 - 27); a base of its own per set (and no pool) gives each lab specimens of
its own. With ``--packing-pool P`` (for the
standard preset, whose packings take minutes each to compact) the replicates come from a pool of
P packings instead, seeds B .. B + P - 1, compacted first, once each. ``--pool-draw
random`` (the default since session 26): case c's K specimens are K distinct packings of the
pool drawn at random from a stream of the set's seed and c, so two cases share K²/P specimens
on average and no group of specimens recurs. ``--pool-draw rotate`` (every set to session 26,
and what resuming or replaying one needs): case c's replicate r is packing 1000 + (K c + r) mod
P, so consecutive cases take the next K of the pool and, with K dividing P, case c and c + P/K
have the same specimens -- one strong batch then weighs on every P/K-th case of every set (the
five packings 1030 - 1034 of cases 6, 14 and 22 held six of the ~eleven visible in-library
misses of sets 2059 - 2066, docs/STATUS.md #6 session 26). Each case keeps its own noise
stream either way.

Targets (issue #6): top-1 accuracy >= 90 %; no false alarm on >= 90 % of effect-free cases;
"unexplained" on >= 80 % of cases whose effect is outside the library; median gap shrink >= 80 %;
one diagnosis < 30 min on this machine.

    python studies/blind_check.py [--cases 18] [--seed 2026] [--replicates 5] [--workers 2]
                                  [--out out/blind] [--library runs/gap_library/...]

Each case also records where its specimens broke (``CASE.fractures.csv``, as a lab notes it);
the diagnosis uses those positions unless ``--fractures ignore`` (the curves alone: run it on a
copy of a check's ``cases`` and ``packings`` folders to score the same cases both ways).

Prints one JSON object (the scores); writes ``scores.json``, ``cases.csv`` (one row per
diagnosis), ``confusion.png`` and each case's CSV/JSON/overlay under ``--out``. Finished cases
and diagnoses on disk are reused, so an interrupted check resumes.

    python studies/blind_check.py --rescore OUT [OUT ...]

scores finished checks again under the current decision rules, from their diagnosis JSON alone
(no DEM run, no library): each set and the pooled cases, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402

MAGNITUDES = {
    "weibull": (0.4, 0.8),
    "weak_plane": (0.4, 0.8),
    "compliance": (0.05, 0.3),
    "viscosity": (1.0, 2.0),
    "residual": (0.15, 0.4),
}
"""Range each effect's magnitude is drawn from (the upper part of its parameter range)."""

CENTRAL = (0.2, 0.8)
"""Parameter points are drawn in this part of the unit cube of the calibration space."""


RESOLVABLE_POWER = 0.9
"""``--draw resolvable`` keeps an in-library draw only where the predicted power of the test to
see its effect, the emulators' own error counted (:func:`predicted_power` with
``emulator_error``), is at least this (the power of the detection limits)."""

MAX_TRIES = 400
"""Draws of (point, magnitude) tried per in-library case under ``--draw resolvable``."""


def draw_cases(n: int, seed: int, effects, power=None,
               specimen_base: int | None = None) -> list[dict]:
    """``n`` case specifications: a third effect-free, the rest spread evenly over ``effects``
    (in a shuffled order), each with a drawn parameter point and magnitude.

    ``power`` (None: every draw is kept, the *range* draw): a function of a specification
    giving the predicted power of the test to see its effect; an in-library case then draws
    its point and magnitude again until that power is at least :data:`RESOLVABLE_POWER` (the
    *resolvable* draw: the range draw conditioned on the effect leaving a gap the test can see
    with these replicates). Each such case records ``draw_tries`` and ``draw_power``; after
    :data:`MAX_TRIES` fruitless draws it is ``unresolvable`` (the effect left no visible gap
    anywhere it was drawn) and the check leaves it out. ``specimen_base`` (default
    :data:`POOL_BASE`): case c's seed is ``specimen_base + 10 c`` (its specimens' packings
    without a pool, and its noise stream)."""
    from cohesion_sa.gap.pipeline import calibration_space

    base = POOL_BASE if specimen_base is None else check_specimen_base(specimen_base, n)

    rng = np.random.default_rng([0xB11D, int(seed)])
    space = calibration_space()
    n_none = max(1, n // 3)
    kinds = ["none"] * n_none + [effects[k % len(effects)] for k in range(n - n_none)]
    kinds = [kinds[k] for k in rng.permutation(len(kinds))]

    def draw(kind, stream):
        u = stream.uniform(*CENTRAL, size=(1, space.dim))
        params = space.point(space.to_physical(space.from_unit(u))[0])
        mag = 0.0 if kind == "none" else float(stream.uniform(*MAGNITUDES[kind]))
        return mag, {k: float(v) for k, v in params.items()}

    cases = []
    for c, kind in enumerate(kinds):
        mag, params = draw(kind, rng)
        spec = {"name": f"case{c:03d}", "effect": kind, "magnitude": mag, "params": params,
                "seed": base + 10 * c}
        if power is not None and kind != "none":
            # redraws from the case's own stream: the first try is the range draw's case, and
            # the other cases are drawn as there
            again = np.random.default_rng([0xB11D, int(seed), c])
            for tries in range(1, MAX_TRIES + 1):
                pw = float(power(spec))
                if pw >= RESOLVABLE_POWER:
                    break
                if tries < MAX_TRIES:
                    spec["magnitude"], spec["params"] = draw(kind, again)
            spec.update(draw_tries=tries, draw_power=pw,
                        unresolvable=bool(pw < RESOLVABLE_POWER))
        cases.append(spec)
    return cases


def draw_acceptance(specs) -> dict:
    """Per effect, under the resolvable draw: cases, draws tried, and the share of draws whose
    effect the test could see (cases found / draws tried; an estimate of how much of the
    drawn range and space shows the effect with these replicates)."""
    out = {}
    for s in specs:
        if "draw_tries" not in s:
            continue
        e = out.setdefault(s["effect"], {"cases": 0, "unresolvable": 0, "draws": 0})
        e["cases"] += 1
        e["unresolvable"] += int(s["unresolvable"])
        e["draws"] += s["draw_tries"]
    for e in out.values():
        e["resolvable_share"] = (e["cases"] - e["unresolvable"]) / e["draws"]
    return out


POOL_BASE = 1000
"""First packing seed of ``--packing-pool`` and of the cases' own specimens (``--specimen-base``
moves both)."""

SPECIMEN_FLOOR = 1000
"""``--specimen-base`` may not start below this: the packings under it are the emulators'
training runs (0 - 7) and the diagnosis' DEM runs (8 - 99: the check, the refined runs, the
directed test's), which no lab specimen may share."""


def check_specimen_base(base, cases: int = 1) -> int:
    """``base`` as the first specimen seed of a set of ``cases`` cases, or a clear error."""
    if (not isinstance(base, int | np.integer) or isinstance(base, bool)
            or not SPECIMEN_FLOOR <= base <= 2**31 - 100 - 10 * max(int(cases), 1)):
        raise ValueError(f"specimen base = {base!r}; allowed: an integer from "
                         f"{SPECIMEN_FLOOR} (below it lie the model's own packings) to "
                         f"2**31 - 100 - 10 x cases")
    return int(base)


SET_BASE = 100_000
"""The default specimen base of a set (:func:`set_specimen_base`): past the blind pool's 1000 ..
and the synthetic cases' packings."""

SET_SPACING = 1000
"""Seeds between the default bases of consecutive set seeds: a set of up to 100 cases (10 seeds
a case) or a pool of up to 1000 packings keeps to its own."""


def set_specimen_base(seed: int, span: int = 10) -> int:
    """The default ``--specimen-base`` of the set of ``seed``: :data:`SET_BASE` +
    :data:`SET_SPACING` x ((seed - 2000) mod 2 000 000), so each set's labs have specimens of
    their own (sets 2085 - 2087 were so made by hand; every set to 2084 took 1000, and their
    labs shared one pool's offset: docs/STATUS.md #6 session 32). ``span``: the seeds the set
    takes from its base (10 a case, or the pool's size), at most :data:`SET_SPACING`."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed = {seed!r}; allowed: an integer")
    if not 1 <= int(span) <= SET_SPACING:
        raise ValueError(f"a set taking {span} specimen seeds; allowed by the default base: up "
                         f"to {SET_SPACING} (100 cases, a pool of 1000) -- give "
                         "--specimen-base for more")
    return check_specimen_base(SET_BASE + SET_SPACING * ((int(seed) - 2000) % 2_000_000))


POOL_WORD = 0x9AC5
"""Fixed entropy word of the random pool draw (:func:`pool_packing_seeds`)."""

POOL_DRAWS = ("random", "rotate")


def pool_packing_seeds(case_index: int, replicates: int, pool: int, draw: str = "rotate",
                       seed: int | None = None, base: int = POOL_BASE) -> list[int]:
    """Packing seeds of case ``case_index``'s replicates drawn from a pool of ``pool`` (module
    docstring), seeds ``base`` .. ``base + pool - 1``: ``draw`` "rotate", the next
    ``replicates`` of the pool in turn; "random", that many distinct ones at random from the
    stream of (``seed``, ``case_index``)."""
    base = check_specimen_base(base)
    if base + pool > 2**31 - 1:
        raise ValueError(f"packing pool = {pool!r} from base {base}: its seeds pass 2**31 - 1")
    if not (isinstance(pool, int) and pool >= replicates):
        raise ValueError(f"packing pool = {pool!r}; need an integer >= replicates "
                         f"({replicates}), so that a case's specimens are distinct")
    if draw == "rotate":
        return [base + (replicates * case_index + r) % pool for r in range(replicates)]
    if draw != "random":
        raise ValueError(f"pool draw = {draw!r}; allowed: {', '.join(POOL_DRAWS)}")
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool):
        raise ValueError(f"seed = {seed!r}; the random pool draw needs the set's integer seed")
    rng = np.random.default_rng([int(seed), int(case_index), POOL_WORD])
    return [base + int(k) for k in rng.choice(pool, size=replicates, replace=False)]


def _make_case(spec, out_dir, replicates, config):
    from cohesion_sa.gap.synth import DEMRunner, synth_case, write_case
    from reference_dem.tensile.packing import PackingCache

    path = Path(out_dir) / "cases" / f"{spec['name']}.csv"
    if path.is_file():
        from cohesion_sa.gap.synth import label_path

        label = json.loads(label_path(path).read_text())
        want = spec.get("packing_seeds") or [spec["seed"] + r for r in range(replicates)]
        if label.get("packing_seeds") != want or label.get("config") != config:
            raise SystemExit(f"{path} was made with other specimens or another preset "
                             f"(packing seeds {label.get('packing_seeds')}, config "
                             f"{label.get('config')!r}; this check wants {want}, {config!r}): "
                             "use another --out")
        return str(path), 0.0
    t0 = time.perf_counter()
    # the cases' packings (fresh seeds) are cached beside them, not in data/packings
    runner = DEMRunner(cache=PackingCache(Path(out_dir) / "packings"))
    case = synth_case(spec["effect"], spec["magnitude"], replicates=replicates,
                      seed=spec["seed"], config=config, params=spec["params"], runner=runner,
                      packing_seeds=spec.get("packing_seeds"))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_case(path, case)
    return str(path), time.perf_counter() - t0


def _compact(seed, out_dir, config):
    """Compact (or find) the packing of ``seed`` in the check's packing folder; seconds."""
    from reference_dem.tensile.config import get_config
    from reference_dem.tensile.packing import PackingCache
    from reference_dem.tensile.preparation import compact

    t0 = time.perf_counter()
    PackingCache(Path(out_dir) / "packings").get(get_config(config), seed, compact)
    return time.perf_counter() - t0


def checked_as_now(res: dict, curves) -> bool:
    """Whether a stored diagnosis' DEM check ran on the packings the current rule gives its lab
    (``curves``, the lab's replicate curves: :func:`cohesion_sa.gap.pipeline.confirm_seeds`
    from the lab's :func:`cohesion_sa.gap.pipeline.lab_packing_base`; up to session 14 they
    were seeds 0 .. m - 1, among them the emulators' training packings, up to session 32 seeds
    8 .. for every lab): a resumed check redoes one that did not, so that no set mixes the
    rules. One without a DEM check counts as current."""
    from cohesion_sa.gap.pipeline import confirm_seeds, lab_packing_base

    seeds = (res.get("dem_confirmation") or {}).get("seeds")
    if seeds is None:
        return True
    k = int(res["replicates"])
    return list(seeds) == list(confirm_seeds(k, lab_packing_base(curves, len(confirm_seeds(k)))))


def _diagnose(spec, out_dir, library_path, variant, effects, use_fractures=True,
              directed="decide"):
    """One diagnosis with DEM confirmation: ``variant`` "full" (all candidates) or "removed"
    (the true effect left out of the library); ``use_fractures``: with the specimens'
    fracture positions (the case's ``.fractures.csv``) or from the curves alone; ``directed``:
    what the DEM test aimed at each candidate does for a "no gap" (``--directed``)."""
    from cohesion_sa.gap.pipeline import EmulatorLibrary, diagnose_lab

    out = Path(out_dir) / "diagnoses" / (f"{spec['name']}_{variant}"
                                         + ("" if use_fractures else "_curves"))
    done = out / "diagnosis.json"
    lab_path = Path(out_dir) / "cases" / f"{spec['name']}.csv"
    if done.is_file():
        from cohesion_sa.gap.synth import read_lab_curves

        stored = json.loads(done.read_text())
        # a diagnosis since session 40 records its directed mode; one of another mode is made
        # again, so that a resumed set does not mix them
        asked = stored.get("directed", directed) == directed
        if asked and checked_as_now(stored, read_lab_curves(lab_path)):
            return stored
        print(f"{out.name}: " + (
            f"its DEM check ran on packings {stored['dem_confirmation']['seeds']}, not the "
            "current rule's" if asked else
            f"diagnosed with --directed {stored['directed']}, not {directed}")
            + ": diagnosed again", file=sys.stderr)
    lib = EmulatorLibrary.load(library_path)
    t0 = time.perf_counter()
    # confirmation runs through the library's store: the full and the removed diagnosis of a
    # case calibrate the baseline alike and share its runs
    result = diagnose_lab(lab_path, lib,
                          effects=effects, confirm_runs=True, out_dir=out,
                          store=Path(library_path).parent, use_fractures=use_fractures,
                          directed=directed)
    result["seconds"] = time.perf_counter() - t0
    done.write_text(json.dumps(result, indent=2, default=float))
    return result


def _directed_block_pointed(res):
    """The candidate the directed test's first block (the DEM check's packings) pointed to:
    its ``check_block`` record, or the test's own where it ran on the check's packings alone
    (no block recorded); None where it did not run or saw nothing."""
    aimed = res.get("dem_directed") or {}
    block = aimed.get("check_block")
    return block.get("pointed") if block is not None else aimed.get("pointed")


def _directed_z(res) -> dict:
    aimed = res.get("dem_directed") or {}
    return {c: v for c, v in (aimed.get("z") or {}).items() if v is not None and np.isfinite(v)}


def _directed_z_max(res):
    """The largest z of the directed test of a "no gap" (None where it did not run)."""
    z = _directed_z(res)
    return max(z.values()) if z else None


def _directed_threshold(res):
    """The point of the candidate the test pointed to, or where it pointed to none of the
    largest z's (``thresholds``: session 32's shares of the level; a record before them has
    one point for all)."""
    aimed = res.get("dem_directed") or {}
    z = _directed_z(res)
    if not z:
        return aimed.get("threshold")
    top = aimed.get("pointed") or max(z, key=z.get)
    return (aimed.get("thresholds") or {}).get(top, aimed.get("threshold"))


def _directed_equal_pointed(res):
    """The candidate the directed test would have pointed to with the level shared equally
    over its candidates (session 31's rule: the largest z past the Bonferroni point of t with
    the packings' m - 1 degrees of freedom); None where it did not run or would see nothing."""
    from cohesion_sa.gap.directed import z_threshold

    aimed = res.get("dem_directed") or {}
    z = _directed_z(res)
    if not z:
        return None
    top = max(z, key=z.get)
    thr = z_threshold(len(aimed["z"]), aimed["level"], len(aimed["seeds"]) - 1)
    return top if z[top] > thr else None


def _fracture_z(res):
    """z of the lab's mean fracture position against the calibrated baseline (None where the
    diagnosis had no fracture positions)."""
    from cohesion_sa.gap.features import FRACTURE

    feat = (res["baseline"].get("features") or {}).get(FRACTURE) or {}
    return feat.get("z")


def _extra_params(res):
    """The top-ranked candidate's calibrated parameters beyond the baseline's, as
    ``name=value`` joined by commas (None without candidates)."""
    cands = res.get("candidates") or []
    if not cands:
        return None
    base = res["baseline"].get("params") or {}
    extra = {k: v for k, v in (cands[0].get("params") or {}).items() if k not in base}
    return ",".join(f"{k}={float(v):.6g}" for k, v in extra.items())


def _row(spec, variant, res) -> dict:
    conf = res.get("dem_confirmation") or {}
    ref = res.get("dem_refined") or {}
    arb = res.get("dem_arbiter") or {}
    look = res.get("dem_second_look") or {}
    runoff = res.get("dem_runoff") or {}
    aimed = res.get("dem_directed") or {}
    ranked = [c["name"] for c in res.get("candidates", [])]
    return {
        "case": spec["name"], "variant": variant, "effect": spec["effect"],
        "magnitude": spec["magnitude"], **{k: spec["params"][k] for k in ("YM", "NS", "NSL")},
        "verdict": res["verdict"], "best": res["best"],
        # what the DEM check's first runs alone decided (before a second look; older
        # diagnoses without one: the verdict)
        "verdict_first_check": (res.get("first_check") or res)["verdict"],
        "best_first_check": (res.get("first_check") or res)["best"],
        "second_look": look.get("rule"),
        "second_look_overturns": look.get("overturns"),
        "top_ranked": ranked[0] if ranked else None,
        "likelihood_ratio_top": res["candidates"][0]["likelihood_ratio"] if ranked else None,
        "evidence_p_top": res["candidates"][0]["evidence_p"] if ranked else None,
        "baseline_p": res["baseline"]["p_value"],
        "gap_regions": ",".join(res["baseline"]["significant_regions"]),
        "gap_before_emulated": res["gap_before"], "gap_after_emulated": res["gap_after"],
        "gap_before_dem": conf.get("gap_before"), "gap_after_dem": conf.get("gap_after"),
        "p_before_dem": conf.get("p_before"), "p_after_dem": conf.get("p_after"),
        "shrink_dem": conf.get("shrink"), "dem_specimens": len(conf.get("seeds") or ()),
        "gap_before_refined": ref.get("gap_before"), "gap_after_refined": ref.get("gap_after"),
        "p_after_refined": ref.get("p_after"), "shrink_refined": ref.get("shrink"),
        # the refined baseline's own fit to the lab (what refined_clearance_scores reads)
        "p_before_refined": ref.get("p_before"),
        # what the offline analysis of session 22 missed (docs/results/gap_analysis_s22): the
        # lab's fracture position against the calibrated baseline (z), the top-ranked
        # candidate's own calibrated parameter, and the DEM detection's refined p
        "fracture_z": _fracture_z(res),
        "top_extra_params": _extra_params(res),
        "p_refined_detection": (res.get("dem_detection") or {}).get("p_refined"),
        # the detection tried its top-ranked candidate, none supported (session 29)
        "detection_unsupported": bool((res.get("dem_detection") or {}).get("unsupported")),
        # the DEM test aimed at each candidate of a "no gap" (--directed, session 30)
        "directed_pointed": aimed.get("pointed"),
        "directed_z_max": _directed_z_max(res),
        "directed_threshold": _directed_threshold(res),
        # what the level shared equally over the candidates would have pointed to (session 31)
        "directed_equal_pointed": _directed_equal_pointed(res),
        "directed_explains": (aimed.get("decision") or {}).get("explains"),
        # what the check's packings alone pointed to (the ten-packing test of session 30; where
        # the test ran on no more packings than the check's, the test itself)
        "directed_block_pointed": _directed_block_pointed(res),
        # the arbiter's DEM runs and the second look's (set 2059 lost two right Weibull answers
        # there at p 0.014 - 0.043 against the closing 0.05; a failed arbiter's runs leave no
        # p_after_dem, so its level could not be judged on the older sets' rows)
        "arbiter_candidate": arb.get("candidate"),
        # the top-ranked candidate of a gap none had support for (pipeline, session 36)
        "arbiter_unsupported": bool(arb.get("unsupported")),
        "arbiter_p_after": arb.get("p_after"),
        "arbiter_gap_before": arb.get("gap_before"),
        "arbiter_gap_after": arb.get("gap_after"),
        "second_look_p_after": look.get("p_after"),
        # the DEM runoff between near-tied closing candidates (pipeline.dem_runoff, session 26)
        "runoff_emulated_best": runoff.get("emulated_best"),
        "runoff_winner": runoff.get("winner"),
        # which runs decided it: "refined" (each runner refined, session 29) or "check"
        "runoff_decided_by": runoff.get("decided_by", "check" if runoff else None),
        # the effect the shrink bar set aside (pipeline.closes_enough, session 28)
        "shrink_bar_candidate": (res.get("dem_shrink_bar") or {}).get("emulated_best"),
        # the rule the named effect's DEM runs overruled (veto, refined clearance; session 29)
        "overruled": (res.get("dem_overrule") or {}).get("rule"),
        "seconds": res.get("seconds"),
        "effects_tried": ",".join(res["effects_tried"]),
        "fractures_used": res.get("fractures_used", False),
    }


def score(rows, first_check: bool = False) -> dict:
    """The four scores of the issue from the per-diagnosis rows (``first_check``: without the
    nested scores of :func:`first_check_scores`)."""
    full = [r for r in rows if r["variant"] == "full"]
    none = [r for r in full if r["effect"] == "none"]
    eff = [r for r in full if r["effect"] != "none"]
    removed = [r for r in rows if r["variant"] == "removed"]
    gap_found = [r for r in eff if r["verdict"] != "no_gap"]
    explained_right = [r for r in eff if r["verdict"] == "explained" and r["best"] == r["effect"]]
    ranked_right = [r for r in eff if r["top_ranked"] == r["effect"]]
    shrinks = [r["shrink_dem"] for r in explained_right if r["shrink_dem"] is not None]
    refined = [r["shrink_refined"] for r in explained_right
               if r.get("shrink_refined") is not None]
    removed_gap = [r for r in removed if r["verdict"] != "no_gap"]

    def frac(a, b):
        return (len(a) / len(b)) if b else None

    by_effect = {}
    for name in sorted({r["effect"] for r in eff}):
        sel = [r for r in eff if r["effect"] == name]
        by_effect[name] = {"cases": len(sel),
                           "gap_found": sum(r["verdict"] != "no_gap" for r in sel),
                           "explained_right": sum(r in explained_right for r in sel),
                           "ranked_first": sum(r["top_ranked"] == name for r in sel),
                           "verdicts": [r["verdict"] + (f":{r['best']}" if r["best"] else "")
                                        for r in sel]}
    return {
        "cases": len(full), "effect_free": len(none), "in_library": len(eff),
        "top1_accuracy": frac(explained_right, eff),
        "top1_accuracy_target": 0.9,
        "top_ranked_by_evidence": frac(ranked_right, eff),
        "gap_detected": frac(gap_found, eff),
        "top1_accuracy_where_gap_detected": frac([r for r in explained_right], gap_found),
        "no_false_alarm": frac([r for r in none if r["verdict"] == "no_gap"], none),
        "no_false_alarm_target": 0.9,
        "unexplained_when_removed": frac([r for r in removed if r["verdict"] == "unexplained"],
                                         removed),
        "unexplained_when_removed_target": 0.8,
        "unexplained_when_removed_where_gap": frac(
            [r for r in removed_gap if r["verdict"] == "unexplained"], removed_gap),
        "median_shrink_dem": float(np.median(shrinks)) if shrinks else None,
        "median_shrink_target": 0.8,
        "shrink_cases": len(shrinks),
        # both models recalibrated with their emulators corrected by the check's runs, run on
        # fresh packings (cohesion_sa.gap.pipeline.refine)
        "median_shrink_refined": float(np.median(refined)) if refined else None,
        "shrink_refined_cases": len(refined),
        "max_diagnosis_seconds": max((r["seconds"] or 0.0) for r in rows) if rows else None,
        "median_diagnosis_seconds": float(np.median([r["seconds"] or 0.0 for r in full]))
        if full else None,
        "by_effect": by_effect,
        **identifiable_scores(rows),
        **({} if first_check else {"first_check": first_check_scores(rows),
                                   "if_cleared_by_refined_baseline":
                                       refined_clearance_scores(rows),
                                   "if_cleared_by_refined_baseline_any_p":
                                       refined_clearance_scores(rows, marginal_only=False),
                                   "directed": directed_scores(rows)}),
    }


def first_check_scores(rows) -> dict:
    """Top-1, no false alarm and "unexplained when removed" as the DEM check's first runs
    alone decided them (``verdict_first_check``: before the second look of
    :func:`cohesion_sa.gap.pipeline.second_look_refutes`), and how many answers the second
    look changed."""
    swapped = [{**r, "verdict": r.get("verdict_first_check", r["verdict"]),
                "best": r.get("best_first_check", r["best"])} for r in rows]
    changed = [r for r in rows if (r.get("verdict_first_check", r["verdict"]), r.get(
        "best_first_check", r["best"])) != (r["verdict"], r["best"])]
    return _headline_scores(swapped) | {
        "changed_by_second_look": [f"{r['case']}:{r['variant']}:{r['effect']}:"
                                   f"{r.get('verdict_first_check')}->{r['verdict']}"
                                   + (f":{r['best']}" if r["best"] else "") for r in changed]}


def _headline_scores(rows) -> dict:
    """Top-1, no false alarm and "unexplained when removed" of ``rows`` (answers swapped in by
    an alternative rule)."""
    sc = score(rows, first_check=True)
    return {k: sc[k] for k in ("top1_accuracy", "no_false_alarm", "unexplained_when_removed")}


def cleared_by_refined_baseline(row, marginal_only: bool = True) -> bool:
    """A rule scored here (#6 session 19's lead; its broader form, ``marginal_only=False``, is
    the diagnosis's own since session 21, :func:`cohesion_sa.gap.pipeline.refined_clearance`,
    so on later sets it clears nothing and scores older sets as they would now be): an "explained"
    answer to an emulated gap that the DEM check confirmed only marginally (GAP_LEVEL <=
    p_before_dem < CONFIRM_LEVEL) falls to "no gap" when the refined baseline -- recalibrated
    with its emulator conditioned on those runs, run on fresh packings -- fits the lab
    (p_before_refined >= CONFIRM_LEVEL): the gap was the emulators' calibration error, as
    :func:`cohesion_sa.gap.pipeline.dem_detection` already rules for a gap only the DEM saw.
    With ``marginal_only=False`` (#6 session 20's broader lead, from set 2057's two false
    alarms, whose DEM checks missed the lab at p 0.00025 and whose refined baselines fitted it
    at p 0.89 and 0.88) the DEM check's p is not asked: a refined baseline that fits clears
    any "explained" answer. Rows without the refined baseline's p (sets before session 19) are
    never cleared."""
    from cohesion_sa.gap.diagnose import GAP_LEVEL
    from cohesion_sa.gap.pipeline import CONFIRM_LEVEL

    def num(key):
        v = row.get(key)
        return float(v) if v not in (None, "") else float("nan")

    p_check, p_refined = num("p_before_dem"), num("p_before_refined")
    marginal = GAP_LEVEL <= p_check < CONFIRM_LEVEL
    # the named effect's DEM runs overruled the clearance (pipeline.effect_runs_overrule)
    overruled = "refined clearance" in str(row.get("overruled") or "")
    return bool(row["verdict"] == "explained" and (marginal or not marginal_only)
                and p_refined >= CONFIRM_LEVEL and not overruled)


def refined_clearance_scores(rows, marginal_only: bool = True) -> dict:
    """Top-1, no false alarm and "unexplained when removed" as they would be under
    :func:`cleared_by_refined_baseline`, and the answers it would change."""
    cleared = [r for r in rows if cleared_by_refined_baseline(r, marginal_only)]
    ids = {id(r) for r in cleared}
    swapped = [{**r, "verdict": "no_gap", "best": None} if id(r) in ids else r for r in rows]
    return _headline_scores(swapped) | {
        "cleared": [f"{r['case']}:{r['variant']}:{r['effect']}:explained:{r['best']}->no_gap"
                    for r in cleared]}


def directed_scores(rows) -> dict:
    """What the directed test's decisions (``--directed decide``) did to the scores: top-1, no
    false alarm and "unexplained when removed" with each answer it gave taken back to the "no
    gap" it turned (``off``), the answers it changed; and as the DEM check's packings alone
    would have decided (``check_block``, where the test ran on more): an answer stands where
    the block pointed to the same candidate, goes back to "no gap" where the block saw
    nothing, and is counted ``unknown`` (left as run) where the block would have pointed
    elsewhere or seen what the whole test did not -- those need their own runs."""
    decided = [r for r in rows if r.get("directed_explains") is not None]
    ids = {id(r) for r in decided}
    off = [{**r, "verdict": "no_gap", "best": None} if id(r) in ids else r for r in rows]
    block, unknown = [], []
    for r in rows:
        if r.get("directed_z_max") is None:
            block.append(r)
            continue
        bp, pointed = r.get("directed_block_pointed"), r.get("directed_pointed")
        if id(r) in ids and bp is None:
            block.append({**r, "verdict": "no_gap", "best": None})
        else:
            if bp is not None and bp != pointed:
                unknown.append(f"{r['case']}:{r['variant']}:{r['effect']}:{pointed}|{bp}")
            block.append(r)
    return {"decided": [f"{r['case']}:{r['variant']}:{r['effect']}:no_gap->{r['verdict']}"
                        + (f":{r['best']}" if r["best"] else "") for r in decided],
            "off": _headline_scores(off),
            "check_block": _headline_scores(block) | {"unknown": unknown},
            "equal_shares": _equal_shares_scores(rows)}


def _equal_shares_scores(rows) -> dict:
    """The headline scores had the directed test shared its level equally over the candidates
    (session 31's rule, read from each row's z's: ``directed_equal_pointed``): a decision
    stands where that rule points to the same candidate, goes back to "no gap" where it sees
    nothing; a lab it would have pointed elsewhere, or seen where the shared-out test did
    not, is counted ``unknown`` (left as run: it needs its own runs)."""
    out, unknown = [], []
    for r in rows:
        if r.get("directed_z_max") is None or "directed_equal_pointed" not in r:
            out.append(r)
            continue
        eq, pointed = r.get("directed_equal_pointed"), r.get("directed_pointed")
        decided = r.get("directed_explains") is not None
        if decided and eq is None:
            out.append({**r, "verdict": "no_gap", "best": None})
            continue
        if eq is not None and eq != pointed:
            unknown.append(f"{r['case']}:{r['variant']}:{r['effect']}:{pointed}|{eq}")
        out.append(r)
    return _headline_scores(out) | {"unknown": unknown}


VETO_LEVELS = (None, 0.1, 0.2)
"""Veto levels the scores are also given at (None: no DEM veto; the diagnosis uses
:data:`cohesion_sa.gap.pipeline.CONFIRM_LEVEL`)."""

CLOSE_LEVELS = (None, 0.01, 0.05, 0.1)
"""Levels of a DEM closing rule the scores are also given at (None: off, as in the diagnosis):
a named effect would stand only if the DEM runs of the recalibrated extended model fit the lab,
p_after >= level (:func:`leaves_gap`). Scored on the seen sets 2028-2030 at 0.01: top-1 25/48
against 26/48 without, "unexplained when removed" 19/48 against 18/48 -- no gain, so the
diagnosis does not use it; the table keeps the evidence."""


def leaves_gap(verdict: str, p_after, level) -> bool:
    """The DEM closing rule scored here: an "explained" verdict falls when the DEM runs of the
    recalibrated best candidate still miss the lab, p_after < ``level`` (None: off)."""
    if level is None or verdict != "explained" or p_after is None:
        return False
    return bool(np.isfinite(p_after) and p_after < level)


def baseline_fits(res: dict) -> bool:
    """Whether a diagnosis record's baseline fits the lab at the record's own gap level (records
    before session 36 carry none: theirs was 1 %, :data:`cohesion_sa.gap.diagnose.GAP_LEVEL`)."""
    from cohesion_sa.gap.diagnose import GAP_LEVEL

    base = res["baseline"]
    return bool(base["p_value"] >= base.get("level", GAP_LEVEL))


def emulated_answer(res: dict, fit_level: float) -> tuple[str, str | None]:
    """The emulated verdict and best candidate had a candidate needed a recalibrated misfit
    p-value of at least ``fit_level`` to close the gap: the diagnosis' own decision rule
    (:func:`cohesion_sa.gap.diagnose.decide`) on the candidates of the diagnosis JSON (ranked by
    likelihood ratio there). Where the DEM found a gap the emulators did not
    (:func:`cohesion_sa.gap.pipeline.dem_detection`) the baseline counts as missing the lab, and
    the candidates' support is as the diagnosis re-judged it (``dem_detected``). Where that
    answer is the one a DEM runoff started from (``dem_runoff``, :func:`cohesion_sa.gap.
    pipeline.dem_runoff`), its winner is the answer: the runoff ran on the emulators' named
    effect, before every other DEM rule."""
    from cohesion_sa.gap.diagnose import decide

    ranked = [(c["name"], c["supported"], c["p_value"]) for c in res["candidates"]]
    detected = bool((res.get("dem_detection") or {}).get("detects"))
    verdict, best = decide(baseline_fits(res) and not detected, ranked,
                           fit_level)
    runoff = res.get("dem_runoff")
    if runoff and verdict == "explained" and best == runoff["emulated_best"]:
        best = runoff["winner"]
    return verdict, best


def _at_range_bound(res: dict, name) -> bool:
    """:func:`cohesion_sa.gap.pipeline.at_range_bound` of candidate ``name`` from a diagnosis
    JSON: :func:`cohesion_sa.gap.pipeline.magnitude_at_bound` of its calibrated magnitude and
    95 % interval against the effect's range (as the effect library defines it now)."""
    from cohesion_sa.gap.pipeline import magnitude_at_bound
    from reference_dem.effects import make_effect

    cand = next((c for c in res.get("candidates", []) if c["name"] == name), None)
    if cand is None:
        return False
    for par in make_effect(name, 0.0).parameters:
        if par.name not in cand.get("params", {}):
            return False  # an older or a test record without the calibrated magnitude
        interval = cand.get("params_interval", {}).get(par.name, (None, None))
        if magnitude_at_bound(par, cand["params"][par.name], interval):
            return True
    return False


def at_levels(res: dict, veto_level, close_level=None, fit_level=None) -> dict:
    """A diagnosis' verdict had the DEM veto (:func:`cohesion_sa.gap.pipeline.dem_veto`) used
    ``veto_level``, a DEM closing rule (:func:`leaves_gap`) ``close_level`` (None: no veto / no
    DEM closing rule) and, if given, the emulated closing level ``fit_level``
    (:func:`emulated_answer`; None: the diagnosis' own), the refutation rule applied last as
    in the diagnosis (:func:`cohesion_sa.gap.pipeline.dem_refutes`; also to diagnoses made
    before it existed): a function of the candidates, the baseline's emulated fit and the DEM
    gaps and p-values, all in the diagnosis JSON. A second look
    (:func:`second_look_candidate`) is judged by the current rule from its runs' numbers, and
    ``first_check`` is the same rescoring without it."""

    if res.get("dem_second_look"):
        first = at_levels({**res, "dem_second_look": None}, veto_level, close_level, fit_level)
        return {**_at_levels(res, veto_level, close_level, fit_level),
                "first_check": {"verdict": first["verdict"], "best": first["best"]}}
    out = _at_levels(res, veto_level, close_level, fit_level)
    return {**out, "first_check": {"verdict": out["verdict"], "best": out["best"]}}


def second_look_candidate(res: dict) -> str | None:
    """The candidate whose second look (``dem_second_look``, :func:`cohesion_sa.gap.pipeline.
    diagnose_lab`) turns a "no" of the first check's runs, by the current rule on its refined
    runs' numbers (:func:`cohesion_sa.gap.pipeline.second_look_refutes` for a refutation,
    :func:`cohesion_sa.gap.pipeline.dem_settles` for the arbiter and the detection); None
    without one, or where they do not."""
    from cohesion_sa.gap.pipeline import SECOND_LOOK_LEVEL, dem_settles

    look = res.get("dem_second_look") or {}
    if not look:
        return None
    if look["rule"] == "refutation":
        ok = bool(look["p_after"] >= SECOND_LOOK_LEVEL)
    else:
        ok = dem_settles(look["gap_before"], look["gap_after"], look["p_after"])
    return look["candidate"] if ok else None


def _note_overrule(res: dict, rule: str, candidate) -> None:
    """Add ``rule`` to the rules the record says the named effect's DEM runs overruled
    (``dem_overrule``, as pipeline.diagnose_lab writes it: "veto", "refined clearance" or both
    joined by " and "), keeping those it names already."""
    old = res.get("dem_overrule") or {}
    rules = [r for r in ("veto", "refined clearance")
             if r == rule or r in str(old.get("rule") or "")]
    res["dem_overrule"] = {**old, "rule": " and ".join(rules), "candidate": candidate}


def _at_levels(res: dict, veto_level, close_level, fit_level) -> dict:
    """:func:`at_levels` with the second look as the record has it."""
    from cohesion_sa.gap.pipeline import (
        CONFIRM_LEVEL,
        closes_enough,
        dem_check_power,
        dem_refutes,
        overrules,
        refuted_verdict,
        vetoes,
    )

    res = dict(res)
    # a "no gap" the directed test decided (pipeline.directed_decision, session 31): the rules
    # read the record as it was before -- "no gap", and the confirmation the verdict's rules
    # read, which the decision's runs replaced in the record (kept with the decision; records
    # without it: the after-figures unknown) -- and the decision is applied last
    decision = (res.get("dem_directed") or {}).get("decision")
    decided_conf = None
    if decision is not None:
        decided_conf = res.get("dem_confirmation")
        before = decision.get("confirmation_before")
        if before is None and decided_conf is not None:
            before = {**decided_conf, "gap_after": None, "p_after": None, "shrink": None}
        res.update(verdict="no_gap", best=None, dem_confirmation=before)
    veto = res.get("dem_veto")
    refuted = res.get("dem_refuted")
    short = res.get("dem_shrink_bar")
    if fit_level is not None:
        ev, eb = emulated_answer(res, fit_level)
    elif veto:
        ev, eb = veto["emulated_verdict"], veto["emulated_best"]
    elif refuted:
        ev, eb = "explained", refuted["emulated_best"]
    elif short:
        ev, eb = "explained", short["emulated_best"]
    else:
        ev, eb = res["verdict"], res["best"]
    arbiter = res.get("dem_arbiter")
    look = res.get("dem_second_look") or {}
    # a candidate whose refined runs overturn a "no" of the first check's (second look)
    second = second_look_candidate(res)
    if arbiter and (arbiter.get("explains") or second == arbiter["candidate"]) and (
            ev == "unexplained"):
        # the DEM runs of the grey-band candidate decided it (pipeline.dem_settles); they ran
        # where the emulated verdict at the diagnosis' own closing level was "unexplained"
        ev, eb = "explained", arbiter["candidate"]
    det = res.get("dem_detection") or {}
    if (det.get("detects") and det.get("candidate") and not det.get("explains")
            and second != det["candidate"] and ev == "explained" and eb == det["candidate"]):
        ev, eb = "unexplained", None  # a DEM-detected gap its candidate's DEM runs missed
    if (det.get("detects") and det.get("unsupported") and ev == "unexplained"
            and (det.get("explains") or second == det["candidate"])):
        # the detection's top-ranked candidate, none supported (pipeline.detection_candidate),
        # whose DEM runs (or their second look) settled the gap
        ev, eb = "explained", det["candidate"]
    conf = res.get("dem_confirmation") or {}
    confirmed = (arbiter["candidate"] if arbiter and (arbiter.get("explains")
                                                      or second == arbiter["candidate"])
                 else veto["emulated_best"] if veto
                 else refuted["emulated_best"] if refuted
                 else short["emulated_best"] if short
                 else res["dem_refined_clearance"]["emulated_best"]
                 if res.get("dem_refined_clearance") else res["best"])
    if conf and eb != confirmed:
        # another candidate than the one the DEM ran: its DEM gap after is not known
        conf = {**conf, "gap_after": None, "p_after": None, "shrink": None}
        res["dem_confirmation"] = conf
    fits = baseline_fits(res)
    # the named effect's own DEM runs overrule the veto (pipeline.effect_runs_overrule, session
    # 29; applied also to diagnoses made before it)
    overruled = (ev == "explained" and bool(conf) and conf.get("gap_after") is not None
                 and overrules(conf.get("gap_before"), conf["gap_after"], conf.get("p_after")))
    if veto_level is not None and conf and vetoes(
            ev, fits, conf.get("p_before"), veto_level,
            power=dem_check_power(res["gap_before"], res["replicates"], len(conf["seeds"]),
                                  len(res["baseline"]["features"]), veto_level)):
        if overruled:
            _note_overrule(res, "veto", eb)
        else:
            ev, eb = "no_gap", None
    if leaves_gap(ev, look["p_after"] if eb is not None and eb == second
                  else conf.get("p_after"), close_level):
        ev, eb = "unexplained", None
    dem = (ev, conf.get("gap_before"), conf.get("gap_after"), conf.get("p_after"))
    # the range is read only where it decides: the runs miss the lab, the gap did not grow
    if eb != second and (dem_refutes(*dem) or (dem_refutes(*dem, True)
                                                and _at_range_bound(res, eb))):
        level = CONFIRM_LEVEL if veto_level is None else veto_level
        ev, eb = refuted_verdict(fits, conf.get("p_before"), level), None
    # the refined clearance as the diagnosis applies it (pipeline.refined_clearance: the refined
    # baseline fits the lab), unless the named effect's runs overrule it (session 29); before
    # session 29 the rescoring left it to the side scores and counted the cleared answer
    clear = res.get("dem_refined_clearance")
    if clear and ev == "explained" and eb == clear["emulated_best"]:
        if overruled:
            _note_overrule(res, "refined clearance", eb)
        else:
            ev, eb = "no_gap", None
    # refined for the answer the diagnosis refined: its own, or the one its refined baseline
    # then cleared to "no gap" (dem_refined_clearance), which cleared_by_refined_baseline reads,
    # or the one the shrink bar set aside
    refined_for = (res.get("dem_refined_clearance") or short or {}).get("emulated_best",
                                                                        res["best"])
    # the shrink bar (pipeline.closes_enough), last as in the diagnosis; also applied to
    # diagnoses made before it existed
    refined_shrink = (res.get("dem_refined") or {}).get("shrink") if eb == refined_for else None
    if (ev == "explained" and conf and conf.get("gap_after") is not None
            and not closes_enough(conf.get("shrink"), refined_shrink)):
        level = CONFIRM_LEVEL if veto_level is None else veto_level
        res["dem_shrink_bar"] = {"emulated_best": eb, "shrink": conf.get("shrink"),
                                 "shrink_refined": refined_shrink}
        ev, eb = refuted_verdict(fits, conf.get("p_before"), level), None
    elif short:  # the bar did not decide at these levels
        res.pop("dem_shrink_bar")
    if res.get("dem_refined") and (ev != "explained" or eb != refined_for):
        res.pop("dem_refined")
    # the directed test's decision: it decided the "no gap" the rules above left, so it
    # decides wherever they leave one, its runs the record's confirmation again
    if decision is not None and ev == "no_gap":
        ev, eb = (("explained", decision["candidate"]) if decision["explains"]
                  else ("unexplained", None))
        res["dem_confirmation"] = decided_conf
    res["verdict"], res["best"] = ev, eb
    return res


def level_sensitivity(jobs, results) -> dict:
    """The headline scores at each veto level (closing rule off) and at each closing level (veto
    at :data:`cohesion_sa.gap.pipeline.CONFIRM_LEVEL`)."""
    from cohesion_sa.gap.pipeline import CONFIRM_LEVEL

    keys = ("top1_accuracy", "top_ranked_by_evidence", "gap_detected", "no_false_alarm",
            "unexplained_when_removed", "median_shrink_dem")

    def scores_at(veto, close):
        rows = [_row(s, v, at_levels(r, veto, close)) for (s, v, _), r in zip(jobs, results,
                                                                               strict=True)]
        sc = score(rows)
        return {k: sc[k] for k in keys}

    tag = lambda x: "none" if x is None else f"{x:g}"  # noqa: E731
    return {"veto": {tag(v): scores_at(v, None) for v in VETO_LEVELS},
            "close": {tag(c): scores_at(CONFIRM_LEVEL, c) for c in CLOSE_LEVELS}}


IDENTIFIABLE_POWER = 0.9
"""A case counts as identifiable when the predicted detection power of its effect at its
magnitude and parameters, with its replicates, is at least this
(:mod:`cohesion_sa.gap.identifiability`)."""


def predicted_power(spec, library, replicates, use_fractures=True,
                    emulator_error=False) -> float | None:
    """Predicted power of the diagnosis to see a case's effect (None for effect-free cases),
    with or without the fracture positions. ``emulator_error``: the baseline emulator's own
    uncertainty counted as the diagnosis's test counts it for these replicates
    (:func:`cohesion_sa.gap.identifiability.separation`'s ``k``; lower, and nearer what the
    test sees at many replicates, where that error is a large part of the yardstick); without
    it the emulators are taken as exact (the known-scatter limit)."""
    from cohesion_sa.gap.features import FEATURES, FRACTURE
    from cohesion_sa.gap.identifiability import (
        _scatter,
        degrees_of_freedom,
        detection_power,
        separation,
    )

    if spec["effect"] == "none" or spec["effect"] not in library.candidates:
        return None
    cand = library.candidates[spec["effect"]]
    x = [spec["params"].get(n, spec["magnitude"]) for n in cand.space.names]
    scatter = _scatter(cand)
    if not use_fractures:
        scatter[FEATURES.index(FRACTURE)] = np.inf
    d2 = float(separation(library.baseline, cand, np.array([x]), scatter=scatter,
                          k=int(replicates) if emulator_error else None)[0])
    used = int(np.isfinite(scatter).sum())
    return float(detection_power(d2, replicates, degrees_of_freedom(library.baseline, used),
                                 library.gap_level))


def identifiable_scores(rows) -> dict:
    """The scores restricted to the cases the test can identify (predicted power >= 0.9)."""
    eff = [r for r in rows if r["variant"] == "full" and r.get("predicted_power") is not None
           and r["predicted_power"] >= IDENTIFIABLE_POWER]
    removed = [r for r in rows if r["variant"] == "removed"
               and r.get("predicted_power") is not None
               and r["predicted_power"] >= IDENTIFIABLE_POWER]
    right = [r for r in eff if r["verdict"] == "explained" and r["best"] == r["effect"]]
    powers = [r["predicted_power"] for r in rows if r["variant"] == "full"
              and r.get("predicted_power") is not None]
    return {
        # the share of the in-library cases the misfit test is expected to see at the gap
        # level (mean predicted power; emulated, known scatter: an upper estimate): top-1 and
        # "unexplained when removed" above it rest on the stricter support of a candidate alone
        "detectable_share": float(np.mean(powers)) if powers else None,
        "identifiable_cases": len(eff),
        "top1_accuracy_identifiable": len(right) / len(eff) if eff else None,
        "gap_detected_identifiable": (sum(r["verdict"] != "no_gap" for r in eff) / len(eff)
                                      if eff else None),
        "unexplained_when_removed_identifiable": (
            sum(r["verdict"] == "unexplained" for r in removed) / len(removed)
            if removed else None),
    }


def confusion_png(path, rows, effects):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth = ["none", *effects]
    answers = ["no_gap", "unexplained", *effects]
    full = [r for r in rows if r["variant"] == "full"]
    m = np.zeros((len(truth), len(answers)), dtype=int)
    for r in full:
        a = r["best"] if r["verdict"] == "explained" else r["verdict"]
        if a in answers and r["effect"] in truth:
            m[truth.index(r["effect"]), answers.index(a)] += 1
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(answers), 1.0 + 0.6 * len(truth)))
    ax.imshow(m, cmap="Blues")
    for i in range(len(truth)):
        for j in range(len(answers)):
            ax.text(j, i, str(m[i, j]), ha="center", va="center",
                    color="white" if m[i, j] > m.max() / 2 else "black")
    ax.set_xticks(range(len(answers)), answers, rotation=30, ha="right")
    ax.set_yticks(range(len(truth)), truth)
    ax.set_xlabel("diagnosis (all candidates)")
    ax.set_ylabel("hidden truth")
    ax.set_title("blind check: truth vs diagnosis")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def rescore(out_dirs) -> dict:
    """Scores of finished blind checks under the current rules (:func:`at_levels` at
    :data:`cohesion_sa.gap.pipeline.CONFIRM_LEVEL` and the current closing level), per set and
    pooled; the predicted power of each case is read from the set's cases.csv. The candidates'
    likelihood ratios and support flags are as the diagnosis stored them."""
    import pandas as pd

    from cohesion_sa.gap.diagnose import CLOSE_LEVEL
    from cohesion_sa.gap.pipeline import CONFIRM_LEVEL

    keys = ("top1_accuracy", "no_false_alarm", "unexplained_when_removed", "median_shrink_dem",
            "median_shrink_refined",
            "gap_detected", "top1_accuracy_identifiable", "unexplained_when_removed_identifiable",
            "detectable_share", "first_check", "if_cleared_by_refined_baseline",
            "if_cleared_by_refined_baseline_any_p", "directed")
    out, pooled = {}, []
    for d in map(Path, out_dirs):
        specs_file = d / "specs.json"
        if not specs_file.is_file():
            raise SystemExit(f"{d} holds no blind check (no specs.json)")
        specs = [s for s in json.loads(specs_file.read_text()) if not s.get("unresolvable")]
        power = {}
        cases = pd.read_csv(d / "cases.csv") if (d / "cases.csv").is_file() else None
        if cases is not None and "predicted_power" in cases:
            power = dict(zip(cases["case"], cases["predicted_power"], strict=False))
        else:
            print(f"{d}: no predicted powers (cases.csv), so no identifiable-case scores",
                  file=sys.stderr)
        rows = []
        for spec in specs:
            for variant in ("full", "removed") if spec["effect"] != "none" else ("full",):
                f = d / "diagnoses" / f"{spec['name']}_{variant}" / "diagnosis.json"
                if not f.is_file():
                    raise SystemExit(f"{f} is missing: finish that check first")
                res = at_levels(json.loads(f.read_text()), CONFIRM_LEVEL, None, CLOSE_LEVEL)
                p = power.get(spec["name"])
                rows.append({**_row(spec, variant, res),
                             "predicted_power": None if p is None or p != p else float(p)})
        sc = score(rows)
        out[d.name] = {k: sc.get(k) for k in keys} | {"in_library": sc["in_library"]}
        pooled += rows
    sc = score(pooled)
    out["pooled"] = {k: sc.get(k) for k in keys} | {"in_library": sc["in_library"],
                                                   "effect_free": sc["effect_free"]}
    return out


def parser() -> argparse.ArgumentParser:
    """The command line of :func:`main`."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=18)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", default="quick")
    ap.add_argument("--out", default="out/blind")
    ap.add_argument("--packing-pool", type=int, default=0,
                    help="draw the replicates from a pool of this many packings (0: fresh "
                         "packings for every case)")
    ap.add_argument("--specimen-base", type=int, default=None,
                    help="first packing seed of the cases' specimens (case c: base + 10 c "
                         "..; with --packing-pool the pool base .. base + P - 1); default "
                         "100000 + 1000 (seed - 2000) mod 2e6, each set specimens of its own "
                         "(1000 for every set to 2084)")
    ap.add_argument("--library", default=None,
                    help="emulator library (default runs/gap_library/library_CONFIG.joblib; "
                         "built from DEM runs if missing)")
    ap.add_argument("--directed", choices=("off", "report", "decide"), default="decide",
                    help="a 'no gap' also gets the DEM test aimed at each candidate: reported "
                         "(directed_* columns of cases.csv) or deciding the verdict (the "
                         "default, as cohesion-sa diagnose runs it); off: neither")
    ap.add_argument("--fractures", choices=("use", "ignore"), default="use",
                    help="diagnose with the specimens' fracture positions (default) or from "
                         "the curves alone")
    ap.add_argument("--draw", choices=("range", "resolvable"), default="range",
                    help="in-library cases: magnitude and point as drawn (range, default), or "
                         "drawn again until the emulators say the test could see the effect "
                         "with these replicates (resolvable; see the module docstring)")
    ap.add_argument("--pool-draw", choices=POOL_DRAWS, default="random",
                    help="with --packing-pool: each case's specimens drawn at random from the "
                         "pool (random, default) or the next ones in turn (rotate: sets made "
                         "before session 26)")
    ap.add_argument("--rescore", nargs="+", metavar="OUT", default=None,
                    help="score finished checks again under the current rules, then exit")
    return ap


def main(argv=None) -> dict:
    args = parser().parse_args(argv)
    if args.rescore:
        res = rescore(args.rescore)
        print(json.dumps(res, indent=1, default=float))
        return res

    from cohesion_sa.gap.pipeline import DEFAULT_CANDIDATES, EmulatorLibrary, build_library

    effects = [e for e in DEFAULT_CANDIDATES if e in MAGNITUDES]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    lib_path = Path(args.library or f"runs/gap_library/library_{args.config}.joblib")
    t0 = time.perf_counter()
    if lib_path.is_file():
        lib = EmulatorLibrary.load(lib_path)
    else:
        print(f"building the emulator library {lib_path} (DEM runs; once)", file=sys.stderr)
        lib = build_library(args.config, DEFAULT_CANDIDATES, store=lib_path.parent,
                            workers=args.workers)
        lib.save(lib_path)
    library_seconds = time.perf_counter() - t0
    missing = [e for e in effects if e not in lib.candidates]
    if missing:
        raise SystemExit(f"the library {lib_path} lacks candidates {', '.join(missing)}; "
                         "delete it to rebuild")

    use = args.fractures == "use"
    seen = ((lambda spec: predicted_power(spec, lib, args.replicates, use, emulator_error=True))
            if args.draw == "resolvable" else None)
    if args.specimen_base is None:
        args.specimen_base = set_specimen_base(
            args.seed, args.packing_pool if args.packing_pool else 10 * args.cases)
    drawn = draw_cases(args.cases, args.seed, effects, seen, args.specimen_base)
    if args.packing_pool:
        for c, spec in enumerate(drawn):
            spec["packing_seeds"] = pool_packing_seeds(c, args.replicates, args.packing_pool,
                                                       args.pool_draw, args.seed,
                                                       args.specimen_base)
    specs_path = out / "specs.json"

    def ident(specs):  # what makes a case (a resolvable draw's power may differ in its last bits)
        keys = ("name", "effect", "magnitude", "params", "seed", "packing_seeds", "unresolvable")
        return [{k: s.get(k) for k in keys} for s in specs]

    if specs_path.is_file() and ident(json.loads(specs_path.read_text())) != ident(drawn):
        raise SystemExit(f"{specs_path} holds other cases (another --seed, --cases, --draw, "
                         "--replicates, packing pool or --pool-draw; sets made before session "
                         "26 need --pool-draw rotate): use another --out")
    specs_path.write_text(json.dumps(drawn, indent=2))
    specs = [s for s in drawn if not s.get("unresolvable")]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        if args.packing_pool:  # each pool packing once, before two cases could race for it
            seeds = sorted({k for s in specs for k in s["packing_seeds"]})
            list(pool.map(_compact, seeds, [out] * len(seeds), [args.config] * len(seeds)))
        made = list(pool.map(_make_case, specs, [out] * len(specs),
                             [args.replicates] * len(specs), [args.config] * len(specs)))
    synth_seconds = time.perf_counter() - t0

    jobs = [(s, "full", list(lib.candidates)) for s in specs]
    jobs += [(s, "removed", [e for e in lib.candidates if e != s["effect"]])
             for s in specs if s["effect"] != "none"]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(_diagnose, [j[0] for j in jobs], [out] * len(jobs),
                                [lib_path] * len(jobs), [j[1] for j in jobs],
                                [j[2] for j in jobs], [use] * len(jobs),
                                [args.directed] * len(jobs)))
    diagnose_seconds = time.perf_counter() - t0
    rows = [_row(s, v, r) for (s, v, _), r in zip(jobs, results, strict=True)]
    # each row's power as its diagnosis was judged: with the fracture positions or without
    power = {(s["name"], use): predicted_power(s, lib, args.replicates, use)
             for s in specs for use in (True, False)}
    for r in rows:
        r["predicted_power"] = power[r["case"], bool(r["fractures_used"])]
    import pandas as pd

    pd.DataFrame(rows).to_csv(out / "cases.csv", index=False)
    scores = score(rows)
    scores.update({"seed": args.seed, "replicates": args.replicates, "config": args.config,
                   "packing_pool": args.packing_pool, "specimen_base": args.specimen_base,
                   "fractures": args.fractures,
                   "pool_draw": args.pool_draw if args.packing_pool else None,
                   "draw": args.draw, "draw_acceptance": draw_acceptance(drawn),
                   "unresolvable_cases": [s["name"] for s in drawn if s.get("unresolvable")],
                   "library": str(lib_path), "candidates": list(lib.candidates),
                   "magnitude_ranges": MAGNITUDES, "library_seconds": library_seconds,
                   "synth_seconds": synth_seconds, "diagnose_seconds": diagnose_seconds,
                   "synth_seconds_per_case": [m[1] for m in made],
                   "level_sensitivity": level_sensitivity(jobs, results),
                   "total_seconds": time.perf_counter() - t_start,
                   "confusion_png": str(confusion_png(out / "confusion.png", rows,
                                                      list(lib.candidates)))})
    (out / "scores.json").write_text(json.dumps(scores, indent=2, default=float))
    print(json.dumps(scores, default=float))
    return scores


if __name__ == "__main__":
    main()
