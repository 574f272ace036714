"""Figures and the JSON summary of a mission run (``thermaltrack mission``, docs/mission.md).

- ``track.png``: seed 0's track over the ground, the task or search route, the true living
  thermals at the end, and every thermal the memory remembered (its centres over time);
- ``memory.png``: the memory's thermals over time: how many it held, and each one's aged
  expected strength;
- ``memory_error.png``: the error of remembered centres against the true drifting centres
  against the time since last seen (every seed);
- ``summary.json``: :meth:`~thermaltrack.sim.mission_loop.MissionRunResult.summary`.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..fileio import write_atomic
from .io import to_jsonable

__all__ = ["write_mission_report", "memory_error_bins"]


def memory_error_bins(err: np.ndarray, edges_s=(0, 60, 120, 300, 600, 900, 1200, 1800, 3600)) -> list[dict]:
    """Median and 90th percentile of the centre error [m] per bin of time since last seen
    (rows ``(age_s, error_m)``; NaN errors, thermals that died, are counted apart)."""
    out = []
    err = np.asarray(err, dtype=float).reshape(-1, 2)
    for a, b in zip(edges_s[:-1], edges_s[1:]):
        sel = (err[:, 0] >= a) & (err[:, 0] < b)
        e = err[sel, 1]
        ok = e[np.isfinite(e)]
        out.append({"age_from_s": a, "age_to_s": b, "n": int(sel.sum()), "n_thermal_gone": int((~np.isfinite(e)).sum()),
                    "median_error_m": float(np.median(ok)) if ok.size else None,
                    "p90_error_m": float(np.percentile(ok, 90)) if ok.size else None})
    return out


def write_mission_report(result, out_dir, *, dpi: int = 90) -> dict:
    """Write the figures and ``summary.json`` into ``out_dir``; returns the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = result.config
    summary = result.summary()
    summary["memory_error_by_age"] = memory_error_bins(result.memory_error)
    summary["return_error_by_age"] = memory_error_bins(result.return_error)
    summary["climbs"] = [[{"time_s": t, "decision": r, "climb_mps": None if not np.isfinite(c) else c, "height_m": h}
                          for (t, r, c, h) in seed] for seed in result.climbs]

    # the track
    fig, ax = plt.subplots(figsize=(7, 6))
    wp = np.asarray(cfg.task.waypoints_m if cfg.task is not None else cfg.route_m + cfg.route_m[:1])
    ax.plot(wp[:, 0], wp[:, 1], "k--", lw=0.8, label="task" if cfg.task is not None else "search route")
    ax.plot(result.east_m[:, 0], result.north_m[:, 0], lw=1.0, color="tab:blue", zorder=3,
            label=f"track (seed {result.seeds[0]})")
    if result.sky_snapshots:
        sk = np.asarray(result.sky_snapshots)
        last = sk[sk[:, 0] == sk[-1, 0]]
        ax.scatter(last[:, 2], last[:, 3], s=8 + 20 * last[:, 4], c="tab:orange", alpha=0.5,
                   label=f"true living thermals at {last[0, 0]:.0f} s")
    if result.memory_snapshots:
        ms = np.asarray(result.memory_snapshots)
        sc = ax.scatter(ms[:, 2], ms[:, 3], s=6, c=ms[:, 0], cmap="viridis", zorder=4,
                        label="remembered centres (colour: time)")
        fig.colorbar(sc, ax=ax, label="time [s]")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"mission, arm {cfg.arm}: seed {result.seeds[0]}")
    fig.tight_layout()
    fig.savefig(out / "track.png", dpi=dpi)
    plt.close(fig)

    # the memory's thermals over time
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.plot(result.time_s, result.memory_count[:, 0], color="tab:blue")
    a1.set_ylabel("remembered")
    a1b = a1.twinx()
    a1b.plot(result.time_s, result.height_m[:, 0], color="0.5", lw=0.7)
    a1b.set_ylabel("height [m]", color="0.5")
    if result.memory_snapshots:
        ms = np.asarray(result.memory_snapshots)
        for k in np.unique(ms[:, 1]):
            sel = ms[:, 1] == k
            a2.plot(ms[sel, 0], ms[sel, 4], lw=1)
    a2.set_ylabel("expected W (aged) [m/s]")
    a2.set_xlabel("time [s]")
    a1.set_title(f"the memory's thermals over time (seed {result.seeds[0]})")
    fig.tight_layout()
    fig.savefig(out / "memory.png", dpi=dpi)
    plt.close(fig)

    # accuracy against the time since last seen
    fig, ax = plt.subplots(figsize=(6, 4))
    me = result.memory_error
    if me.size:
        ok = np.isfinite(me[:, 1])
        ax.scatter(me[ok, 0], me[ok, 1], s=3, alpha=0.3, label="every remembered thermal, every 10 s")
    re_ = result.return_error
    if re_.size:
        ok = np.isfinite(re_[:, 1])
        ax.scatter(re_[ok, 0], re_[ok, 1], s=20, c="tab:red", label="on a return")
    ax.set_xlabel("time since last seen [s]")
    ax.set_ylabel("predicted centre - true centre [m]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "memory_error.png", dpi=dpi)
    plt.close(fig)

    summary = to_jsonable(summary)
    write_atomic(out / "summary.json", json.dumps(summary, indent=1, allow_nan=False))
    return summary
