"""One flight of an archive -> a flight row and its thermal rows (plain values, picklable).

Every flight goes through the one tracking pipeline,
:func:`thermaltrack.flightlog.pipeline.analyse_flight` (circling, wind, energy rate, the
thermal filter with its drifting frame, thermal records). IGC files are read by the
vectorised reader (:mod:`thermaltrack.flightlog.igc_fast`, the same fixes as
``read_igc``); other logs by :func:`thermaltrack.flightlog.load_flight`.

The thermals are the pipeline's: its trusted thermals (``Analysis.thermals``: the
smoothed filter and one fit per thermal, :mod:`thermaltrack.flightlog.offline`) by
default, the forward filter's records with ``trusted=False`` (about 3x faster); the
column ``source_kind`` says which. Per thermal, besides the record (centre at base and
top, W, R and their status, climb, heights):

* ``ground_lat/lon``: the thermal's source on the ground, the base centre carried back
  upwind along the drift for the time the air took to rise from the ground to the base,
  ``(base_m - ground_m) / W`` (W the strength, the core's rise speed, clamped to
  0.5..8 m/s; the climb + 1 m/s where W is not determined); ``ground_m`` is the flight's lowest altitude (its airfield). Thermals from
  one trigger on days of different wind meet again there; the map bins this point.
* ``local_time``: mean solar time at the centre (UTC + longitude / 15 h): hours of day
  comparable across time zones without a zone database.

Privacy: pilot name and registration (HFPLT, HFGID) are kept only with
``keep_names=True``; the flight id is the content hash (:func:`.inputs.flight_id`).
"""
from __future__ import annotations

import dataclasses
import functools
import json
import os
import tempfile
import traceback
from dataclasses import dataclass
from datetime import timedelta
from math import isfinite
from typing import Any

import numpy as np

from ..errors import ThermaltrackError
from .h3cells import DEFAULT_PASS_RESOLUTION, track_cells
from .inputs import InputItem, flight_id

__all__ = ["FlightWorkConfig", "FlightOutcome", "ByReference", "Hashed", "process_item", "process_bytes", "process_many", "THERMAL_COLUMNS", "FLIGHT_COLUMNS"]

THERMAL_COLUMNS = (
    "flight_id", "thermal", "month", "date", "start_utc", "end_utc", "local_time_h", "glider_class",
    "lat_deg", "lon_deg", "base_lat_deg", "base_lon_deg", "top_lat_deg", "top_lon_deg", "ground_lat_deg",
    "ground_lon_deg", "drift_east_mps", "drift_north_mps", "strength_mps", "radius_m", "strength_sd_mps",
    "radius_sd_m", "sigma_m", "climb_mps", "height_gain_m", "base_m", "top_m", "ground_m", "duration_s",
    "wind_source", "strength_status", "radius_status", "centre_status", "source_kind",
)
FLIGHT_COLUMNS = (
    "flight_id", "source", "status", "error", "kind", "month", "date", "start_utc", "glider_class", "glider_type",
    "n_fixes", "duration_s", "n_thermals", "cells", "wind_source", "energy_path", "preset", "skipped", "pilot",
    "registration", "track_lat", "track_lon",
)
#: points of the thinned track kept per flight (the map's optional flight lines)
TRACK_POINTS = 150


@dataclass(frozen=True)
class FlightWorkConfig:
    keep_names: bool = False                 #: store pilot names and registrations
    trusted: bool = True                     #: the pipeline's trusted thermals (offline smoother + fit), else the filter's records
    pass_resolution: int = DEFAULT_PASS_RESOLUTION   #: H3 resolution of the cells a flight flew through


@dataclass(frozen=True)
class FlightOutcome:
    flight: dict[str, Any]
    thermals: list[dict[str, Any]]
    n_fixes: int = 0


def _glider_class(polar: Any) -> str:
    name = _preset_names().get(id(polar))
    if name is not None:
        return name
    return getattr(polar, "name", "unknown") if polar is not None else "unknown"


@functools.lru_cache(maxsize=1)
def _preset_names() -> dict[int, str]:
    """The registry's preset name of each of its polars, by the polar's identity (the first name
    of a polar two presets share, as a walk over the registry finds it). The registry and its
    polars live as long as the process, so their ids stay theirs."""
    from ..sensing.polar_presets import POLAR_PRESETS

    names: dict[int, str] = {}
    for name, preset in POLAR_PRESETS.items():
        names.setdefault(id(preset.polar), name)
    return names


def _load(name: str, data: bytes):
    from ..flightlog.igc import looks_like_igc
    from ..flightlog.igc_fast import read_igc_fast
    from ..flightlog.load import load_flight

    if looks_like_igc(data[:4096]):
        return read_igc_fast(name, data=data, decoder="compiled")   # the workers load numba anyway
    suffix = os.path.splitext(name)[1] or ".log"
    with tempfile.TemporaryDirectory() as d:   # the binary readers take a path
        p = os.path.join(d, "flight" + suffix)
        with open(p, "wb") as fh:
            fh.write(data)
        try:
            fl = load_flight(p)
        except ThermaltrackError as exc:   # name the input, not the temporary copy
            raise type(exc)(str(exc).replace(p, name)) from exc
    return dataclasses.replace(fl, telemetry=fl.telemetry.replace(source=name))


def _failure(fid: str, name: str, message: str) -> FlightOutcome:
    row = dict.fromkeys(FLIGHT_COLUMNS)
    row.update(flight_id=fid, source=name, status="failed", error=message.replace(os.linesep, " ")[:500],
               n_fixes=0, n_thermals=0, cells=[], month="unknown", track_lat=[], track_lon=[])
    return FlightOutcome(row, [])


def process_bytes(name: str, data: bytes | str, cfg: FlightWorkConfig = FlightWorkConfig()) -> FlightOutcome:
    """The whole per-flight chain on one log's bytes; a bad flight is a failure row, never a raise.

    ``data`` may be the error text of an input that could not be read (a failure row).
    :func:`process_many` on a batch of one.
    """
    return process_many([(name, data)], cfg)[0]


@dataclass
class _Analysed:
    """A flight through the pipeline, before its rows."""

    fid: str
    name: str
    flight: Any
    analysis: Any
    ground_m: float


@dataclass(frozen=True)
class ByReference:
    """A log file the worker reads itself, with the content hash the client read: the engine's
    own LocalCluster shares the client's disk, so the bytes need not travel through the
    scheduler (docs/maps.md, *Scale*). A file changed in between is a failure row."""

    item: InputItem
    flight_id: str


@dataclass(frozen=True)
class Hashed:
    """A log's bytes with the content hash the client took when it read them (the engine's
    batches): the worker does not hash them again (0.03 us per fix; bytes in a task do not
    change on the way, unlike a file read twice: :class:`ByReference`)."""

    data: bytes
    flight_id: str


def _analyse(name: str, data: bytes | str | ByReference | Hashed, cfg: FlightWorkConfig) -> _Analysed | FlightOutcome:
    """Read and analyse one flight: the flight and its analysis, or its failure row."""
    from ..flightlog.pipeline import analyse_flight

    if isinstance(data, Hashed):
        fid, data = data.flight_id, data.data
    elif isinstance(data, ByReference):
        fid = data.flight_id
        try:
            data = data.item.read_bytes()
        except ThermaltrackError as exc:
            return _failure(fid, name, str(exc))
        if flight_id(data) != fid:
            return _failure(fid, name, f"{name}: the file changed while the run read it (content hash "
                                       f"{flight_id(data)}, was {fid}): run the map again")
    elif isinstance(data, str):
        return _failure("unreadable-" + flight_id(name.encode()), name, data)
    else:
        fid = flight_id(data)
    try:
        flight = _load(name, data)
        a = analyse_flight(flight, offline=cfg.trusted, front_backend="compiled")   # numba's loaded here anyway
    except ThermaltrackError as exc:
        return _failure(fid, name, str(exc))
    except Exception as exc:  # noqa: BLE001 - one flight must never end an archive's run
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return _failure(fid, name, f"{type(exc).__name__}: {exc} (at {os.path.basename(where.filename)}:{where.lineno})")
    return _Analysed(fid, name, flight, a, percentile_linear(flight.telemetry.alt_m, 1.0))


def percentile_linear(x: np.ndarray, q: float) -> float:
    """``float(np.percentile(x, q))`` (numpy's default linear method) by its own arithmetic,
    bit for bit, in one numpy call (``np.partition``) instead of the dozens ``np.percentile``
    makes (about 40 us a call, for the flight's ground level: docs/maps.md): the virtual index
    ``(n - 1) q / 100``, its neighbours (both the last value at or above it), numpy's ``_lerp``
    (from the upper neighbour when the weight is 0.5 or more), NaN when ``x`` has a NaN.
    tests/test_maps_records.py compares it with np.percentile."""
    a = np.asarray(x, dtype=float).ravel()
    n = a.size
    if n == 0:
        raise IndexError("percentile of an empty array")
    v = (n - 1) * (q / 100)
    if v >= n - 1:
        lo = hi = n - 1
        base = -1.0
    elif v < 0:
        lo = hi = 0
        base = 0.0
    else:
        lo = int(np.floor(v))
        hi = lo + 1
        base = float(lo)
    part = np.partition(a, sorted({lo, hi, n - 1}))   # the last: NaN sorts there
    if part[-1] != part[-1]:
        return float("nan")
    prev, nxt = float(part[lo]), float(part[hi])
    gamma = v - base
    diff = nxt - prev
    return nxt - diff * (1 - gamma) if gamma >= 0.5 else prev + diff * gamma


def _ground_sources(done: list[_Analysed]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every thermal's ground source (module docstring), ``(lat_deg, lon_deg)`` per flight: the
    base centre carried upwind by drift * rise time, for all the flights' thermals in one pair of
    conversions (``geo``'s, with a home per point; each point's arithmetic is that of a
    conversion per flight, bit for bit: tests/test_maps_records.py)."""
    from ..geo import enu_to_geodetic, geodetic_to_enu

    recs = [th for d in done for th in d.analysis.thermals]
    counts = [len(d.analysis.thermals) for d in done]
    if not recs:
        return [(np.zeros(0), np.zeros(0)) for _ in done]
    homes = np.repeat(np.array([tuple(d.flight.telemetry.home)[:3] for d in done], float).reshape(-1, 3), counts, axis=0)
    ground_m = np.repeat(np.array([d.ground_m for d in done], float), counts)
    cols = np.array([(r.base_lat_deg, r.base_lon_deg, r.strength_mps, r.mean_climb_mps, r.base_m, r.drift_east_mps,
                      r.drift_north_mps) for r in recs], float)
    base_lat, base_lon, w_fit, climb, base_m, drift_e, drift_n = cols.T
    zero = np.zeros(len(recs))
    b_e, b_n, _ = geodetic_to_enu(base_lat, base_lon, zero, homes)
    # the air's rise speed: the fit's W; where W is not determined, the climb plus 1 m/s
    # (a circling glider's sink), a lower bound of the core's speed
    w = np.clip(np.where(np.isfinite(w_fit), w_fit, climb + 1.0), 0.5, 8.0)
    rise_s = np.maximum(base_m - ground_m, 0.0) / w
    g_lat, g_lon, _ = enu_to_geodetic(b_e - drift_e * rise_s, b_n - drift_n * rise_s, zero, homes)
    cuts = np.cumsum(counts)[:-1]
    return list(zip(np.split(np.asarray(g_lat, float), cuts), np.split(np.asarray(g_lon, float), cuts)))


def _rows(d: _Analysed, g_lat: np.ndarray, g_lon: np.ndarray, cfg: FlightWorkConfig) -> FlightOutcome:
    """The flight row and its thermal rows."""
    flight, a, fid, name, ground_m = d.flight, d.analysis, d.fid, d.name, d.ground_m
    tel = flight.telemetry
    start = flight.start_utc
    day = start.date().isoformat() if start else None
    month = day[:7] if day else "unknown"
    glider_class = _glider_class(a.polar)
    wind_source = a.wind.origin
    kind = "trusted" if a.offline is not None else "filter"
    thermals = []
    for th, gla, glo in zip(a.thermals, g_lat.tolist(), g_lon.tolist()):
        mid_s = 0.5 * (th.start_s + th.end_s)
        local_h = float("nan")
        if start is not None and isfinite(mid_s):   # flight.utc(mid_s), without its call
            mid_utc = start + timedelta(seconds=float(mid_s))
            local_h = ((mid_utc.hour + mid_utc.minute / 60 + mid_utc.second / 3600) + th.lon_deg / 15.0) % 24.0
        thermals.append({
            "flight_id": fid, "thermal": th.index, "month": month, "date": day,
            "start_utc": th.start_utc, "end_utc": th.end_utc, "local_time_h": local_h, "glider_class": glider_class,
            "lat_deg": th.lat_deg, "lon_deg": th.lon_deg, "base_lat_deg": th.base_lat_deg,
            "base_lon_deg": th.base_lon_deg, "top_lat_deg": th.top_lat_deg, "top_lon_deg": th.top_lon_deg,
            "ground_lat_deg": gla, "ground_lon_deg": glo,
            "drift_east_mps": th.drift_east_mps, "drift_north_mps": th.drift_north_mps,
            "strength_mps": th.strength_mps, "radius_m": th.radius_m, "strength_sd_mps": th.strength_sd_mps,
            "radius_sd_m": th.radius_sd_m, "sigma_m": th.sigma_m, "climb_mps": th.mean_climb_mps,
            "height_gain_m": th.height_gain_m, "base_m": th.base_m, "top_m": th.top_m, "ground_m": ground_m,
            "duration_s": th.duration_s, "wind_source": wind_source,
            "strength_status": getattr(th, "strength_status", None), "radius_status": getattr(th, "radius_status", None),
            # a trusted thermal's centre: fitted, bounded by the circles, outside the circles (offline.py); None for the filter's
            "centre_status": getattr(th, "centre_status", None), "source_kind": kind,
        })
    cells = track_cells(tel.lat_deg, tel.lon_deg, cfg.pass_resolution, backend="compiled")   # the workers load numba anyway
    row = {
        "flight_id": fid, "source": name, "status": "ok", "error": None, "kind": flight.kind, "month": month,
        "date": day, "start_utc": start, "glider_class": glider_class,
        "glider_type": str(flight.meta.get("glider_model") or ""), "n_fixes": len(tel),
        "duration_s": float(tel.duration_s), "n_thermals": len(thermals), "cells": cells,
        "wind_source": wind_source, "energy_path": a.energy_path, "preset": a.result.preset.name,
        "skipped": json.dumps(flight.skipped) if flight.skipped else "{}", "pilot": None, "registration": None,
    }
    if cfg.keep_names:
        row["pilot"] = flight.meta.get("pilot")
        row["registration"] = flight.meta.get("glider_registration")
    k = _track_points(len(tel))
    row["track_lat"] = tel.lat_deg[k].round(5).tolist()   # np.round's method, without its wrapper
    row["track_lon"] = tel.lon_deg[k].round(5).tolist()
    return FlightOutcome(row, thermals, len(tel))


@functools.lru_cache(maxsize=4096)
def _track_points(n: int) -> np.ndarray:
    """The fixes of an ``n``-fix track kept for the map's flight lines: ``TRACK_POINTS`` evenly
    spaced (all of a shorter track). Depends on ``n`` alone, so worked out once per length."""
    k = np.unique(np.linspace(0, n - 1, min(TRACK_POINTS, n)).astype(int))
    k.setflags(write=False)
    return k


def process_many(batch: list[tuple[str, bytes | str | ByReference | Hashed]], cfg: FlightWorkConfig = FlightWorkConfig()) -> list[FlightOutcome]:
    """:func:`process_bytes` on every ``(name, bytes)`` of a batch (a worker's task), in order:
    each flight through the pipeline, then the thermals' ground sources of all of them at once,
    then the rows. The same rows as one flight at a time."""
    from ..flightlog.offline import batched_geodesy

    with batched_geodesy():   # the trusted thermals' latitudes and longitudes of the batch in one conversion
        staged = [_analyse(name, data, cfg) for name, data in batch]
        done = [s for s in staged if isinstance(s, _Analysed)]
        ground = iter(_ground_sources(done))
        return [s if isinstance(s, FlightOutcome) else _rows(s, *next(ground), cfg) for s in staged]


def process_item(item: InputItem, cfg: FlightWorkConfig = FlightWorkConfig()) -> FlightOutcome:
    """Read the item's bytes and run :func:`process_bytes` (a read error is a failure row)."""
    try:
        data: bytes | str = item.read_bytes()
    except ThermaltrackError as exc:
        data = str(exc)
    return process_bytes(item.name, data, cfg)
