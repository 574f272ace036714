"""``thermaltrack track FILE [FILE|DIR ...]``: thermals from recorded flights.

Each FILE is an IGC file, an ArduPilot DataFlash ``.bin``, a MAVLink ``.tlog``, or a
``superlog.csv`` written by the live link (replayed from its logged ``w_hat``); the kind
is recognised from the content. Prints a table of thermals and writes into ``--out``:
thermals.csv, thermals.geojson, thermals.kml, thermals.cup, thermals.json, superlog.csv,
flight_map.html (an offline interactive map: the track coloured by climb, each thermal's
centre, drift and 2-sigma ellipse; open it from the file system), the figures
(track_energy.png, altitude_time.png, altitude_distance.png) and track_summary.json.
With several files or a folder (searched recursively for .igc, .bin, .tlog and
superlog*.csv), each flight gets its own folder under --out; a file that cannot be read is
reported in one line and the others still run (exit code 2 if any failed). --json prints
one JSON document per flight on standard output, one per line (docs/track.schema.json),
and nothing else there. Bad input: one line naming the file and the record, exit code 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..constants import MAX_ALL_UP_MASS_KG, MIN_ALL_UP_MASS_KG
from . import _validate as V

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser("track", help="find thermals in a recorded flight (IGC, .bin, .tlog, superlog.csv)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    from ..sensing.polar_presets import polar_names

    p.add_argument("file", nargs="*", metavar="FILE",
                   help="flight logs or folders of them (IGC, DataFlash .bin, MAVLink .tlog, or superlog.csv)")
    p.add_argument("--polar", default=None, metavar="NAME",
                   help=f"sink polar preset, case-insensitive: {', '.join(polar_names())} "
                        "(default: from the file's glider type, else its speeds); "
                        "'--polar list' prints them with aliases and sources")
    p.add_argument("--mass", type=_mass, default=None, metavar="KG",
                   help="the glider's all-up mass [kg] (pilot, ballast): the polar is scaled to it, speed and sink "
                        "by sqrt(mass / the preset's reference mass) (default: the preset's reference mass; "
                        "IGC headers carry no mass)")
    p.add_argument("--out", type=V.out_dir, default=None,
                   help="output directory (default: out/track/<file stem>; with several files, "
                        "one folder per file under it, default out/track)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON document per flight (one per line) instead of the text (docs/track.schema.json)")
    p.add_argument("--units", default="m/s,m", type=_units, metavar="CLIMB,HEIGHT",
                   help="units of the printed table and summary: m/s or kt for climbs, m or ft for heights "
                        "(default m/s,m; e.g. kt,ft); files and JSON stay SI")
    p.add_argument("--wind", default="auto", choices=["auto", "log", "circling", "none"],
                   help="wind the thermals drift with (the filter's drift) and the wind triangle uses (default auto: logged, else circling)")
    from ..presets import PRESETS

    p.add_argument("--preset", default="AUTO", type=_preset_name,
                   help="filter preset (default AUTO: RECORDED_FLIGHT, or RECORDED_FLIGHT_SLOW when the flight "
                        f"circles tighter than 60 m); one of AUTO, {', '.join(PRESETS)}")
    p.add_argument("--model", default="wharington", choices=["wharington", "gedeon"])
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--allow-no-date", action="store_true",
                   help="accept an IGC file without its HFDTE date (times relative to the first fix)")
    p.add_argument("--max-input-mb", type=V.positive, default=None, metavar="MIB",
                   help="refuse a log larger than this [MiB] (default: 16 for IGC and superlog, 512 for .bin and "
                        ".tlog; reading an IGC takes about 40 times its size in memory)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


#: the printed table's units: name -> factor from SI
CLIMB_UNITS = {"m/s": 1.0, "kt": 3600.0 / 1852.0}
HEIGHT_UNITS = {"m": 1.0, "ft": 1.0 / 0.3048}


def _preset_name(text: str) -> str:
    """AUTO or a preset of the registry (case-insensitive); the error lists them all."""
    from ..presets import PRESETS

    name = text.strip().upper()
    if name != "AUTO" and name not in PRESETS:
        raise argparse.ArgumentTypeError(f"unknown preset {text!r}; choose AUTO (the default) or one of "
                                         f"{', '.join(PRESETS)}")
    return name


_mass = V.number(MIN_ALL_UP_MASS_KG, MAX_ALL_UP_MASS_KG, why="all-up mass in kg")


def _units(text: str) -> tuple[str, str]:
    parts = [t.strip().lower() for t in text.split(",")]
    if len(parts) != 2 or parts[0] not in CLIMB_UNITS or parts[1] not in HEIGHT_UNITS:
        raise argparse.ArgumentTypeError(
            f"--units must be CLIMB,HEIGHT with CLIMB one of {', '.join(CLIMB_UNITS)} and HEIGHT one of "
            f"{', '.join(HEIGHT_UNITS)}, got {text!r}")
    return parts[0], parts[1]


def _fmt_table(analysis, units: tuple[str, str] = ("m/s", "m")) -> str:
    from ..report.exports import MEASURED, statuses

    cu, hu = units
    c, h = CLIMB_UNITS[cu], HEIGHT_UNITS[hu]
    rows = [("#", "flight", "start UTC", "min", "lat", "lon", f"climb {cu}", f"gain {hu}", f"base {hu}", f"top {hu}",
             f"W {cu}", "R m", "95% m")]
    for th in analysis.thermals:
        start = th.start_utc.strftime("%H:%M:%S") if th.start_utc else f"+{th.start_s:.0f}s"
        ws, rs = statuses(th, analysis.result.preset)
        w = f"{th.strength_mps * c:.2f}" if ws == MEASURED else ("bound" if ws == "at bound" else "n/d")
        r = f"{th.radius_m:.0f}" if rs == MEASURED else ("bound" if rs == "at bound" else "n/d")
        rows.append((str(th.index), str(getattr(th, "flight", "")), start, f"{th.duration_s / 60:.1f}",
                     f"{th.lat_deg:.5f}", f"{th.lon_deg:.5f}", f"{th.mean_climb_mps * c:.2f}",
                     f"{th.height_gain_m * h:.0f}", f"{th.base_m * h:.0f}", f"{th.top_m * h:.0f}", w, r,
                     f"{2.45 * th.sigma_m:.0f}"))
    widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows)


def _fmt_summary(stats, units: tuple[str, str]) -> str:
    """The flight summary line, as the analysers print it."""
    cu, hu = units
    c, h = CLIMB_UNITS[cu], HEIGHT_UNITS[hu]
    hours, rest = divmod(int(round(stats.duration_s)), 3600)
    climb = "-" if stats.average_climb_mps is None else f"{stats.average_climb_mps * c:.2f} {cu}"
    glide = "-" if stats.glide_ratio is None else f"{stats.glide_ratio:.0f}"
    return (f"flight summary: duration {hours}:{rest // 60:02d} h, distance {stats.track_distance_m / 1000:.1f} km "
            f"(track), circling {100 * stats.circling_fraction:.0f} %, {stats.n_thermals} thermals, "
            f"average climb {climb}, gain in thermals {stats.thermal_gain_m * h:.0f} {hu}, "
            f"glide ratio between thermals {glide}")


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigurationError, ThermaltrackError
    from ..flightlog.inputs import expand_inputs
    from ..presets import get_preset
    from ..sensing.polar_presets import describe_polars, get_polar

    if args.polar is not None and args.polar.strip().lower() == "list":
        print(describe_polars())
        return 0
    if not args.file:
        raise ConfigurationError("the FILE argument is required (a flight log), unless --polar list")
    if args.polar is not None:
        get_polar(args.polar)  # an unknown name fails here, before the file is read
    if args.preset == "AUTO":
        preset = None
    else:
        preset = get_preset(args.preset)
    inputs = expand_inputs(args.file)
    if not inputs:
        raise ConfigurationError(f"no flight logs (.igc, .bin, .tlog, superlog*.csv) in {', '.join(args.file)}")
    several = len(inputs) > 1
    failed = 0
    from ..report import background

    # on a second core (report/background.py): a worker imports matplotlib while this
    # process reads and analyses the flight, then draws the figures; the superlog is
    # written by a forked child beside the other exports. The same files as serially.
    figures = _PRESTARTED.pop() if _PRESTARTED else None
    parallel = figures is not None or background.available()
    if args.no_figures and figures is not None:
        figures.close()
        figures = None
    if parallel and not args.no_figures and figures is None:
        figures = background.start_worker("the figures", _prepare_figures)
    try:
        for path in inputs:
            if several:
                out = Path(args.out or Path("out") / "track") / path.stem
            else:
                out = Path(args.out) if args.out else Path("out") / "track" / path.stem
            try:
                doc = _track_one(path, args, preset, out, parallel=parallel, figures=figures)
            except ThermaltrackError as exc:
                if not several:
                    raise
                print(f"thermaltrack track: error: {exc}", file=sys.stderr)
                failed += 1
                continue
            if args.json:
                import json

                from ..report.io import to_jsonable

                print(json.dumps(to_jsonable(doc), allow_nan=False), flush=True)
    finally:
        if figures is not None:
            figures.close()
    return 2 if failed else 0


#: the figure worker :func:`prestart` started, until :func:`run` takes it
_PRESTARTED: list = []


def prestart(argv: list[str]):
    """Called by ``thermaltrack``'s entry with ``track``'s arguments before they are
    parsed: when they ask for figures (no ``--no-figures``, ``--help`` or ``--polar``;
    any abbreviation counts), the figure worker starts now, before numpy is imported, so
    that its numpy and matplotlib imports overlap this process's numpy, parser and
    analysis (numpy imported here first put 0.08 s more on the figures' path, measured:
    experiments/track_timeline.py). Returns what ends it if :func:`run` did not take it
    (a parse error), or None."""
    from ..report import background

    if any(a in ("-h", "--help") or a.startswith(("--no-f", "--po")) for a in argv) or not background.available():
        return None
    worker = background.start_worker("the figures", _prepare_figures)
    if worker is None:
        return None
    _PRESTARTED.append(worker)

    def release() -> None:
        while _PRESTARTED:
            _PRESTARTED.pop().close()

    return release


def _prepare_figures() -> None:
    """The figure worker's setup, in the child (the parent imports none of it)."""
    from ..report.track_figures import prepare_figures

    prepare_figures()


#: the ``--json`` document's schema (docs/track.schema.json)
JSON_SCHEMA_ID = "thermaltrack-track/1"


def _track_one(path: Path, args: argparse.Namespace, preset, out: Path, *, parallel: bool = False,
               figures=None) -> dict | None:
    """Track one file, write its outputs into ``out``, print its text (unless ``--json``);
    returns its ``--json`` document with ``--json`` (else None). ``parallel``: the
    superlog formatted with a forked child's help, the map page by another (without
    figures); ``figures``: a :class:`~thermaltrack.report.background.Worker` that
    draws them (else they are drawn here)."""
    from ..flightlog.load import load_flight
    from ..flightlog.pipeline import analyse_flight
    from ..flightlog.statistics import flight_statistics
    from ..report.exports import thermals_json

    from ..errors import ConfigurationError

    try:
        V.out_dir(str(out))  # the default folder too: checked before the analysis, not after it
    except argparse.ArgumentTypeError as exc:
        raise ConfigurationError(f"output folder {exc}") from None
    max_bytes = None if args.max_input_mb is None else int(args.max_input_mb * 2**20)
    flight = load_flight(path, require_date=not args.allow_no_date, max_input_bytes=max_bytes)
    n = len(flight.telemetry)
    bar = None
    if not args.quiet and n > 2000:
        from tqdm import tqdm

        bar = tqdm(total=n, desc=f"tracking {path.name}", unit="fix", file=sys.stderr, leave=False, disable=None)
    try:
        analysis = analyse_flight(flight, polar=args.polar, wind=args.wind, preset=preset, model=args.model,
                                  progress=None if bar is None else bar.update, mass_kg=args.mass)
    finally:
        if bar is not None:
            bar.close()
    paths = _write_outputs(analysis, out, parallel=parallel and figures is None)
    if not args.no_figures:
        paths.update(_figures(analysis, out, figures))
    off = analysis.offline
    stats = None
    if off is not None:
        stats = flight_statistics(flight.telemetry, off.segments, off.climbs, off.thermals)
    if args.json:  # the document only when it is printed (its thermals' rows again: 0.5-1.5 ms)
        doc = {"schema": JSON_SCHEMA_ID, "file": str(path), "kind": flight.kind,
               "start_utc": None if flight.start_utc is None else flight.start_utc.isoformat().replace("+00:00", "Z"),
               "summary": None if stats is None else stats.as_dict(), "out_dir": str(out),
               "energy_path": str(analysis.energy_path), "filter_preset": analysis.result.preset.name}
        doc |= thermals_json(analysis.thermals, preset=analysis.result.preset, offline=off,
                             source=Path(flight.telemetry.source).name, wind_source=analysis.wind.origin)
        return doc
    units = args.units
    print(flight.summary())
    for note in flight.notes + analysis.result.notes + (analysis.offline.notes if analysis.offline else ()):
        print(f"  note: {note}")
    pol = f"; polar {analysis.polar.name} ({analysis.polar_reason})" if analysis.polar is not None else ""
    print(f"energy rate: {analysis.energy_path}{pol}; wind: {analysis.wind.origin} (the filter's wind source: {analysis.result.wind_source})")
    print(f"filter preset: {analysis.result.preset.name} ({analysis.preset_reason})")
    if off is not None:
        segs = ", ".join(f"#{s.index} {s.duration_s / 60:.0f} min" for s in off.segments) or "none"
        print(f"flights in the file: {len(off.segments)} ({segs})")
        print(f"{len(off.thermals)} thermals ({off.climb_config.describe()}); "
              f"{len(off.no_lift)} circling without lift")
    print(f"filter: {len(analysis.result.thermals)} records; {sum(m.matched for m in analysis.matches)} of "
          f"{len(analysis.matches)} circling climbs > 0.5 m/s matched")
    if stats is not None:
        print(_fmt_summary(stats, units))
    if analysis.thermals:
        print(_fmt_table(analysis, units))
    print(f"wrote {len(paths)} files to {out}")
    return None


#: the share of the superlog's rows a forked child formats while this process writes the
#: other exports and then the rest (the exports, 15 ms, and the map page's child, 11 ms,
#: against the superlog's 45 ms: both cores end together near this share)
SUPERLOG_CHILD_SHARE = 0.75


def _write_outputs(analysis, out: Path, *, parallel: bool) -> dict[str, Path]:
    """The exports and the map page into ``out``; ``parallel``: the superlog (its
    float-to-text) and the map page (its track's JSON), the two longest, by forked
    children while this process writes the other exports (not while a figure worker
    imports matplotlib: the exports end before it does, and more processes would only
    slow it): the map page's child writes it, the superlog's formats the first
    :data:`SUPERLOG_CHILD_SHARE` of its rows while this process, after the exports,
    formats the rest and writes the file."""
    from ..report.exports import write_exports
    from ..report.flight_map import write_flight_map

    head = page = None
    if parallel:
        from ..flightlog.superlog import format_superlog_rows
        from ..report.background import start_background

        out.mkdir(parents=True, exist_ok=True)
        table = analysis.result.superlog_table()
        split = int(len(table) * SUPERLOG_CHILD_SHARE)
        head = start_background("superlog.csv", format_superlog_rows, table[:split])
        page = start_background("flight_map.html", write_flight_map, analysis.result, out)
    from ..fileio import deferred_sync

    try:
        # each file's fsync and rename beside the next one's formatting (fileio.deferred_sync)
        with deferred_sync():
            paths = write_exports(analysis.result, out, offline=analysis.offline, superlog=head is None)
            if head is not None:  # written before the map page, as the serial run does
                from ..flightlog.superlog import write_superlog_text

                tail = format_superlog_rows(table[split:])
                paths["superlog"] = write_superlog_text(out / "superlog.csv", head.result() + tail)
            # flight_map.html: offline, the thermal map's component
            paths["map"] = write_flight_map(analysis.result, out) if page is None else page.result()
    finally:
        for child in (head, page):
            if child is not None:
                child.close()
    return paths


def _figures(analysis, out: Path, figures) -> dict[str, Path]:
    """The figures and track_summary.json into ``out``: by the figure worker ``figures``
    (sent plain data: it imports none of the pipeline to read it), else here."""
    from ..report.track_figures import draw_figures, figure_data

    data = figure_data(analysis.result, w_hat_mps=analysis.w_hat_mps, thermals=analysis.thermals)
    if figures is None:
        return draw_figures(data, out)
    figures.submit(draw_figures, data, out, split=True)
    return figures.result()
