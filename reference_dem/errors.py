"""Errors raised by the DEM engine and the integer flags its compiled kernels return.

Compiled code never raises: each kernel returns a bit set of :class:`Flag` values and the
Python layer (:func:`raise_for_flags`) turns them into the exceptions below.
"""

from __future__ import annotations

from enum import IntFlag


class DEMError(RuntimeError):
    """Base class of every error raised while a simulation runs."""


class NaNError(DEMError):
    """A position, velocity or force became NaN or infinite (usually a time step too large)."""


class LostParticleError(DEMError):
    """A particle left the simulation domain."""


class NeighbourOverflowError(DEMError):
    """The neighbour list could not be (re)built within its capacity."""


class UnstableError(DEMError):
    """A particle moved more than half the Verlet skin in one step."""


class Flag(IntFlag):
    """Bits returned by the compiled step kernel."""

    OK = 0
    NAN = 1
    LOST = 2
    OVERFLOW = 4
    REBUILD = 8  # internal: the Verlet list must be rebuilt before the next step
    TOO_FAST = 16


def raise_for_flags(flags: int, step: int, time: float, detail: str = "") -> None:
    """Raise the :class:`DEMError` matching ``flags`` (no-op for ``Flag.OK``/``REBUILD``)."""
    where = f" at step {step} (t = {time:.6g} s)"
    extra = f"; {detail}" if detail else ""
    if flags & Flag.NAN:
        raise NaNError(
            "NaN or infinite particle state" + where + extra
            + "; reduce dt (dt_safety) or check the input"
        )
    if flags & Flag.LOST:
        raise LostParticleError("a particle left the simulation domain" + where + extra)
    if flags & Flag.OVERFLOW:
        raise NeighbourOverflowError("neighbour list overflow" + where + extra)
    if flags & Flag.TOO_FAST:
        raise UnstableError(
            "a particle moved more than half the Verlet skin in one step" + where + extra
            + "; reduce dt or increase skin"
        )


class TimeStepError(ValueError):
    """A requested time step exceeds the critical one (bad input, hence a ValueError)."""
