"""Paired A/B of numba's private entry point (``kernels.stream_entry``, what
``ThermalUKF.update`` calls) against the public dispatcher of the same compiled function.

    python benchmarks/ab_stream_entry.py [--windows 40] [--out benchmarks/ab_stream_entry.json]

Both call ``kernels.stream_update_at`` on their own copy of one buffer (TABLE_4_1,
Wharington) with the same 4,000 samples of a circling path; windows alternate A, B then
B, A so a change of the machine's speed falls on both; each window's median call time is
one pair. Writes the medians, the paired differences' quartiles and the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from _ab import machine_record, save_json  # noqa: E402  (this folder, first on the path of a script)
from thermaltrack import ThermalUKF, presets  # noqa: E402
from thermaltrack.estimation import kernels  # noqa: E402


def window(fn, args) -> float:
    """Median time [s] of one call of ``fn(*a)`` over ``args``."""
    clock = time.perf_counter
    out = np.empty(len(args))
    for i, a in enumerate(args):
        t0 = clock()
        fn(*a)
        out[i] = clock() - t0
    return float(np.median(out))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--windows", type=int, default=40)
    ap.add_argument("--out", default=str(HERE / "ab_stream_entry.json"))
    args = ap.parse_args(argv)
    f = ThermalUKF(presets.TABLE_4_1)
    p = kernels.pack_params(f.preset, f.model, f.points)
    bufs = [np.concatenate([p, kernels.new_state(1, p)[0]]) for _ in range(2)]
    rng = np.random.default_rng(0)
    th = np.linspace(0.0, 60.0 * np.pi, 4000)
    samples = [(float(500 + 60 * np.cos(t)), float(500 + 60 * np.sin(t)), float(rng.normal(1.0, 0.1)), 0.05)
               for t in th]
    entry, dispatcher = kernels.stream_entry(), kernels.stream_update_at
    arms = {"entry_point": (entry, [(bufs[0].ctypes.data,) + s for s in samples]),
            "dispatcher": (dispatcher, [(bufs[1].ctypes.data,) + s for s in samples])}
    for fn, a in arms.values():
        fn(*a[0])  # compiled before timing
    load0 = os.getloadavg()
    times = {k: [] for k in arms}
    for w in range(args.windows):
        order = ("entry_point", "dispatcher") if w % 2 == 0 else ("dispatcher", "entry_point")
        for k in order:
            times[k].append(window(*arms[k]))
    a, b = np.array(times["entry_point"]) * 1e6, np.array(times["dispatcher"]) * 1e6
    d = b - a
    res = {"entry_point_us_median": float(np.median(a)), "entry_point_us_min": float(a.min()),
           "dispatcher_us_median": float(np.median(b)), "dispatcher_us_min": float(b.min()),
           "paired_difference_us_median": float(np.median(d)),
           "paired_difference_us_quartiles": [float(np.quantile(d, 0.25)), float(np.quantile(d, 0.75))],
           "windows": args.windows, "calls_per_window": len(samples), **machine_record(load0)}
    save_json(args.out, res)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
