"""Synthetic lab experiments: replicate tensile curves with one unmodelled effect (or none).

No open raw soil tensile data exist, so the gap diagnosis is developed and checked on curves
the DEM makes with one effect of :mod:`reference_dem.effects` switched on at a known magnitude,
plus the scatter a lab sees between replicates:

* **specimen scatter** -- every replicate is a different sample: replicate r uses packing seed
  ``seed + r`` (a different random packing, so a different bond network and strength), and the
  effect's own random draws (e.g. Weibull strengths) come from a stream seeded by that packing
  seed and ``seed`` (:func:`reference_dem.effects.run.effect_rng`);
* **measurement noise** (:class:`Noise`) -- per replicate a load-cell gain g_F ~ N(1, force_gain)
  and a displacement gain g_u ~ N(1, disp_gain) (calibration and specimen-length errors), and
  per record white noise: force e_F ~ N(0, (force_noise F_peak)^2) with F_peak the replicate's
  own peak, displacement e_u ~ N(0, disp_noise^2) in mm. Recorded:
  ``U = cummax(g_u u + e_u)`` (a rig's displacement reading is non-decreasing; where the noise
  would step it back the previous reading is kept) and ``F = g_F f + e_F``. The first record
  stays at (0, noise) -- the zero of the rig is set on the unloaded sample.

A case is written as a curve CSV (``displacement_mm,force_N,replicate``, the format of
:mod:`reference_dem.tensile.curves`, which is also what a user brings from the lab) and its
label -- effect, magnitude, parameters, configuration, seeds, noise -- in a JSON file of the same
name beside it (``CASE.csv`` and ``CASE.json``), so a diagnosis reads the curves without seeing
the answer.

Where each specimen broke is recorded too, as a lab notes it: the crack's unsigned distance from
the specimen's mid-length, mm (:func:`cohesion_sa.gap.features.fracture_offset` of the run's
``fracture_x_mm``), read with an error e ~ N(0, fracture_noise²) on the position (a rule on a
rough crack face), in a second file beside the curves, ``CASE.fractures.csv``
(``replicate,fracture_offset_mm``, one line per specimen; :func:`read_fractures`). A lab that
did not note it leaves the file out; the diagnosis then goes without that feature.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..space import PAPER_MIDDLE

NOISE_STREAM = 0x5A17
"""Fixed entropy word of the measurement-noise stream (independent of packings and effects)."""

FRACTURE_STREAM = 0xF7AC
"""Fixed entropy word of the fracture-reading noise (a stream of its own, so the curves' noise
is the same with or without it)."""

FRACTURE_HEADER = ("replicate", "fracture_offset_mm")

NO_EFFECT = "none"


@dataclass(frozen=True)
class Noise:
    """Measurement noise of the synthetic rig (see the module docstring); all >= 0.

    Parameters
    ----------
    force_noise : float
        White force noise SD as a fraction of the replicate's peak force (0.005: a load cell
        read to 0.5 % of the test's range).
    force_gain : float
        SD of the per-replicate load-cell gain (relative).
    disp_noise : float
        White displacement noise SD, mm (an LVDT / encoder read to a few micrometres).
    disp_gain : float
        SD of the per-replicate displacement gain (relative; gauge length, calibration).
    fracture_noise : float
        SD of the reading of a rupture's position, mm (a rule on a crack face that is rough at
        the grain scale).
    """

    force_noise: float = 0.005
    force_gain: float = 0.01
    disp_noise: float = 0.002
    disp_gain: float = 0.01
    fracture_noise: float = 1.0

    def __post_init__(self):
        for name, v in asdict(self).items():
            top = 10.0 if name == "fracture_noise" else 0.5
            if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v <= top):
                raise ValueError(f"Noise.{name} = {v!r}; allowed: a number in [0, {top:g}]"
                                 + (" mm" if name == "fracture_noise" else ""))


def add_noise(curve, noise: Noise, rng: np.random.Generator) -> np.ndarray:
    """One recorded replicate from a model curve ((n, 2) mm, N): gains, white noise, cummax."""
    c = np.asarray(curve, dtype=float)
    n = c.shape[0]
    g_f = 1.0 + noise.force_gain * rng.standard_normal()
    g_u = 1.0 + noise.disp_gain * rng.standard_normal()
    f_peak = float(np.max(np.abs(c[:, 1]))) if n else 0.0
    e_f = noise.force_noise * f_peak * rng.standard_normal(n)
    e_u = noise.disp_noise * rng.standard_normal(n)
    e_u[0] = 0.0
    u = np.maximum.accumulate(np.maximum(g_u * c[:, 0] + e_u, 0.0))
    return np.column_stack([u, g_f * c[:, 1] + e_f])


class SynthCase(NamedTuple):
    """A synthetic experiment: replicate curves and the label the diagnosis must not see."""

    curves: dict  # replicate id -> (n, 2) mm, N
    label: dict
    fractures: dict | None = None  # replicate id -> fracture offset, mm (None: not recorded)


Runner = Callable[[Mapping[str, float], str, int, Sequence], np.ndarray]
"""``runner(params, config, packing_seed, effects) -> (n, 2) curve`` (mm, N). A runner with a
``last_meta`` attribute (the meta of its last run, as :class:`DEMRunner`'s) also gives where the
specimen broke; one without it makes a case without fracture positions."""


class DEMRunner:
    """The default runner: the DEM tensile test with effects, reusing prepared samples.

    Effects that act after bonding share the baseline's prepared sample of the same seed
    (:func:`reference_dem.effects.run.preparation_key`); the last ``keep`` prepared samples are
    held in memory, so a study that loops over effects within a seed prepares each sample once.
    """

    def __init__(self, cache=None, keep: int = 2, effect_seed: int = 0):
        self.cache = cache
        self.keep = int(keep)
        self.effect_seed = int(effect_seed)
        self._prepared: dict[str, object] = {}
        self.last_meta: dict = {}

    def __call__(self, params, config, seed, effects):
        from reference_dem.effects.run import preparation_key, prepare_sample, pull_sample

        key = preparation_key(params, config, seed, effects)
        sample = self._prepared.get(key)
        if sample is None:
            sample = prepare_sample(params, config, seed, effects, cache=self.cache)
            self._prepared[key] = sample
            while len(self._prepared) > self.keep:
                self._prepared.pop(next(iter(self._prepared)))
        run = pull_sample(sample, effects, effect_seed=self.effect_seed, frames=False)
        self.last_meta = run.meta
        return run.curve


def default_runner() -> Runner:
    """The runner the command line uses (a fresh :class:`DEMRunner`; tests replace this)."""
    return DEMRunner()


def _effects(effect: str, magnitude: float, settings: Mapping | None):
    from reference_dem.effects import EFFECTS, make_effect

    if effect == NO_EFFECT:
        if magnitude != 0.0 or settings:
            raise ValueError(f"effect 'none' takes no magnitude or settings (magnitude = "
                             f"{magnitude!r}); name an effect: {', '.join(EFFECTS)}")
        return ()
    return (make_effect(effect, magnitude, **dict(settings or {})),)


def synth_case(effect: str = NO_EFFECT, magnitude: float = 0.0, *, replicates: int = 5,
               seed: int = 0, config: str = "quick", params: Mapping[str, float] | None = None,
               noise: Noise | None = None, settings: Mapping | None = None,
               runner: Runner | None = None,
               packing_seeds: Sequence[int] | None = None) -> SynthCase:
    """Make one synthetic case (see the module docstring).

    Parameters
    ----------
    effect : str
        An effect of :data:`reference_dem.effects.EFFECTS`, or ``"none"``.
    magnitude : float
        The effect's magnitude (its first parameter's value); 0 for ``"none"``.
    replicates : int
        Number of replicate specimens K (2..50).
    seed : int
        Case seed: replicate r uses packing seed ``seed + r``; the noise stream is seeded by
        ``seed`` and r.
    config : str
        Tensile preset (``quick``, ``standard``, ``fine``).
    params : mapping, optional
        YM (MPa), NS (N/m^3), NSL (kPa), TS (N/m^3), TSL (kPa); default Table 1's middle.
    noise : Noise, optional
    settings : mapping, optional
        Effect settings (e.g. ``{"position": 0.3}`` for a weak plane).
    runner : callable, optional
        ``runner(params, config, packing_seed, effects) -> curve``; default a :class:`DEMRunner`.
    packing_seeds : sequence of int, optional
        The replicates' packing seeds (distinct, one per replicate) instead of ``seed + r``, e.g.
        specimens drawn from a pool of packings already compacted; the noise stream stays
        seeded by ``seed``.
    """
    if not (isinstance(replicates, int | np.integer) and 2 <= replicates <= 50):
        raise ValueError(f"replicates = {replicates!r}; allowed: an integer from 2 to 50")
    if not (isinstance(seed, int | np.integer) and 0 <= seed < 2**31 - 100):
        raise ValueError(f"seed = {seed!r}; allowed: an integer from 0 to 2**31 - 101")
    if packing_seeds is None:
        packing_seeds = [int(seed) + r for r in range(int(replicates))]
    else:
        given = list(packing_seeds)
        if (len(given) != replicates or len(set(given)) != len(given)
                or not all(isinstance(k, int | np.integer) and not isinstance(k, bool)
                           and 0 <= k < 2**31 for k in given)):
            raise ValueError(f"packing_seeds = {given!r}; need {replicates} distinct integers "
                             "from 0 to 2**31 - 1, one per replicate")
        packing_seeds = [int(k) for k in given]
    try:
        magnitude = float(magnitude)
    except (TypeError, ValueError):
        raise ValueError(f"magnitude = {magnitude!r} is not a number") from None
    params = dict(PAPER_MIDDLE if params is None else params)
    noise = Noise() if noise is None else noise
    if not isinstance(noise, Noise):
        raise ValueError(f"noise is a {type(noise).__name__}; need a Noise")
    effects = _effects(effect, magnitude, settings)
    runner = DEMRunner() if runner is None else runner
    curves, seeds, fractures = {}, [], {}
    for r in range(int(replicates)):
        packing_seed = packing_seeds[r]
        model = np.asarray(runner(params, config, packing_seed, effects), dtype=float)
        rng = np.random.default_rng([NOISE_STREAM, int(seed), r])
        curves[f"R{r + 1}"] = add_noise(model, noise, rng)
        seeds.append(packing_seed)
        meta = getattr(runner, "last_meta", None)
        if fractures is not None and isinstance(meta, Mapping) and "fracture_x_mm" in meta:
            fractures[f"R{r + 1}"] = read_fracture(meta, noise, np.random.default_rng(
                [FRACTURE_STREAM, int(seed), r]))
        else:
            fractures = None
    label = {
        "effect": effect,
        "magnitude": magnitude,
        "parameter": effects[0].parameter_name if effects else None,
        "effect_settings": effects[0].settings() if effects else None,
        "params": params,
        "config": config,
        "seed": int(seed),
        "packing_seeds": seeds,
        "replicates": int(replicates),
        "noise": asdict(noise),
    }
    return SynthCase(curves, label, fractures)


def read_fracture(meta: Mapping, noise: Noise, rng: np.random.Generator) -> float:
    """A lab's reading of where a DEM specimen broke: the unsigned distance (mm) from its
    mid-length of the run's ``fracture_x_mm`` read with N(0, fracture_noise²) error; NaN for a
    run that recorded none."""
    from .features import run_fracture_offset

    length = meta.get("length_m")
    x = meta.get("fracture_x_mm")
    if x is None or length is None:
        return float("nan")
    return run_fracture_offset({"fracture_x_mm": float(x) + noise.fracture_noise
                                * rng.standard_normal(), "length_m": length})


def label_path(csv_path) -> Path:
    """The label file beside a case CSV: same name, ``.json``."""
    return Path(csv_path).with_suffix(".json")


def fractures_path(csv_path) -> Path:
    """The fracture-position file beside a lab CSV: ``NAME.fractures.csv``."""
    return Path(csv_path).with_suffix(".fractures.csv")


def write_case(path, case: SynthCase) -> tuple[Path, Path]:
    """Write ``CASE.csv`` (curves), ``CASE.json`` (label) and, when the case has them,
    ``CASE.fractures.csv`` (:func:`write_fractures`); returns the first two paths."""
    from reference_dem.tensile.curves import write_curves

    path = Path(path)
    if path.suffix.lower() != ".csv":
        raise ValueError(f"out = {str(path)!r}; the case file must end in .csv")
    csv = write_curves(path, case.curves)
    lab = label_path(path)
    lab.write_text(json.dumps(case.label, indent=2, sort_keys=True) + "\n")
    side = fractures_path(path)
    if case.fractures is not None:
        write_fractures(side, case.fractures)
    elif side.exists():
        side.unlink()  # a stale file from an earlier case would be read as this one's
    return csv, lab


def write_fractures(path, fractures: Mapping[str, float]) -> Path:
    """Write ``replicate,fracture_offset_mm`` lines (an empty value: not recorded)."""
    path = Path(path)
    lines = [",".join(FRACTURE_HEADER)]
    for rep, v in fractures.items():
        v = float(v)
        lines.append(f"{rep},{repr(v) if np.isfinite(v) else ''}")
    path.write_text("\n".join(lines) + "\n")
    return path


def read_fractures(path, replicates: Sequence[str] | None = None) -> dict[str, float]:
    """Fracture positions of a lab's specimens: ``{replicate: offset mm}`` from a CSV of
    ``replicate,fracture_offset_mm`` lines (the crack's unsigned distance from the specimen's
    mid-length; header optional, ``#`` lines ignored; an empty value: not recorded, NaN).

    With ``replicates`` (the curve file's ids), every one of them must have a line and no other
    may: a malformed line, a negative or non-numeric offset, a repeated or unknown replicate
    each raise an error naming the file and line.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"fracture file {str(path)!r} not found")
    out: dict[str, float] = {}
    header_seen = False
    for lineno, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{path}, line {lineno}"
        fields = [f.strip() for f in line.split(",")]
        if len(fields) != 2:
            raise ValueError(f"{where}: {len(fields)} fields; expected 2 "
                             f"({', '.join(FRACTURE_HEADER)}): {raw!r}")
        if not header_seen and not out and fields[0].lower() == "replicate":
            if not fields[1].lower().startswith("fracture_offset"):
                raise ValueError(f"{where}: second column {fields[1]!r} should be "
                                 "'fracture_offset_mm' (distance from mid-length, mm)")
            header_seen = True
            continue
        rep, text = fields
        if not rep:
            raise ValueError(f"{where}: empty replicate id in {raw!r}")
        if rep in out:
            raise ValueError(f"{where}: replicate {rep!r} appears twice")
        if replicates is not None and rep not in replicates:
            raise ValueError(f"{where}: replicate {rep!r} is not in the curve file (its "
                             f"replicates: {', '.join(replicates)})")
        if text == "":
            out[rep] = float("nan")
            continue
        try:
            v = float(text)
        except ValueError:
            raise ValueError(f"{where}: fracture_offset_mm = {text!r} is not a number") from None
        if not (np.isfinite(v) and v >= 0.0):
            raise ValueError(f"{where}: fracture_offset_mm = {text!r}; allowed: a distance "
                             ">= 0 mm from the specimen's mid-length (empty: not recorded)")
        out[rep] = v
    if not out:
        raise ValueError(f"{path}: no data lines")
    if replicates is not None:
        missing = [r for r in replicates if r not in out]
        if missing:
            raise ValueError(f"{path}: no line for replicate(s) {', '.join(missing)}; give one "
                             "for every replicate of the curve file (an empty value where it "
                             "was not recorded)")
        out = {r: out[r] for r in replicates}
    return out


def read_lab(path, fractures=None) -> tuple[dict[str, np.ndarray], dict[str, float] | None]:
    """(curves, fracture offsets) of a lab file: the curves by :func:`read_lab_curves`, the
    fracture positions from ``fractures`` (a path) or, when that is None, from
    ``NAME.fractures.csv`` beside the curves if it exists (None where there is none)."""
    curves = read_lab_curves(path)
    side = Path(fractures) if fractures is not None else fractures_path(path)
    if fractures is None and not side.is_file():
        return curves, None
    return curves, read_fractures(side, list(curves))


def read_lab_curves(path) -> dict[str, np.ndarray]:
    """Replicate curves of a lab (or synthetic) CSV; malformed lines are named by number.

    Needs at least two replicates, each with non-decreasing displacement (the diagnosis compares
    a model against the replicate scatter).
    """
    from reference_dem.tensile.curves import read_curves

    curves = read_curves(path)
    if len(curves) < 2:
        raise ValueError(f"{path}: {len(curves)} replicate curve(s); the gap diagnosis needs at "
                         "least 2 (a 'replicate' column)")
    for rep, c in curves.items():
        back = np.flatnonzero(np.diff(c[:, 0]) < 0)
        if back.size:
            raise ValueError(f"{path}: replicate {rep!r}: displacement decreases at its point "
                             f"{int(back[0]) + 2} ({c[back[0], 0]!r} -> {c[back[0] + 1, 0]!r} "
                             "mm); sort the records or remove the unloading part")
    return curves


def read_case(path) -> tuple[dict[str, np.ndarray], dict | None]:
    """(curves, label) of a case; the label is None when there is no JSON beside the CSV."""
    curves = read_lab_curves(path)
    lab = label_path(path)
    return curves, (json.loads(lab.read_text()) if lab.is_file() else None)
