"""Side-by-side benchmark of reference_dem against YADE on the same bonded packing (issue #2).

For each packing (``--cases``, the peers' ``packs/N<case>.spheres``) the script runs YADE's peer
script (``../shared/peers/yade_tensile.py``, ``yade -j1 -n -x``, one OpenMP thread) and our
engine one after the other, both pinned to one core (``--core``), on the very same spheres, grips,
parameters and time step, and prints one JSON line per case: both particle-steps/s, their ratio,
the load average before and after. For N2000 it then pulls the sample to rupture in both codes
(``--curve``), prints one JSON line per variant of our model with the two curves' peak force,
displacement at the peak, pre-peak stiffness and energy
(:func:`reference_dem.tensile.responses.curve_responses`) and their relative differences
(ours - YADE) / YADE, and writes the curves (CSV) and an overlay PNG to ``--out``.
Without a ``yade`` executable it says so in one line (stderr) and compares with the peer README's
one-thread table and ``yade_curve_N2000.csv`` instead.

Common set-up (both codes): spheres, radii and positions from the packing file, 2650 kg/m3, no
gravity; bonds between every pair with gap < 0.05 (r_i + r_j) (5301 at N2000), normal and
tangential bond stiffness NS = TS = 1e9 N/m3 per unit bond area, strengths NSL = TSL = 500 kPa;
contact modulus E = 40 MPa; grips = particles whose centre lies within 10 % of the centres' x span
from either end (YADE's rule; 181 and 197 at N2000), all their degrees of freedom prescribed; the
+x grip moves at 0.05 m/s from the first step, the other is fixed; force = minus the x-sum of the
forces on the moving grip's particles (tension > 0); one record every 100 steps; the pull stops
when the force stays below 5 % of its peak for 20 records after the peak, or at a grip travel of
a quarter of the centres' span. No damping in either code.

Time step: by default both use YADE's default, 0.5 x PWaveTimeStep = 0.5 r_min sqrt(rho/E)
(3.26e-6 s at N2000), passed to YADE as ``DT``. Our engine would pick 0.2 x min sqrt(m/k) =
1.22e-6 s (k the stiffest Walton-Braun unloading stiffness K_nl/eps^2); YADE's step is 0.54 of
min sqrt(m/k), so our run is built with ``dt_safety = 1`` (the refusal then only guards against
a step above sqrt(m/k)). ``--dt ours`` gives both codes our default step instead. The cost of one
step does not depend on dt (only the neighbour-list rebuild rate does); our N2000 curves hardly
do: with our own default step F_max moved by 0.04 % (own) and 0.2 % (matched), u_peak < 0.4 %.

What differs between the two models (read the comparison with these in mind):

1. Bond area. Ours (DESIGN.md, Potyondy-Cundall): r_b = r_i r_j/(r_i + r_j), A = pi r_b^2 -
   about r/2, so A ~ pi r^2/4. YADE's script: A = pi min(r_i, r_j)^2. With the same NS and NSL
   a YADE bond is about 3.5x stiffer and stronger in force (min(r)^2/r_b^2: mean 3.51, range
   2.79-4.00 over the 5301 bonds at N2000),
   so the sample's stiffness and peak force differ by about that factor while the bond
   elongation at failure, NSL/NS, and hence the displacement at the peak, is the same.
2. Moments. Ours has bending and twisting bond moments (K_n I, K_t J) and adds |M_t| r_b/I to the
   tensile stress and |M_n| r_b/J to the shear stress; YADE's script has none
   (``momentRotationLaw=False``), so no rolling or twisting resistance of a bond.
3. Failure. Ours breaks a bond when sigma > NSL or tau > TSL and removes it; a broken pair is then
   an ordinary contact. YADE checks tension (deletes the interaction) and shear
   (``fragile=True``: the pair stays a frictional contact but keeps the bond stiffness and rest
   length) separately.
4. Contacts. Ours: Walton-Braun hysteretic normal spring, K_nl = E d combined in series (E r for
   equal spheres, 4e4 N/m), unloading K_nl/eps^2 with eps = 0.5, friction mu_s 0.7 / mu_d 0.6,
   and the contact acts in parallel with a bond whenever a bonded pair overlaps (3271 of the 5301
   bonded pairs at N2000 overlap at t = 0, by up to 0.3 % of r_i + r_j, so their contact forces
   are unbalanced at the start and the sample rings). YADE: linear elastic normal spring
   2 E r_1 E r_2/(E r_1 + E r_2) (the same E r loading stiffness, no hysteresis), mu = 0.7, and a
   bond and its contact are one spring: a bonded pair has the bond stiffness only, in compression
   too, and starts stress-free (``unp`` = initial overlap).
5. Damping. Neither code damps (YADE NewtonIntegrator damping = 0, our local damping 0 and bond
   damping 0). YADE dissipates only by friction and bond failure; ours also by contact
   hysteresis, so post-peak ringing decays faster in ours.
6. Tangential bond deformation. Both are incremental; ours is taken at the bond centre and turned
   with the pair's mean spin (objective), YADE's ScGeom6D uses its own contact-point kinematics.

``--curve matched`` (default ``both``) therefore also pulls a *matched* variant of our engine
that removes differences 1-4 where our API allows it: per-bond NS, TS, NSL and TSL multiplied by
min(r_i, r_j)^2 / r_b^2 (so K A and the failure forces equal YADE's), moments off, restitution
1 (a linear elastic contact, no hysteresis) and mu_s = mu_d = 0.7. What remains: the contact in
parallel with overlapping bonds and its unbalanced initial overlaps, the combined mode choice,
the fate of shear-broken bonds, and the kinematics of item 6. The matched curve is a check of
the engine against YADE; the "own" curve is the comparison of the two models.

Speed: the throughput runs use our own model (with moments, more work per bond than YADE's)
and YADE's bench mode (``STEPS`` timed after ``WARMUP``; its figure excludes start-up and
Python recording). Ours is timed the same way around ``Simulation.step``. Each case takes
``--rounds`` rounds (default 3), YADE's run then ours, alternating; the line lists every round and
gives the medians of both codes' rates and of the rounds' own ratios (``ratio_ours_over_yade``),
the spread of those ratios and the ratio of the two bests. One round alone is not enough on this
shared host: in session 22 YADE ran 0.81 M particle-steps/s in one run and 1.07-1.21 M in the
next three, and the ratio moved 6.5-9.95x within minutes.

Run: ``python studies/benchmark_vs_yade.py [--cases 2000,8000] [--steps 2000] [--rounds 3]
[--curve both] [--out out/benchmark_vs_yade]``; the machine is shared, read every speed against
``load_avg``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from reference_dem import (
    BondParams,
    ContactParams,
    DEMError,
    Simulation,
    make_particles,
    read_packing,
)
from reference_dem.tensile.responses import curve_responses

PEERS = Path(__file__).resolve().parents[1].parent / "shared" / "peers"

RHO = 2650.0  # kg/m3
E = 40e6  # Pa, contact modulus
NS = TS = 1e9  # N/m3, bond stiffness per unit area
NSL = TSL = 500e3  # Pa, bond strengths
F_AC = 0.05  # bond activation gap / (r_i + r_j)
V_PULL = 0.05  # m/s, +x grip speed
GRIP = 0.1  # grip slab, fraction of the centres' x span (YADE's rule)
REC = 100  # steps between curve records (as yade_tensile.py)
STOPFRAC = 0.05  # pull ends when F < STOPFRAC F_peak for STOP_RECORDS records after the peak
STOP_RECORDS = 20
MU = 0.7  # YADE's friction coefficient (static = dynamic)
VARIANTS = ("own", "matched")


# ---------------------------------------------------------------------------------- set-up
def yade_default_dt(radius: np.ndarray) -> float:
    """YADE's default step, 0.5 x ``utils.PWaveTimeStep()`` = 0.5 min r / sqrt(E/rho), s."""
    return 0.5 * float(radius.min()) / math.sqrt(E / RHO)


def grips(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the left and right grip particles from the centres' x (yade_tensile.py's rule)."""
    x0, x1 = float(x.min()), float(x.max())
    span = x1 - x0
    return x < x0 + GRIP * span, x > x1 - GRIP * span


def build_ours(pack: Path, variant: str, dt: float | None) -> tuple[Simulation, np.ndarray]:
    """Our engine on ``pack``: the model of ``variant`` ("own" or "matched", see the module
    docstring), bonds activated, the right grip moving. Returns (simulation, right-grip mask)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant = {variant!r}; allowed: {', '.join(VARIANTS)}")
    pos, r, _ = read_packing(pack)
    left, right = grips(pos[:, 0])
    p = make_particles(pos, r, RHO, fixed=left | right)
    if variant == "own":
        contact = ContactParams(E=E)
        bond = BondParams(k_n=NS, k_t=TS, sigma_max=NSL, tau_max=TSL)
    else:
        contact = ContactParams(E=E, restitution=1.0, mu_s=MU, mu_d=MU)
        bond = BondParams(k_n=NS, k_t=TS, sigma_max=NSL, tau_max=TSL, moments=False)
    # a given dt is checked against sqrt(m/k) itself (dt_safety 1), see the module docstring
    sim = Simulation(p, contact=contact, bond=bond, dt=dt,
                     dt_safety=0.2 if dt is None else 1.0, threads=1)
    sim.activate_bonds(F_AC)
    if variant == "matched":
        b = sim.bonds()
        scale = np.minimum(r[b.i], r[b.j]) ** 2 / b.radius**2  # A_yade / A_ours per bond
        sim.bond_stiffness(k_n=NS * scale, k_t=TS * scale)
        sim.bond_limits(sigma_max=NSL * scale, tau_max=TSL * scale)
    sim.set_particle_velocity(np.flatnonzero(right), velocity=(V_PULL, 0.0, 0.0))
    return sim, right


def grip_force(sim: Simulation, right: np.ndarray) -> float:
    """Pull on the moving grip along +x, N (tension > 0), as yade_tensile.py's grip_force()."""
    return -float(sim.particle_forces()[right, 0].sum())


# ---------------------------------------------------------------------------------- YADE side
def find_yade() -> str | None:
    """Path of the ``yade`` (or ``yadedaily``) executable, or None."""
    return shutil.which("yade") or shutil.which("yadedaily")


def pin_prefix(core: int) -> list[str]:
    return [] if core < 0 or shutil.which("taskset") is None else ["taskset", "-c", str(core)]


def run_yade(yade: str, script: Path, core: int, timeout: float, **params) -> dict:
    """Run the peer script headless on one thread; return its JSON line as a dict.

    ``params`` are the script's KEY=VALUE words (e.g. N, PACK, STEPS, DT, MODE, CSV).
    """
    for k in ("STEPS", "WARMUP"):
        if k in params and int(params[k]) < 1:  # O.run(0) in YADE means "run for ever"
            raise ValueError(f"{k} = {params[k]!r}; YADE needs >= 1 (O.run(0) never returns)")
    words = [f"{k}={v}" for k, v in params.items()]
    cmd = pin_prefix(core) + [yade, "-j1", "-n", "-x", str(script), *words]
    with tempfile.TemporaryDirectory() as cwd:  # the script writes nothing else, but be safe
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=timeout,
                              env={**os.environ, "OMP_NUM_THREADS": "1"})
    for line in reversed(proc.stdout.splitlines()):
        if line.startswith('{"peer": "yade"'):
            return json.loads(line)
    tail = (proc.stderr or proc.stdout)[-2000:]
    raise RuntimeError(f"YADE ({' '.join(cmd)}) exited with {proc.returncode} and printed no "
                       f"result line; its output ends:\n{tail}")


def peer_table_rates(readme: Path) -> dict[int, float]:
    """One-thread YADE particle-steps/s by particle count, from the peer README's table."""
    rates = {}
    for line in readme.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 10 or not cells[0].startswith("YADE") or cells[2] != "OpenMP 1":
            continue
        rates[int(cells[1])] = float(cells[9])
    if not rates:
        raise ValueError(f"{readme}: no 'YADE ... | OpenMP 1 |' row with particle-steps/s found")
    return rates


def read_yade_curve(path: Path) -> tuple[np.ndarray, float | None]:
    """A yade_tensile.py curve CSV as an (n, 2) array (displacement mm, force N) and its dt (s,
    from the '# ... dt=' comment line, or None)."""
    path = Path(path)
    dt, names, rows = None, None, []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = re.search(r"\bdt=([0-9.eE+-]+)", s)
            dt = float(m.group(1)) if m else dt
            continue
        cells = s.split(",")
        if names is None:
            names = cells
            missing = [c for c in ("displacement_m", "force_N") if c not in names]
            if missing:
                raise ValueError(f"{path}:{lineno}: no column {missing[0]!r}; header is {s!r}")
            iu, jf = names.index("displacement_m"), names.index("force_N")
            continue
        try:
            rows.append((float(cells[iu]) * 1e3, float(cells[jf])))
        except (ValueError, IndexError) as err:
            raise ValueError(f"{path}:{lineno}: cannot read {s!r} ({err})") from None
    if not rows:
        raise ValueError(f"{path}: no data rows")
    return np.array(rows), dt


# ---------------------------------------------------------------------------------- our side
def bench_ours(pack: Path, steps: int, warmup: int, dt: float | None) -> dict:
    sim, right = build_ours(pack, "own", dt)
    sim.step(warmup)
    t0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = sim.particles.n
    return {"particles": n, "bonds": sim.n_bonds, "intact_bonds": int(sim.bonds().intact.sum()),
            "dt": sim.dt, "wall_s": wall, "cpu_s": cpu, "particle_steps_per_s": n * steps / wall,
            "grip_force_N": grip_force(sim, right)}


def pull_ours(pack: Path, variant: str, dt: float | None) -> dict:
    """Pull to rupture with yade_tensile.py's recording and stopping rules."""
    sim, right = build_ours(pack, variant, dt)
    x = sim.particles.positions[:, 0]
    max_disp = 0.25 * float(x.max() - x.min())
    rows, f_peak, d_peak, low, ended = [], 0.0, 0.0, 0, "max displacement"
    t0 = time.perf_counter()
    while True:
        try:
            sim.step(REC)
        except DEMError as err:  # e.g. a particle ejected after rupture
            ended = f"{type(err).__name__}: {err}"
            break
        d, f = V_PULL * sim.time, grip_force(sim, right)
        rows.append((d * 1e3, f))
        if f > f_peak:
            f_peak, d_peak = f, d
        low = low + 1 if (f_peak > 0 and f < STOPFRAC * f_peak and d > d_peak) else 0
        if low >= STOP_RECORDS:
            ended = "force below 5 % of the peak"
            break
        if d >= max_disp:
            break
    wall = time.perf_counter() - t0
    return {"curve": np.array(rows), "steps": sim.step_count, "wall_s": wall, "dt": sim.dt,
            "particle_steps_per_s": sim.particles.n * sim.step_count / wall,
            "intact_bonds": int(sim.bonds().intact.sum()), "bonds": sim.n_bonds, "ended": ended}


# ---------------------------------------------------------------------------------- comparison
def responses(curve: np.ndarray) -> dict:
    r = curve_responses(curve)
    return {"F_max_N": r.F_max, "u_peak_mm": r.u_peak, "stiffness_N_per_mm": r.stiffness,
            "energy_J": r.energy, "failed": r.failed, "notes": r.notes}


def relative_differences(ours: dict, yade: dict) -> dict:
    """(ours - yade) / yade for each numeric response both have."""
    out = {}
    for k in ("F_max_N", "u_peak_mm", "stiffness_N_per_mm", "energy_J"):
        a, b = ours[k], yade[k]
        out[k] = (a - b) / b if (b != 0 and math.isfinite(a) and math.isfinite(b)) else None
    return out


def plot_overlay(curves: dict, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    styles = {"YADE": dict(color="k", lw=1.6), "ours (own model)": dict(color="tab:red", lw=1.2),
              "ours (matched to YADE)": dict(color="tab:blue", lw=1.2, ls="--")}
    for name, c in curves.items():
        r = curve_responses(c)
        ax.plot(c[:, 0], c[:, 1], label=f"{name}: F_max {r.F_max:.2f} N at {r.u_peak:.2f} mm, "
                f"k {r.stiffness:.2f} N/mm", **styles.get(name, {}))
        ax.plot([r.u_peak], [r.F_max], "o", color=styles.get(name, {}).get("color", "g"), ms=4)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("grip displacement (mm)")
    ax.set_ylabel("grip force (N, tension > 0)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def write_curve(path: Path, curve: np.ndarray) -> None:
    np.savetxt(path, curve, delimiter=",", header="displacement_mm,force_N", comments="")


# ---------------------------------------------------------------------------------- driver
def parse_dt(text: str):
    """--dt value: "yade" (YADE's default step), "ours" (our engine's default) or seconds."""
    if text in ("yade", "ours"):
        return text
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"--dt {text!r}; allowed: yade, ours or a time > 0 (s)")
    return v


def resolve_dt(choice, pack: Path) -> float:
    _, r, _ = read_packing(pack)
    if choice == "yade":
        return yade_default_dt(r)
    if choice == "ours":
        return build_ours(pack, "own", None)[0].dt
    return float(choice)


def paired_rounds(rounds: list[dict]) -> dict:
    """Headline figures of alternating timed rounds (each {"yade": rate, "ours": rate}): the
    median of each code's rates, the median of the rounds' own ratios (a round's two runs are
    minutes apart at most, so a drift of the shared host moves both), the best of each and the
    spread of the ratios."""
    y = np.array([r["yade"] for r in rounds], dtype=float)
    o = np.array([r["ours"] for r in rounds], dtype=float)
    ratios = o / y
    return {"ours_particle_steps_per_s": float(np.median(o)),
            "yade_particle_steps_per_s": float(np.median(y)),
            "ratio_ours_over_yade": float(np.median(ratios)),
            "ratio_min": float(ratios.min()), "ratio_max": float(ratios.max()),
            "ours_best_particle_steps_per_s": float(o.max()),
            "yade_best_particle_steps_per_s": float(y.max()),
            "ratio_of_bests": float(o.max() / y.max())}


def speed_case(n: int, args, yade: str | None, table: dict | None) -> dict:
    """``args.rounds`` rounds of YADE's timed run then ours, alternating, on packing N<n>
    (without YADE, ours against the peer table's one-thread row); the headline figures are
    medians (:func:`paired_rounds`), every round is listed."""
    pack = args.peers / "packs" / f"N{n}.spheres"
    dt = resolve_dt(args.dt, pack)
    load0 = os.getloadavg()
    rounds, y_extra = [], {}
    for _ in range(args.rounds):
        if yade:
            y = run_yade(yade, args.peers / "yade_tensile.py", args.core, args.timeout, N=n,
                         PACK=pack, STEPS=args.steps, WARMUP=args.warmup, DT=repr(dt))
            y_rate, y_src = y["particle_steps_per_s"], "run"
            y_extra = {"yade_bonds": y["n_bonds_initial"], "yade_particles": y["n_particles"],
                       "yade_version": y["yade_version"], "yade_grip_force_N": y["grip_force_N"]}
        o = bench_ours(pack, args.steps, args.warmup, dt)
        if not yade:
            if o["particles"] not in table:
                raise ValueError(f"peer table has no one-thread YADE row for {o['particles']} "
                                 f"particles (rows: {sorted(table)})")
            y_rate, y_src = table[o["particles"]], "peer README table (dt 3.26e-6 s)"
        rounds.append({"yade": y_rate, "ours": o["particle_steps_per_s"],
                       "ratio": o["particle_steps_per_s"] / y_rate,
                       "load_avg": os.getloadavg()[0]})
    return {"case": f"N{n}", "particles": o["particles"], "bonds": o["bonds"],
            "steps": args.steps, "warmup": args.warmup, "dt": o["dt"], "core": args.core,
            **paired_rounds(rounds), "rounds": rounds, "ours_grip_force_N": o["grip_force_N"],
            "yade_source": y_src, **y_extra,
            "load_avg_before": load0[0], "load_avg_after": os.getloadavg()[0]}


def curve_case(args, yade: str | None) -> list[dict]:
    pack = args.peers / "packs" / "N2000.spheres"
    args.out.mkdir(parents=True, exist_ok=True)
    yade_info = {}
    if args.yade_curve is not None:
        y_curve, dt_file = read_yade_curve(args.yade_curve)
        y_src = f"file {args.yade_curve}"
        dt = dt_file if dt_file is not None else resolve_dt(args.dt, pack)
    elif yade:
        dt = resolve_dt(args.dt, pack)
        csv = args.out / "yade_curve_N2000.csv"
        t = time.perf_counter()
        y = run_yade(yade, args.peers / "yade_tensile.py", args.core, args.timeout, N=2000,
                     PACK=pack, MODE="curve", DT=repr(dt), CSV=csv.resolve())
        yade_info = {"yade_wall_s": y["wall_s"], "yade_steps": y["steps"],
                     "yade_particle_steps_per_s": y["particle_steps_per_s"],
                     "yade_process_s": time.perf_counter() - t,
                     "yade_intact_bonds_end": y["n_bonds"]}
        y_curve, _ = read_yade_curve(csv)
        y_src = "run"
    else:
        y_curve, dt = read_yade_curve(args.peers / "yade_curve_N2000.csv")
        y_src = "peer yade_curve_N2000.csv"
    y_resp = responses(y_curve)
    curves = {"YADE": y_curve}
    lines = []
    variants = VARIANTS if args.curve == "both" else (args.curve,)
    for v in variants:
        o = pull_ours(pack, v, dt)
        name = "ours (own model)" if v == "own" else "ours (matched to YADE)"
        curves[name] = o["curve"]
        write_curve(args.out / f"ours_{v}_curve_N2000.csv", o["curve"])
        o_resp = responses(o["curve"])
        lines.append({"case": "N2000 full pull", "variant": v, "dt": o["dt"],
                      "yade_source": y_src, "yade": y_resp, "ours": o_resp,
                      "rel_diff_ours_vs_yade": relative_differences(o_resp, y_resp),
                      "ours_steps": o["steps"], "ours_wall_s": o["wall_s"],
                      "ours_particle_steps_per_s": o["particle_steps_per_s"],
                      "ours_bonds_broken": o["bonds"] - o["intact_bonds"],
                      "ours_ended": o["ended"], **yade_info,
                      "load_avg": os.getloadavg()[0]})
    png = plot_overlay(curves, args.out / "overlay_N2000.png",
                       f"N2000 bonded bar pulled at {V_PULL} m/s, dt {dt:.3g} s; YADE: {y_src}")
    for line in lines:
        line["png"] = str(png)
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="2000", help="packings N<case>.spheres, comma-separated")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per speed case")
    ap.add_argument("--warmup", type=int, default=300, help="untimed steps before timing")
    ap.add_argument("--rounds", type=int, default=3,
                    help="timed rounds per case, YADE and ours alternating (medians reported)")
    ap.add_argument("--dt", type=parse_dt, default="yade", help="yade | ours | seconds")
    ap.add_argument("--curve", default="both", choices=("none", *VARIANTS, "both"),
                    help="full pull of N2000 with our model variant(s), 'none' to skip")
    ap.add_argument("--yade-curve", type=Path, default=None,
                    help="reuse this yade_tensile.py curve CSV instead of running YADE's pull")
    ap.add_argument("--core", type=int, default=0, help="pin both codes to this core (-1: no)")
    ap.add_argument("--peers", type=Path, default=PEERS, help="folder with yade_tensile.py, "
                    "README.md, packs/")
    ap.add_argument("--out", type=Path, default=Path("out/benchmark_vs_yade"))
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per YADE run")
    args = ap.parse_args(argv)
    try:
        cases = [int(v) for v in args.cases.split(",")]
    except ValueError:
        ap.error(f"--cases {args.cases!r}; need comma-separated integers such as 2000,8000")
    for n in cases:
        if not (args.peers / "packs" / f"N{n}.spheres").is_file():
            ap.error(f"--cases: no packing {args.peers / 'packs' / f'N{n}.spheres'}")
    # YADE's O.run(0) runs forever, so the peer script needs STEPS and WARMUP >= 1
    if args.steps < 1 or args.warmup < 1:
        ap.error(f"--steps {args.steps} / --warmup {args.warmup}; both must be >= 1 "
                 "(YADE's O.run(0) would never return)")
    if args.rounds < 1:
        ap.error(f"--rounds {args.rounds}; must be >= 1")
    if args.core >= 0:
        if args.core not in os.sched_getaffinity(0):
            ap.error(f"--core {args.core}; allowed: -1 or one of {sorted(os.sched_getaffinity(0))}")
        os.sched_setaffinity(0, {args.core})
    yade = find_yade()
    table = None
    if yade is None:
        print("yade is not installed (no 'yade' or 'yadedaily' on PATH): comparing with the peer "
              "README table and yade_curve_N2000.csv instead", file=sys.stderr, flush=True)
        table = peer_table_rates(args.peers / "README.md")
    for n in cases:
        print(json.dumps(speed_case(n, args, yade, table), default=str), flush=True)
    if args.curve != "none" and 2000 in cases:
        for line in curve_case(args, yade):
            print(json.dumps(line, default=str), flush=True)


if __name__ == "__main__":
    main()
