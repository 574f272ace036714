"""Paired A/B of the compiled kernels of two source trees (a change's before and after).

    python benchmarks/ab_kernels.py --a /path/to/old/src --b src [--rounds 6] [--out benchmarks/ab_kernels.json]

Each round runs both trees, each in a fresh process (its own numba cache), in the order
A, B on odd rounds and B, A on even ones, so a change of this shared machine's speed falls
on both. A process times, on the benchmark's TABLE_4_1 circling data: one filter over
T = 200,000 samples (``kernels.run_filters``, no history, best of 5), 10,000 filters x 200
samples (best of 5), and the streaming entry (``kernels.stream_entry``, the lowest of 3
window medians of 4,000 calls). Writes every round, the per-round ratios B / A and their
median, and the load average.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

from _ab import (interleaved, machine_record, paired_summary, save_json,  # noqa: E402  (this folder, first on the path)
                 tree_arguments)

ROUND = r'''
import json, os, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from thermaltrack import ThermalUKF, presets
from thermaltrack.estimation import kernels
from thermaltrack.models import wharington
from thermaltrack.sim.paths import circling
f = ThermalUKF(presets.TABLE_4_1)
p = kernels.pack_params(f.preset, f.model, f.points)
c = circling()
def data(T, seed):
    reps = -(-T // c.east_m.size)
    e = np.tile(c.east_m, reps)[:T]; n = np.tile(c.north_m, reps)[:T]
    z = wharington(e - 500.0, n - 500.0, 3.0, 150.0) + np.random.default_rng(seed).normal(0, 0.1, T)
    return e, n, z
def best(fn, k=5):
    out = []
    for _ in range(k):
        t0 = time.perf_counter(); fn(); out.append(time.perf_counter() - t0)
    return min(out)
out = {}
T = 200_000
e, n, z = data(T, 1)
E, N, Z, DT = e[:, None].copy(), n[:, None].copy(), z[:, None].copy(), np.full((T, 1), 0.05)
kernels.run_filters(p, kernels.new_state(1, p), E[:100], N[:100], Z[:100], DT[:100], keep="none")
out["one_filter_us"] = best(lambda: kernels.run_filters(p, kernels.new_state(1, p), E, N, Z, DT, keep="none")) / T * 1e6
M, T2 = 10_000, 200
e2, n2, z2 = data(T2 * M, 2)
E2, N2, Z2 = (a.reshape(T2, M).copy() for a in (e2, n2, z2))
DT2 = np.full((T2, M), 0.05)
kernels.run_filters(p, kernels.new_state(M, p), E2[:2], N2[:2], Z2[:2], DT2[:2], keep="none")
out["batched_us"] = best(lambda: kernels.run_filters(p, kernels.new_state(M, p), E2, N2, Z2, DT2, keep="none")) / (T2 * M) * 1e6
entry = kernels.stream_entry()
buf = np.concatenate([p, kernels.new_state(1, p)[0]]); addr = buf.ctypes.data
args = [(addr, float(a), float(b), float(cz), 0.05) for a, b, cz in zip(e[:4000], n[:4000], z[:4000])]
entry(*args[0])
meds = []
for _ in range(3):
    ts = np.empty(len(args))
    for i, a in enumerate(args):
        t0 = time.perf_counter(); entry(*a); ts[i] = time.perf_counter() - t0
    meds.append(float(np.median(ts)))
out["stream_entry_us"] = min(meds) * 1e6
out["load"] = os.getloadavg()[0]
print(json.dumps(out))
'''

KEYS = ("one_filter_us", "batched_us", "stream_entry_us")


def one_round(src: str) -> dict:
    r = subprocess.run([sys.executable, "-c", ROUND, src], capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    args = tree_arguments(__doc__.split("\n\n")[0], str(HERE.parent / "src"), str(HERE / "ab_kernels.json")).parse_args(argv)
    load0 = os.getloadavg()
    rounds = interleaved(args.rounds, lambda arm: one_round(getattr(args, arm)))
    summary = paired_summary(rounds, KEYS)
    save_json(args.out, {"a": args.a, "b": args.b, "rounds": rounds, "summary": summary, **machine_record(load0)})
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
