"""``thermaltrack map INPUT... --out DIR``: thermal hotspot maps from an archive of flights.

INPUTs are flight logs (IGC, DataFlash .bin, MAVLink .tlog), folders (searched
recursively), glob patterns (quote them) and .zip / .tar(.gz) archives of them. Every flight
goes through the one tracking pipeline; the thermal catalogue (partitioned Parquet, with a
manifest: a re-run resumes and never processes a flight twice) goes to DIR/catalogue/, the
map to DIR: map.html (offline, open it from the file system), cells.geojson,
cells.parquet (GeoParquet), cells.kml, hotspots.cup, failures.csv, summary.json.
Runs on this machine's cores (--workers N, a local Dask cluster on loopback) or on an
existing Dask cluster (--scheduler ADDRESS). See docs/maps.md.
"""
from __future__ import annotations

import argparse
import os
import sys

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("map", help="thermal hotspot map from many flights (IGC archives, folders, zip/tar)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="files, folders, glob patterns, .zip/.tar archives")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (a re-run into it resumes)")
    p.add_argument("--resolution", type=int, default=7, metavar="RES",
                   help="H3 resolution of the map's cells, 0..8 (default 7: 5.2 km^2 hexagons, 1.4 km edge)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of a local Dask cluster on loopback; 0 runs in this process "
                        "(default: the number of cores, 0 when there is one)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask distributed cluster, e.g. tcp://10.0.0.5:8786 (default: none)")
    p.add_argument("--min-thermals", type=int, default=5, metavar="N",
                   help="a hotspot has at least N thermals (default 5)")
    p.add_argument("--batch-size", type=int, default=0, metavar="N",
                   help="flights per task (default 0: automatic, the archive over 8 tasks per worker, 8..128)")
    p.add_argument("--thermals", default="trusted", choices=["trusted", "filter"],
                   help="trusted: the pipeline's trusted thermals (smoothed filter, one fit per thermal; as track "
                        "prints); filter: the forward filter's records, about 3x faster (default trusted)")
    p.add_argument("--tracks", action="store_true", help="draw the flights' tracks on the HTML map (default: off)")
    p.add_argument("--keep-names", action="store_true",
                   help="store pilot names and registrations from the IGC headers (default: not stored)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (it is off anyway when not on a terminal)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigurationError
    from ..maps.engine import MapConfig, run_map

    if not 0 <= args.resolution <= 8:
        raise ConfigurationError(f"--resolution must be 0..8, got {args.resolution}")
    if args.batch_size < 0:
        raise ConfigurationError(f"--batch-size must be >= 0 (0: automatic), got {args.batch_size}")
    if args.workers is not None and args.workers < 0:
        raise ConfigurationError(f"--workers must be >= 0, got {args.workers}")
    workers = args.workers
    if workers is None:
        n = os.cpu_count() or 1
        workers = n if n > 1 else 0
    cfg = MapConfig(resolution=args.resolution, min_thermals=args.min_thermals, batch_size=args.batch_size,
                    keep_names=args.keep_names, tracks=args.tracks, trusted=args.thermals == "trusted")
    r = run_map(args.inputs, args.out, cfg, workers=0 if args.scheduler else workers, scheduler=args.scheduler,
                quiet=args.quiet)
    rate = r.n_fixes / r.elapsed_s if r.elapsed_s > 0 else float("nan")
    print(f"{r.n_inputs} inputs: {r.n_processed} flights processed ({r.n_failed} failed, see failures.csv), "
          f"{r.n_already_done} already in the catalogue, {r.n_duplicates} duplicates; "
          f"{r.n_fixes} fixes in {r.elapsed_s:.1f} s ({rate:,.0f} fixes/s, {r.executor})", file=sys.stderr)
    print(f"{r.n_cells} cells, {r.n_hotspots} hotspots -> {r.outputs.get('html')}")
    return 0
