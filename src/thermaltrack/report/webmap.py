"""The interactive offline map: one HTML page plus its assets beside it, no network.

Shared by the thermal maps of an archive (``thermaltrack map``) and by the per-flight map
(issue 13): :func:`write_map` takes layers --

* ``cells``: a GeoJSON FeatureCollection of polygons, coloured by a numeric property the
  reader chooses on the page (``color_by``: e.g. probability or climb); a click opens a
  popup with the feature's numbers (``popup_fields``);
* ``points``: markers with popups (thermal centres, hotspots);
* ``lines``: polylines (flight tracks), optional, each with its own colour;
* ``shapes``: any GeoJSON features drawn with their own ``properties.style`` (Leaflet path
  options: ``color``, ``fillColor``, ``weight``...) and a popup of ``properties.popup``
  (a per-flight map's error ellipses and drift arrows);

-- and writes ``DIR/NAME.html`` and ``DIR/map_assets/`` with Leaflet (BSD-2-Clause), the
TopoJSON client (ISC) and the Natural Earth 1:50m country outlines of ``world-atlas``
(ISC; Natural Earth is public domain) as the background, with their licences. All from
the npm registry (``package.json``; ``make vendor-js`` refreshes the copies in
``thermaltrack/report/vendor/``), shipped inside the Python package. The data are inline
in the page; the assets are ``<script src>`` siblings, which browsers load from
``file://`` (a ``fetch`` of a JSON file would be refused there). No tiles: the page works
with the network off.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .io import escape_markup

__all__ = ["MapLayers", "write_map", "vendor_dir", "ASSETS"]

#: vendored files copied next to every map (name in vendor/ -> name in map_assets/)
ASSETS = {
    "leaflet.js": "leaflet.js", "leaflet.css": "leaflet.css", "topojson-client.min.js": "topojson-client.min.js",
    "LICENSE.leaflet": "LICENSE.leaflet", "LICENSE.topojson-client": "LICENSE.topojson-client",
    "LICENSE.world-atlas": "LICENSE.world-atlas",
}


def vendor_dir() -> Path:
    # beside this module in an installed or source tree; importlib.resources (zipfile and
    # its readers: 7 ms of track's start) only for a package that is not plain files
    here = Path(__file__).with_name("vendor")
    if here.is_dir():
        return here
    from importlib import resources

    return Path(str(resources.files("thermaltrack.report").joinpath("vendor")))


@dataclass
class MapLayers:
    cells: dict[str, Any] | None = None              #: GeoJSON FeatureCollection
    color_by: tuple[str, ...] = ("probability",)    #: numeric properties offered for the colour
    popup_fields: tuple[tuple[str, str], ...] = ()  #: (property, label) in the popup, in order
    points: list[dict[str, Any]] = field(default_factory=list)   #: {"lat", "lon", "label", "popup": {...}}
    lines: list[dict[str, Any]] = field(default_factory=list)    #: {"coords": [[lat, lon]...], "color", "label"}
    shapes: dict[str, Any] | None = None                         #: GeoJSON with properties.style / .popup
    title: str = "thermaltrack map"
    subtitle: str = ""


def _copy_assets(dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    src = vendor_dir()
    for a, b in ASSETS.items():
        _put_bytes(dest / b, (src / a).read_bytes())
    # the world file as bytes (it is UTF-8 with LF line ends: the same bytes as the text round trip)
    world = (src / "countries-50m.json").read_bytes()
    _put_bytes(dest / "world-50m.js", b"window.THERMALTRACK_WORLD = " + world + b";\n")


def _put_bytes(target: Path, data: bytes) -> None:
    """Write ``data`` atomically, unless ``target`` already holds exactly those bytes (a
    re-run into the same directory: reading 1 MB is cheaper than writing it)."""
    try:
        if target.stat().st_size == len(data) and target.read_bytes() == data:
            return
    except OSError:
        pass
    tmp = target.with_name(f".{target.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, target)


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<link rel="stylesheet" href="map_assets/leaflet.css">
<script src="map_assets/leaflet.js"></script>
<script src="map_assets/topojson-client.min.js"></script>
<script src="map_assets/world-50m.js"></script>
<style>
html, body {{ margin: 0; height: 100%; font: 13px/1.35 system-ui, sans-serif; }}
#map {{ position: absolute; top: 0; bottom: 0; left: 0; right: 0; background: #cfe3f3; }}
.tt-panel {{ background: rgba(255,255,255,0.92); padding: 6px 9px; border-radius: 4px; box-shadow: 0 1px 4px #0005; }}
.tt-panel h1 {{ font-size: 14px; margin: 0 0 3px 0; }}
.tt-legend i {{ display: inline-block; width: 18px; height: 10px; margin-right: 4px; }}
.tt-popup table {{ border-collapse: collapse; }} .tt-popup td {{ padding: 0 6px 0 0; }}
</style></head>
<body><div id="map"></div>
<script id="tt-data" type="application/json">{data}</script>
<script>
(function () {{
  "use strict";
  var D = JSON.parse(document.getElementById("tt-data").textContent);
  var map = L.map("map", {{ preferCanvas: false, zoomSnap: 0.25 }});
  window.thermaltrackMap = map;
  var layers = [];   // added once the view is set (Leaflet draws vectors against a view)
  if (window.THERMALTRACK_WORLD) {{
    var w = window.THERMALTRACK_WORLD;
    layers.push(L.geoJSON(topojson.feature(w, w.objects.countries), {{
      style: {{ color: "#8a8a7a", weight: 1, fillColor: "#f2efe6", fillOpacity: 1 }}, interactive: false
    }}));
  }}
  var bounds = L.latLngBounds([]);
  function colour(t) {{   // 0..1 -> yellow..red
    t = Math.max(0, Math.min(1, t));
    var g = Math.round(230 * (1 - t));
    return "rgb(255," + g + ",0)";
  }}
  function fmt(v) {{
    if (v === null || v === undefined) return "";
    if (typeof v === "number") return Math.abs(v) >= 100 || Number.isInteger(v) ? String(Math.round(v)) : v.toFixed(2);
    return String(v);
  }}
  function popupHtml(props, fields) {{
    var rows = fields.map(function (f) {{ return "<tr><td>" + f[1] + "</td><td><b>" + fmt(props[f[0]]) + "</b></td></tr>"; }});
    return "<div class='tt-popup'><table>" + rows.join("") + "</table></div>";
  }}
  var cellLayer = null, colourKey = D.color_by.length ? D.color_by[0] : null, range = {{}};
  if (D.cells && D.cells.features.length) {{
    D.color_by.forEach(function (k) {{
      var vals = D.cells.features.map(function (f) {{ return f.properties[k]; }}).filter(function (v) {{ return typeof v === "number"; }});
      range[k] = [Math.min.apply(null, vals), Math.max.apply(null, vals)];
    }});
    cellLayer = L.geoJSON(D.cells, {{
      style: function (f) {{
        var r = range[colourKey], v = f.properties[colourKey];
        var t = (r && r[1] > r[0]) ? (v - r[0]) / (r[1] - r[0]) : 1;
        return {{ color: f.properties.hotspot ? "#600" : "#444", weight: f.properties.hotspot ? 2 : 0.6,
                 fillColor: colour(t), fillOpacity: 0.6 }};
      }},
      onEachFeature: function (f, layer) {{ layer.bindPopup(popupHtml(f.properties, D.popup_fields)); }}
    }});
    bounds.extend(cellLayer.getBounds());
  }}
  (D.lines || []).forEach(function (ln) {{
    // tracks are drawn, not clicked: a click goes through to the cell below
    var pl = L.polyline(ln.coords, {{ color: ln.color || "#1f5fbf", weight: 1.2, opacity: 0.6, interactive: false }});
    layers.push(pl); bounds.extend(pl.getBounds());
  }});
  if (D.shapes && D.shapes.features && D.shapes.features.length) {{
    var sh = L.geoJSON(D.shapes, {{
      style: function (f) {{ return (f.properties && f.properties.style) || {{}}; }},
      pointToLayer: function (f, ll) {{ return L.circleMarker(ll, (f.properties && f.properties.style) || {{ radius: 4 }}); }},
      onEachFeature: function (f, layer) {{
        var pp = (f.properties && f.properties.popup) || null;
        if (pp) layer.bindPopup(popupHtml(pp, Object.keys(pp).map(function (k) {{ return [k, k]; }})));
      }}
    }});
    layers.push(sh); bounds.extend(sh.getBounds());
  }}
  (D.points || []).forEach(function (p) {{
    var m = L.circleMarker([p.lat, p.lon], {{ radius: 5, color: "#000", weight: 1, fillColor: p.color || "#2a2", fillOpacity: 0.9 }});
    var fields = Object.keys(p.popup || {{}}).map(function (k) {{ return [k, k]; }});
    m.bindPopup("<b>" + (p.label || "") + "</b>" + popupHtml(p.popup || {{}}, fields));
    layers.push(m); bounds.extend(m.getLatLng());
  }});
  if (bounds.isValid()) map.fitBounds(bounds.pad(0.05), {{ animate: false }}); else map.setView([0, 0], 2);
  layers.forEach(function (l, i) {{ l.addTo(map); if (i === 0 && cellLayer) cellLayer.addTo(map); }});
  if (cellLayer && !layers.length) cellLayer.addTo(map);
  var info = L.control({{ position: "topright" }});
  info.onAdd = function () {{
    var div = L.DomUtil.create("div", "tt-panel");
    var h = "<h1>" + D.title + "</h1>" + (D.subtitle ? "<div>" + D.subtitle + "</div>" : "");
    if (D.color_by.length > 1) {{
      h += "<label>colour by <select id='tt-colour'>" + D.color_by.map(function (k) {{
        return "<option value='" + k + "'>" + k + "</option>"; }}).join("") + "</select></label>";
    }}
    if (colourKey && range[colourKey]) h += "<div class='tt-legend' id='tt-legend'></div>";
    div.innerHTML = h;
    L.DomEvent.disableClickPropagation(div);
    return div;
  }};
  info.addTo(map);
  function legend() {{
    var el = document.getElementById("tt-legend"); if (!el || !range[colourKey]) return;
    var r = range[colourKey];
    el.innerHTML = "<i style='background:" + colour(0) + "'></i>" + fmt(r[0]) + " &nbsp; <i style='background:" +
      colour(1) + "'></i>" + fmt(r[1]) + " (" + colourKey + ")";
  }}
  legend();
  var sel = document.getElementById("tt-colour");
  if (sel) sel.addEventListener("change", function () {{ colourKey = sel.value; cellLayer.setStyle(cellLayer.options.style); legend(); }});
  document.body.setAttribute("data-tt-ready", "1");
}})();
</script></body></html>
"""


def write_map(out_dir: str | os.PathLike[str], layers: MapLayers, *, name: str = "map") -> Path:
    """Write ``out_dir/NAME.html`` and ``out_dir/map_assets/`` (atomic page write); returns the page."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _copy_assets(out / "map_assets")
    data = {"cells": layers.cells, "color_by": list(layers.color_by), "popup_fields": [list(f) for f in layers.popup_fields],
            "points": layers.points, "lines": layers.lines, "shapes": layers.shapes, "title": escape_markup(layers.title),
            "subtitle": escape_markup(layers.subtitle)}
    text = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    page = _PAGE.format(title=escape_markup(layers.title), data=text)
    p = out / f"{name}.html"
    tmp = out / f".{name}.html.tmp"
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, p)
    return p
