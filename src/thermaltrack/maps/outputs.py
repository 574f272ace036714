"""The map's files users open: GeoJSON and GeoParquet of the cells, KML, a CUP of the best hotspots.

* ``cells.geojson``: RFC 7946 FeatureCollection, one Polygon per cell (lon/lat, WGS 84), the
  :class:`~.hotspots.CellStats` numbers as properties.
* ``cells.parquet``: GeoParquet 1.0 (a WKB ``geometry`` column, the ``geo`` schema metadata;
  CRS left out, which the specification reads as OGC:CRS84), the same columns.
* ``cells.kml``: one Placemark per cell, filled by the probability of a thermal (yellow to
  red) with the numbers in its description (Google Earth).
* ``hotspots.cup``: the ``n_best`` hotspots as SeeYou waypoints (aerofiles' writer; style
  "thermal" is not a CUP style, so 1 = normal waypoint), elevation = median thermal base.

Every file is written to a temporary name and renamed (atomic).
"""
from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from xml.sax.saxutils import escape

from ..fileio import write_atomic
from .hotspots import CellStats

__all__ = ["cell_polygon", "write_geojson", "write_geoparquet", "write_kml", "write_cup", "cells_geojson"]


def _atomic_text(path: Path, text: str) -> None:
    write_atomic(path, text)


def cell_polygon(cell: int) -> list[tuple[float, float]]:
    """The cell's boundary as a closed ring of (lon, lat)."""
    import h3.api.numpy_int as h3n

    ring = [(float(lng), float(lat)) for lat, lng in h3n.cell_to_boundary(cell)]
    return ring + ring[:1]


def _props(s: CellStats) -> dict:
    d = s.as_dict()
    d["by_hour"] = list(s.by_hour)
    return {k: (None if isinstance(v, float) and v != v else v) for k, v in d.items()}


def cells_geojson(cells: list[CellStats]) -> dict:
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "id": s.h3, "properties": _props(s),
         "geometry": {"type": "Polygon", "coordinates": [[list(p) for p in cell_polygon(s.cell)]]}} for s in cells]}


def write_geojson(path: str | os.PathLike[str], cells: list[CellStats]) -> Path:
    p = Path(path)
    _atomic_text(p, json.dumps(cells_geojson(cells), separators=(",", ":")))
    return p


def _wkb_polygon(ring: list[tuple[float, float]]) -> bytes:
    # little-endian WKB Polygon (type 3), one ring (OGC Simple Features 1.2.1, section 8.2)
    return struct.pack("<BII", 1, 3, 1) + struct.pack("<I", len(ring)) + b"".join(struct.pack("<dd", x, y) for x, y in ring)


def write_geoparquet(path: str | os.PathLike[str], cells: list[CellStats]) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = Path(path)
    rows = [_props(s) for s in cells]
    cols: dict[str, list] = {k: [r[k] for r in rows] for k in (rows[0] if rows else {"h3": None})}
    if "by_month" in cols:
        cols["by_month"] = [json.dumps(m) for m in cols["by_month"]]
    rings = [cell_polygon(s.cell) for s in cells]
    cols["geometry"] = [_wkb_polygon(r) for r in rings]
    table = pa.table({k: pa.array(v, pa.binary() if k == "geometry" else None) for k, v in cols.items()})
    xs = [x for r in rings for x, _ in r] or [0.0]
    ys = [y for r in rings for _, y in r] or [0.0]
    geo = {"version": "1.0.0", "primary_column": "geometry",
           "columns": {"geometry": {"encoding": "WKB", "geometry_types": ["Polygon"],
                                    "bbox": [min(xs), min(ys), max(xs), max(ys)]}}}
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), b"geo": json.dumps(geo).encode()})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    write_atomic(p, sink.getvalue().to_pybytes())
    return p


def _kml_colour(prob: float, alpha: int = 0x99) -> str:
    """KML aabbggrr: yellow (p = 0) to red (p >= 0.8)."""
    q = max(0.0, min(1.0, prob / 0.8)) if prob == prob else 0.0
    g = int(round(255 * (1.0 - q)))
    return f"{alpha:02x}00{g:02x}ff"


def write_kml(path: str | os.PathLike[str], cells: list[CellStats], *, name: str = "thermal hotspots") -> Path:
    p = Path(path)
    marks = []
    for s in cells:
        coords = " ".join(f"{x:.6f},{y:.6f},0" for x, y in cell_polygon(s.cell))
        desc = (f"thermals {s.n_thermals} in {s.n_passes} passes; probability {s.probability:.2f}; "
                f"climb median {s.climb_median_mps:.1f} m/s, p90 {s.climb_p90_mps:.1f} m/s; "
                f"base {s.base_median_m:.0f} m, top {s.top_median_m:.0f} m")
        marks.append(
            f"<Placemark><name>{'hotspot ' if s.hotspot else ''}{s.h3}</name><description>{escape(desc)}</description>"
            f"<Style><LineStyle><color>ff000000</color><width>0.5</width></LineStyle>"
            f"<PolyStyle><color>{_kml_colour(s.probability)}</color></PolyStyle></Style>"
            f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{coords}</coordinates></LinearRing></outerBoundaryIs>"
            f"</Polygon></Placemark>")
    text = ('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
            f"<name>{escape(name)}</name>" + "".join(marks) + "</Document></kml>\n")
    _atomic_text(p, text)
    return p


def write_cup(path: str | os.PathLike[str], cells: list[CellStats], *, n_best: int = 50) -> Path:
    """The best ``n_best`` hotspots (by score) as a SeeYou .cup waypoint file."""
    import io

    from aerofiles.seeyou import Writer

    p = Path(path)
    best = [s for s in cells if s.hotspot][:n_best]
    buf = io.BytesIO()
    w = Writer(buf)
    for k, s in enumerate(best, start=1):
        w.write_waypoint(name=f"Thermal {k:03d}", shortname=f"T{k:03d}", country="", latitude=s.lat_deg,
                         longitude=s.lon_deg, elevation=(round(s.base_median_m), "m"), style=1,
                         description=f"p={s.probability:.2f} n={s.n_thermals} climb={s.climb_median_mps:.1f}m/s "
                                     f"h3={s.h3}")
    write_atomic(p, buf.getvalue())
    return p
