"""What a diagnosis shows: the overlay plot (lab band, baseline and extended model, the feature
z-scores, where the specimens broke), the summary lines and the markdown report.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .dem_check import CONFIRM_LEVEL, Confirmation, Refinement
from .diagnose import CLOSE_LEVEL, GAP_LEVEL, Diagnosis
from .features import CURVE_FEATURES, FEATURES, FRACTURE
from .library import EmulatorLibrary


def _emulated_curve(emulator, params, grid):
    """The emulated curve at ``params`` on ``grid``, or None for an emulator without curves."""
    try:
        X = np.array([[params[n] for n in emulator.space.names]])
        return np.column_stack([grid, emulator.predict_curves(X, grid)[0][0]])
    except (AttributeError, ValueError):
        return None


def _finite_lines(ax):
    ys = (np.asarray(ln.get_ydata(), dtype=float) for ln in ax.get_lines())
    return [y for y in ys if np.isfinite(y).any()]


def _recoil_only_below(ax, frac: float) -> bool:
    """Whether the curves drawn on ``ax`` go below ``-frac`` times the highest peak, and only
    after their own peaks (a rupture's recoil, not a force offset or a failed run)."""
    lines = _finite_lines(ax)
    if not lines:
        return False
    top = max(float(np.max(y[np.isfinite(y)])) for y in lines)
    if not top > 0:
        return False
    deep = False
    for y in lines:
        y = np.where(np.isfinite(y), y, 0.0)
        k = int(np.argmax(y))
        if np.any(y[: k + 1] < -frac * top):
            return False  # below the axis before the peak: show everything
        deep |= bool(np.any(y[k:] < -frac * top))
    return deep


def baseline_label(confirmation: Confirmation, refined: Refinement | None = None,
                   detection: dict | None = None) -> str:
    """The legend of the check's baseline DEM runs: their gap, and the refined baseline's where
    one was run (``refined``, or a DEM detection's refined runs, which decide its answer)."""
    if refined is not None:
        return f"baseline DEM (gap {confirmation.gap_before:.2f}; refined {refined.gap_before:.2f})"
    if detection is not None:
        return (f"baseline DEM (gap {confirmation.gap_before:.2f}; refined "
                f"{detection['gap_refined']:.2f}, p {detection['p_refined']:.2f})")
    return f"baseline DEM (gap {confirmation.gap_before:.2f})"


def rupture_rows(diagnosis: Diagnosis, confirmation: Confirmation | None,
                 name: str | None = None, why: str | None = None) -> list[dict]:
    """What the overlay's rupture panel draws: one row per source of fracture offsets (mm from
    mid-length), each ``{"label", "color", "values", "mean", "sd"}``. The lab's replicates; with
    a DEM check, its baseline runs and (``name``, where its runs exist; ``why``: the reason the
    DEM set them aside, as the curve panel gives it) the candidate's; without one, the
    calibrated models' emulated means with the replicate sd the test judged by (``values``
    empty). A label counts the runs that recorded a rupture, "k of m" where some did not.
    Empty where the diagnosis did not judge where the specimens broke."""
    if diagnosis.lab is None or FRACTURE not in diagnosis.baseline.features:
        return []
    j = FEATURES.index(FRACTURE)

    def specimens(label, color, F, note=None):
        v = np.asarray(F, float)[:, j]
        m = v.size
        v = v[np.isfinite(v)]
        count = f"{v.size}" if v.size == m else f"{v.size} of {m}"
        label = f"{label} ({count}{', ' + note if note else ''})"
        return {"label": label, "color": color, "values": v,
                "mean": float(v.mean()) if v.size else float("nan"), "sd": float("nan")}

    rows = [specimens("lab", "0.35", diagnosis.lab.values)]
    if confirmation is not None:
        if confirmation.baseline_features is not None:
            rows.append(specimens("baseline DEM", "tab:red", confirmation.baseline_features))
        if name and confirmation.extended_features is not None:
            rows.append(specimens(f"+ {name} DEM", "tab:blue", confirmation.extended_features,
                                  why))
        return rows
    fits = [("baseline (emulated)", "tab:red", diagnosis.baseline)]
    best = diagnosis.best_candidate
    if best is not None:
        fits.append((f"+ {best.name} (emulated)", "tab:blue", best.fit))
    for label, color, fit in fits:
        cal = fit.calibration
        rows.append({"label": label, "color": color, "values": np.zeros(0),
                     "mean": float(cal.features[j]), "sd": float(np.sqrt(cal.covariance[j, j]))})
    return rows


def _rupture_panel(cx, rows) -> None:
    """The rows of :func:`rupture_rows` as a strip plot: each specimen a dot (spread over a
    fixed vertical jitter, no random draw), its row's mean a bar; an emulated row its mean with
    +-1 replicate sd."""
    for y, row in enumerate(rows):
        v = row["values"]
        if v.size:
            jitter = np.linspace(-0.18, 0.18, v.size) if v.size > 1 else np.zeros(1)
            cx.scatter(v, y + jitter, s=18, color=row["color"], alpha=0.8, zorder=3)
            cx.plot([row["mean"]] * 2, [y - 0.3, y + 0.3], color=row["color"], lw=2)
        else:
            cx.errorbar(row["mean"], y, xerr=row["sd"], fmt="o", color=row["color"],
                        capsize=3, ms=5)
    cx.set_yticks(range(len(rows)), [r["label"] for r in rows], fontsize=7)
    cx.set_ylim(len(rows) - 0.5, -0.5)
    ends = [float(v) for r in rows for v in (*r["values"], r["mean"] + np.nan_to_num(r["sd"]))
            if np.isfinite(v)]
    cx.set_xlim(0.0, 1.08 * max(ends) if ends and max(ends) > 0 else None)
    cx.set_xlabel("rupture: distance from mid-length (mm)")
    cx.set_title("where the specimens broke (bar: mean)", fontsize=9)


def overlay_plot(path, lab_curves, diagnosis: Diagnosis, confirmation: Confirmation | None,
                 library: EmulatorLibrary | None = None,
                 set_aside: tuple[str, str] | None = None,
                 refined: Refinement | None = None, detection: dict | None = None):
    """Lab replicates, baseline and extended model curves; the feature z-scores beside them
    (``set_aside``: (candidate, why) when the DEM check set the emulators' answer aside -- its
    DEM runs are drawn dashed and labelled so; ``refined``: the DEM-refined gaps, given in the
    legend beside the check's; ``detection``: a DEM detection's refined baseline, likewise,
    :func:`baseline_label`); and, where the diagnosis judged where the specimens broke, a third
    panel with the lab's fracture offsets beside the models' (:func:`rupture_rows`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name, why = ((diagnosis.best, None) if diagnosis.best or set_aside is None else set_aside)
    rows = rupture_rows(diagnosis, confirmation, name, why)
    if rows:
        fig, (ax, bx, cx) = plt.subplots(1, 3, figsize=(14.5, 4.2), width_ratios=(1.6, 1, 0.8))
        _rupture_panel(cx, rows)
    else:
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2), width_ratios=(1.6, 1))
    for i, c in enumerate(lab_curves.values()):
        ax.plot(c[:, 0], c[:, 1], color="0.55", lw=0.9, label="lab replicates" if i == 0 else None)
    best = diagnosis.best_candidate
    if confirmation is not None:
        label = baseline_label(confirmation, refined, detection)
        for i, c in enumerate(confirmation.baseline_curves):
            ax.plot(*c.T, color="tab:red", lw=1.1, alpha=0.8, label=label if i == 0 else None)
        for i, c in enumerate(confirmation.extended_curves or ()):
            ax.plot(*c.T, color="tab:blue", lw=1.1, alpha=0.8, ls="--" if why else "-",
                    label=f"+ {name} DEM (gap {confirmation.gap_after:.2f}"
                    + (f", {why})" if why else f"; refined {refined.gap_after:.2f})" if refined
                       else ")") if i == 0 else None)
    elif library is not None:
        u_end = max(float(c[-1, 0]) for c in lab_curves.values())
        grid = np.linspace(0.0, 1.3 * u_end, 300)
        c = _emulated_curve(library.baseline, diagnosis.baseline.calibration.params, grid)
        if c is not None:
            ax.plot(*c.T, color="tab:red", lw=1.4, ls="--",
                    label=f"baseline (emulated, gap {diagnosis.gap_before:.2f})")
        if best is not None:
            c = _emulated_curve(library.candidates[best.name], best.calibration.params, grid)
            if c is not None:
                ax.plot(*c.T, color="tab:blue", lw=1.4, ls="--",
                        label=f"+ {best.name} (emulated, gap {diagnosis.gap_after:.2f})")
    ax.set_xlabel("grip displacement (mm)")
    ax.set_ylabel("force (N)")
    # a specimen's snap-back at rupture can drive the grip force negative for a sample or two,
    # to a few times the peak: below -10 % of the highest peak the axis cuts it off
    if _recoil_only_below(ax, 0.1):
        top = max(float(np.max(y[np.isfinite(y)])) for y in _finite_lines(ax))
        ax.set_ylim(-0.1 * top, 1.08 * top)
        ax.text(0.99, 0.02, "rupture recoil below the axis: cut off", transform=ax.transAxes,
                ha="right", va="bottom", fontsize=7, color="0.4")
    ax.set_title(f"diagnosis: {diagnosis.verdict}" + (f" — {diagnosis.best}"
                                                       if diagnosis.best else ""))
    ax.legend(fontsize=8)
    ax.set_xlim(left=0)

    names = [f for f in FEATURES if f in diagnosis.baseline.features]
    y = np.arange(len(names))
    zb = [diagnosis.baseline.features[f].z for f in names]
    bx.barh(y + 0.2, zb, height=0.4, color="tab:red", label="baseline")
    if best is not None:
        zc = [best.fit.features[f].z if f in best.fit.features else np.nan for f in names]
        bx.barh(y - 0.2, zc, height=0.4, color="tab:blue", label=f"+ {best.name}")
    thr = next(iter(diagnosis.baseline.features.values())).threshold
    for t in (-thr, thr):
        bx.axvline(t, color="k", ls=":", lw=1)
    bx.set_yticks(y, [f"{n}\n({diagnosis.baseline.features[n].region})" for n in names],
                  fontsize=7)
    bx.invert_yaxis()
    bx.set_xlabel("lab − model (standardised)")
    bx.set_title("features (dotted: family-wise 1 % threshold)", fontsize=9)
    bx.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def clearance_line(clear: dict, p_check=None) -> str:
    """The summary's line for a refined clearance record
    (:func:`cohesion_sa.gap.dem_rules.refined_clearance`); ``p_check``: the DEM check's p for the
    baseline (at or above :data:`cohesion_sa.gap.dem_check.CONFIRM_LEVEL` where the
    check's power was too low for the veto to act on it)."""
    check = ("confirmed" if p_check is None or p_check < CONFIRM_LEVEL else
             f"did not rule out (p = {p_check:.3g}, too weak a check to veto it)")
    return (f"the emulators named {clear['emulated_best']} for a gap the DEM check {check}, "
            "but the baseline recalibrated with its emulator corrected by those runs fits the "
            f"lab on fresh packings (p = {clear['p_before_refined']:.3g} >= {clear['level']:g}, "
            f"gap {clear['gap_before_refined']:.2f}): the emulators' calibration error, not a "
            "gap")


def runoff_line(runoff: dict) -> str:
    """The summary's line for a DEM runoff record (:func:`cohesion_sa.gap.runoff.dem_runoff`)."""
    refined = "refined_gap_before" in runoff

    def figures(r):
        out = f"{r['candidate']} gap after {r['gap_after']:.2f} (p = {r['p_after']:.3g}"
        if refined:
            out += (f"; refined {r['refined_gap_after']:.2f}, p = {r['refined_p_after']:.3g}, "
                    f"closing {r['refined_shrink']:.0%}")
        return out + ")"

    head = (f"the emulators could not tell {runoff['emulated_best']} from "
            + ", ".join(r["candidate"] for r in runoff["runs"][1:])
            + f" (likelihood ratios within {runoff['margin']:g}), so their DEM runs decided"
            + (f" (refined baseline gap {runoff['refined_gap_before']:.2f})" if refined else "")
            + ": " + "; ".join(figures(r) for r in runoff["runs"]) + "; ")
    win = runoff["winner"]
    if runoff.get("decided_by") == "refined":
        return head + (f"{win}'s refined runs fit the lab closing at least "
                       f"{runoff['refined_bar']:.0%} of the gap, and its two blocks of runs come "
                       f"nearest of those that do: {win} named")
    lead = (f"no runner's refined runs fit the lab closing {runoff['refined_bar']:.0%} of the "
            "gap, so the first runs decide: " if refined else "")
    return head + lead + (
        f"nearest: {win}" if win == runoff["nearest"] else
        f"{win} kept ({runoff['nearest']}'s nearer runs do not settle the gap: p >= "
        f"{CLOSE_LEVEL:g} and nearer than the baseline's)")


def summary_text(result: dict) -> str:
    """A few lines: the verdict, where the baseline misses, the ranking, the DEM check."""
    base = result["baseline"]
    lines = [f"verdict: {result['verdict']}" + (f" ({result['best']})" if result["best"] else "")
             + (f"; cannot be told from: {', '.join(result['alternatives'])}"
                if result.get("alternatives") else "")]
    where = ", ".join(f"{r} ({', '.join(names)})" for r, names in base["regions"].items()
                      if names)
    lines.append(f"baseline misfit p = {base['p_value']:.3g} (a gap below "
                 f"{base.get('level', GAP_LEVEL):g}); gap "
                 f"{result['gap_before']:.2f} replicate sd; significant in: "
                 f"{where or 'no region'}")
    if "fractures_used" in result:
        lines.append("where the specimens broke: " + (
            "judged (fracture_offset, region rupture)" if result["fractures_used"] else
            "not judged (no fracture positions given, or the library does not emulate them)"))
    if result.get("library_level_runs"):
        how = ("refitted on their training runs and" if result.get("library_level_refit")
               else "level-corrected on")
        lines.append(f"emulators {how} {result['library_level_runs']} runs a model "
                     "on other packings (cohesion_sa.gap.level)")
    left_out = [f for f in CURVE_FEATURES if f not in result.get("features_used", CURVE_FEATURES)]
    if left_out:
        lines.append(f"left out of the judgement: {', '.join(left_out)}")
    refuted = result.get("dem_refuted")
    for c in result["candidates"]:
        lines.append(f"  {c['name']:<12} LR {c['likelihood_ratio']:7.1f}  p {c['evidence_p']:.2g}"
                     f"  supported: {c['supported']!s:<5}  closes gap: {c['closes_gap']}"
                     + ("  (refuted by its DEM runs)" if refuted
                        and c["name"] == refuted["emulated_best"] else "")
                     + ("  (its DEM runs close too little of the gap)"
                        if result.get("dem_shrink_bar")
                        and c["name"] == result["dem_shrink_bar"]["emulated_best"] else ""))
    limits = result.get("detection_limits")
    if limits:
        k = result.get("replicates")
        lines.append(f"no gap; with {k} replicates these would have been seen (90 %): " + "; ".join(
            f"{v['parameter']} >= {v['limit']:.3g}" if v["limit"] is not None
            else f"{v['parameter']}: at no magnitude in its range" for v in limits.values()))
    dc = result.get("dem_confirmation")
    if dc:
        after = dc["gap_after"]
        power = result.get("dem_check_power")
        seeds = dc["seeds"]
        where = (f"packings {min(seeds)}-{max(seeds)}, " if seeds == list(
            range(min(seeds), max(seeds) + 1)) else "")
        lines.append(f"DEM check ({where}{len(seeds)} specimens): gap before "
                     f"{dc['gap_before']:.2f} (p = {dc['p_before']:.3g}"
                     + (f"; power {power:.2f} to see the emulated gap" if power is not None
                        else "") + ")"
                     + (f", after {after:.2f} (p = {dc.get('p_after', float('nan')):.3g}, "
                        f"shrink {dc['shrink']:.0%})" if after is not None else ""))
    ref = result.get("dem_refined")
    if ref:
        lines.append(f"DEM-refined calibrations ({len(ref['seeds'])} fresh specimens each, the "
                     f"emulators corrected by the check's runs): gap before "
                     f"{ref['gap_before']:.2f} (p = {ref['p_before']:.3g}), after "
                     f"{ref['gap_after']:.2f} (p = {ref['p_after']:.3g}, shrink "
                     f"{ref['shrink']:.0%})")
    if refuted:  # right under the verdict, as the veto
        gaps = f"gap {refuted['gap_before']:.2f} -> {refuted['gap_after']:.2f}"
        if refuted.get("at_range_bound") and refuted["gap_after"] <= refuted["gap_before"]:
            why = (f"miss the lab (p = {refuted['p_after']:.3g}, {gaps}) with its magnitude "
                   "calibrated against an end of its range")
        else:
            why = f"miss the lab by more than the baseline's ({gaps})"
        lines.insert(1, f"the emulators named {refuted['emulated_best']}, but its DEM runs "
                     f"{why}: refuted, not an explanation")
    arb = result.get("dem_arbiter")
    if arb:  # right under the verdict: the emulated lines show the candidate short of closing
        runs = (f"(p = {arb['p_after']:.3g}, gap {arb['gap_before']:.2f} -> "
                f"{arb['gap_after']:.2f})")
        why = (f"no candidate has the evidence to be named (the top-ranked, "
               f"{arb['candidate']}, at likelihood-ratio p = {arb['evidence_p']:.3g})"
               if arb.get("unsupported") else
               f"the emulators left {arb['candidate']} short of closing the gap (misfit "
               f"p = {arb['emulated_p']:.3g}, closing at {arb['level']:g})")
        lines.insert(1, why + ", so its DEM runs decide: they "
                     + (f"fit the lab {runs}, nearer than the baseline's"
                        if arb["explains"] else f"do not {runs}"))
    det = result.get("dem_detection")
    if det:  # right under the verdict: the emulated lines below show no gap
        runs = (f"the DEM runs of the calibrated baseline miss the lab (p = {det['p_before']:.3g}"
                f" < {det['level']:g})")
        refined = (f"its DEM-refined calibration on {len(det['seeds'])} fresh packings "
                   f"(p = {det['p_refined']:.3g})")
        tried = (f"; {det['candidate']}'s DEM runs "
                 + ("(the top-ranked candidate, none supported by the emulators) "
                    if det.get("unsupported") else "")
                 + ("fit it" if det["explains"] else "do not fit it")
                 if det.get("candidate") else "")
        lines.insert(1, f"the emulators saw no gap, but {runs} and so do those of {refined}: "
                     f"a gap the emulators missed{tried}" if det["detects"] else
                     f"{runs}, but not those of {refined}: the emulators' calibration error, "
                     "not a gap")
    look = result.get("dem_second_look")
    if look:  # after the line of the rule it reconsidered (refutation, arbiter, detection)
        runs = (f"p = {look['p_after']:.3g}, gap {look['gap_before']:.2f} -> "
                f"{look['gap_after']:.2f}")
        at = 2 if lines[1].startswith(("the emulators", "no candidate has")) else 1
        lines.insert(at, f"second look at {look['candidate']}: its first DEM runs (at the "
                     "emulators' calibration) turned it down; with it and the baseline "
                     "recalibrated, their emulators corrected by those runs, its runs on "
                     f"{len(look['seeds'])} fresh packings "
                     + (f"fit it ({runs}): the first miss was the emulator's error, and "
                        f"{look['candidate']} stands" if look["overturns"] else
                        f"do not fit it either ({runs})"))
    clear = result.get("dem_refined_clearance")
    if clear:  # right under the verdict: the lines below still show the gap and the effect
        lines.insert(1, clearance_line(clear, (result.get("dem_confirmation") or {}).get(
            "p_before")))
    over = result.get("dem_overrule")
    if over:  # right under the verdict: the named effect stands against those rules
        said = []
        if "veto" in over["rules"]:
            said.append(f"the DEM runs of the calibrated baseline do not miss the lab (p = "
                        f"{over['p_before']:.3g} >= {over['level']:g})")
        if "refined clearance" in over["rules"]:
            said.append("the baseline recalibrated with its emulator corrected by the check's "
                        f"runs fits the lab on fresh packings (p = "
                        f"{over['p_before_refined']:.3g} >= {over['level_refined']:g})")
        base = " and ".join(said)
        lines.insert(1, f"{base}, but {over['candidate']}'s DEM runs fit it (p = "
                     f"{over['p_after']:.3g}) closing {over['shrink']:.0%} of the DEM gap "
                     f"({over['gap_before']:.2f} -> {over['gap_after']:.2f}; at least "
                     f"{over['bar']:.0%} asked): they overrule the {over['rule']}")
    short = result.get("dem_shrink_bar")
    if short:  # right under the verdict: the lines below show the effect and its shrinks
        refined = ("" if short["shrink_refined"] is None else
                   f", its DEM-refined runs {short['shrink_refined']:.0%}")
        lines.insert(1, f"{short['emulated_best']} was named, but its DEM runs close "
                     f"{short['shrink']:.0%} of the gap{refined}: less than {short['bar']:.0%}"
                     " by either, no explanation of the gap")
    veto = result.get("dem_veto")
    if veto:  # right under the verdict: the emulated lines below still show that gap
        lines.insert(1, f"the emulators saw a gap ({veto['emulated_verdict']}"
                     + (f": {veto['emulated_best']}" if veto["emulated_best"] else "")
                     + f") that the DEM runs of the calibrated baseline do not show (p = "
                     f"{veto['p_before']:.3g} >= {veto['level']:g}"
                     + (f", with power {veto['power']:.2f} to see it" if "power" in veto else "")
                     + "): an emulator error, not a gap")
    runoff = result.get("dem_runoff")
    if runoff:  # first under the verdict: it came before every other DEM rule
        lines.insert(1, runoff_line(runoff))
    aimed = result.get("dem_directed")
    if aimed:  # last: a report beside the verdict, not a part of it
        lines.append(directed_line(aimed))
    return "\n".join(lines)


def directed_line(aimed: dict) -> str:
    """The summary's line of the DEM test aimed at each candidate
    (:func:`cohesion_sa.gap.directed_dem.directed_check`) and,
    where it decided, of its decision (:func:`cohesion_sa.gap.directed_dem.directed_decision`)."""
    thr = aimed.get("thresholds") or dict.fromkeys(aimed["z"], aimed.get("threshold"))
    zs = ", ".join(f"{c} {z:.1f} ({thr[c]:.2f})" for c, z in aimed["z"].items()
                   if np.isfinite(z))
    dec = aimed.get("decision")
    said = (f"it sees a gap pointing to {aimed['pointed']}" if aimed["seen"] else
            "it sees no gap either")
    if dec is not None:
        said += (f"; {dec['candidate']}'s runs at its calibrated point fit the lab (p = "
                 f"{dec['p_after']:.3g}) and leave it {dec['z_after']:.1f} along its direction"
                 f" (within +-{dec['bound']:.2f}): it explains the gap" if dec["explains"] else
                 f"; {dec['candidate']}'s runs at its calibrated point (p = "
                 f"{dec['p_after']:.3g}, {dec['z_after']:.1f} along its direction, +-"
                 f"{dec['bound']:.2f} asked) do not account for it: unexplained")
        how = "the verdict follows it"
    else:
        how = "reported, the verdict stands"
    return (f"DEM test aimed at each candidate ({len(aimed['seeds'])} packings, each candidate "
            f"at its reference magnitude; {how}): z (and the point it must pass, at its share "
            f"of {aimed['level']:.0%} over the candidates) {zs or 'none'}: {said}")


def report_markdown(result: dict, diagnosis: Diagnosis) -> str:
    """The report: verdict, the feature table (lab, baseline, best candidate), the ranking."""
    best = diagnosis.best_candidate
    rows = ["| feature | region | lab mean | baseline | z | " +
            (f"+ {best.name} | z |" if best else ""),
            "|---|---|---|---|---|" + ("---|---|" if best else "")]
    for f in FEATURES:
        g = diagnosis.baseline.features.get(f)
        if g is None:
            continue
        mark = " **gap**" if g.significant else ""
        row = f"| {f} | {g.region} | {g.lab:.3f} | {g.model:.3f} | {g.z:+.2f}{mark} |"
        if best is not None and f in best.fit.features:
            h = best.fit.features[f]
            row += f" {h.model:.3f} | {h.z:+.2f}{' **gap**' if h.significant else ''} |"
        rows.append(row)
    refuted = (result.get("dem_refuted") or {}).get("emulated_best")
    short = (result.get("dem_shrink_bar") or {}).get("emulated_best")
    cands = ["| candidate | LR | p | supported | closes gap (emulated) | magnitude (95 % interval) "
             "|", "|---|---|---|---|---|---|"]
    for c in diagnosis.candidates:
        extra = [n for n in c.calibration.params if n not in diagnosis.baseline.calibration.params]
        ci = c.fit.to_dict()["params_interval"]
        mag = ", ".join(f"{n} = {c.calibration.params[n]:.3g} ({ci[n][0]:.3g}–"
                        f"{ci[n][1]:.3g})" for n in extra)
        cands.append(f"| {c.name} | {c.likelihood_ratio:.1f} | {c.evidence_p:.2g} | "
                     f"{c.supported} | {c.closes_gap}"
                     f"{' (refuted by its DEM runs)' if c.name == refuted else ''}"
                     f"{' (its DEM runs close too little of the gap)' if c.name == short else ''}"
                     f" | {mag} |")
    params = ", ".join(f"{k} = {v:.4g}" for k, v in diagnosis.baseline.calibration.params.items())
    return "\n".join([
        f"# Gap diagnosis of {result['lab']}", "", "```", result["summary"], "```", "",
        f"Baseline calibrated to: {params}", "",
        "Features (lab mean of the replicates; models: emulated means at their calibrated "
        "parameters; z: standardised residual, a gap beyond the family-wise 1 % threshold "
        f"{next(iter(diagnosis.baseline.features.values())).threshold:.2f})", "",
        *rows, "", "Candidates (each adds one parameter; LR = J_baseline - J_candidate, p its "
        "null p-value; the interval is the Laplace approximation at the best point, nan where "
        "the misfit is flat there)", "", *cands,
        "", "![overlay](overlay.png)", ""])


def set_aside_answer(result: dict, emulated, *, cleared=None, short=None, arbiter=None,
                     detection=None) -> tuple[str, str] | None:
    """(candidate, why) when the DEM runs set an emulated answer aside, for the overlay to
    draw as such; None when they did not (or a decision of the directed test stands). The
    first that applies: the refined DEM found no gap (``cleared``), the candidate's runs closed
    too little of it (``short``), its runs refuted it, the DEM veto took the gap away, the
    arbiter's or the detection's candidate missed the lab."""
    if (result.get("dem_directed") or {}).get("decision"):
        return None
    if cleared is not None:
        return cleared["emulated_best"], "no gap by the refined DEM"
    if short is not None:
        return short["emulated_best"], "closes too little of the gap"
    if "dem_refuted" in result:
        return result["dem_refuted"]["emulated_best"], "refuted"
    if "dem_veto" in result and emulated.best:
        return emulated.best, "no gap by the DEM"
    if arbiter is not None and not arbiter["explains"]:
        return arbiter["candidate"], "misses the lab"
    if detection is not None and detection.get("candidate") and not detection.get("explains"):
        return detection["candidate"], "misses the lab"
    return None
