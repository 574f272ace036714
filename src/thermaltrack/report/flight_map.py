"""The map of one flight (``thermaltrack track``): ``flight_map.html`` through the shared web map.

The same component as the archive's thermal map (:mod:`thermaltrack.report.webmap`,
offline Leaflet): the track coloured by climb rate (10 classes from -3 to +3 m/s, blue
sink to red lift, drawn as one polyline per run of a class), each thermal's centre (a
click gives its numbers), its drift from base to top (a line, the centre's path while the
pilot climbed) and its 2-sigma error ellipse from the filter's centre covariance.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..flightlog.tracking import TrackResult
from ..geo import enu_to_geodetic
from .webmap import MapLayers, write_map

__all__ = ["write_flight_map", "CLIMB_CLASSES_MPS"]

#: class edges of the track colour [m/s]
CLIMB_CLASSES_MPS = np.linspace(-3.0, 3.0, 11)


def _climb_colour(k: int) -> str:
    t = k / (len(CLIMB_CLASSES_MPS) - 2)
    r, b = int(round(255 * t)), int(round(255 * (1 - t)))
    return f"#{r:02x}40{b:02x}"


#: each class's colour, worked out once (a flight's track has thousands of runs)
_CLASS_COLOURS = [_climb_colour(k) for k in range(len(CLIMB_CLASSES_MPS) - 1)]


def _ellipses(result: TrackResult, thermals, n: int = 48) -> list[list[list[float]]]:
    """The 2-sigma ellipse of each thermal's centre as a closed (lon, lat) ring: the rings'
    points through one conversion to latitude and longitude (one pymap3d call, not one a
    thermal: the same values, elementwise)."""
    a = np.linspace(0.0, 2 * np.pi, n + 1)
    circle = np.vstack([np.cos(a), np.sin(a)])
    east, north = [], []
    for th in thermals:
        ve, vn, c = th.centre_cov_m2
        vals, vecs = np.linalg.eigh(np.array([[ve, c], [c, vn]]))
        pts = vecs @ (2.0 * np.sqrt(np.maximum(vals, 0.0))[:, None] * circle)
        east.append(th.east_m + pts[0])
        north.append(th.north_m + pts[1])
    if not east:
        return []
    lat, lon, _ = enu_to_geodetic(np.concatenate(east), np.concatenate(north), np.zeros(a.size * len(east)),
                                  result.flight.telemetry.home)
    ring = list(zip(lon.tolist(), lat.tolist()))
    return [[list(p) for p in ring[k * a.size:(k + 1) * a.size]] for k in range(len(east))]


def write_flight_map(result: TrackResult, out_dir: str | os.PathLike[str], *, name: str = "flight_map",
                     max_points: int = 4000) -> Path:
    """Write ``out_dir/NAME.html`` (and its ``map_assets/``) for one tracked flight."""
    tel = result.flight.telemetry
    k = np.linspace(0, len(tel) - 1, min(max_points, len(tel))).astype(int)
    k = k[np.concatenate([[True], k[1:] != k[:-1]])] if k.size else k  # np.unique of sorted indices (without numpy.ma)
    lat, lon, t = tel.lat_deg[k], tel.lon_deg[k], tel.time_s[k]
    climb = np.gradient(np.asarray(result.flight.climb_alt_m, float)[k], t) if k.size > 1 else np.zeros(k.size)
    # a 5-sample running mean: a logger's 1 m altitude steps make single-fix climbs jumpy
    climb = np.convolve(climb, np.ones(5) / 5, mode="same") if climb.size >= 5 else climb
    cls = np.clip(np.digitize(climb, CLIMB_CLASSES_MPS[1:-1]), 0, len(CLIMB_CLASSES_MPS) - 2)
    lines = []
    edges = np.flatnonzero(np.diff(cls)) + 1
    # Python floats rounded once each (a run's last point is the next run's first)
    pts = [[round(x, 6), round(y, 6)] for x, y in zip(lat.tolist(), lon.tolist())]
    for a, b, c in zip(np.concatenate([[0], edges]).tolist(), np.concatenate([edges, [cls.size]]).tolist(),
                       cls[np.concatenate([[0], edges])].tolist()):
        # overlap one point so the line is continuous
        lines.append({"coords": pts[a:min(b + 1, cls.size)], "color": _CLASS_COLOURS[c]})
    features = []
    points = []
    rings = _ellipses(result, result.thermals)
    for th, ring in zip(result.thermals, rings):
        popup = {"thermal": th.index, "start UTC": th.start_utc.strftime("%H:%M:%S") if th.start_utc else f"{th.start_s:.0f} s",
                 "climb m/s": round(th.mean_climb_mps, 2), "gain m": round(th.height_gain_m), "base m": round(th.base_m),
                 "top m": round(th.top_m), "W m/s": round(th.strength_mps, 2), "R m": round(th.radius_m),
                 "2 sigma m": round(2 * th.sigma_m), "drift m/s": round(float(np.hypot(th.drift_east_mps, th.drift_north_mps)), 1)}
        points.append({"lat": th.lat_deg, "lon": th.lon_deg, "label": f"thermal {th.index}", "color": "#e22",
                       "popup": popup})
        features.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                         "properties": {"style": {"color": "#a00", "weight": 1, "fillColor": "#f66", "fillOpacity": 0.15},
                                        "popup": popup}})
        features.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [
            [th.base_lon_deg, th.base_lat_deg], [th.lon_deg, th.lat_deg], [th.top_lon_deg, th.top_lat_deg]]},
            "properties": {"style": {"color": "#000", "weight": 2, "dashArray": "4 3"}, "popup": popup}})
    layers = MapLayers(color_by=(), lines=lines, points=points,
                       shapes={"type": "FeatureCollection", "features": features},
                       title=f"{Path(tel.source).name}",
                       subtitle=f"{len(result.thermals)} thermals; track coloured by climb, blue -3 to red +3 m/s; "
                                "dashed: drift base to top; ellipse: 2 sigma")
    return write_map(out_dir, layers, name=name)
