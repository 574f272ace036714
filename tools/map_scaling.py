"""One worker against two on a large synthetic archive, back to back: does the ratio of
``make bench``'s 2,000-flight rows (issue 15: "two workers at least 1.8x one worker") hold
once a run's fixed start (the cluster, the fork server's imports, the first batch) and end
(the outputs) are a small part of it?

    OPENBLAS_NUM_THREADS=1 python tools/map_scaling.py --flights 10000 --dir /tmp/map_memory --pairs 3 \
        --out docs/figures/maps/scaling_10000.json

The archive is ``tools/map_memory.py``'s (seed 2, 1-3 hotspots a flight; generated or reused
in ``--dir``, never committed). Each pair is ``benchmarks/archive.py``'s ``engine_row`` with 1
and then 2 workers (the same rows as ``make bench``: wall, CPU of the client and of the
workers, cores obtained); the summary has every pair's ratio and the median. Wall-clock
ratios on a shared VM drift: read the spread, not one pair.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from archive import archive, engine_row  # noqa: E402  (benchmarks/, first on the path)

from thermaltrack.fileio import write_atomic  # noqa: E402

_KEYS = ("seconds", "n_fixes", "fixes_per_cpu_s", "cores_obtained", "load_start", "load_end", "notes")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=10000)
    ap.add_argument("--dir", default="/tmp/map_memory", help="where the archive is generated or reused")
    ap.add_argument("--pairs", type=int, default=3, help="1-worker / 2-worker runs back to back, this many times")
    ap.add_argument("--out", required=True, help="the JSON summary")
    args = ap.parse_args(argv)
    root = Path(args.dir)
    arch, _ = archive(root, args.flights, seed=2, hotspots_per_flight=(1, 3))
    pairs = []
    for k in range(args.pairs):
        r1, _ = engine_row([arch], root / "scaling_1", 1, f"LocalCluster 1 worker, {args.flights} flights")
        r2, _ = engine_row([arch], root / "scaling_2", 2, f"LocalCluster 2 workers, {args.flights} flights")
        pairs.append({"ratio": r1["seconds"] / r2["seconds"],
                      "one_worker": {k_: r1.get(k_) for k_ in _KEYS},
                      "two_workers": {k_: r2.get(k_) for k_ in _KEYS}})
        print(f"pair {k}: {r1['seconds']:.1f} s / {r2['seconds']:.1f} s = {pairs[-1]['ratio']:.2f}x", flush=True)
    ratios = sorted(p["ratio"] for p in pairs)
    out = {"flights": args.flights, "archive": str(arch), "pairs": pairs, "ratios_sorted": ratios,
           "median_ratio": ratios[len(ratios) // 2], "cpu_count": os.cpu_count()}
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(out, indent=1) + "\n")
    print(f"median {out['median_ratio']:.2f}x of {len(ratios)} pairs; wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
