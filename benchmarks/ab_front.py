"""Paired A/B of the front of ``thermaltrack map``'s per-flight chain in two source trees.

    python benchmarks/ab_front.py --a /path/to/old/src --b src [--rounds 6] [--flights 50] [--out benchmarks/ab_front.json]

The front is what runs before the filter (issue 15's throughput target, docs/performance.md
"The front of the per-flight chain"): the IGC reader with its ``Telemetry``
(``read_igc_fast(..., decoder="compiled")``), circling, the circling wind, the preset, the
polar and the netto energy rate, each called as ``analyse_flight`` calls it, with the
compiled front (``backend="compiled"``) where the tree has it. A synthetic archive of
``--flights`` flights is generated once into a temporary folder (deleted after; never
committed). Each round runs both trees, each in a fresh process, in the order A, B on odd
rounds and B, A on even ones, so a change of this shared machine's speed falls on both; a
process runs the chain once over the archive to load its kernels, then five times, and
reports the CPU time (``time.process_time``) per stage of the least-CPU pass, in us per fix.
Writes every round, the per-round ratios B / A and their median, and the load average.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

from _ab import (interleaved, machine_record, paired_summary, save_json,  # noqa: E402  (this folder, first on the path)
                 tree_arguments)

STAGES = ("read", "circling", "wind", "preset", "polar", "netto")

ROUND = r'''
import inspect, json, os, sys, time
sys.path.insert(0, sys.argv[1])
from pathlib import Path
from thermaltrack.flightlog.igc_fast import read_igc_fast
from thermaltrack.flightlog import pipeline as P
data = [(str(p), p.read_bytes()) for p in sorted(Path(sys.argv[2]).rglob("*.igc"))]
kw = {"backend": "compiled"} if "backend" in inspect.signature(P.detect_circling).parameters else {}
def chain(name, raw, acc):
    c = time.process_time
    t0 = c(); fl = read_igc_fast(name, data=raw, decoder="compiled"); t1 = c()
    tel = fl.telemetry
    circ = P.detect_circling(tel.time_s, tel.east_m, tel.north_m, fl.climb_alt_m, **kw); t2 = c()
    ws, _ = P.circling_wind(tel.time_s, tel.east_m, tel.north_m, circ, **kw); t3 = c()
    P.recorded_flight_preset(fl, circ, None if ws.is_calm_assumption else ws); t4 = c()
    pol, _ = P.guess_polar(fl); t5 = c()
    P.netto_from_flight(fl, ws, pol, **kw); t6 = c()
    for k, v in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)):
        acc[k] = acc.get(k, 0.0) + v
    return len(tel)
STAGES = ("read", "circling", "wind", "preset", "polar", "netto")
for n, r in data:
    chain(n, r, {})
best = None
for _ in range(5):
    acc = {}
    nfix = sum(chain(n, r, acc) for n, r in data)
    if best is None or sum(acc.values()) < sum(best.values()):
        best = acc
out = {k: v / nfix * 1e6 for k, v in best.items()}
out["front_us"] = sum(best.values()) / nfix * 1e6
out["fixes"] = nfix
out["compiled_front"] = bool(kw)
out["load"] = os.getloadavg()[0]
print(json.dumps(out))
'''


def one_round(src: str, archive: str) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}   # as Dask's workers run
    r = subprocess.run([sys.executable, "-c", ROUND, src, archive], capture_output=True, text=True, check=True, env=env)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = tree_arguments(__doc__.split("\n\n")[0], str(HERE.parent / "src"), str(HERE / "ab_front.json"))
    ap.add_argument("--flights", type=int, default=50)
    args = ap.parse_args(argv)
    sys.path.insert(0, args.b)
    from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as d:
        generate_archive(d, ArchiveConfig(n_flights=args.flights, n_hotspots=20, seed=1, hotspots_per_flight=(4, 8)))
        rounds = interleaved(args.rounds, lambda arm: one_round(getattr(args, arm), d))
    summary = paired_summary(rounds, STAGES + ("front_us",), suffix="_us_per_fix")
    save_json(args.out, {"a": args.a, "b": args.b, "flights": args.flights, "fixes": rounds[0]["a"]["fixes"],
                         "rounds": rounds, "summary": summary, **machine_record(load0)})
    print(json.dumps({k: {kk: round(vv, 3) for kk, vv in v.items() if kk != "ratios"} for k, v in summary.items()},
                     indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
