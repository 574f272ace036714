"""Each thermal as a pilot would check it: its circles and the reported centre.

One panel per thermal, in the frame drifting with the air (where the circles of a
thermal carried by the wind stack up), centred on the circles' centroid: the track of
the climb coloured by energy rate, the circles' centroid (x) and one circle radius
about it (dotted: "the circled area"), the reported centre (+) with its 95 % ellipse (and, when it is bounded by the
circles, the data's own optimum outside them: a small magenta x),
and the forward filter's centre at the end of the climb (grey o) for comparison.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .io import save_figure

__all__ = ["plot_thermals"]


def plot_thermals(analysis, path: str | os.PathLike[str], *, max_panels: int = 12, title: str | None = None) -> Path:
    """Write the per-thermal figure of an :class:`~thermaltrack.flightlog.pipeline.Analysis`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..estimation.thermal_fit import ellipse_axes
    from ..flightlog.offline import ELLIPSE_PROBABILITY

    off = analysis.offline
    tel = analysis.flight.telemetry
    de, dn = analysis.result.wind.displacement(tel.time_s)
    ea, na = tel.east_m - de, tel.north_m - dn
    w = np.asarray(analysis.w_hat_mps, float)
    ths = off.thermals[:max_panels]
    cols = min(4, max(len(ths), 1))
    rows = max(1, math.ceil(len(ths) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.3 * rows), squeeze=False)
    sc = None
    for ax, th in zip(axes.flat, ths):
        tm = 0.5 * (th.start_s + th.end_s)
        dm = (float(np.interp(tm, tel.time_s, de)), float(np.interp(tm, tel.time_s, dn)))
        ce, cn = th.circle_east_m - dm[0], th.circle_north_m - dm[1]     # air frame
        m = (tel.time_s >= th.start_s) & (tel.time_s <= th.end_s)
        sc = ax.scatter(ea[m] - ce, na[m] - cn, c=w[m], s=4, cmap="RdYlBu_r", vmin=-3, vmax=3)
        ax.plot(ea[m] - ce, na[m] - cn, "-", color="0.6", lw=0.4, zorder=0)
        a = np.linspace(0, 2 * np.pi, 90)
        r = th.circle_radius_m
        ax.plot(r * np.cos(a), r * np.sin(a), ":", color="k", lw=0.8)
        ax.plot(0, 0, "kx", ms=7)
        fe, fn = th.east_m - dm[0] - ce, th.north_m - dm[1] - cn
        ve, vn, c = th.centre_cov_m2
        vals, vecs = np.linalg.eigh(np.array([[ve, c], [c, vn]]))
        k = math.sqrt(-2.0 * math.log1p(-ELLIPSE_PROBABILITY))
        pts = vecs @ (np.sqrt(np.maximum(vals, 0.0))[:, None] * np.stack([np.cos(a), np.sin(a)])) * k
        ax.plot(fe + pts[0], fn + pts[1], "m-", lw=1.2)
        ax.plot(fe, fn, "m+", ms=12, mew=2)
        ub = getattr(th.fit, "unbounded_centre_m", None)
        if th.fit.centre_status != "fitted" and ub is not None:   # the data's optimum, outside the circles
            ax.plot(ub[0] - ce, ub[1] - cn, "x", color="m", ms=6, mew=1)
        ax.plot(th.filtered_east_m - dm[0] - ce, th.filtered_north_m - dm[1] - cn, "o", mfc="none", mec="0.4", ms=7)
        lim = max(2.2 * r, float(np.max(np.abs(np.concatenate([ea[m] - ce, na[m] - cn])))) * 1.1,
                  abs(fe) + ellipse_axes([[ve, c], [c, vn]])[0])
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ws = f"W {th.strength_mps:.1f}" if th.strength_measured else f"W {th.strength_status}"
        rs = f"R {th.radius_m:.0f} m" if th.radius_measured else f"R {th.radius_status}"
        cs = "" if th.fit.centre_status == "fitted" else f"\ncentre {th.fit.centre_status} (data's optimum x)"
        ax.set_title(f"T{th.index}: {th.mean_climb_mps:.1f} m/s, {th.turns:.0f} turns\n{ws}, {rs}{cs}", fontsize=7)
    for ax in list(axes.flat)[len(ths):]:
        ax.axis("off")
    if sc is not None:
        fig.colorbar(sc, ax=axes, shrink=0.6, label="energy rate [m/s]")
    fig.suptitle(title or (f"{Path(tel.source).name}: circles (air-mass frame, m from their centroid x), "
                           f"centre + with its {ELLIPSE_PROBABILITY:.0%} ellipse, filter o"), fontsize=9)
    return save_figure(fig, Path(path))
