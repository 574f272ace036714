"""Figures of a tracked flight, in the style of the thesis's chapter 5.

* ``track_energy.png``: the ground track coloured by energy rate, thermal centres and
  their 2-sigma position ellipses (from the filter's centre covariance at the end of
  each thermal), drift lines base -> top;
* ``altitude_time.png``: altitude over time, thermals shaded (Figures 5.1, 5.3);
* ``altitude_distance.png``: altitude over distance along the course (the path length
  of the track averaged over 60 s, so circles add no distance), where thermals stand as
  near-vertical columns (Figures 5.2, 5.4);
* ``track_summary.json``: the numbers behind them.

Speed (issue 18: ``track`` with figures under 1 s): the figures are plain
``matplotlib.figure.Figure`` objects rendered by Agg (no pyplot, no figure manager) with
fixed margins, so each PNG is drawn once (``bbox_inches="tight"`` draws it twice: once
to measure, once to save); the same content. What they draw is plain data
(:class:`FigureData`, made by :func:`figure_data`): ``thermaltrack track`` sends it to a
figure worker (report/background.py), which then imports neither the pipeline nor its
classes, only matplotlib. Measured in docs/flights.md ("Speed").
"""
from __future__ import annotations

import io
import os
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .io import write_atomic, write_json

if TYPE_CHECKING:
    from ..flightlog.tracking import TrackResult

__all__ = ["plot_track", "figure_data", "draw_figures", "FigureData", "ellipse_points", "course_distance_m"]


def course_distance_m(time_s: np.ndarray, east_m: np.ndarray, north_m: np.ndarray, window_s: float = 60.0) -> np.ndarray:
    """Distance along the course [m]: path length of the track averaged over ``window_s``.

    A centred moving average (applied twice) over about two circles collapses each
    circle onto its drift, so circling adds (almost) no distance and a climb stands as a column, as in
    Figures 5.2 and 5.4; straight legs keep their length.
    """
    t = np.asarray(time_s, float)
    lo = np.searchsorted(t, t - 0.5 * window_s)
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    cnt = hi - lo

    def box(x: np.ndarray) -> np.ndarray:
        c = np.concatenate([[0.0], np.cumsum(x)])
        return (c[hi] - c[lo]) / cnt

    # two passes of the box (a triangular window): a circle that does not fit the window
    # a whole number of times leaves a residual of sinc^2 (2 % of its radius) instead of
    # sinc (13 %), which would otherwise add its own path length turn after turn
    es = box(box(np.asarray(east_m, float)))
    ns = box(box(np.asarray(north_m, float)))
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(es), np.diff(ns)))])


def ellipse_points(cov2: tuple[float, float, float], n_sigma: float = 2.0, n: int = 72) -> tuple[np.ndarray, np.ndarray]:
    """Points (east, north offsets [m]) of the ``n_sigma`` ellipse of a 2x2 covariance (var_e, var_n, cov_en)."""
    ve, vn, c = cov2
    vals, vecs = np.linalg.eigh(np.array([[ve, c], [c, vn]]))
    a = np.linspace(0, 2 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)])
    pts = vecs @ (np.sqrt(np.maximum(vals, 0.0))[:, None] * circle) * n_sigma
    return pts[0], pts[1]


class ThermalMarks(NamedTuple):
    """What the figures draw of one thermal (its record's fields of these names)."""

    index: int
    start_s: float          #: [s] since the flight's start
    end_s: float            #: [s]
    east_m: float           #: centre, local ENU [m]
    north_m: float          #: [m]
    centre_cov_m2: tuple[float, float, float]  #: (var east, var north, cov east-north) [m^2]


@dataclass(frozen=True, eq=False)
class FigureData:
    """What the three figures and track_summary.json are made of: plain arrays and numbers
    (per telemetry sample ``[n]``, local ENU about the flight's home)."""

    source: str                      #: the log's file name (the titles)
    start_utc: datetime | None       #: the flight's first fix (the time axis' label)
    time_s: np.ndarray               #: [s] since the start
    east_m: np.ndarray               #: [m]
    north_m: np.ndarray              #: [m]
    alt_m: np.ndarray                #: altitude [m]
    w_hat_mps: np.ndarray            #: energy rate at each sample [m/s] (the track's colour)
    dist_m: np.ndarray               #: distance along the course [m] (:func:`course_distance_m`)
    thermals: tuple[ThermalMarks, ...]
    summary: dict[str, Any]          #: track_summary.json's document


def figure_data(result: TrackResult, *, w_hat_mps: np.ndarray | None = None,
                thermals: list | None = None) -> FigureData:
    """The figures' data of a tracked flight; ``thermals`` (default the filter's records)
    are the ones drawn, ``w_hat_mps`` the energy rate per telemetry sample (default the
    filter's, interpolated)."""
    tel = result.flight.telemetry
    w = np.asarray(w_hat_mps if w_hat_mps is not None else np.interp(tel.time_s, result.time_s, result.w_hat_mps))
    thermals = result.thermals if thermals is None else thermals
    dist_m = course_distance_m(tel.time_s, tel.east_m, tel.north_m)
    marks = tuple(ThermalMarks(th.index, th.start_s, th.end_s, th.east_m, th.north_m, th.centre_cov_m2)
                  for th in thermals)
    return FigureData(source=Path(tel.source).name, start_utc=result.flight.start_utc, time_s=tel.time_s,
                      east_m=tel.east_m, north_m=tel.north_m, alt_m=tel.alt_m, w_hat_mps=w, dist_m=dist_m,
                      thermals=marks, summary=_summary(result, thermals, dist_m))


def plot_track(result: TrackResult, out_dir: str | os.PathLike[str], *, w_hat_mps: np.ndarray | None = None,
               thermals: list | None = None, split: bool = False) -> dict[str, Path]:
    """The figures and summary; ``thermals`` (default the filter's records) are the ones
    drawn (:func:`figure_data`, then :func:`draw_figures`)."""
    return draw_figures(figure_data(result, w_hat_mps=w_hat_mps, thermals=thermals), out_dir, split=split)


def draw_figures(data: FigureData, out_dir: str | os.PathLike[str], *, split: bool = False) -> dict[str, Path]:
    """Write track_energy.png, altitude_time.png, altitude_distance.png and
    track_summary.json into ``out_dir``.

    ``split``: draw each altitude figure in a forked child of its own (report/background.py)
    while this process draws the track's (about 0.17, 0.1 and 0.1 CPU s: on two idle
    cores about 0.2 s instead of 0.28 with both altitude figures in one child), when
    :func:`~.background.available`; the same files either way."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    children: list = []
    if split:
        from . import background

        for name, draw in (("altitude_time", _plot_altitude_time), ("altitude_distance", _plot_altitude_distance)):
            if background.available():
                child = background.start_background(f"{name}.png", draw, data, out / f"{name}.png")
                if child is not None:
                    children.append((name, child))
    try:
        paths = {"track_energy": _plot_track_energy(data, out / "track_energy.png")}
        drawn = {name: child.result() for name, child in children}
        for name, draw in (("altitude_time", _plot_altitude_time), ("altitude_distance", _plot_altitude_distance)):
            paths[name] = drawn[name] if name in drawn else draw(data, out / f"{name}.png")
    finally:
        for _, child in children:
            child.close()
    return paths | {"summary": write_json(out / "track_summary.json", data.summary)}


def prepare_figures() -> None:
    """What drawing the figures first costs, paid ahead (a figure worker's setup while the
    flight is read and analysed: cli/track.py): matplotlib's modules. (Drawing a small
    figure as well, to load the font and start the canvas, cost as much the second time
    as the first: nothing one-off to take ahead, 0.06 CPU s on the figures' path.)"""
    from matplotlib.backends import backend_agg  # noqa: F401
    from matplotlib.collections import LineCollection  # noqa: F401
    from matplotlib.colors import Normalize  # noqa: F401
    from matplotlib.figure import Figure  # noqa: F401


def _figure(size_in: tuple[float, float], margins: dict[str, float]):
    """A figure and its axes, Agg-rendered, without pyplot; ``margins`` as subplots_adjust's."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size_in)
    fig.subplots_adjust(**margins)
    return fig, fig.add_subplot()


def _save(fig, path: Path) -> Path:
    """The PNG at 100 dpi, written atomically, drawn once (module docstring)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return write_atomic(path, buf.getvalue())


#: margins of the altitude figures (9 x 4 in): room for the axis labels and the title
_WIDE = {"left": 0.08, "right": 0.98, "bottom": 0.14, "top": 0.91}


def _plot_track_energy(data: FigureData, path: Path) -> Path:
    """The ground track coloured by energy rate, the centres and their 2-sigma ellipses."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    w, thermals = data.w_hat_mps, data.thermals
    e, n = data.east_m / 1000.0, data.north_m / 1000.0
    fig, ax = _figure((8, 7), {"left": 0.09, "right": 0.99, "bottom": 0.07, "top": 0.92})
    seg = np.stack([np.column_stack([e[:-1], n[:-1]]), np.column_stack([e[1:], n[1:]])], axis=1)
    wc = 0.5 * (w[:-1] + w[1:])
    lim = max(1.0, float(np.nanpercentile(np.abs(wc), 98))) if np.any(np.isfinite(wc)) else 1.0
    lc = LineCollection(seg, cmap="RdYlBu_r", norm=Normalize(-lim, lim), linewidths=1.2)
    lc.set_array(np.where(np.isfinite(wc), wc, 0.0))
    ax.add_collection(lc, autolim=False)  # the data limits are the box set below (it holds every fix)
    fig.colorbar(lc, ax=ax, label="energy rate w_hat [m/s]")
    for th in thermals:
        de, dn = ellipse_points(th.centre_cov_m2, 2.0)
        ax.plot((th.east_m + de) / 1000.0, (th.north_m + dn) / 1000.0, "k-", lw=0.8)
        ax.plot(th.east_m / 1000.0, th.north_m / 1000.0, "k+", ms=8)
        ax.annotate(f"T{th.index}", (th.east_m / 1000.0, th.north_m / 1000.0), fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    ax.update_datalim([(np.nanmin(e) - 0.5, np.nanmin(n) - 0.5), (np.nanmax(e) + 0.5, np.nanmax(n) + 0.5)])
    ax.margins(0.0)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")  # equal scale by the data's range: the axes fill their box
    ax.set_xlabel("east [km]")
    ax.set_ylabel("north [km]")
    ax.set_title(f"{data.source}\ntrack by energy rate; thermal centres (+) with 2-sigma ellipses")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def _plot_altitude_time(data: FigureData, path: Path) -> Path:
    """Altitude over time, thermals shaded (Figures 5.1, 5.3)."""
    fig, ax = _figure((9, 4), _WIDE)
    ax.plot(data.time_s / 3600.0, data.alt_m, "b-", lw=0.8, label="altitude")
    for k, th in enumerate(data.thermals):
        ax.axvspan(th.start_s / 3600.0, th.end_s / 3600.0, color="orange", alpha=0.35, lw=0,
                   label="thermal (tracked)" if k == 0 else None)
    start = data.start_utc
    ax.set_xlabel("time since start [h]" + (f" (start {start:%Y-%m-%d %H:%M} UTC)" if start else ""))
    ax.set_ylabel("altitude [m]")
    ax.set_title(f"{data.source}: altitude trace")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def _plot_altitude_distance(data: FigureData, path: Path) -> Path:
    """Altitude over distance along the course, thermals as columns (Figures 5.2, 5.4)."""
    dist = data.dist_m / 1000.0
    fig, ax = _figure((9, 4), _WIDE)
    ax.plot(dist, data.alt_m, "b-", lw=0.8)
    for th in data.thermals:
        m = (data.time_s >= th.start_s) & (data.time_s <= th.end_s)
        ax.plot(dist[m], data.alt_m[m], "-", color="orange", lw=1.6)
    ax.set_xlabel("distance along the course [km]")
    ax.set_ylabel("altitude [m]")
    ax.set_title(f"{data.source}: altitude over distance flown (thermals in orange)")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def _summary(result: TrackResult, thermals: list, dist_m: np.ndarray) -> dict:
    """The numbers behind the figures (track_summary.json)."""
    fl = result.flight
    tel = fl.telemetry
    return {
        "source": Path(tel.source).name, "n_samples": len(tel), "duration_s": tel.duration_s,
        "distance_km": float(dist_m[-1] / 1000.0) if dist_m.size else 0.0,
        "start_utc": fl.start_utc.isoformat() if fl.start_utc else None,
        "n_thermals": len(thermals), "preset": result.preset.name, "model": result.model,
        "wind": result.wind.origin, "wind_source": result.wind_source, "n_soft_resets": int(result.soft_reset.sum()),
        "thermals": [{"index": t.index, "start_s": t.start_s, "end_s": t.end_s, "east_m": t.east_m, "north_m": t.north_m,
                      "mean_climb_mps": t.mean_climb_mps, "height_gain_m": t.height_gain_m,
                      "centre_2sigma_major_m": 2.0 * t.sigma_m} for t in thermals],
    }
