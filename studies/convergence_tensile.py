"""Convergence of the DEM tensile test in pull speed and in resolution.

Speed: the configuration's ``Pull.transits`` (loading time in elastic-wave transits, see
reference_dem/tensile/test.py) is multiplied by 1, 2, 4 -- halving and quartering the grip
speed -- at Table 1's middle levels; the criterion is |F_max(v/2) / F_max(v) - 1| < 2 %.
Resolution: the quick / standard / fine presets (one bar, mean radius 1.8 / 1.0 / 0.7 mm).

Prints one JSON object; writes convergence_speed.png and convergence_resolution.png.

    python studies/convergence_tensile.py [--config standard] [--out out/convergence]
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


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="standard", help="preset for the speed study")
    ap.add_argument("--factors", default="1,2,4", help="multiples of Pull.transits")
    ap.add_argument("--resolutions", default="quick,standard,fine")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/convergence_tensile")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = dict(PAPER_MIDDLE)
    base = get_config(args.config)

    speed = []
    for f in (float(x) for x in args.factors.split(",")):
        cfg = base.replace(pull__transits=base.pull.transits * f)
        speed.append({"transits": cfg.pull.transits, **_run(params, cfg, args.seed)})
    res = []
    for name in (n for n in args.resolutions.split(",") if n):
        if name == base.name and speed and speed[0]["transits"] == base.pull.transits:
            res.append({"config": name, **speed[0]})  # the same run: reuse it
        else:
            res.append({"config": name, **_run(params, get_config(name), args.seed)})

    ref = speed[0]
    half = speed[1] if len(speed) > 1 else None
    figures = {
        "config": base.name,
        "seed": args.seed,
        "params": params,
        "speed": [{k: v for k, v in s.items() if k != "curve"} for s in speed],
        "resolution": [{k: v for k, v in s.items() if k != "curve"} for s in res],
        "F_max_change_at_half_speed": None if half is None else half["F_max"] / ref["F_max"] - 1,
    }
    if half is not None:
        figures["speed_converged"] = abs(figures["F_max_change_at_half_speed"]) < 0.02

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=110)
    for s in speed:
        axes[0].plot(s["curve"][:, 0], s["curve"][:, 1],
                     label=f"{s['transits']:g} transits, v = {s['speed_m_s']:.3g} m/s")
    axes[0].set(xlabel="grip displacement (mm)", ylabel="force (N)",
                title=f"{base.name}: pull speed")
    axes[0].legend(fontsize=8)
    x = [s["speed_m_s"] for s in speed]
    for k in RESPONSES:
        axes[1].plot(x, [s[k] / ref[k] for s in speed], "o-", label=k)
    axes[1].axhspan(0.98, 1.02, color="0.9", label="+-2 %")
    axes[1].set(xscale="log", xlabel="grip speed (m/s)", ylabel="response / response at v",
                title="responses vs speed")
    axes[1].legend(fontsize=8)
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
