"""Where a flight's time goes in ``thermaltrack map``'s per-flight pipeline: CPU per stage.

    OPENBLAS_NUM_THREADS=1 nice -n 10 python tools/map_stages.py --flights 50 --repeat 3 --out out/map_stages

Generates a synthetic archive of ``--flights`` flights (in a temporary folder, deleted after;
never committed), runs :func:`thermaltrack.maps.flights.process_many` on batches of up to 64
flights (a worker's task) once to load the kernels, then again with each stage wrapped in a CPU timer
(``time.process_time``): the reader, circling, the wind, the energy rate, the filter and its
thermal records (``track_flight``), the trusted-thermal stage (``offline_thermals``: climbs,
smoother, one fit per thermal; and inside it the segments, the climbs, the smoother and the
fits; inside track_flight the near spans, the record cutting and the records), the
flights' rows (``_rows``: the cells inside) and the batch's ground sources. With trusted thermals and with
``--thermals filter``. Writes ``map_stages.json`` (seconds, share and CPU us per fix of each
stage, and the load average). Run it with ``OPENBLAS_NUM_THREADS=1``: Dask's workers run so
(its nanny sets it), and a threaded BLAS on a loaded machine costs more than it gives here.
Stages nest (the reader's ``Telemetry`` is inside the reader, the climbs inside
``offline_thermals``, the cells inside ``_rows``), so the shares do not add to 100 %; ``rest``
is the total less the top-level stages (``process_many``'s own work, the ground level).
"""
from __future__ import annotations

import argparse
import functools
import importlib
import json
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

STAGES = [
    ("thermaltrack.flightlog.igc_fast", "read_igc_fast"), ("thermaltrack.flightlog.pipeline", "detect_circling"),
    ("thermaltrack.flightlog.pipeline", "circling_wind"), ("thermaltrack.flightlog.pipeline", "netto_from_flight"),
    ("thermaltrack.flightlog.pipeline", "guess_polar"), ("thermaltrack.flightlog.pipeline", "recorded_flight_preset"),
    ("thermaltrack.flightlog.pipeline", "track_flight"), ("thermaltrack.flightlog.pipeline", "offline_thermals"),
    ("thermaltrack.flightlog.pipeline", "match_climbs"), ("thermaltrack.maps.flights", "track_cells"),
    ("thermaltrack.maps.flights", "flight_id"),
    # inside offline_thermals (the trusted-thermal stage) and track_flight
    ("thermaltrack.flightlog.offline", "flight_segments"), ("thermaltrack.flightlog.offline", "find_climbs"),
    ("thermaltrack.flightlog.offline", "urts_smooth"), ("thermaltrack.flightlog.offline", "fit_thermal"),
    ("thermaltrack.flightlog.offline", "fit_thermals"),   # the compiled path's fits, a flight's in one call
    ("thermaltrack.flightlog.tracking", "_near_span_bounds"), ("thermaltrack.flightlog.tracking", "_cut_records_fast"),
    ("thermaltrack.flightlog.tracking", "_records"), ("thermaltrack.maps.flights", "_ground_sources"),
    ("thermaltrack.maps.flights", "_rows"),
]
#: flights per call of process_many, as the engine's automatic batches at most (engine.BATCH_SIZE_BOUNDS)
BATCH = 64


#: stages timed inside others (their parents' rows hold them)
INNER = {"flight_segments", "find_climbs", "urts_smooth", "fit_thermal", "fit_thermals", "_near_span_bounds", "_cut_records_fast",
         "_records", "track_cells"}


def _wrap(acc: dict[str, float], modname: str, fname: str):
    """Time ``modname.fname`` into ``acc``; returns a function that puts the original back."""
    mod = importlib.import_module(modname)
    f = getattr(mod, fname)

    @functools.wraps(f)
    def timed(*a, **k):
        c0 = time.process_time()
        try:
            return f(*a, **k)
        finally:
            acc[fname] += time.process_time() - c0

    setattr(mod, fname, timed)
    return lambda: setattr(mod, fname, f)


def measure(data: list[tuple[str, bytes]], repeat: int = 3) -> dict:
    """CPU per stage of ``process_many`` over ``data`` (``(name, bytes)``), with trusted thermals
    and with ``--thermals filter``: the least of ``repeat`` timed passes after a first untimed one."""
    import thermaltrack.maps.flights as mf

    acc: dict[str, float] = defaultdict(float)
    undo = [_wrap(acc, modname, fname) for modname, fname in STAGES]
    runs = {}
    try:
        for trusted in (True, False):
            cfg = mf.FlightWorkConfig(trusted=trusted)
            batches = [data[k:k + BATCH] for k in range(0, len(data), BATCH)]
            for b in batches:   # kernels compiled or loaded, modules imported
                mf.process_many(b, cfg)
            best = None
            for _ in range(max(repeat, 1)):
                acc.clear()
                c0 = time.process_time()
                n = sum(o.n_fixes for b in batches for o in mf.process_many(b, cfg))   # as a worker's task
                total = time.process_time() - c0
                if best is None or total < best[1]:
                    best = (dict(acc), total)
            stage_s, total = best
            stage_s["rest"] = total - sum(v for k, v in stage_s.items() if k not in INNER)
            stages = {k: {"cpu_s": v, "share": v / total, "cpu_us_per_fix": v / n * 1e6, "inner": k in INNER}
                      for k, v in sorted(stage_s.items(), key=lambda kv: -kv[1])}
            runs["trusted" if trusted else "filter"] = {"fixes": n, "flights": len(data), "cpu_s": total,
                                                        "fixes_per_cpu_s": n / total, "cpu_us_per_fix": total / n * 1e6,
                                                        "stages": stages}
    finally:
        for u in undo:
            u()
    return runs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="out/map_stages")
    ap.add_argument("--repeat", type=int, default=1, help="timed passes per mode; the one with the least CPU is kept")
    args = ap.parse_args(argv)
    from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

    result = {"flights": args.flights, "seed": args.seed, "repeat": args.repeat, "load_average_at_start": list(os.getloadavg()),
              "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "runs": {}}
    with tempfile.TemporaryDirectory() as d:
        generate_archive(d, ArchiveConfig(n_flights=args.flights, n_hotspots=20, seed=args.seed,
                                          hotspots_per_flight=(4, 8)))
        data = [(str(p), p.read_bytes()) for p in sorted(Path(d).rglob("*.igc"))]
        result["runs"] = measure(data, args.repeat)
    for label, r in result["runs"].items():
        print(f"{label}: {r['flights']} flights, {r['fixes']} fixes, {r['cpu_s']:.3f} CPU s, "
              f"{r['fixes_per_cpu_s']:,.0f} fixes per CPU s")
        for k, v in r["stages"].items():
            print(f"  {k:24s} {v['cpu_s']:7.3f} s {v['share']:6.1%} {v['cpu_us_per_fix']:6.2f} us/fix")
    result["load_average_at_end"] = list(os.getloadavg())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".map_stages.json.tmp"
    tmp.write_text(json.dumps(result, indent=1) + "\n")
    os.replace(tmp, out / "map_stages.json")
    print(f"wrote {out / 'map_stages.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
