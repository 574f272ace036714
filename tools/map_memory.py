"""A long ``thermaltrack map`` run on a 2-worker LocalCluster with the resident memory of the client
and of each worker sampled every 2 s: is the memory flat over an archive of N flights?

    nice -n 10 python tools/map_memory.py --flights 10000 --dir /tmp/map_memory --out docs/figures/maps

Generates (or reuses, in ``--dir``; never committed) the synthetic archive of
``benchmarks/archive.py``'s memory row (seed 2, 1-3 hotspots a flight, 20 hotspots), runs
:func:`thermaltrack.maps.engine.run_map` on it with ``workers=2``, and writes
``memory_<N>.json`` (the run's counts and time, the trace, the peaks, the RSS at 10/50/90 %
of the flights and a linear fit of the growth per flight from 10 % on, the hotspots found)
and ``maps_memory_<N>.png``. The final aggregation (cells from the whole catalogue) runs in
the client after the workers have closed: its peak is the last samples'.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from archive import PeriodicSampler  # noqa: E402  (benchmarks/, first on the path)


class Sampler(PeriodicSampler):
    """RSS of this process and of each child process [MB] every ``every_s``, with the committed batches."""

    def __init__(self, every_s: float = 2.0):
        super().__init__(every_s)
        self.trace: list[dict] = []
        self.batches = 0

    def sample(self) -> None:
        kids = {}
        for c in self.proc.children(recursive=True):
            try:
                kids[str(c.pid)] = c.memory_info().rss / 2**20
            except Exception:  # noqa: BLE001 - a worker that just exited
                pass
        self.trace.append({"t_s": time.perf_counter() - self.t0, "client_mb": self.proc.memory_info().rss / 2**20,
                           "children_mb": kids, "batches": self.batches, "load": os.getloadavg()[0]})


def summarise(trace: list[dict], n_flights: int, batch_size: int) -> dict:
    t = np.array([s["t_s"] for s in trace])
    client = np.array([s["client_mb"] for s in trace])
    flights = np.minimum(np.array([s["batches"] for s in trace]) * batch_size, n_flights)
    pids = sorted({p for s in trace for p in s["children_mb"]},
                  key=lambda p: -max(s["children_mb"].get(p, 0.0) for s in trace))
    workers = np.array([[s["children_mb"].get(p, np.nan) for p in pids[:2]] for s in trace])
    total = client + np.array([sum(s["children_mb"].values()) for s in trace])

    def at(frac: float) -> dict:
        i = min(int(np.searchsorted(flights, frac * n_flights)), len(t) - 1)
        return {"flights": int(flights[i]), "t_s": round(float(t[i]), 1), "client_mb": round(float(client[i]), 1),
                "workers_mb": [round(float(x), 1) for x in workers[i]], "total_mb": round(float(total[i]), 1)}

    running = flights < n_flights
    out = {"peak_client_mb_while_processing": float(client[running].max()), "peak_client_mb": float(client.max()),
           "peak_workers_mb": [float(np.nanmax(workers[:, j])) for j in range(workers.shape[1])],
           "peak_total_mb": float(total.max()), "at_10pct": at(0.1), "at_50pct": at(0.5), "at_90pct": at(0.9),
           "samples": len(t), "load_min_max": [min(s["load"] for s in trace), max(s["load"] for s in trace)]}
    sel = (flights >= 0.1 * n_flights) & running
    if sel.sum() > 10:
        out["client_kb_per_flight"] = float(np.polyfit(flights[sel], client[sel], 1)[0] * 1024)
        out["total_kb_per_flight"] = float(np.polyfit(flights[sel], total[sel], 1)[0] * 1024)
    return out


def figure(trace: list[dict], title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [s["t_s"] for s in trace]
    client = np.array([s["client_mb"] for s in trace])
    pids = sorted({p for s in trace for p in s["children_mb"]},
                  key=lambda p: -max(s["children_mb"].get(p, 0.0) for s in trace))
    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=100)
    ax.plot(t, client + np.array([sum(s["children_mb"].values()) for s in trace]), label="client + workers")
    ax.plot(t, client, label="client (the scheduler runs in it)")
    for j, p in enumerate(pids[:2]):
        ax.plot(t, [s["children_mb"].get(p, np.nan) for s in trace], lw=0.8, label=f"worker {j + 1}")
    ax.set_xlabel("time since the run started [s]")
    ax.set_ylabel("resident memory [MB]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center right")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=10000)
    ap.add_argument("--dir", default="/tmp/map_memory", help="the archive and the run's output (not committed)")
    ap.add_argument("--out", default="out/map_memory", help="where the JSON and the figure go")
    args = ap.parse_args(argv)
    import shutil

    from archive import accuracy, archive

    from thermaltrack.maps.engine import MapConfig, run_map

    root = Path(args.dir)
    t0 = time.time()
    arch, truth = archive(root, args.flights, seed=2, hotspots_per_flight=(1, 3))
    gen_s = time.time() - t0
    out = root / f"out_{args.flights}"
    shutil.rmtree(out, ignore_errors=True)
    from thermaltrack.maps.engine import auto_batch_size

    # fixed-size batches (the automatic size, without the small last ones), so that the
    # committed batches count the flights done in the trace
    cfg = MapConfig(batch_size=auto_batch_size(args.flights, 2))
    with Sampler() as s:
        r = run_map([arch], out, cfg, workers=2, on_batch=lambda k, client: setattr(s, "batches", k))
    res = {"n_flights": args.flights, "fixes": r.n_fixes, "processed": r.n_processed, "failed": r.n_failed,
           "elapsed_s": r.elapsed_s, "pipeline_s": r.pipeline_s, "n_workers": r.n_workers, "cells": r.n_cells,
           "hotspots": r.n_hotspots, "generate_s": gen_s, "accuracy": accuracy(out, truth),
           "batch_size": r.batch_size, "memory": summarise(s.trace, r.n_processed, r.batch_size), "trace": s.trace}
    dest = Path(args.out)
    dest.mkdir(parents=True, exist_ok=True)
    tmp = dest / f".memory_{args.flights}.json.tmp"
    tmp.write_text(json.dumps(res, indent=1) + "\n")
    os.replace(tmp, dest / f"memory_{args.flights}.json")
    figure(s.trace, f"map, {r.n_processed:,} flights ({r.n_fixes:,} fixes), LocalCluster 2 workers",
           dest / f"maps_memory_{args.flights}.png")
    print(json.dumps({k: v for k, v in res.items() if k != "trace"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
