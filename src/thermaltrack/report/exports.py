"""Thermal records out, in the files pilots' and researchers' tools open.

* ``thermals.csv``: one row per thermal (:data:`CSV_COLUMNS`; times ISO 8601 UTC);
* ``thermals.geojson``: a FeatureCollection (RFC 7946: lon, lat order), one Point per
  thermal with every field as properties, plus its drift line (base -> top) when the
  centre drifted;
* ``thermals.kml``: KML 2.2 for Google Earth: a placemark per thermal at its top
  altitude (absolute), the drift line, and the flight track; when the flight has UTC
  times the track is a ``gx:Track`` (Google's KML extension 2.2) with one ``<when>`` per
  fix, so Google Earth's time slider replays the flight (the thermals stay shown at
  every time); without UTC times a plain ``LineString``;
* ``thermals.cup``: SeeYou CUP waypoints (XCSoar, SeeYou, LK8000) through aerofiles'
  CUP writer: header ``name,code,country,lat,lon,elev,style,...``, latitude
  ``DDMM.mmmN``, longitude ``DDDMM.mmmE``, elevation with its unit (``1234.0m``; the
  thermal's base). The CUP format has no thermal style: style 18 ("marker", one of the
  styles 18-21 the newer CUP specification added; older readers such as aerofiles 1.5's
  show it as 0, "unknown", i.e. a plain waypoint) is used and the description says what
  it is (climb, gain, top, time);
* ``thermals.json``: the thermals, the flights within the file, the circling without
  lift and the thresholds, machine-readable;
* ``superlog.csv``: the thesis's 16 columns (:mod:`thermaltrack.flightlog.superlog`).

A number the data did not determine is never written as if measured: W and R carry a
status (``measured``, ``at bound`` -- the filter's clamp or the fit's bound --, ``not
determined`` -- a flat likelihood); unless ``measured`` the number is left empty in the
CSV, ``null`` in GeoJSON/JSON, and KML/CUP descriptions say "not determined" or "at
bound". A trusted thermal's centre has a status too (``centre_status``: ``fitted``, or
``bounded by the circles`` when the data's optimum lay outside the circled area and the
centre written is the area's best point; KML/CUP descriptions say so). The thermals written are the trusted ones of :mod:`thermaltrack.flightlog.offline`
when given (``offline=``), else the filter's records with their clamps flagged.

Every file is written atomically (temporary file in the same directory, then rename).
"""
from __future__ import annotations

import csv
import functools
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from ..flightlog.superlog import write_superlog
from ..flightlog.tracking import ThermalRecord, TrackResult
from .io import escape_markup, write_atomic, write_json

#: XML text escaping (&, <, >): xml.sax.saxutils.escape's, without its import of urllib.request (http, ssl: 20 ms)
escape = functools.partial(escape_markup, quote=False)

__all__ = ["CSV_COLUMNS", "thermals_csv", "thermals_geojson", "thermals_kml", "thermals_cup", "write_exports",
           "CUP_STYLE_THERMAL"]

#: SeeYou CUP style code used for thermals ("marker"; the format has no thermal style)
CUP_STYLE_THERMAL = 18

CSV_COLUMNS = (
    "index", "start_utc", "end_utc", "duration_s", "lat", "lon", "strength_mps", "radius_m", "mean_climb_mps",
    "height_gain_m", "base_m", "top_m", "base_lat", "base_lon", "top_lat", "top_lon", "strength_sd_mps",
    "radius_sd_m", "centre_sigma_m", "mean_w_hat_mps", "drift_east_mps", "drift_north_mps", "start_s", "end_s",
    "strength_status", "radius_status", "ellipse_major_m", "ellipse_minor_m", "ellipse_azimuth_deg",
    "ellipse_probability", "flight", "turns", "circle_radius_m", "wind_source", "centre_status",
)

MEASURED, AT_BOUND, NOT_DETERMINED = "measured", "at bound", "not determined"


def _clamp_status(value: float, clamp: tuple[float, float] | None) -> str:
    if clamp is None or not math.isfinite(value):
        return MEASURED if math.isfinite(value) else NOT_DETERMINED
    lo, hi = clamp
    tol = 1e-6 * max(abs(lo), abs(hi), 1.0)
    return AT_BOUND if (value <= lo + tol or value >= hi - tol) else MEASURED


def statuses(th, preset=None) -> tuple[str, str]:
    """(W status, R status) of a thermal: its own for a trusted one, the clamps for a filter record."""
    if hasattr(th, "strength_status"):
        return th.strength_status, th.radius_status
    return (_clamp_status(th.strength_mps, getattr(preset, "strength_clamp_mps", None)),
            _clamp_status(th.radius_m, getattr(preset, "radius_clamp_m", None)))


def _ellipse(th) -> tuple[float, float, float, float]:
    from ..estimation.thermal_fit import ellipse_axes

    ve, vn, c = th.centre_cov_m2
    p = 0.95
    a, b, az = ellipse_axes([[ve, c], [c, vn]], p)
    return a, b, az, p


def _iso(th: ThermalRecord, which: str) -> str:
    dt = th.start_utc if which == "start" else th.end_utc
    return "" if dt is None else dt.isoformat(timespec="seconds").replace("+00:00", "Z")


def _row(th: ThermalRecord, preset=None, wind_source: str | None = None) -> dict[str, object]:
    ws, rs = statuses(th, preset)
    a, b, az, p = _ellipse(th)
    turns = getattr(th, "turns", None)
    cr = getattr(th, "circle_radius_m", None)
    return {
        "index": th.index, "start_utc": _iso(th, "start"), "end_utc": _iso(th, "end"),
        "duration_s": round(th.duration_s, 1), "lat": round(th.lat_deg, 7), "lon": round(th.lon_deg, 7),
        "strength_mps": round(th.strength_mps, 3), "radius_m": round(th.radius_m, 1),
        "mean_climb_mps": round(th.mean_climb_mps, 3), "height_gain_m": round(th.height_gain_m, 1),
        "base_m": round(th.base_m, 1), "top_m": round(th.top_m, 1),
        "base_lat": round(th.base_lat_deg, 7), "base_lon": round(th.base_lon_deg, 7),
        "top_lat": round(th.top_lat_deg, 7), "top_lon": round(th.top_lon_deg, 7),
        "strength_sd_mps": round(th.strength_sd_mps, 3), "radius_sd_m": round(th.radius_sd_m, 1),
        "centre_sigma_m": round(th.sigma_m, 1), "mean_w_hat_mps": round(th.mean_w_hat_mps, 3),
        "drift_east_mps": round(th.drift_east_mps, 2), "drift_north_mps": round(th.drift_north_mps, 2),
        "start_s": round(th.start_s, 1), "end_s": round(th.end_s, 1),
        "strength_status": ws, "radius_status": rs, "ellipse_major_m": round(a, 1), "ellipse_minor_m": round(b, 1),
        "ellipse_azimuth_deg": round(az, 1), "ellipse_probability": p, "flight": getattr(th, "flight", None),
        "turns": None if turns is None else round(turns, 2), "circle_radius_m": None if cr is None else round(cr, 1),
        "wind_source": getattr(th, "wind_source", wind_source),  # where the drift's wind came from
        "centre_status": getattr(th, "centre_status", None),     # a trusted thermal's: fitted / bounded by the circles
    } | ({} if ws == MEASURED else {"strength_mps": None, "strength_sd_mps": None}) \
      | ({} if rs == MEASURED else {"radius_m": None, "radius_sd_m": None})


def thermals_csv(thermals: list[ThermalRecord], preset=None, wind_source: str | None = None) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for th in thermals:
        w.writerow({k: ("" if v is None else v) for k, v in _row(th, preset, wind_source).items()})
    return buf.getvalue()


def _clean(row: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def thermals_geojson(thermals: list[ThermalRecord], *, source: str = "", preset=None, no_lift=(),
                     wind_source: str | None = None) -> str:
    """GeoJSON; ``no_lift``: circling pieces without lift (:class:`~thermaltrack.flightlog.climbs.Climb`)
    as ``(climb, lat, lon)``, written as points of kind "circling without lift"."""
    feats = []
    for th in thermals:
        props = _clean(_row(th, preset, wind_source))
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [round(th.lon_deg, 7), round(th.lat_deg, 7)]},
                      "properties": dict(props, kind="thermal")})
        if (th.base_lat_deg, th.base_lon_deg) != (th.top_lat_deg, th.top_lon_deg):
            feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [
                [round(th.base_lon_deg, 7), round(th.base_lat_deg, 7)], [round(th.top_lon_deg, 7), round(th.top_lat_deg, 7)]]},
                "properties": {"index": th.index, "kind": "drift (base to top)"}})
    for c, lat, lon in no_lift:
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [round(lon, 7), round(lat, 7)]},
                      "properties": {"kind": "circling without lift", "start_s": round(c.start_s, 1),
                                     "end_s": round(c.end_s, 1), "mean_climb_mps": round(c.mean_climb_mps, 3),
                                     "height_gain_m": round(c.height_gain_m, 1), "turns": round(c.turns, 2)}})
    head = {"type": "FeatureCollection", "name": "thermals", "source": source}
    if wind_source is not None:
        head["wind_source"] = wind_source
    return json.dumps(dict(head, features=feats),
                      indent=1, allow_nan=False) + "\n"


def _wr_text(th, preset) -> str:
    ws, rs = statuses(th, preset)
    w = f"W {th.strength_mps:.1f} m/s" if ws == MEASURED else f"W {ws}"
    r = f"R {th.radius_m:.0f} m" if rs == MEASURED else f"R {rs}"
    a, b, _, p = _ellipse(th)
    cs = getattr(th, "centre_status", None)
    bound = f" ({cs})" if cs not in (None, "fitted") else ""
    return f"{w}, {r}, centre{bound} within {a:.0f} x {b:.0f} m ({p:.0%})"


def _kml_when(epoch_s: np.ndarray) -> list[str]:
    """XML Schema dateTime in UTC (``2011-09-02T10:20:35Z``), milliseconds only when a time has them."""
    t = np.asarray(epoch_s, dtype=float)
    ms = np.round(t * 1000.0).astype(np.int64)
    spec = "seconds" if np.all(ms % 1000 == 0) else "milliseconds"
    # numpy's datetime64 text is datetime.isoformat's for these specs, a whole flight at once
    text = np.datetime_as_string(ms.astype("datetime64[ms]"), unit="s" if spec == "seconds" else "ms")
    return [w + "Z" for w in text.tolist()]


def _per_fix(template: str, *columns: np.ndarray) -> str:
    """``template % (column values of fix k)`` for every fix, joined: one ``%`` over the
    template repeated (the same text as an f-string per fix with the same format specs,
    ``%.6f`` is ``format(x, ".6f")``, in a quarter of the time: docs/flights.md, "Speed")."""
    n = len(columns[0]) if columns else 0
    return (template * n) % tuple(np.column_stack(columns).ravel().tolist()) if n else ""


def thermals_kml(thermals: list[ThermalRecord], *, track: tuple | None = None, name: str = "thermals",
                 preset=None, no_lift=(), track_epoch_s: np.ndarray | None = None) -> str:
    """KML 2.2; ``track`` = (lat_deg, lon_deg, alt_m) arrays of the flight, optional;
    ``track_epoch_s`` = the fixes' UTC times as UNIX seconds (same length), optional: with
    them the track is a ``gx:Track`` with a ``<when>`` per fix (Google Earth's time slider),
    without them a ``LineString``; fixes with a non-finite position are left out of either.
    ``no_lift`` as for :func:`thermals_geojson` (grey placemarks "circling without lift")."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<kml xmlns="http://www.opengis.net/kml/2.2" xmlns:gx="http://www.google.com/kml/ext/2.2">', "<Document>",
           f"<name>{escape(name)}</name>",
           '<Style id="thermal"><IconStyle><color>ff00a5ff</color><scale>1.1</scale><Icon>'
           "<href>http://maps.google.com/mapfiles/kml/shapes/target.png</href></Icon></IconStyle></Style>",
           '<Style id="drift"><LineStyle><color>ff0000ff</color><width>3</width></LineStyle></Style>',
           '<Style id="track"><IconStyle><Icon><href>http://maps.google.com/mapfiles/kml/shapes/airports.png</href>'
           "</Icon></IconStyle><LineStyle><color>ffffff00</color><width>1.5</width></LineStyle></Style>",
           '<Style id="nolift"><IconStyle><color>ff909090</color><scale>0.7</scale><Icon>'
           "<href>http://maps.google.com/mapfiles/kml/shapes/placemark_circle.png</href></Icon></IconStyle></Style>"]
    for th in thermals:
        desc = (f"climb {th.mean_climb_mps:.1f} m/s, gain {th.height_gain_m:.0f} m, base {th.base_m:.0f} m, "
                f"top {th.top_m:.0f} m, {_wr_text(th, preset)}, "
                f"{_iso(th, 'start')} to {_iso(th, 'end')}")
        out.append(f"<Placemark><name>T{th.index} {th.mean_climb_mps:.1f} m/s</name>"
                   f"<description>{escape(desc)}</description><styleUrl>#thermal</styleUrl>"
                   f"<Point><altitudeMode>absolute</altitudeMode><coordinates>{th.lon_deg:.7f},{th.lat_deg:.7f},"
                   f"{th.top_m:.1f}</coordinates></Point></Placemark>")
        out.append(f"<Placemark><name>T{th.index} drift</name><styleUrl>#drift</styleUrl><LineString>"
                   f"<altitudeMode>absolute</altitudeMode><coordinates>{th.base_lon_deg:.7f},{th.base_lat_deg:.7f},"
                   f"{th.base_m:.1f} {th.top_lon_deg:.7f},{th.top_lat_deg:.7f},{th.top_m:.1f}</coordinates>"
                   "</LineString></Placemark>")
    for c, lat, lon in no_lift:
        out.append(f"<Placemark><name>circling without lift</name><description>{escape(f'mean climb {c.mean_climb_mps:.2f} m/s, {c.turns:.1f} turns, {c.duration_s:.0f} s: not a thermal')}"
                   f"</description><styleUrl>#nolift</styleUrl><Point><coordinates>{lon:.7f},{lat:.7f},0</coordinates>"
                   "</Point></Placemark>")
    if track is not None:
        lat, lon, alt = (np.asarray(a, dtype=float) for a in track)
        ok = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt)
        if track_epoch_s is not None:
            t = np.asarray(track_epoch_s, dtype=float)
            if t.shape != lat.shape:
                raise ValueError(f"track_epoch_s has {t.shape[0]} times for {lat.shape[0]} fixes")
            ok &= np.isfinite(t)
            whens = "".join(["<when>" + "</when><when>".join(_kml_when(t[ok])) + "</when>"] if ok.any() else [])
            coords = _per_fix("<gx:coord>%.6f %.6f %.1f</gx:coord>", lon[ok], lat[ok], alt[ok])
            out.append("<Placemark><name>flight</name><styleUrl>#track</styleUrl><gx:Track><altitudeMode>absolute"
                       f"</altitudeMode>{whens}{coords}</gx:Track></Placemark>")
        else:
            coords = _per_fix("%.6f,%.6f,%.1f ", lon[ok], lat[ok], alt[ok])[:-1]
            out.append("<Placemark><name>flight</name><styleUrl>#track</styleUrl><LineString><altitudeMode>absolute"
                       f"</altitudeMode><coordinates>{coords}</coordinates></LineString></Placemark>")
    out += ["</Document>", "</kml>"]
    return "\n".join(out) + "\n"


def thermals_cup(thermals: list[ThermalRecord], preset=None) -> bytes:
    """SeeYou CUP bytes (aerofiles' writer; CRLF line ends as SeeYou writes them)."""
    from aerofiles.seeyou import Writer

    buf = io.BytesIO()
    w = Writer(buf)
    for th in thermals:
        when = _iso(th, "start")[11:16] if th.start_utc else f"t+{th.start_s:.0f}s"
        w.write_waypoint(
            name=f"T{th.index:02d} {th.mean_climb_mps:.1f}ms", shortname=f"T{th.index:02d}", country="",
            latitude=th.lat_deg, longitude=th.lon_deg, elevation=(round(th.base_m, 1), "m"), style=CUP_STYLE_THERMAL,
            description=(f"thermal {th.mean_climb_mps:.1f} m/s, gain {th.height_gain_m:.0f} m, top {th.top_m:.0f} m, "
                         f"{when} UTC; {_wr_text(th, preset)}"))
    return buf.getvalue()


def thermals_json(thermals, *, preset=None, offline=None, source: str = "", wind_source: str = "") -> dict:
    """The machine-readable record: thermals (unmeasured numbers null), flights, circling without lift."""
    out: dict[str, object] = {"source": source, "wind_source": wind_source,
                              "thermals": [_clean(_row(th, preset)) for th in thermals]}
    if offline is not None:
        from ..flightlog.offline import segment_statistics

        out["thermal_definition"] = offline.climb_config.describe()
        out["flights"] = segment_statistics(offline)
        out["circling_without_lift"] = [
            {"start_s": round(c.start_s, 1), "end_s": round(c.end_s, 1), "mean_climb_mps": round(c.mean_climb_mps, 3),
             "height_gain_m": round(c.height_gain_m, 1), "turns": round(c.turns, 2)} for c in offline.no_lift]
    return out


def write_exports(result: TrackResult, out_dir: str | os.PathLike[str], *, offline=None,
                  superlog: bool = True) -> dict[str, Path]:
    """Write thermals.csv/.geojson/.kml/.cup/.json and superlog.csv into ``out_dir``.

    ``offline``: an :class:`~thermaltrack.flightlog.offline.OfflineResult`; its thermals
    are written (else the filter's records, ``result.thermals``). ``superlog=False``:
    not superlog.csv (the caller writes it: ``thermaltrack track`` beside these).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tel = result.flight.telemetry
    th = result.thermals if offline is None else offline.thermals
    pre = result.preset
    no_lift = []
    if offline is not None and offline.no_lift:
        from ..geo import enu_to_geodetic

        de, dn = result.wind.displacement(tel.time_s)
        for c in offline.no_lift:
            tm = 0.5 * (c.start_s + c.end_s)
            e = c.circle_east_m + float(np.interp(tm, tel.time_s, de))
            n = c.circle_north_m + float(np.interp(tm, tel.time_s, dn))
            lat, lon, _ = enu_to_geodetic(e, n, 0.0, tel.home)
            no_lift.append((c, float(lat), float(lon)))
    src = Path(tel.source).name
    paths = {
        "csv": write_atomic(out / "thermals.csv", thermals_csv(th, pre, result.wind_source)),
        "geojson": write_atomic(out / "thermals.geojson", thermals_geojson(th, source=src, preset=pre, no_lift=no_lift,
                                                                             wind_source=result.wind_source)),
        "kml": write_atomic(out / "thermals.kml", thermals_kml(
            th, track=(tel.lat_deg, tel.lon_deg, tel.alt_m), name=f"thermals: {src}", preset=pre, no_lift=no_lift,
            track_epoch_s=None if result.flight.start_utc is None else result.flight.epoch_s(tel.time_s))),
        "cup": write_atomic(out / "thermals.cup", thermals_cup(th, pre)),
        "json": write_json(out / "thermals.json", thermals_json(th, preset=pre, offline=offline, source=src,
                                                                 wind_source=result.wind.origin)),
    }
    if superlog:
        paths["superlog"] = write_superlog(out / "superlog.csv", result.superlog_table())
    return paths
