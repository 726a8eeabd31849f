"""Convergence of the DEM tensile test in pull speed, time step and resolution.

Speed: the configuration's ``Pull.transits`` (loading time in elastic-wave transits, see
reference_dem/tensile/test.py) is multiplied by 1, 2, 4 -- halving and quartering the grip
speed -- at Table 1's middle levels, on each of ``--seeds`` (packings); the criterion is
|mean F_max(v/2) / mean F_max(v) - 1| < 2 %, means over the seeds (one brittle rupture moves
F_max by ~1 % when anything changes at round-off level, so one seed cannot show 2 %).
Time step: the same runs at the factors ``--dt-safeties`` (Preparation.dt_safety, the run uses
0.4); the criterion is the same 2 % on F_max and 1 % on the stiffness.
Resolution: the quick / standard / fine presets (one bar, mean radius 1.8 / 1.0 / 0.7 mm),
first seed only.

Prints one JSON object; writes convergence_speed.png and convergence_resolution.png.

    python studies/convergence_tensile.py [--config standard] [--seeds 0,1,2] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cohesion_sa.space import PAPER_MIDDLE  # noqa: E402
from reference_dem.tensile.config import get_config  # noqa: E402
from reference_dem.tensile.test import run_tensile_test  # noqa: E402

RESPONSES = ("F_max", "energy", "stiffness")


def _run(params, cfg, seed):
    t = time.perf_counter()
    r = run_tensile_test(params, cfg, seed, frames=False)
    return {**r.responses, "speed_m_s": r.meta["speed_m_s"], "n_particles": r.meta["n_particles"],
            "bonds": r.meta["bonds"], "pull_steps": r.meta["pull_steps"],
            "stopped": r.meta["stopped"], "seconds": round(time.perf_counter() - t, 2),
            "curve": r.curve}


def _mean(runs, key):
    return sum(r[key] for r in runs) / len(runs)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="standard", help="preset for the speed study")
    ap.add_argument("--factors", default="1,2,4", help="multiples of Pull.transits")
    ap.add_argument("--dt-safeties", default="0.2", help="time-step factors besides the preset's")
    ap.add_argument("--resolutions", default="quick,standard,fine")
    ap.add_argument("--seeds", default="0", help="packing seeds, comma-separated")
    ap.add_argument("--out", default="out/convergence_tensile")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = dict(PAPER_MIDDLE)
    base = get_config(args.config)
    seeds = [int(x) for x in args.seeds.split(",")]

    speed = []  # one entry per factor: the runs on every seed
    for f in (float(x) for x in args.factors.split(",")):
        cfg = base.replace(pull__transits=base.pull.transits * f)
        runs = [{"seed": sd, **_run(params, cfg, sd)} for sd in seeds]
        speed.append({"transits": cfg.pull.transits, "runs": runs,
                      **{k: _mean(runs, k) for k in (*RESPONSES, "speed_m_s")}})
    steps = []
    for c in (float(x) for x in args.dt_safeties.split(",") if x):
        cfg = base.replace(preparation__dt_safety=c)
        runs = [{"seed": sd, **_run(params, cfg, sd)} for sd in seeds]
        steps.append({"dt_safety": c, "runs": runs, **{k: _mean(runs, k) for k in RESPONSES}})
    res = []
    for name in (n for n in args.resolutions.split(",") if n):
        if name == base.name and speed and speed[0]["transits"] == base.pull.transits:
            res.append({"config": name, **speed[0]["runs"][0]})  # the same run: reuse it
        else:
            res.append({"config": name, "seed": seeds[0],
                        **_run(params, get_config(name), seeds[0])})

    ref = speed[0]
    half = speed[1] if len(speed) > 1 else None

    def strip(entry):
        e = {k: v for k, v in entry.items() if k not in ("curve", "runs")}
        if "runs" in entry:
            e["runs"] = [{k: v for k, v in r.items() if k != "curve"} for r in entry["runs"]]
        return e

    figures = {
        "config": base.name,
        "seeds": seeds,
        "params": params,
        "dt_safety": base.preparation.dt_safety,
        "speed": [strip(s) for s in speed],
        "time_step": [strip(s) for s in steps],
        "resolution": [strip(s) for s in res],
        "F_max_change_at_half_speed": None if half is None else half["F_max"] / ref["F_max"] - 1,
    }
    if half is not None:
        figures["speed_converged"] = abs(figures["F_max_change_at_half_speed"]) < 0.02
    if steps:
        figures["time_step_changes"] = [
            {"dt_safety": s["dt_safety"], **{k: s[k] / ref[k] - 1 for k in RESPONSES}}
            for s in steps]
        figures["time_step_converged"] = all(
            abs(c["F_max"]) < 0.02 and abs(c["stiffness"]) < 0.01
            for c in figures["time_step_changes"])

    fig, axes = plt.subplots(1, 3, figsize=(16, 4), dpi=110)
    for s in speed:
        r0 = s["runs"][0]
        axes[0].plot(r0["curve"][:, 0], r0["curve"][:, 1],
                     label=f"{s['transits']:g} transits, v = {s['speed_m_s']:.3g} m/s")
    for s in steps:
        r0 = s["runs"][0]
        axes[0].plot(r0["curve"][:, 0], r0["curve"][:, 1], "--",
                     label=f"dt_safety {s['dt_safety']:g} (run: {base.preparation.dt_safety:g})")
    axes[0].set(xlabel="grip displacement (mm)", ylabel="force (N)",
                title=f"{base.name}, seed {seeds[0]}: pull speed and time step")
    axes[0].legend(fontsize=8)
    x = [s["speed_m_s"] for s in speed]
    for k, mk in zip(RESPONSES, "osd", strict=True):
        line, = axes[1].plot(x, [s[k] / ref[k] for s in speed], mk + "-",
                             label=f"{k} (mean of {len(seeds)} seeds)")
        for s in speed:  # each seed against its own run at v
            axes[1].plot([s["speed_m_s"]] * len(s["runs"]),
                         [r[k] / r0[k] for r, r0 in zip(s["runs"], ref["runs"], strict=True)],
                         mk, color=line.get_color(), alpha=0.3, ms=4)
    axes[1].axhspan(0.98, 1.02, color="0.9", label="+-2 %")
    axes[1].set(xscale="log", xlabel="grip speed (m/s)", ylabel="response / mean at v",
                title="responses vs speed (faint: each seed vs its own run at v)")
    axes[1].legend(fontsize=8)
    cs = [s["dt_safety"] for s in steps] + [base.preparation.dt_safety]
    entries = steps + [ref]
    for k, mk in zip(RESPONSES, "osd", strict=True):
        line, = axes[2].plot(cs, [e[k] / ref[k] for e in entries], mk, label=k, ms=7)
        for e in steps:
            axes[2].plot([e["dt_safety"]] * len(e["runs"]),
                         [r[k] / r0[k] for r, r0 in zip(e["runs"], ref["runs"], strict=True)],
                         mk, color=line.get_color(), alpha=0.3, ms=4)
    axes[2].axhspan(0.98, 1.02, color="0.9", label="+-2 %")
    axes[2].set(xlabel="time-step factor C (dt = C min sqrt(m/k))",
                ylabel="response / response at the run's C", title="responses vs time step")
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "convergence_speed.png")
    plt.close(fig)

    if res:
        fig, axes = plt.subplots(1, 4, figsize=(15, 3.8), dpi=110)
        for s in res:
            axes[0].plot(s["curve"][:, 0], s["curve"][:, 1],
                         label=f"{s['config']} ({s['n_particles']} particles)")
        axes[0].set(xlabel="grip displacement (mm)", ylabel="force (N)", title="resolution")
        axes[0].legend(fontsize=8)
        radius = [get_config(s["config"]).sizes.mean_radius for s in res]
        for ax, k, unit in zip(axes[1:], RESPONSES, ("N", "J", "N/mm"), strict=True):
            ax.plot(radius, [s[k] for s in res], "o-")
            ax.set(xlabel="mean radius (mm)", ylabel=f"{k} ({unit})", title=k)
        fig.tight_layout()
        fig.savefig(out / "convergence_resolution.png")
        plt.close(fig)
    print(json.dumps(figures, indent=2, default=str))
    return figures


if __name__ == "__main__":
    main()
