"""Which of the model's packings a diagnosis' DEM runs take: the check's (:func:`confirm_seeds`,
from a base drawn from the lab's own curves, :func:`lab_packing_base`), the refined runs' after
them (:func:`refine_seeds`) and the directed test's (:func:`directed_seeds`) -- never one of the
emulators' training packings (:data:`cohesion_sa.gap.library.TRAINING_SEEDS`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .library import TRAINING_SEEDS

CONFIRM_SPECIMENS = (6, 24)
"""Fewest and most specimens (packings) of the DEM check of one calibrated model
(:func:`confirm_seeds`)."""


CHECK_SEED_BASE = max(TRAINING_SEEDS) + 1
"""The first of the model's packings for a diagnosis' DEM runs (:data:`MODEL_PACKINGS`), past
the emulators' training packings :data:`cohesion_sa.gap.library.TRAINING_SEEDS`; the default base of
:func:`check_seeds` (a diagnosis takes its lab's, :func:`lab_packing_base`)."""


def check_seeds(m: int, base: int = CHECK_SEED_BASE) -> tuple[int, ...]:
    """The ``m`` packings of a DEM check: seeds ``base`` .. + m - 1 (a lab's base:
    :func:`lab_packing_base`), none of them a training packing of the emulators."""
    return tuple(range(int(base), int(base) + int(m)))


MODEL_PACKINGS = (CHECK_SEED_BASE, 100)
"""The model's packings for the DEM runs of a diagnosis: seeds 8 .. 99 (the quick preset's all
in git, data/packings; the synthetic cases' specimens start at 100, the blind check's at 1000).
Each lab takes a window of them from a base drawn from its own data (:func:`lab_packing_base`).

Up to session 32 every lab's runs took the same packings, 8 .. 27 at K = 5, and the mean of
twenty packings is off the model's by a sampling error every lab then shared: on the blind
check's effect-free labs the directed test's z's lay -0.85 to -0.92 along Weibull's, the weak
plane's and compliance's directions (8 labs with specimens of their own, set 2085; the halves
8-17 and 18-27 of the block differing by up to 1.3, docs/STATUS.md #6 session 32). Its sd is
sqrt((1/m) / (1/k + 1/m)) in z, 0.45 at k = 5, m = 20 -- inside each lab's test, which
allows for it, but one and the same for every lab of every user, so a blind check's labs were
not independent and each direction's power or false-alarm rate rode on one draw. A window
drawn per lab from 92 packings spreads it: over labs the offset left is the whole pool's,
sd ~0.23 (sqrt((1/92) / (1/5 + 1/92)))."""

MAX_DEM_SPECIMENS = (MODEL_PACKINGS[1] - MODEL_PACKINGS[0]) // 3
"""Most packings of a DEM check (``dem_specimens``): its three blocks (:func:`packing_window`)
fill the model's 92 packings at 30."""


def packing_window(m: int) -> int:
    """Packings a lab's DEM runs take from its base, the DEM check having ``m``: the check's,
    the refined runs' (and the second look's) after them, a detection's third block after
    those (3m), and the directed test's :data:`cohesion_sa.gap.directed.DIRECTED_PACKINGS`
    from the check's first."""
    from .directed import DIRECTED_PACKINGS

    return max(3 * int(m), DIRECTED_PACKINGS)


def last_packing_base(m: int) -> int:
    """The last base whose :func:`packing_window` fits :data:`MODEL_PACKINGS` (below the first
    when none fits: m over :data:`MAX_DEM_SPECIMENS`)."""
    return MODEL_PACKINGS[1] - packing_window(m)


def lab_packing_base(curves, m: int) -> int:
    """The first of a lab's packings (:data:`MODEL_PACKINGS`): drawn uniformly over the bases
    whose :func:`packing_window` fits the pool, seeded by a digest of the lab's curves
    (``curves``: replicate -> (n, 2) displacement, force, as :func:`cohesion_sa.gap.synth.
    read_lab_curves` gives them) -- so the same lab always takes the same packings (its
    diagnoses with and without a candidate share their runs) and different labs take windows
    spread over the pool (windows overlap, and at K = 5 two labs of 24 take the same one
    about four times)."""
    import hashlib

    lo, hi = MODEL_PACKINGS
    n = last_packing_base(m) - lo + 1
    if n < 1:
        raise ValueError(f"m = {m!r}: a window of {packing_window(m)} packings is longer than "
                         f"the model's {hi - lo} ({lo}..{hi - 1}); allowed: m up to "
                         f"{MAX_DEM_SPECIMENS}")
    digest = hashlib.sha256()
    for rep, c in curves.items():
        digest.update(str(rep).encode())
        digest.update(np.ascontiguousarray(c, dtype=float).tobytes())
    return lo + int.from_bytes(digest.digest()[:8], "little") % n


def _not_training(seeds, where: str) -> None:
    """A DEM check or refinement on one of the emulators' training packings is refused
    (:func:`confirm_seeds` says why)."""
    shared = sorted(set(seeds) & set(TRAINING_SEEDS))
    if shared:
        raise ValueError(f"{where}: seeds {shared} are training packings of the emulators "
                         f"(seeds {TRAINING_SEEDS[0]}..{TRAINING_SEEDS[-1]}); a DEM check "
                         f"needs others, e.g. check_seeds(m) from {CHECK_SEED_BASE}")


def confirm_seeds(k: int, base: int = CHECK_SEED_BASE) -> tuple[int, ...]:
    """Packings of the DEM check for a lab of ``k`` replicates: m = 2k seeds, at least 6 and at
    most 24 (:data:`CONFIRM_SPECIMENS`), from ``base`` on (:func:`check_seeds`; a diagnosis
    gives its lab's, :func:`lab_packing_base`).

    Each calibrated model is run on m specimens and their features averaged, as the lab
    averages its replicates. The check compares two means, so its statistic is
    rᵀ Σ⁻¹ r / (1/k + 1/m) (:func:`cohesion_sa.gap.calibrate.two_sample_p_value`): its power
    is set by the lab's k and the DEM's m together. Six specimens whatever the lab (the rule of
    sessions 3-10) gave a K = 20 lab's check 23 % of the statistic its own replicates allow
    (0.05 against 0.05 + 0.17) and vetoed real gaps the emulators had seen (blind checks of
    session 10: 5 of 48 effect cases, emulated p ≤ 0.009, DEM p 0.12-0.71); m = 2k keeps two
    thirds of it at any k below the cap (55 % at K = 20). The cap bounds the cost: 2 x 24
    runs are ~1.5 min of the quick preset and ~15 min of the standard one, inside the issue's
    30 minutes a diagnosis.

    None of the packings is one of the emulators' training packings
    (:data:`cohesion_sa.gap.library.TRAINING_SEEDS`). A packing's own arrangement moves every
    feature of a specimen (its part of the scatter the lab's replicates show), and the emulators'
    means carry the average of their eight training packings' offsets: a check run on those packings
    (the rule up to session 14, seeds 0 .. m - 1, so 8 of a five-replicate lab's 10 specimens)
    shares that average with the calibration it checks, and its runs agree with the emulated point
    more than independent specimens would, against the 1/k + 1/m scatter its statistic assumes.
    (Seen on the same eight effect-free labs of blind check 2046, K = 20: at the emulated
    calibration three had a check p below 0.05 on packings 0..23, five on 8..31; the refined runs of
    :func:`cohesion_sa.gap.dem_rules.dem_detection` kept every one "no gap", docs/STATUS.md #6
    session 15.)
    """
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"k = {k!r}: the lab's replicate count, an integer >= 1")
    lo, hi = CONFIRM_SPECIMENS
    return check_seeds(min(max(2 * int(k), lo), hi), base)


def refine_seeds(seeds, n: int | None = None) -> tuple[int, ...]:
    """Packings of the refined runs (:func:`cohesion_sa.gap.dem_check.refine`): ``n`` of them (None:
    as many as ``seeds``, the DEM check's), numbered on from the highest of ``seeds``, so that none
    is one the bias was measured on."""
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError("refine_seeds: no packings given to number on from")
    top = max(seeds) + 1
    return tuple(range(top, top + (len(seeds) if n is None else int(n))))


def directed_seeds(check_seeds: Sequence[int], packings: int | None = None) -> tuple:
    """The packings of the directed test: the DEM check's (``check_seeds``) and, up to
    ``packings`` (default :data:`cohesion_sa.gap.directed.DIRECTED_PACKINGS`), the ones after
    its last; never fewer than the check's."""
    from .directed import DIRECTED_PACKINGS

    check = tuple(int(s) for s in check_seeds)
    want = DIRECTED_PACKINGS if packings is None else packings
    if not (isinstance(want, int | np.integer) and want >= 2):
        raise ValueError(f"packings = {want!r}; allowed: an integer >= 2")
    extra = max(want - len(check), 0)
    return check + tuple(range(max(check) + 1, max(check) + 1 + int(extra)))
