"""Where `thermaltrack track`'s CPU time goes, stage by stage in one process (docs/flights.md, Speed).

    PYTHONPATH=src MPLBACKEND=Agg python experiments/track_stages.py FLIGHT.igc [OUT_DIR]

Prints and writes ``OUT_DIR/track_stages.json`` (default ``out/track_stages``): the CPU
seconds (``time.process_time``) of each stage of the command's path in its order: the
imports (numpy, the CLI and its parser, the pipeline's modules), the read, the analysis
(wind, energy rate, the filter), the offline step (segments, climbs, smoother, fits), the
statistics, the exports (CSV, GeoJSON, KML, CUP, JSON, superlog, map page), matplotlib's
import and the figures; and whether the kernels were built ahead of time
(estimation/kernel_aot.py) and numba was imported. Run it in a fresh process: the
imports are what is measured first. The interpreter's own start (``python -c pass``,
about 0.02 s) comes before the first stage.
"""
from __future__ import annotations

import sys
import time

T = time.process_time
_t = [T()]
stages: dict[str, float] = {}


def _lap(name: str) -> None:
    now = T()
    stages[name] = round(now - _t[0], 4)
    _t[0] = now


def main(argv: list[str]) -> int:
    import numpy  # noqa: F401

    _lap("import numpy")
    from thermaltrack.cli import build_parser

    args = build_parser().parse_args(["track", argv[1], "--no-figures"])
    _lap("import thermaltrack.cli, parse track's arguments")
    from pathlib import Path

    from thermaltrack.flightlog import pipeline
    from thermaltrack.flightlog.load import load_flight
    from thermaltrack.flightlog.offline import offline_thermals
    from thermaltrack.flightlog.statistics import flight_statistics
    from thermaltrack.report.exports import write_exports
    from thermaltrack.report.flight_map import write_flight_map
    from thermaltrack.report.io import write_json

    _lap("import the pipeline and the exports")
    fl = load_flight(args.file[0])
    _lap("read the flight")
    a = pipeline.analyse_flight(fl, offline=False)
    _lap("analysis: wind, energy rate, the filter")
    off = offline_thermals(fl, a.result, w_fit_mps=None if a.netto is None else a.netto.w_raw_mps)
    _lap("offline step: segments, climbs, smoother, fits")
    flight_statistics(fl.telemetry, off.segments, off.climbs, off.thermals)
    _lap("flight statistics")
    out = Path(argv[2] if len(argv) > 2 else "out/track_stages")
    write_exports(a.result, out, offline=off)
    write_flight_map(a.result, out)
    _lap("exports and the map page")
    numba_loaded = "numba" in sys.modules
    from matplotlib.backends import backend_agg  # noqa: F401
    from matplotlib.figure import Figure  # noqa: F401

    _lap("import matplotlib (Figure, Agg)")
    from thermaltrack.report.track_figures import plot_track

    plot_track(a.result, out, w_hat_mps=a.w_hat_mps, thermals=off.thermals)
    _lap("figures (three PNG and the summary)")
    from thermaltrack.estimation import kernel_aot

    aot = kernel_aot.load() is not None
    for k, v in stages.items():
        print(f"{k:<50} {v:6.3f} s")
    total = sum(stages.values())
    no_fig = total - stages["import matplotlib (Figure, Agg)"] - stages["figures (three PNG and the summary)"]
    print(f"{'total (no figures)':<50} {no_fig:6.3f} s\n{'total':<50} {total:6.3f} s")
    print(f"kernels built ahead of time: {aot}; numba imported before the figures: {numba_loaded}")
    write_json(out / "track_stages.json", {"flight": Path(argv[1]).name, "n_fixes": len(fl.telemetry), "cpu_s": stages,
                                           "cpu_no_figures_s": no_fig, "cpu_total_s": total,
                                           "kernels_built_ahead_of_time": aot, "numba_imported": numba_loaded})
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
