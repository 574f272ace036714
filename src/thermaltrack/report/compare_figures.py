"""Figures 4.4-4.6 of section 4.2 for a :class:`~thermaltrack.sim.compare.CompareResult`.

- ``fig_4_4_time_per_iteration.png``: time per iteration, log scale, with the real-time
  line (the 20 Hz sample period); the batch fit only where it fitted (every tenth sample)
- ``fig_4_5_mse.png``: mean squared position error over samples (mean over seeds), log scale
- ``fig_4_6_position_estimates.png``: aircraft path, the thermal, and each estimator's
  position history (seed 0)
- ``summary.json`` and ``histories_seed0.csv`` beside them.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..estimation.contract import ThermalEstimate
from ..sim.compare import THERMAL_EAST_M, THERMAL_NORTH_M, CompareResult
from .io import save_figure, write_atomic, write_json

__all__ = ["plot_time_per_iteration", "plot_mse", "plot_position_estimates", "write_compare_report"]

_STYLE = {"batch": ("Batch Processing", "tab:blue"), "ukf": ("Thermal UKF", "tab:green"), "ekf": ("EKF", "tab:red")}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _axes(ax, figsize: tuple[float, float]):
    """``ax``, or the axes of a new figure of ``figsize`` [in] when it is None."""
    return _pyplot().subplots(figsize=figsize)[1] if ax is None else ax


def _per_sample(ax, ylabel: str, n_samples: int):
    """Figures 4.4 and 4.5's frame: sample number along x, a log grid, the legend; the figure."""
    ax.set_xlabel("sample number")
    ax.set_ylabel(ylabel)
    ax.set_xlim(0, n_samples)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return ax.figure


def plot_time_per_iteration(result: CompareResult, ax=None):
    """Figure 4.4: processing time per iteration [s] against sample number, log scale."""
    ax = _axes(ax, (7.5, 4.5))
    k = np.arange(result.ukf_time_s.size)
    fit = np.isfinite(result.batch_time_s)
    ax.semilogy(k[fit], result.batch_time_s[fit], ".", ms=3, color=_STYLE["batch"][1], label="Batch Processing (per fit)")
    ax.semilogy(k, result.ukf_time_s, ".", ms=1.5, color=_STYLE["ukf"][1], label=f"Thermal UKF ({result.ukf_backend})")
    ax.semilogy(k, result.ekf_time_s, ".", ms=1.5, color=_STYLE["ekf"][1], label="EKF")
    ax.axhline(result.path.dt_s, color="k", ls="--", lw=1, label=f"realtime threshold ({result.path.dt_s:g} s)")
    return _per_sample(ax, "processing time per iteration, s", k.size)


def plot_mse(result: CompareResult, ax=None):
    """Figure 4.5: mean squared position error [m^2] over samples (mean over seeds)."""
    ax = _axes(ax, (7.5, 4.5))
    k = np.arange(result.ukf_mse_m2.size)
    for key, mse, n in (("batch", result.batch_mse_m2, result.batch_state.shape[1]),
                        ("ukf", result.ukf_mse_m2, result.ukf_state.shape[1]),
                        ("ekf", result.ekf_mse_m2, result.ekf_state.shape[1])):  # fmt: skip
        label, color = _STYLE[key]
        ax.semilogy(k, np.maximum(mse, 1e-3), color=color, lw=1.2, label=f"{label} ({n} seeds)")
    for name, (a, _b) in result.path.segments.items():
        if a > 0:
            ax.axvline(a, color="0.6", lw=0.8, ls=":")
            ax.text(a, ax.get_ylim()[1], f" {name}", va="top", fontsize=7, color="0.4")
    return _per_sample(ax, "MSE error, m$^2$", k.size)


def plot_position_estimates(result: CompareResult, ax=None, member: int = 0):
    """Figure 4.6: position estimates of the three estimators (one seed) and the path."""
    ax = _axes(ax, (8.5, 4.5))
    ax.plot(result.path.east_m, result.path.north_m, color="0.6", lw=1, label="Aircraft Position")
    for key, st in (("batch", result.batch_state), ("ukf", result.ukf_state), ("ekf", result.ekf_state)):
        label, color = _STYLE[key]
        est = ThermalEstimate.from_array(st[:, member])
        ax.plot(est.east_m, est.north_m, ".", ms=2, color=color, label=label)
    ax.plot([THERMAL_EAST_M], [THERMAL_NORTH_M], "k*", ms=12, label="Actual Thermal Location")
    ax.set_xlabel("x estimate, m")
    ax.set_ylabel("y estimate, m")
    ax.set_aspect("equal", adjustable="box")
    pad = 100.0
    ax.set_xlim(result.path.east_m.min() - pad, result.path.east_m.max() + pad)
    ax.set_ylim(min(result.path.north_m.min(), THERMAL_NORTH_M) - 2 * pad, max(result.path.north_m.max(), THERMAL_NORTH_M) + 2 * pad)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return ax.figure


def _history_csv(result: CompareResult) -> str:
    buf = io.StringIO()
    cols = ["sample", "east_m", "north_m", "w_meas_mps"]
    for key in ("ukf", "ekf", "batch"):
        cols += [f"{key}_strength_mps", f"{key}_radius_m", f"{key}_east_m", f"{key}_north_m"]
    cols += ["ukf_time_s", "ekf_time_s", "batch_fit_time_s", "batch_queue_len"]
    buf.write(",".join(cols) + "\n")
    data = np.column_stack([
        np.arange(result.path.east_m.size), result.path.east_m, result.path.north_m, result.w_meas_mps[:, 0],
        result.ukf_state[:, 0], result.ekf_state[:, 0], result.batch_state[:, 0],
        result.ukf_time_s, result.ekf_time_s, result.batch_time_s, result.batch_queue_len,
    ])  # fmt: skip
    np.savetxt(buf, data, delimiter=",", fmt="%.10g")
    return buf.getvalue()


def write_compare_report(result: CompareResult, out_dir: str | Path, *, dpi: int = 100) -> dict[str, Path]:
    """Write the three figures, ``summary.json`` and ``histories_seed0.csv`` into ``out_dir``."""
    out = Path(out_dir)
    written = {
        "fig_4_4": save_figure(plot_time_per_iteration(result), out / "fig_4_4_time_per_iteration.png", dpi=dpi),
        "fig_4_5": save_figure(plot_mse(result), out / "fig_4_5_mse.png", dpi=dpi),
        "fig_4_6": save_figure(plot_position_estimates(result), out / "fig_4_6_position_estimates.png", dpi=dpi),
        "csv": write_atomic(out / "histories_seed0.csv", _history_csv(result)),
    }
    written["summary"] = write_json(out / "summary.json", result.summary() | {"files": {k: v.name for k, v in written.items()}})
    return written
