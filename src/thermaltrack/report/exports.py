"""Thermal records out, in the files pilots' and researchers' tools open.

* ``thermals.csv``: one row per thermal (:data:`CSV_COLUMNS`; times ISO 8601 UTC);
* ``thermals.geojson``: a FeatureCollection (RFC 7946: lon, lat order), one Point per
  thermal with every field as properties, plus its drift line (base -> top) when the
  centre drifted;
* ``thermals.kml``: KML 2.2 for Google Earth: a placemark per thermal at its top
  altitude (absolute), the drift line, and the flight track;
* ``thermals.cup``: SeeYou CUP waypoints (XCSoar, SeeYou, LK8000) through aerofiles'
  CUP writer: header ``name,code,country,lat,lon,elev,style,...``, latitude
  ``DDMM.mmmN``, longitude ``DDDMM.mmmE``, elevation with its unit (``1234.0m``; the
  thermal's base). The CUP format has no thermal style: style 18 ("marker", one of the
  styles 18-21 the newer CUP specification added; older readers such as aerofiles 1.5's
  show it as 0, "unknown", i.e. a plain waypoint) is used and the description says what
  it is (climb, gain, top, time);
* ``superlog.csv``: the thesis's 16 columns (:mod:`thermaltrack.flightlog.superlog`).

Every file is written atomically (temporary file in the same directory, then rename).
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from xml.sax.saxutils import escape

from ..flightlog.superlog import write_superlog
from ..flightlog.tracking import ThermalRecord, TrackResult
from .io import write_atomic

__all__ = ["CSV_COLUMNS", "thermals_csv", "thermals_geojson", "thermals_kml", "thermals_cup", "write_exports",
           "CUP_STYLE_THERMAL"]

#: SeeYou CUP style code used for thermals ("marker"; the format has no thermal style)
CUP_STYLE_THERMAL = 18

CSV_COLUMNS = (
    "index", "start_utc", "end_utc", "duration_s", "lat", "lon", "strength_mps", "radius_m", "mean_climb_mps",
    "height_gain_m", "base_m", "top_m", "base_lat", "base_lon", "top_lat", "top_lon", "strength_sd_mps",
    "radius_sd_m", "centre_sigma_m", "mean_w_hat_mps", "drift_east_mps", "drift_north_mps", "start_s", "end_s",
)


def _iso(th: ThermalRecord, which: str) -> str:
    dt = th.start_utc if which == "start" else th.end_utc
    return "" if dt is None else dt.isoformat(timespec="seconds").replace("+00:00", "Z")


def _row(th: ThermalRecord) -> dict[str, object]:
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
    }


def thermals_csv(thermals: list[ThermalRecord]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for th in thermals:
        w.writerow(_row(th))
    return buf.getvalue()


def thermals_geojson(thermals: list[ThermalRecord], *, source: str = "") -> str:
    feats = []
    for th in thermals:
        props = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in _row(th).items()}
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [round(th.lon_deg, 7), round(th.lat_deg, 7)]},
                      "properties": dict(props, kind="thermal")})
        if (th.base_lat_deg, th.base_lon_deg) != (th.top_lat_deg, th.top_lon_deg):
            feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [
                [round(th.base_lon_deg, 7), round(th.base_lat_deg, 7)], [round(th.top_lon_deg, 7), round(th.top_lat_deg, 7)]]},
                "properties": {"index": th.index, "kind": "drift (base to top)"}})
    return json.dumps({"type": "FeatureCollection", "name": "thermals", "source": source, "features": feats},
                      indent=1, allow_nan=False) + "\n"


def thermals_kml(thermals: list[ThermalRecord], *, track: tuple | None = None, name: str = "thermals") -> str:
    """KML 2.2; ``track`` = (lat_deg, lon_deg, alt_m) arrays of the flight, optional."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>', '<kml xmlns="http://www.opengis.net/kml/2.2">', "<Document>",
           f"<name>{escape(name)}</name>",
           '<Style id="thermal"><IconStyle><color>ff00a5ff</color><scale>1.1</scale><Icon>'
           "<href>http://maps.google.com/mapfiles/kml/shapes/target.png</href></Icon></IconStyle></Style>",
           '<Style id="drift"><LineStyle><color>ff0000ff</color><width>3</width></LineStyle></Style>',
           '<Style id="track"><LineStyle><color>ffffff00</color><width>1.5</width></LineStyle></Style>']
    for th in thermals:
        desc = (f"climb {th.mean_climb_mps:.1f} m/s, gain {th.height_gain_m:.0f} m, base {th.base_m:.0f} m, "
                f"top {th.top_m:.0f} m, W {th.strength_mps:.1f} m/s, R {th.radius_m:.0f} m, "
                f"{_iso(th, 'start')} to {_iso(th, 'end')}")
        out.append(f"<Placemark><name>T{th.index} {th.mean_climb_mps:.1f} m/s</name>"
                   f"<description>{escape(desc)}</description><styleUrl>#thermal</styleUrl>"
                   f"<Point><altitudeMode>absolute</altitudeMode><coordinates>{th.lon_deg:.7f},{th.lat_deg:.7f},"
                   f"{th.top_m:.1f}</coordinates></Point></Placemark>")
        out.append(f"<Placemark><name>T{th.index} drift</name><styleUrl>#drift</styleUrl><LineString>"
                   f"<altitudeMode>absolute</altitudeMode><coordinates>{th.base_lon_deg:.7f},{th.base_lat_deg:.7f},"
                   f"{th.base_m:.1f} {th.top_lon_deg:.7f},{th.top_lat_deg:.7f},{th.top_m:.1f}</coordinates>"
                   "</LineString></Placemark>")
    if track is not None:
        lat, lon, alt = track
        coords = " ".join(f"{lo:.6f},{la:.6f},{al:.1f}" for la, lo, al in zip(lat, lon, alt)
                          if math.isfinite(la) and math.isfinite(lo) and math.isfinite(al))
        out.append("<Placemark><name>flight</name><styleUrl>#track</styleUrl><LineString><altitudeMode>absolute"
                   f"</altitudeMode><coordinates>{coords}</coordinates></LineString></Placemark>")
    out += ["</Document>", "</kml>"]
    return "\n".join(out) + "\n"


def thermals_cup(thermals: list[ThermalRecord]) -> bytes:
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
                         f"{when} UTC"))
    return buf.getvalue()


def write_exports(result: TrackResult, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write thermals.csv/.geojson/.kml/.cup and superlog.csv into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tel = result.flight.telemetry
    th = result.thermals
    paths = {
        "csv": write_atomic(out / "thermals.csv", thermals_csv(th)),
        "geojson": write_atomic(out / "thermals.geojson", thermals_geojson(th, source=Path(tel.source).name)),
        "kml": write_atomic(out / "thermals.kml", thermals_kml(th, track=(tel.lat_deg, tel.lon_deg, tel.alt_m),
                                                                 name=f"thermals: {Path(tel.source).name}")),
        "cup": write_atomic(out / "thermals.cup", thermals_cup(th)),
        "superlog": write_superlog(out / "superlog.csv", result.superlog_rows()),
    }
    return paths
