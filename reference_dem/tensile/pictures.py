"""PNG pictures of a tensile test (matplotlib, Agg backend).

* :func:`plot_curve` -- the force--displacement curve with its responses marked: the peak, the
  failure point, the stiffness fit over its window and the energy as a shaded area.
* :func:`plot_sample` -- the sample seen along z, before and after rupture (like the paper's
  Fig. 3): particles as grey discs, intact bonds as lines coloured by normal force (tension red,
  compression blue), broken bonds as crosses where they broke (tension black, shear orange), and
  below, the histogram of break positions along the bar, which shows the fracture line.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection, LineCollection  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402

from .frames import Frame  # noqa: E402
from .responses import STIFFNESS_WINDOW, curve_responses  # noqa: E402


def plot_curve(curve, path, *, title: str = "", others: dict | None = None, **rules) -> Path:
    """Write the force--displacement curve PNG.

    Parameters
    ----------
    curve : ndarray (n, 2)
        Displacement (mm), force (N).
    path : str or Path
        PNG file.
    title : str
    others : dict of str to ndarray, optional
        Further curves (e.g. lab replicates) drawn thin and grey under the main one.
    **rules
        Passed to :func:`curve_responses` (failure_fraction, stiffness_window, smooth).
    """
    curve = np.asarray(curve, dtype=float)
    r = curve_responses(curve, **rules)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for c in (others or {}).values():
        ax.plot(c[:, 0], c[:, 1], color="0.7", lw=0.8, label=None)
    u, f = curve[:, 0], curve[:, 1]
    upto = u <= r.u_failure
    ax.fill_between(u[upto], 0, f[upto], color="tab:blue", alpha=0.15,
                    label=f"energy {r.energy * 1e3:.3g} mJ")
    ax.plot(u, f, color="tab:blue", lw=1.2, label="grip force")
    ax.plot([r.u_peak], [r.F_max], "o", color="tab:red", label=f"F_max {r.F_max:.3g} N")
    if r.failed:
        ax.axvline(r.u_failure, color="0.4", ls=":", lw=1, label=f"failure {r.u_failure:.3g} mm")
    if np.isfinite(r.stiffness):
        lo, hi = rules.get("stiffness_window", STIFFNESS_WINDOW)
        pre = np.arange(len(u)) <= r.i_peak
        sel = pre & (f >= lo * r.F_max) & (f <= hi * r.F_max)
        us = u[sel]
        fit = np.polyfit(us, f[sel], 1)
        ux = np.array([us.min(), us.max()])
        ax.plot(ux, np.polyval(fit, ux), color="tab:green", lw=2.5, alpha=0.8,
                label=f"stiffness {r.stiffness:.3g} N/mm")
    ax.set_xlabel("grip displacement (mm)")
    ax.set_ylabel("force (N)")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_title(title or "tensile test")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _draw_frame(ax, frame: Frame, norm, cmap):
    # a central slice |z| < 2.5 mean radii: the whole depth projected is an unreadable blob
    half = 2.5 * float(np.mean(frame.radii))
    zc = np.median(frame.positions[:, 2])
    in_slice = np.abs(frame.positions[:, 2] - zc) < half
    pos_mm = frame.positions[in_slice] * 1e3
    d = 2 * frame.radii[in_slice] * 1e3
    ax.add_collection(EllipseCollection(d, d, np.zeros_like(d), units="xy",
                                        offsets=pos_mm[:, :2], offset_transform=ax.transData,
                                        facecolors="0.85", edgecolors="0.6", linewidths=0.3))
    seg = frame.bond_segments()[:, :, :2] * 1e3
    ok = frame.intact & in_slice[frame.bond_i]
    lines = LineCollection(seg[ok], cmap=cmap, norm=norm, linewidths=1.2)
    lines.set_array(frame.normal_force[ok])
    ax.add_collection(lines)
    for mode, color, name in ((1, "k", "broken: tension"), (2, "tab:orange", "broken: shear")):
        sel = (~frame.intact) & (frame.mode == mode)
        if sel.any():
            bp = frame.break_position[sel] * 1e3
            ax.plot(bp[:, 0], bp[:, 1], "x", color=color, ms=4, mew=1.2,
                    label=f"{name} ({int(sel.sum())})")
    for gx in frame.grip_x * 1e3:
        ax.axvline(gx, color="k", lw=2)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title(f"{frame.label}  (slice |z| < {half * 1e3:.2g} mm; all breaks)", fontsize=9)
    ax.set_ylabel("y (mm)")
    if (~frame.intact).any():
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    return lines


def plot_sample(frames: Sequence[Frame], path, *, title: str = "") -> Path:
    """Write the before/after picture of the sample (one panel per frame + break histogram)."""
    frames = list(frames)
    if not frames:
        raise ValueError("plot_sample needs at least one frame")
    forces = np.concatenate([f.normal_force[f.intact] for f in frames] + [np.zeros(1)])
    span = max(float(np.max(np.abs(forces))), 1e-12)
    norm = TwoSlopeNorm(vmin=-span, vcenter=0.0, vmax=span)
    cmap = plt.get_cmap("coolwarm")
    n = len(frames)
    fig, axes = plt.subplots(n + 1, 1, figsize=(7.5, 2.6 * n + 2.0), dpi=120,
                             gridspec_kw={"height_ratios": [3] * n + [1.4]})
    lines = None
    for ax, fr in zip(axes[:-1], frames, strict=True):
        lines = _draw_frame(ax, fr, norm, cmap)
    xlim = axes[0].get_xlim()
    for ax in axes[:-1]:
        ax.set_xlim(xlim)
    last = frames[-1]
    broken = ~last.intact
    ax = axes[-1]
    if broken.any():
        bx = last.break_position[broken, 0] * 1e3
        bins = np.linspace(*xlim, 41)
        modes = last.mode[broken]
        groups = [(bx[modes == m], c, nm) for m, c, nm in
                  ((1, "k", "tension"), (2, "tab:orange", "shear")) if (modes == m).any()]
        ax.hist([g[0] for g in groups], bins=bins, color=[g[1] for g in groups],
                label=[g[2] for g in groups], stacked=True, alpha=0.8)
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no broken bonds", transform=ax.transAxes, ha="center")
    ax.set_xlim(xlim)
    ax.set_xlabel("x along the bar (mm)")
    ax.set_ylabel("breaks")
    fig.colorbar(lines, ax=list(axes[:-1]), label="bond normal force (N), tension > 0",
                 shrink=0.8, pad=0.02)
    if title:
        fig.suptitle(title, fontsize=11)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
