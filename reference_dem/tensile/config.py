"""Configuration of the tensile test: sample geometry, sizes, preparation and pull.

Frozen dataclasses, validated once at construction; every error names the field, its value and
what is allowed. User-facing units are mm, kPa, MPa (as in the paper); the preparation and test
code converts to SI.

Presets (see :data:`CONFIGS`) -- one sample geometry, three resolutions, so quick / standard /
fine is a clean resolution series:

quick
    20 x 20 x 50 mm waisted bar, mean radius 1.8 mm (~450 particles): tests.
standard
    the same bar, mean radius 1.0 mm (the paper's grain scale, ~2,500 particles): studies.
fine
    the same bar, mean radius 0.7 mm (~7,000 particles): resolution checks.

Why 20 x 20 mm: a bond of radius r_b = r_i r_j / (r_i + r_j) ~ r/2 carries NSL A_b ~ 0.4 N at
NSL = 500 kPa and r = 1 mm; about 0.4 bonds cross each mm^2 of a section of this packing, and
the bar's nominal strength comes out at some tens of kPa, so an 11 x 20 mm waist carries F_max of
order 10--20 N at Table 1's middle levels (a 15 x 20 mm waist gave 24.7 N on the standard
preset; studies/convergence_tensile.py prints the current values).
Strength per area is resolution-independent to first order (bonds per area ~ 1/r^2, bond area ~
r^2), while bond stiffness per length scales with r, so stiffness and energy depend on
resolution (the paper's own suspicion about its energy).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

SHAPES = ("prism", "waisted", "notched")
DISTRIBUTIONS = ("uniform",)


def _positive(owner: str, **values) -> None:
    for name, v in values.items():
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{owner}.{name} = {v!r}; allowed: a finite number > 0")


def _fraction(owner: str, lo_open: bool, hi_open: bool, **values) -> None:
    for name, v in values.items():
        ok = isinstance(v, int | float) and math.isfinite(v)
        ok = ok and (v > 0 if lo_open else v >= 0) and (v < 1 if hi_open else v <= 1)
        if not ok:
            rng = f"{'(' if lo_open else '['}0, 1{')' if hi_open else ']'}"
            raise ValueError(f"{owner}.{name} = {v!r}; allowed: a number in {rng}")


@dataclass(frozen=True)
class Geometry:
    """Sample geometry (mm). The bar's axis is x, grips at x = 0 and x = length.

    Parameters
    ----------
    length, width, height : float
        Mould interior (mm): length along the pull (x), width (y), height (z).
    shape : {"prism", "waisted", "notched"}
        ``waisted``: the width narrows smoothly (a cosine profile over the middle
        ``waist_length`` fraction of the length) to ``waist`` times the full width, so the bar
        breaks away from the grips. ``notched``: two opposite V notches at mid-length, each
        ``notch_depth`` times the width deep, with a 90 degree opening.
    waist : float
        Narrowest width / full width for ``waisted``, in (0, 1).
    waist_length : float
        Fraction of the length over which the width varies, in (0, 1].
    notch_depth : float
        Notch depth / width for ``notched``, in (0, 0.5).
    """

    length: float = 50.0
    width: float = 20.0
    height: float = 20.0
    shape: str = "waisted"
    waist: float = 0.55
    waist_length: float = 0.6
    notch_depth: float = 0.15

    def __post_init__(self):
        _positive("Geometry", length=self.length, width=self.width, height=self.height)
        if self.shape not in SHAPES:
            raise ValueError(f"Geometry.shape = {self.shape!r}; allowed: {', '.join(SHAPES)}")
        _fraction("Geometry", True, True, waist=self.waist)
        _fraction("Geometry", True, False, waist_length=self.waist_length)
        if not (isinstance(self.notch_depth, int | float) and 0 < self.notch_depth < 0.5):
            raise ValueError(
                f"Geometry.notch_depth = {self.notch_depth!r}; allowed: 0 < value < 0.5"
            )
        if self.length < 1.5 * max(self.width, self.height) and self.shape != "prism":
            raise ValueError(
                f"Geometry.length = {self.length!r} mm is too short for a {self.shape} bar of "
                f"section {self.width} x {self.height} mm; need length >= 1.5 x the larger side"
            )

    def half_width(self, x):
        """Half-width (mm) of the sample at axial position(s) ``x`` (mm), before any notch."""
        import numpy as np

        x = np.asarray(x, dtype=float)
        w = np.full_like(x, 0.5 * self.width)
        if self.shape == "waisted":
            span = self.waist_length * self.length
            s = (x - 0.5 * self.length) / (0.5 * span)  # -1..1 over the varying part
            inside = np.abs(s) < 1
            narrowing = 0.5 * (1 + np.cos(np.pi * s))  # 1 at the centre, 0 at the ends
            w = np.where(inside, 0.5 * self.width * (1 - (1 - self.waist) * narrowing), w)
        return w

    def min_section(self) -> float:
        """Smallest nominal cross-section (mm^2)."""
        if self.shape == "waisted":
            return self.waist * self.width * self.height
        if self.shape == "notched":
            return (1 - 2 * self.notch_depth) * self.width * self.height
        return self.width * self.height


@dataclass(frozen=True)
class Sizes:
    """Particle size distribution.

    Parameters
    ----------
    mean_radius : float
        Mean radius (mm).
    spread : float
        Relative half-width: radii uniform in ``mean (1 +- spread)``; in [0, 1).
    distribution : {"uniform"}
    """

    mean_radius: float = 1.0
    spread: float = 0.2
    distribution: str = "uniform"

    def __post_init__(self):
        _positive("Sizes", mean_radius=self.mean_radius)
        _fraction("Sizes", False, True, spread=self.spread)
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(
                f"Sizes.distribution = {self.distribution!r}; allowed: {', '.join(DISTRIBUTIONS)}"
            )

    @property
    def r_min(self) -> float:
        return self.mean_radius * (1 - self.spread)

    @property
    def r_max(self) -> float:
        return self.mean_radius * (1 + self.spread)

    def mean_volume(self) -> float:
        """Mean sphere volume (mm^3) of the uniform radius distribution."""
        a, b = self.r_min, self.r_max
        if b == a:
            return 4 / 3 * math.pi * a**3
        return 4 / 3 * math.pi * (b**4 - a**4) / (4 * (b - a))


@dataclass(frozen=True)
class Preparation:
    """Sample preparation: generation, compaction to a prestress, bonding, release.

    Parameters
    ----------
    prestress : float
        Axial compaction stress (kPa) reached by the grip pistons; bonds form under it.
    f_ac : float
        Bond activation distance factor: pairs with gap < f_ac (r_i + r_j) bond; in (0, 1).
    density : float
        Particle density (kg/m^3).
    generation_fraction : float
        Solid fraction of the loose random packing before compaction, in (0, 0.35].
    target_fraction : float
        Expected solid fraction after compaction; fixes the particle count so that the compacted
        sample is about ``Geometry.length`` long; in (0, 0.74).
    reference_modulus : float
        Young's modulus (MPa) used to compact the cached packing (see :mod:`.preparation`).
    damping : float
        Local (Cundall) damping during preparation, in [0, 1).
    dt_safety : float
        Time-step factor C of the run's own stages (re-equilibration at the run's modulus,
        bonding, release and the pull), Δt = C·min sqrt(m/k), in (0, 1]. The cached compaction
        keeps the engine's default 0.2 (no packing file depends on this). 0.5, 2.5x the
        engine's default: on the quick preset at four corners of Table 1's box (middle, all
        stiff and strong, soft bonds on stiff contacts, soft contacts with stiff bonds) the
        pull stays stable up to C = 1; from C = 0.2 to 0.5 F_max, energy and stiffness move no
        more than they do when C changes by 0.1 % (the brittle rupture's own sensitivity: F_max
        +-1 %, energy +-5 % in the shear-weak corner), and the energy books close within 0.5 %
        of the grip work (0.17 / 0.36 / 0.46 / 0.57 / 2.6 % at C = 0.2 / 0.4 / 0.5 / 0.6 / 1.0
        in the stiff corner). The standard preset at the middle levels: F_max 17.40 / 17.57 /
        17.62 N and stiffness 3.269 / 3.267 / 3.266 N/mm at C = 0.2 / 0.4 / 0.5 (17.57 N at
        0.2002: the same +-1 %). studies/convergence_tensile.py repeats the check over seeds.
    """

    prestress: float = 20.0
    f_ac: float = 0.05
    density: float = 2650.0
    generation_fraction: float = 0.3
    target_fraction: float = 0.6
    reference_modulus: float = 40.0
    damping: float = 0.7
    dt_safety: float = 0.5

    def __post_init__(self):
        _positive("Preparation", prestress=self.prestress, density=self.density,
                  reference_modulus=self.reference_modulus)
        _fraction("Preparation", True, True, f_ac=self.f_ac, damping=self.damping)
        _fraction("Preparation", True, False, dt_safety=self.dt_safety)
        if not (0 < self.generation_fraction <= 0.35):
            raise ValueError(f"Preparation.generation_fraction = {self.generation_fraction!r}; "
                             "allowed: 0 < value <= 0.35 (random sequential addition)")
        if not (self.generation_fraction < self.target_fraction < 0.74):
            raise ValueError(f"Preparation.target_fraction = {self.target_fraction!r}; allowed: "
                             f"generation_fraction ({self.generation_fraction}) < value < 0.74")


@dataclass(frozen=True)
class Pull:
    """The pull: speed rule, recording and stopping.

    The grip speed is set per run so that loading to the estimated failure strain lasts
    ``transits`` elastic wave transits of the bar (quasi-static when many), see
    :func:`reference_dem.tensile.test.pull_speed`.

    Parameters
    ----------
    transits : float
        Loading time to the estimated failure strain, in wave transit times of the bar (> 0).
    ramp : float
        The grip accelerates linearly to its speed over this many transit times (>= 0), so
        the start sends no shock down the bar.
    damping : float
        Local (Cundall) damping during the pull, in [0, 1).
    points : int
        Recorded points up to the estimated failure displacement (>= 20).
    stop_fraction : float
        The run stops once the force stays below this fraction of the peak (after the peak)
        for ``stop_points`` records; in (0, 1).
    stop_points : int
        Consecutive records below ``stop_fraction * F_max`` that end the run (>= 1). The default
        1 is a testing machine's break detection: the test ends as the force has dropped, before
        the recoil of the broken halves swings the grip force
        negative -- after a brittle rupture of soft bonds to 1.5 x -F_max within ten steps of
        passing zero (seen at NS 3e8, NSL 650 kPa), a dynamic transient that no lab record of a
        quasi-static test contains, because there it is over within one sample.
    detect_from : float
        The break detection is armed once the grip has travelled this fraction of the estimated
        failure displacement, in (0, 1): before that the force is the noise of a released,
        unloaded sample, whose first wiggle would otherwise count as a peak and the next as a
        rupture (a lab machine arms its break detection above a load threshold likewise).
    drop_fraction, drop_refine : float, int
        Once the force is below ``drop_fraction`` x the peak so far (after it), the force is
        recorded ``drop_refine`` times as often, until it recovers: a brittle drop lasts about
        one wave transit, a few records at the loading rate, and the break detection
        (``stop_points``) must see the force pass ``stop_fraction`` x F_max on its way down, not
        land on the recoil after it. drop_fraction in (0, 1), drop_refine an integer >= 1.
    max_strain : float
        Hard stop: grip travel / length, in units of the estimated failure strain (> 1) ...
    max_travel : float
        ... but at most this grip travel / length (> 0), so that soft, strong bonds are not
        stretched without end; such a run ends as "max_strain" and its curve is flagged unbroken.
    """

    transits: float = 80.0
    ramp: float = 2.0
    damping: float = 0.1
    points: int = 400
    stop_fraction: float = 0.1
    stop_points: int = 1
    detect_from: float = 0.1
    drop_fraction: float = 0.8
    drop_refine: int = 16
    max_strain: float = 4.0
    max_travel: float = 1.0

    def __post_init__(self):
        _positive("Pull", transits=self.transits)
        if not (isinstance(self.ramp, int | float) and math.isfinite(self.ramp) and self.ramp >= 0):
            raise ValueError(f"Pull.ramp = {self.ramp!r}; allowed: a finite number >= 0")
        _fraction("Pull", False, True, damping=self.damping)
        _fraction("Pull", True, True, drop_fraction=self.drop_fraction,
                  detect_from=self.detect_from)
        if not (isinstance(self.drop_refine, int) and self.drop_refine >= 1):
            raise ValueError(f"Pull.drop_refine = {self.drop_refine!r}; allowed: an integer >= 1")
        _fraction("Pull", True, True, stop_fraction=self.stop_fraction)
        if not (isinstance(self.points, int) and self.points >= 20):
            raise ValueError(f"Pull.points = {self.points!r}; allowed: an integer >= 20")
        if not (isinstance(self.stop_points, int) and self.stop_points >= 1):
            raise ValueError(f"Pull.stop_points = {self.stop_points!r}; allowed: an integer >= 1")
        _positive("Pull", max_travel=self.max_travel)
        if not (isinstance(self.max_strain, int | float) and self.max_strain > 1):
            raise ValueError(f"Pull.max_strain = {self.max_strain!r}; allowed: a number > 1")


@dataclass(frozen=True)
class TensileConfig:
    """A complete tensile-test configuration (everything but the micro-parameters and seed)."""

    name: str = "standard"
    geometry: Geometry = field(default_factory=Geometry)
    sizes: Sizes = field(default_factory=Sizes)
    preparation: Preparation = field(default_factory=Preparation)
    pull: Pull = field(default_factory=Pull)

    def __post_init__(self):
        for fname, cls in (("geometry", Geometry), ("sizes", Sizes),
                           ("preparation", Preparation), ("pull", Pull)):
            if not isinstance(getattr(self, fname), cls):
                raise ValueError(f"TensileConfig.{fname} must be a {cls.__name__}, "
                                 f"got {type(getattr(self, fname)).__name__}")
        g, s = self.geometry, self.sizes
        across = min(g.width * (g.waist if g.shape == "waisted" else 1), g.height)
        if across < 4 * s.r_max:
            raise ValueError(
                f"geometry {g.width} x {g.height} mm (narrowest {across:g} mm) is too thin for "
                f"particles of radius up to {s.r_max:g} mm; need at least 2 diameters across"
            )

    def replace(self, **changes) -> TensileConfig:
        """A copy with top-level fields or ``section__field`` entries changed."""
        top = {}
        nested: dict[str, dict] = {}
        for k, v in changes.items():
            if "__" in k:
                sec, f = k.split("__", 1)
                nested.setdefault(sec, {})[f] = v
            else:
                top[k] = v
        for sec, fields in nested.items():
            if not hasattr(self, sec) or sec == "name":
                raise ValueError(f"TensileConfig has no section {sec!r}")
            top[sec] = dataclasses.replace(getattr(self, sec), **fields)
        return dataclasses.replace(self, **top)

    def to_dict(self) -> dict:
        """JSON-able description (part of every store key through the model's config())."""
        return dataclasses.asdict(self)

    def expected_particles(self) -> int:
        """Particles in the prism mould at ``target_fraction`` (before carving)."""
        g = self.geometry
        vol = g.length * g.width * g.height
        return max(1, round(self.preparation.target_fraction * vol / self.sizes.mean_volume()))


CONFIGS = {
    # quick loads in 40 transits, not 80: at Table 1's middle levels F_max differs by 1.3 % from
    # 80 transits (16.08 vs 15.87 N) and the run is 1.6x faster -- the quick preset is for tests
    # and the main job's demonstration; studies use standard (converged: 80 vs 160 transits
    # change F_max by 0.2 %, studies/convergence_tensile.py).
    "quick": TensileConfig(name="quick", sizes=Sizes(mean_radius=1.8), pull=Pull(transits=40.0)),
    "standard": TensileConfig(name="standard", sizes=Sizes(mean_radius=1.0)),
    "fine": TensileConfig(name="fine", sizes=Sizes(mean_radius=0.7)),
}


def get_config(config: str | TensileConfig) -> TensileConfig:
    """A preset by name, or the given configuration."""
    if isinstance(config, TensileConfig):
        return config
    try:
        return CONFIGS[config]
    except (KeyError, TypeError):
        raise ValueError(f"config = {config!r}; allowed: {', '.join(CONFIGS)} "
                         "or a TensileConfig") from None
