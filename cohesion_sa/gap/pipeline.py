"""The diagnosis with the DEM: an emulator library trained on DEM runs, and its confirmation.

:func:`build_library` runs, for the baseline and for each candidate effect, a Latin hypercube of
DEM tensile tests over the calibration space (extended by the effect's magnitude) into the run
store, and fits one curve emulator (:class:`cohesion_sa.gap.emulators.SurrogateEmulator`) per
model. The library is saved once and reused for every lab file; its runs stay in the store, so a
rebuild recomputes nothing.

:func:`diagnose_lab` reads a lab file, calls :func:`cohesion_sa.gap.diagnose.diagnose` with the
library's emulators, then **confirms** the answer with full DEM runs: the baseline at its
calibrated parameters and the best candidate at its own. The gap before and after that the
report gives are those of the DEM runs, not of the emulators.

Calibration space. A tensile curve says little about the tangential bond parameters (the paper's
ANOVA and our sensitivity study: TS and TSL barely move F_max, energy or stiffness in tension), so
the diagnosis calibrates YM, NS and NSL over Table 1's ranges and holds TS and TSL at Table 1's
middle levels (:data:`CALIBRATED`). ``particle_size`` is not a default candidate: every value of
its magnitude is a new packing to compact, too costly for an emulator's training design; name it
with ``effects=`` to include it. Nor is ``rolling``: in tension the bonds, not the contacts,
carry the load, and mu_r = 0.2 moved F_max, energy and stiffness of the quick bar by < 0.4 %
(Table 1's middle levels, seed 0) -- a tensile curve cannot tell it from the baseline.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import designs
from ..execution import run_design
from ..space import PAPER_MIDDLE, ParameterSpace, paper_space
from ..store import open_store
from .band import Band
from .diagnose import Diagnosis, diagnose
from .emulators import SurrogateEmulator
from .locate import leave_one_out_thresholds, locate_gap

CALIBRATED = ("YM", "NS", "NSL")
"""Parameters the diagnosis calibrates; the others are held at Table 1's middle levels."""

DEFAULT_CANDIDATES = ("weibull", "weak_plane", "compliance", "viscosity", "residual")
"""Candidate effects tried when none are named (see the module docstring)."""

LIBRARY_VERSION = "2"


def calibration_space() -> ParameterSpace:
    """YM, NS, NSL over Table 1's ranges; TS, TSL fixed at the middle levels."""
    space = paper_space()
    fixed = {n: PAPER_MIDDLE[n] for n in space.names if n not in CALIBRATED}
    return ParameterSpace(tuple(space[n] for n in CALIBRATED), fixed=fixed)


def _model(config: str, effect: str | None):
    from reference_dem.effects.model import EffectTensileModel

    return EffectTensileModel(config, effects=(effect,) if effect else ())


def _space(effect: str | None) -> ParameterSpace:
    from reference_dem.effects.model import effect_space

    base = calibration_space()
    return effect_space(base, [effect]) if effect else base


@dataclass
class EmulatorLibrary:
    """Curve emulators of the baseline and of each candidate effect, trained on DEM runs."""

    config: str
    baseline: SurrogateEmulator
    candidates: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def save(self, path) -> Path:
        import joblib

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        joblib.dump({"version": LIBRARY_VERSION, "library": self}, path)
        return path

    @classmethod
    def load(cls, path) -> EmulatorLibrary:
        import joblib

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"emulator library {path} does not exist; build it with "
                                    "`cohesion-sa diagnose --build-library` or build_library()")
        doc = joblib.load(path)
        if not isinstance(doc, dict) or doc.get("version") != LIBRARY_VERSION:
            raise ValueError(f"{path} is not an emulator library of version {LIBRARY_VERSION}")
        return doc["library"]


def _train(config, effect, n, store, seed, run_opts) -> tuple[SurrogateEmulator, dict]:
    space = _space(effect)
    model = _model(config, effect)
    # a stable per-model design seed (str hash() is salted per process)
    offset = 0 if effect is None else zlib.crc32(effect.encode()) % 997 + 1
    design = designs.lhs(space, n, seed=seed + offset)
    frame = run_design(model, design, store, seeds=0, **run_opts)
    ok = frame[frame["status"] == "ok"]
    store = open_store(store)
    curves = [store.curve(k) for k in ok["key"]]
    keep = [i for i, c in enumerate(curves) if c is not None and len(c) >= 3]
    X = design.X[ok["point"].to_numpy()[keep]]
    emulator = SurrogateEmulator.fit(space, X, [curves[i] for i in keep], n_grid=96,
                                     random_state=seed)
    return emulator, {"runs": len(frame), "used": len(keep)}


def build_library(config: str = "quick", effects: Sequence[str] = DEFAULT_CANDIDATES, *,
                  n_baseline: int = 48, n_effect: int = 48, store="runs/gap_library",
                  seed: int = 0, workers: int | None = None, backend: str = "local",
                  progress: bool = True) -> EmulatorLibrary:
    """Run the training designs (reusing stored runs) and fit the emulators."""
    run_opts = {"backend": backend, "workers": workers, "progress": progress}
    base, meta = _train(config, None, n_baseline, store, seed, run_opts)
    cands, runs = {}, {"baseline": meta}
    for name in effects:
        cands[name], runs[name] = _train(config, name, n_effect, store, seed, run_opts)
    return EmulatorLibrary(config, base, cands, {"runs": runs, "seed": seed})


@dataclass(frozen=True)
class Confirmation:
    """DEM runs of the calibrated baseline and of the recalibrated best candidate."""

    baseline_curve: np.ndarray
    baseline_gap: object
    extended_curve: np.ndarray | None
    extended_gap: object | None

    @property
    def shrink(self) -> float:
        if self.extended_gap is None or self.baseline_gap.relative_rms <= 0:
            return 0.0
        return 1.0 - self.extended_gap.relative_rms / self.baseline_gap.relative_rms

    def to_dict(self) -> dict:
        return {"gap_before": self.baseline_gap.relative_rms,
                "gap_after": None if self.extended_gap is None
                else self.extended_gap.relative_rms,
                "shrink": self.shrink,
                "baseline": self.baseline_gap.to_dict(),
                "extended": None if self.extended_gap is None else self.extended_gap.to_dict()}


def confirm(diagnosis: Diagnosis, lab_curves: Mapping[str, np.ndarray], config: str, *,
            seed: int = 0) -> Confirmation:
    """Full DEM runs at the calibrated parameters: the gap before and after, by the DEM."""
    band = Band.from_curves(lab_curves, n_grid=200)
    thresholds = leave_one_out_thresholds(band)
    base = _model(config, None).evaluate(diagnosis.baseline.params, seed)
    base_gap = locate_gap(base.curve, band, thresholds)
    ext_curve = ext_gap = None
    if diagnosis.best is not None:
        best = next(c for c in diagnosis.candidates if c.name == diagnosis.best)
        ext = _model(config, diagnosis.best).evaluate(best.calibration.params, seed)
        ext_curve, ext_gap = ext.curve, locate_gap(ext.curve, band, thresholds)
    return Confirmation(base.curve, base_gap, ext_curve, ext_gap)


def overlay_plot(path, lab_curves, diagnosis: Diagnosis, confirmation: Confirmation | None):
    """Lab band (mean ± 2 SD and the replicates), baseline and extended model curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    band = Band.from_curves(lab_curves, n_grid=200)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for c in lab_curves.values():
        ax.plot(c[:, 0], c[:, 1], color="0.75", lw=0.7)
    m, s = band.mean, band.scatter
    ax.fill_between(band.grid, m - 2 * s, m + 2 * s, color="0.6", alpha=0.35,
                    label="lab mean ± 2 SD")
    ax.plot(band.grid, m, color="k", lw=1.5, label="lab mean")
    if confirmation is not None:
        ax.plot(*confirmation.baseline_curve.T, color="tab:red", lw=1.4,
                label=f"baseline DEM (gap {confirmation.baseline_gap.relative_rms:.0%})")
        if confirmation.extended_curve is not None:
            ax.plot(*confirmation.extended_curve.T, color="tab:blue", lw=1.4,
                    label=f"+ {diagnosis.best} DEM (gap "
                          f"{confirmation.extended_gap.relative_rms:.0%})")
    else:
        ax.plot(*diagnosis.baseline.curve.T, color="tab:red", lw=1.4, ls="--",
                label=f"baseline (emulated, gap {diagnosis.gap_before:.0%})")
        if diagnosis.best is not None:
            best = next(c for c in diagnosis.candidates if c.name == diagnosis.best)
            ax.plot(*best.calibration.curve.T, color="tab:blue", lw=1.4, ls="--",
                    label=f"+ {diagnosis.best} (emulated, gap {diagnosis.gap_after:.0%})")
    ax.set_xlabel("grip displacement (mm)")
    ax.set_ylabel("force (N)")
    ax.set_title(f"diagnosis: {diagnosis.verdict}" + (f" — {diagnosis.best}"
                                                       if diagnosis.best else ""))
    ax.legend(fontsize=8)
    ax.set_xlim(left=0)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def diagnose_lab(lab_path, library: EmulatorLibrary, *, effects: Sequence[str] | None = None,
                 confirm_runs: bool = True, seed: int = 0, out_dir=None) -> dict:
    """Diagnose one lab file with the library; optionally confirm by DEM; write the report."""
    from .synth import read_lab_curves

    curves = read_lab_curves(lab_path)
    names = list(library.candidates) if effects is None else list(effects)
    unknown = [n for n in names if n not in library.candidates]
    if unknown:
        raise ValueError(f"effects {', '.join(unknown)} are not in the emulator library; "
                         f"available: {', '.join(library.candidates)}")
    d = diagnose(curves, library.baseline, {n: library.candidates[n] for n in names}, seed=seed)
    conf = confirm(d, curves, library.config, seed=0) if confirm_runs else None
    result = {"lab": str(lab_path), "effects_tried": names, **d.to_dict()}
    if conf is not None:
        result["dem_confirmation"] = conf.to_dict()
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        result["overlay_png"] = str(overlay_plot(out / "overlay.png", curves, d, conf))
        (out / "diagnosis.json").write_text(json.dumps(result, indent=2, default=float))
    return result
