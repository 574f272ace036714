"""Issue 16's numbers for docs/mission.md: endurance and cross-country in a lively sky, three
pilots side by side, the MacCready sweep against the theory, the memory's accuracy, and the
memory on the real IGC flights.

    PYTHONPATH=src MPLBACKEND=Agg nice -n 10 python experiments/mission.py PART [--seeds N] [--out DIR]

PART is ``endurance`` (the thesis's operator, the automatic rule, ours with memory: time
aloft), ``xc`` (the same three on the 26.9 km triangle: task speed), ``sweep`` (ours with the
MacCready setting swept), ``igc`` (the memory on /work/shared/flightdata's IGC flights) or
``report`` (combines the parts' JSON: the theory's prediction, the memory's accuracy,
figures). Each part writes OUT/PART.json (OUT defaults to docs/figures/mission); the
configurations are the CLI's (``thermaltrack mission``), so a row can be re-run there.
"""
from __future__ import annotations

import argparse
import glob
import json
import sys
import time
from pathlib import Path

import numpy as np

from thermaltrack.cli.mission import build_config
from thermaltrack.fileio import write_atomic
from thermaltrack.report.io import to_jsonable
from thermaltrack.report.mission_figures import memory_error_bins
from thermaltrack.sim.mission_loop import run_mission

SWEEP_MPS = (0.25, 0.5, 0.75, 1.0, 1.5)


def _args(**kw) -> argparse.Namespace:
    d = dict(task=None, endurance=False, arm="memory", maccready=0.5, seed=0, seeds=16, duration=None, ceiling=None,
             density=None, wstar=None, wind=None)
    d.update(kw)
    d["maccready_mps"] = d.pop("maccready")  # the option's dest (MissionParams' field)
    return argparse.Namespace(**d)


def _climb_stats(res) -> dict:
    """The climb achieved while soaring: height gained over time soaring, all seeds [m/s]."""
    h, soar = res.height_m, res.soaring
    dh = np.diff(h, axis=0)
    s = soar[:-1] & np.isfinite(dh)
    dt = float(res.time_s[1] - res.time_s[0]) if res.time_s.size > 1 else 1.0
    t_soar = float(s.sum() * dt)
    return {"time_soaring_s": t_soar, "height_gained_soaring_m": float(dh[s].sum()),
            "mean_climb_mps": float(dh[s].sum() / t_soar) if t_soar > 0 else None}


def _one(args: argparse.Namespace, label: str) -> tuple[dict, object]:
    cfg = build_config(args)
    t0 = time.time()
    res = run_mission(cfg, tuple(range(args.seed, args.seed + args.seeds)))
    s = res.summary()
    row = {"label": label, "arm": cfg.arm, "maccready_mps": cfg.mission.maccready_mps if cfg.arm == "memory" else None,
           "seeds": s["seeds"], "time_aloft_s": s["time_aloft_s"], "time_aloft_mean_s": s["time_aloft_mean_s"],
           "time_aloft_median_s": s["time_aloft_median_s"], "landed": s["landed"],
           "decision_counts": s["decision_counts"], "memory": s["memory"], "climb": _climb_stats(res),
           "memory_error_by_age": memory_error_bins(res.memory_error),
           "return_error_by_age": memory_error_bins(res.return_error),
           "n_returns_measured": int(res.return_error.shape[0]), "wall_s": time.time() - t0,
           "config": cfg.as_dict()}
    if cfg.task is not None:
        row.update(task_speed_kmh=s["task_speed_kmh"], task_speed_mean_kmh=s["task_speed_mean_kmh"],
                   finished=s["finished"])
    print(f"{label}: aloft mean {row['time_aloft_mean_s']:.0f} s, landed {row['landed']}"
          + (f", speed mean {row['task_speed_mean_kmh']:.1f} km/h, finished {row['finished']}" if cfg.task else "")
          + f" ({row['wall_s']:.0f} s)", flush=True)
    return row, res


def part_runs(part: str, seeds: int, duration: float | None = None) -> dict:
    rows = []

    def A(**kw):
        return _args(duration=duration, **kw)

    if part == "endurance":
        for arm in ("operator", "auto", "memory"):
            rows.append(_one(A(endurance=True, arm=arm, seeds=seeds), f"endurance {arm}")[0])
    elif part == "xc":
        for arm in ("operator", "auto", "memory"):
            rows.append(_one(A(task="xc", arm=arm, seeds=seeds), f"xc {arm}" + (" MC 0.5" if arm == "memory" else ""))[0])
    elif part == "sweep":
        for mc in SWEEP_MPS:
            rows.append(_one(A(task="xc", arm="memory", maccready=mc, seeds=seeds), f"xc memory MC {mc:g}")[0])
    return {"part": part, "rows": rows}


def part_igc(flightdata: str = "/work/shared/flightdata") -> dict:
    from thermaltrack.estimation.memory import MEMORY_DEFAULT
    from thermaltrack.flightlog.load import load_flight
    from thermaltrack.flightlog.pipeline import analyse_flight

    rows = []
    for f in sorted(glob.glob(str(Path(flightdata) / "*.igc"))):
        fl = load_flight(f)
        a = analyse_flight(fl, memory=MEMORY_DEFAULT, offline=False)
        mem = a.result.memory
        s = mem.summary(0)
        ev = [e for e in mem.events if e.kind in ("created", "returned")]
        rows.append({"flight": Path(f).name, "fixes": len(fl.telemetry), "duration_s": float(fl.telemetry.time_s[-1] - fl.telemetry.time_s[0]),
                     "circling_segments": len(a.circling), "thermal_records": len(a.result.thermals),
                     "remembered": s["created"], "returns": s["returns"], "forgotten": s["forgotten"],
                     "max_remembered_at_once": int(np.max(a.result.memory_count)) if a.result.memory_count is not None else 0,
                     "wind_source": a.result.wind_source,
                     "events": [{"kind": e.kind, "time_s": e.time_s, "east_m": e.east_m, "north_m": e.north_m,
                                 "strength_mps": e.strength_mps} for e in ev]})
        print(f"{Path(f).name}: remembered {s['created']}, returns {s['returns']}, records {len(a.result.thermals)}", flush=True)
    return {"part": "igc", "memory_params": MEMORY_DEFAULT.__dict__, "rows": rows}


def _paired(rows: list[dict], tie_s: float = 30.0, n_boot: int = 10_000) -> dict:
    """Ours against each other pilot, sky by sky (the same seeds): wins, losses and ties
    (within ``tie_s``), the mean difference of time aloft and its 95 % bootstrap interval
    (resampling the skies; seeded)."""
    by = {r["arm"]: np.asarray(r["time_aloft_s"], dtype=float) for r in rows}
    ours = by.get("memory")
    out = {}
    if ours is None:
        return out
    rng = np.random.default_rng(16)
    for arm, other in by.items():
        if arm == "memory" or other.shape != ours.shape:
            continue
        d = ours - other
        boot = rng.choice(d, size=(n_boot, d.size), replace=True).mean(axis=1)
        out[arm] = {"wins": int(np.sum(d > tie_s)), "losses": int(np.sum(d < -tie_s)),
                    "ties": int(np.sum(np.abs(d) <= tie_s)), "mean_difference_s": float(d.mean()),
                    "mean_difference_ci95_s": [float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))],
                    "relative_margin": float(d.mean() / other.mean()) if other.mean() > 0 else None,
                    "tie_s": tie_s, "n": int(d.size)}
    return out


def part_report(out: Path) -> dict:
    """The theory's prediction and the figures, from the parts' JSON."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from thermaltrack.control.mission import best_maccready_mps, cross_country_speed_mps, speed_to_fly_mps
    from thermaltrack.sensing.polar import SBXC_POLAR

    parts = {p: json.loads((out / f"{p}.json").read_text()) for p in ("endurance", "xc", "sweep", "igc")
             if (out / f"{p}.json").exists()}
    rep: dict = {"parts": sorted(parts)}
    if "endurance" in parts:
        rows = parts["endurance"]["rows"]
        rep["endurance"] = {r["arm"]: {"mean_s": r["time_aloft_mean_s"], "median_s": r["time_aloft_median_s"],
                                       "landed": r["landed"], "n": len(r["seeds"])} for r in rows}
        rep["endurance_paired"] = _paired(rows)
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.boxplot([np.asarray(r["time_aloft_s"]) / 60 for r in rows])
        ax.set_xticks(range(1, len(rows) + 1), [r["arm"] for r in rows])
        ax.set_ylabel("time aloft [min]")
        ax.set_title(f"endurance, {len(rows[0]['seeds'])} seeds")
        fig.tight_layout()
        fig.savefig(out / "endurance.png", dpi=90)
        plt.close(fig)
    if "sweep" in parts:
        rows = parts["sweep"]["rows"]
        mcs = np.array([r["maccready_mps"] for r in rows])
        v = np.array([r["task_speed_mean_kmh"] for r in rows])
        best = int(np.argmax(v))
        c_best = rows[best]["climb"]["mean_climb_mps"]
        c_all = [r["climb"]["mean_climb_mps"] for r in rows]
        m_star = best_maccready_mps(SBXC_POLAR, c_best, 10.0, 30.0) if c_best else None
        rep["maccready"] = {
            "swept_mps": mcs.tolist(), "task_speed_mean_kmh": v.tolist(),
            "climb_achieved_mps": c_all, "best_swept_mps": float(mcs[best]),
            "climb_at_best_mps": c_best, "theory_best_mps": m_star,
            "theory_speed_kmh_at_each": [3.6 * cross_country_speed_mps(SBXC_POLAR, c, m, 10.0, 30.0) if c else None
                                         for c, m in zip(c_all, mcs)],
            "speed_to_fly_mps": [speed_to_fly_mps(SBXC_POLAR, m, 10.0, 30.0) for m in mcs],
            "note": "theory: MacCready's best setting equals the achieved climb (cross_country_speed_mps, "
                    "best_maccready_mps); the achieved climb is the height gained while soaring over the time soaring"}
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(mcs, v, "o-", label="ours, measured (mean over seeds, land-outs 0)")
        fin = [r["finished"] / len(r["seeds"]) for r in rows]
        ax.plot(mcs, [3.6 * cross_country_speed_mps(SBXC_POLAR, c, m, 10.0, 30.0) * f if c else np.nan
                      for c, m, f in zip(c_all, mcs, fin)], "s--",
                label="MacCready theory x finished fraction")
        if m_star:
            ax.axvline(m_star, color="k", lw=0.8, ls=":", label=f"theory's best {m_star:.2f} m/s")
        if "xc" in parts:
            for r in parts["xc"]["rows"]:
                if r["arm"] != "memory":
                    ax.axhline(r["task_speed_mean_kmh"], lw=0.8, color="tab:red" if r["arm"] == "auto" else "tab:green",
                               label=f"{r['arm']}: {r['task_speed_mean_kmh']:.1f} km/h")
        ax.set_xlabel("MacCready setting [m/s]")
        ax.set_ylabel("task speed [km/h]")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "maccready.png", dpi=90)
        plt.close(fig)
    if "xc" in parts:
        rep["xc"] = {r["label"]: {"speed_mean_kmh": r["task_speed_mean_kmh"], "finished": r["finished"],
                                  "n": len(r["seeds"])} for r in parts["xc"]["rows"]}
    rows = [r for p in ("endurance", "xc", "sweep") if p in parts for r in parts[p]["rows"] if r["arm"] == "memory"]
    if rows:
        rep["memory_error_by_age"] = {r["label"]: r["memory_error_by_age"] for r in rows}
        rep["return_error_by_age"] = {r["label"]: r["return_error_by_age"] for r in rows}
    if "igc" in parts:
        rep["igc"] = [{k: r[k] for k in ("flight", "duration_s", "circling_segments", "thermal_records", "remembered",
                                         "returns", "forgotten")} for r in parts["igc"]["rows"]]
    return rep


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("part", choices=["endurance", "xc", "sweep", "igc", "report"])
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--out", default="docs/figures/mission")
    ap.add_argument("--duration", type=float, default=None, help="simulated time at most [s] (default 7200)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.part == "igc":
        d = part_igc()
    elif a.part == "report":
        d = part_report(out)
    else:
        d = part_runs(a.part, a.seeds, a.duration)
    write_atomic(out / f"{a.part}.json", json.dumps(to_jsonable(d), indent=1, allow_nan=False))
    print(f"written {out / (a.part + '.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
