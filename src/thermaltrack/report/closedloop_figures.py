"""Figures and summary of a closed-loop run, in the style of thesis Figures 4.7-4.17.

- ``energy_rate_track.png`` (Figure 4.7): the flown track coloured by the energy rate
  w_hat the filter received, with the nominal route and the thermals;
- ``overview.png`` (Figures 4.8, 4.13): nominal route, flown track with soaring on and off,
  the estimated thermal position while soaring, the true thermals;
- ``altitude.png`` (Figures 4.9, 4.17): height above ground over time, soaring on/off;
- ``thermal_<k>.png`` (Figures 4.10-4.12, 4.14-4.16): for each soared thermal, the
  aircraft's distance to it and the estimation error over its soaring episode;
- ``summary.json``: :meth:`ClosedLoopResult.summary` (per-thermal time to converge,
  converged error, height gained; the definition of "converged"); ``history.csv``: run 0
  sample by sample.

All of run 0 (the first seed); the summary covers every seed. Files are written atomically.
"""
from __future__ import annotations

import io
import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..estimation.contract import ThermalEstimate
from ..sim.closedloop import ClosedLoopResult
from .io import save_figure, write_atomic, write_json

__all__ = ["ClosedLoopReport", "write_closedloop_report", "plot_energy_rate_track", "plot_overview", "plot_altitude", "plot_thermal_tracking"]


@dataclass(frozen=True)
class ClosedLoopReport:
    """What was written: file names relative to the output directory, and the summary."""

    out_dir: Path
    figures: dict[str, str]
    summary_file: str
    history_file: str
    summary: dict


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _route_closed(r: ClosedLoopResult) -> np.ndarray:
    wp = np.asarray(r.config.waypoints_m, dtype=float)
    return np.vstack([wp, wp[:1]])


def _plan_view():
    """A plan view's figure and axes (Figures 4.7, 4.8, 4.13), 7.5 x 6 in."""
    return _plt().subplots(figsize=(7.5, 6.0))


def _frame(ax, title: str, legend_fontsize: float) -> None:
    """A plan view's frame: local-frame axes at equal scale, the legend and the title."""
    ax.set_xlabel("local east coordinate, m")
    ax.set_ylabel("local north coordinate, m")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=legend_fontsize)
    ax.set_title(title)


def plot_energy_rate_track(r: ClosedLoopResult, i: int = 0):
    """Figure 4.7: track coloured by w_hat [m/s]."""
    plt = _plt()
    from matplotlib.collections import LineCollection

    fig, ax = _plan_view()
    e, n, w = r.east_m[:, i], r.north_m[:, i], r.w_hat_mps[:, i]
    pts = np.stack([e, n], axis=-1)
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    lim = max(1.0, float(np.nanpercentile(np.abs(w), 99)))
    lc = LineCollection(segs, cmap="jet", norm=plt.Normalize(-lim / 2.5, lim), linewidths=1.6)
    lc.set_array(0.5 * (w[:-1] + w[1:]))
    ax.add_collection(lc)
    route = _route_closed(r)
    ax.plot(route[:, 0], route[:, 1], "k--", lw=0.8, label="Nominal Flight Path")
    c0 = r.thermal_centres_m[0]
    ax.plot(c0[:, 0], c0[:, 1], "k^", ms=9, mfc="none", label="Thermal Locations")
    ax.autoscale()
    fig.colorbar(lc, ax=ax, label="Energy Rate, m/s")
    _frame(ax, f"Energy rate history, closed loop ({r.config.filter_model} filter)", 8)
    return fig


def plot_overview(r: ClosedLoopResult, i: int = 0):
    """Figures 4.8 / 4.13: route, flown track (soaring on/off), estimates while soaring, thermals."""
    fig, ax = _plan_view()
    route = _route_closed(r)
    ax.plot(route[:, 0], route[:, 1], "k--", lw=0.9, label="Nominal Flight Path")
    on = r.soaring[:, i]
    e_on = np.where(on, r.east_m[:, i], np.nan)
    e_off = np.where(~on, r.east_m[:, i], np.nan)
    ax.plot(e_on, r.north_m[:, i], "-", color="tab:red", lw=0.8, label="Actual Flight Path, Soaring On")
    ax.plot(e_off, r.north_m[:, i], "-", color="tab:blue", lw=0.8, label="Actual Flight Path, Soaring Off")
    est = ThermalEstimate.from_array(r.estimate[:, i])
    ax.plot(est.east_m[on], est.north_m[on], ".", color="tab:green", ms=3, label="Estimated Thermal Position, Soaring On")
    c = r.thermal_centres_m
    for k in range(c.shape[1]):
        ax.plot(c[:, k, 0], c[:, k, 1], "-", color="k", lw=0.5)
        ax.annotate(f"T{k + 1}", c[0, k], textcoords="offset points", xytext=(6, 6), fontsize=9)
    ax.plot(c[0, :, 0], c[0, :, 1], "k^", ms=9, mfc="none", label="Actual Thermal Locations")
    _frame(ax, f"Overview of closed-loop simulation, {r.config.filter_model} filter", 7)
    return fig


def plot_altitude(r: ClosedLoopResult, i: int = 0):
    """Figures 4.9 / 4.17: height above ground over time, soaring on and off."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    on = r.soaring[:, i]
    h = r.height_m[:, i]
    ax.plot(r.time_s, np.where(on, h, np.nan), "-", color="tab:red", lw=1.2, label="Soaring On")
    ax.plot(r.time_s, np.where(~on, h, np.nan), "-", color="tab:blue", lw=1.2, label="Soaring Off")
    ax.set_xlabel("time, seconds")
    ax.set_ylabel("AGL altitude, m")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    ax.set_title(f"Altitude time history, {r.config.filter_model} filter")
    return fig


def plot_thermal_tracking(r: ClosedLoopResult, k: int, a: int, b: int, i: int = 0, t_converged_s: float | None = None):
    """Figures 4.10-4.12 / 4.14-4.16: distance to thermal k and estimation error over samples a..b."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    t = r.time_s[a:b]
    ax.plot(t, r.distance_to_thermals_m(i)[a:b, k], "-", color="tab:blue", lw=1.0, label="Aircraft distance to thermal")
    ax.plot(t, r.estimation_error_m(i)[a:b, k], "-", color="tab:red", lw=1.4, label="Estimation Error")
    if t_converged_s is not None:
        ax.axvline(t[0] + t_converged_s, color="0.4", ls=":", lw=1.0, label="converged")
    ax.axhline(20.0, color="0.6", ls="--", lw=0.8, label="20 m")
    ax.set_xlabel("time, seconds")
    ax.set_ylabel("distance, m")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Closed-loop tracking performance for Thermal {k + 1}")
    return fig


def _history_csv(r: ClosedLoopResult, i: int = 0) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time_s", "east_m", "north_m", "height_m", "w_air_mps", "w_hat_mps", "strength_hat_mps", "radius_hat_m",
                "east_hat_m", "north_hat_m", "soaring", "reason", "orbit_radius_m", "soft_reset",
                "wind_source", "drift_east_mps", "drift_north_mps", "true_wind_east_mps", "true_wind_north_mps"])
    x = ThermalEstimate.from_array(r.estimate[:, i])
    src = r.config.wind_source
    nan2 = np.full((r.time_s.shape[0], 2), np.nan)
    drift = nan2 if r.tracker_wind_mps is None else r.tracker_wind_mps[:, i]
    true = nan2 if r.true_wind_mps is None else r.true_wind_mps[:, i]
    for j in range(r.time_s.shape[0]):
        # the drift the tracker used (empty for the thesis's, which uses none) and the true wind at the aircraft
        w.writerow([f"{r.time_s[j]:.3f}", f"{r.east_m[j, i]:.3f}", f"{r.north_m[j, i]:.3f}", f"{r.height_m[j, i]:.3f}",
                    f"{r.w_air_mps[j, i]:.4f}", f"{r.w_hat_mps[j, i]:.4f}", f"{x.strength_mps[j]:.4f}", f"{x.radius_m[j]:.3f}",
                    f"{x.east_m[j]:.3f}", f"{x.north_m[j]:.3f}", int(r.soaring[j, i]), int(r.reason[j, i]),
                    f"{r.orbit_radius_m[j, i]:.3f}", int(r.soft_reset[j, i]), src,
                    *("" if not np.isfinite(v) else f"{v:.3f}" for v in (*drift[j], *true[j]))])
    return buf.getvalue()


def write_closedloop_report(r: ClosedLoopResult, out_dir: str | Path, *, dpi: int = 90) -> ClosedLoopReport:
    """Write every figure, ``summary.json`` and ``history.csv`` of run 0 into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs: dict[str, str] = {}
    figs["energy_rate_track"] = save_figure(plot_energy_rate_track(r), out / "energy_rate_track.png", dpi=dpi).name
    figs["overview"] = save_figure(plot_overview(r), out / "overview.png", dpi=dpi).name
    figs["altitude"] = save_figure(plot_altitude(r), out / "altitude.png", dpi=dpi).name
    metrics = {m["thermal"] - 1: m for m in r.thermal_metrics(0)}
    longest: dict[int, tuple[int, int]] = {}
    for a, b, k in r.episodes(0):
        if k not in longest or (b - a) > (longest[k][1] - longest[k][0]):
            longest[k] = (a, b)
    for k, (a, b) in sorted(longest.items()):
        # a little of the approach before the switch, as the thesis's panels show
        a0 = max(0, a - int(round(20 * r.config.telemetry_hz)))
        name = f"thermal_{k + 1}"
        figs[name] = save_figure(plot_thermal_tracking(r, k, a0, b, t_converged_s=None if metrics[k]["time_to_converge_s"] is None
                                                       else metrics[k]["time_to_converge_s"] + (r.time_s[a] - r.time_s[a0])),
                                 out / f"{name}.png", dpi=dpi).name
    summary = r.summary()
    summary["figures"] = figs
    write_json(out / "summary.json", summary)
    write_atomic(out / "history.csv", _history_csv(r))
    return ClosedLoopReport(out, figs, "summary.json", "history.csv", summary)
