"""Hotspots on H3 cells: per cell, thermals, passes, the probability of a thermal given a pass.

Per cell at resolution ``res`` (:class:`HotspotConfig`):

* ``n_thermals``: thermals whose ground source (``ground_lat/lon``, docs/maps.md) is in it;
* ``n_passes``: flights that passed through it -- its track crossed the cell, or it
  climbed in a thermal sourced there (the source lies upwind of where it circled);
* ``probability``: flights with a thermal there / ``n_passes`` (what thermal maps
  report: the chance to find a thermal when flying through);
* ``climb_median_mps``, ``climb_p90_mps`` (the "upper" climb), ``strength_median_mps``,
  ``base_median_m``, ``top_median_m``; ``by_hour`` (local solar hour, 24 counts) and
  ``by_month`` ({"YYYY-MM": count}).

A cell is a **hotspot** when it holds more thermals than chance puts there and no more
than a neighbour does not: ``n_thermals >= min_thermals``, above the background (the
median count of cells with a thermal, ``b``) by ``sigma`` Poisson deviations
(``n > b + sigma sqrt(b)``), and a local maximum of ``n_thermals`` over its ring of six
neighbours (ties kept). Thermals at random places spread thinly over many cells and stay
near the background; a working trigger piles its thermals into one cell and its
neighbours. Hotspots are ranked by ``score = probability * n_thermals``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .h3cells import DEFAULT_PASS_RESOLUTION, parent_cells, points_to_cells

__all__ = ["HotspotConfig", "CellStats", "compute_cells", "THERMAL_COLUMNS_USED", "FLIGHT_COLUMNS_USED"]


@dataclass(frozen=True)
class HotspotConfig:
    resolution: int = 7             #: H3 resolution of the map (0..DEFAULT_PASS_RESOLUTION)
    min_thermals: int = 5
    sigma: float = 4.0
    pass_resolution: int = DEFAULT_PASS_RESOLUTION


@dataclass(frozen=True)
class CellStats:
    cell: int
    lat_deg: float                  #: cell centre
    lon_deg: float
    n_thermals: int
    n_thermal_flights: int
    n_passes: int
    probability: float
    climb_median_mps: float
    climb_p90_mps: float
    strength_median_mps: float
    radius_median_m: float
    base_median_m: float
    top_median_m: float
    by_hour: tuple[int, ...]
    by_month: dict[str, int]
    hotspot: bool
    score: float

    @property
    def h3(self) -> str:
        import h3

        return h3.int_to_str(self.cell)

    def as_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["h3"] = self.h3
        d["cell"] = int(self.cell)
        return d


def _nanmedian(x: np.ndarray) -> float:
    """Median of the determined values (a fit's W or R may be "not determined": NaN); NaN if none."""
    x = x[np.isfinite(x)]
    return median_exact(x) if x.size else float("nan")


def _nanpct(x: np.ndarray, q: float) -> float:
    from .flights import percentile_linear

    x = x[np.isfinite(x)]
    return percentile_linear(x, q) if x.size else float("nan")


def median_exact(x: np.ndarray) -> float:
    """``float(np.median(x))`` of finite values by numpy's own arithmetic in one ``np.partition``
    (np.median makes a dozen calls; a map's cells take thousands, docs/maps.md): the middle
    value, or the two middle ones' mean, summed as numpy's ``add.reduce`` does (from 0.0).
    tests/test_maps_records.py compares it with np.median."""
    n = x.size
    k = n // 2
    if n % 2:
        return float((0.0 + float(np.partition(x, k)[k])) / 1.0)
    part = np.partition(x, [k - 1, k])
    return float((0.0 + (float(part[k - 1]) + float(part[k]))) / 2.0)


#: the columns of the catalogue's tables compute_cells reads (the engine reads only these)
THERMAL_COLUMNS_USED = ("flight_id", "month", "ground_lat_deg", "ground_lon_deg", "climb_mps", "strength_mps", "radius_m",
                        "base_m", "top_m", "local_time_h")
FLIGHT_COLUMNS_USED = ("flight_id", "status", "cells")
_TEXT_COLUMNS = ("flight_id", "month")


def _column(table, name: str) -> np.ndarray:
    """A thermals column as an array: text as objects, numbers as float with NaN for an empty
    value (Arrow's own conversion, not a Python list a row: a map's archive has millions)."""
    col = table.column(name)
    if name in _TEXT_COLUMNS:
        return np.asarray(col.to_pylist(), object)
    return np.asarray(col.to_numpy(), float)


def _list_column(col) -> tuple[np.ndarray, np.ndarray]:
    """A list<uint64> column (a ChunkedArray) as each row's length and all the values in row
    order, from Arrow's offsets (no Python list a row); an empty value (null) is no cells."""
    arr = col.combine_chunks() if col.num_chunks != 1 else col.chunk(0)
    if len(arr) and arr.null_count == 0:
        offs = np.asarray(arr.offsets.to_numpy(), np.int64)   # into arr.values, a slice's included
        return np.diff(offs), np.asarray(arr.values.to_numpy(), np.uint64)[offs[0]:offs[-1]]
    rows = [x or [] for x in arr.to_pylist()]
    return np.array([len(x) for x in rows], np.int64), np.array([c for x in rows for c in x], np.uint64)


def compute_cells(thermals, flights, cfg: HotspotConfig = HotspotConfig()) -> list[CellStats]:
    """Per-cell statistics from the catalogue's tables (pyarrow Tables); cells with a thermal."""
    import h3.api.numpy_int as h3n

    if not 0 <= cfg.resolution <= cfg.pass_resolution:
        raise ValueError(f"resolution must be 0..{cfg.pass_resolution} (the catalogue stores passes at "
                         f"{cfg.pass_resolution}), got {cfg.resolution}")
    th = {k: _column(thermals, k) for k in THERMAL_COLUMNS_USED}
    lat, lon = th["ground_lat_deg"], th["ground_lon_deg"]
    ok = np.isfinite(lat) & np.isfinite(lon)
    idx = np.flatnonzero(ok)
    cells_t = points_to_cells(lat[idx], lon[idx], cfg.resolution)
    fid_t = np.asarray(th["flight_id"], object)[idx]
    # passes: distinct (flight, cell) pairs from the stored track cells, parents at the map's
    # resolution, plus each thermal's own cell; whole arrays (an archive has millions)
    fl = flights.select(list(FLIGHT_COLUMNS_USED))
    ok = np.array([st == "ok" for st in fl["status"].to_pylist()], bool)
    fids = fl["flight_id"].to_pylist()
    index = {f: i for i, f in enumerate(fids)}
    lens, flat = _list_column(fl["cells"])
    keep = np.repeat(ok, lens)
    flat = flat[keep]
    f_pass = np.repeat(np.arange(len(fids), dtype=np.int64), lens)[keep]
    c_pass = parent_cells(flat, cfg.resolution).view(np.int64)
    f_th = np.array([index.get(f, -1) for f in fid_t], np.int64)
    # distinct (flight, cell) pairs as one integer key each: the cells numbered densely first
    # (np.unique over rows sorts far slower than over one integer column)
    pc, c_of = np.unique(np.concatenate([c_pass, cells_t.view(np.int64)]), return_inverse=True)
    f_all = np.concatenate([f_pass, f_th]) + 1                      # -1 (not in the flights table) -> 0
    keys = np.unique(c_of.astype(np.int64) * (len(fids) + 1) + f_all)
    pn = np.bincount(keys // (len(fids) + 1), minlength=pc.size)
    passes = dict(zip(pc.view(np.uint64).tolist(), pn.tolist()))
    if cells_t.size == 0:
        return []
    cols = {k: th[k][idx] for k in ("climb_mps", "strength_mps", "radius_m", "base_m", "top_m", "local_time_h")}
    months = np.asarray(th["month"], object)[idx]
    uniq, inv = np.unique(cells_t, return_inverse=True)
    counts = np.bincount(inv)
    bg = float(np.median(counts))
    count_of = dict(zip(uniq.tolist(), counts.tolist()))
    out = []
    # each cell's thermals as one slice of the thermals sorted by cell (stable: their order kept)
    order = np.argsort(inv, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(counts)])
    # the counts by cell at once, as (cell, value) keys: distinct flights, hours, months
    _, f_code = np.unique(fid_t.astype(str), return_inverse=True)
    n_fl_of = np.bincount(np.unique(inv.astype(np.int64) * (f_code.max(initial=0) + 1) + f_code)
                          // (f_code.max(initial=0) + 1), minlength=uniq.size).tolist()
    hours = cols["local_time_h"]
    fin = np.isfinite(hours)
    by_hour_of = np.bincount(inv[fin].astype(np.int64) * 24 + np.floor(hours[fin]).astype(int) % 24,
                             minlength=uniq.size * 24).reshape(uniq.size, 24).tolist()
    m_names, m_code = np.unique(months.astype(str), return_inverse=True)
    by_month_of = np.bincount(inv.astype(np.int64) * m_names.size + m_code,
                              minlength=uniq.size * m_names.size).reshape(uniq.size, m_names.size).tolist()
    m_names = m_names.tolist()
    for j, c in enumerate(uniq.tolist()):
        sel = order[bounds[j]:bounds[j + 1]]
        n = int(counts[j])
        n_fl = n_fl_of[j]
        npass = max(passes.get(c, 0), n_fl)
        by_hour = by_hour_of[j]
        ring = [x for x in h3n.grid_disk(c, 1).tolist() if x != c]
        local_max = all(count_of.get(x, 0) <= n for x in ring)
        hot = n >= cfg.min_thermals and n > bg + cfg.sigma * np.sqrt(bg) and local_max
        clat, clon = h3n.cell_to_latlng(c)
        prob = n_fl / npass if npass else float("nan")
        climb = cols["climb_mps"][sel]
        out.append(CellStats(
            cell=int(c), lat_deg=float(clat), lon_deg=float(clon), n_thermals=n, n_thermal_flights=n_fl,
            n_passes=int(npass), probability=float(prob), climb_median_mps=_nanmedian(climb),
            climb_p90_mps=_nanpct(climb, 90), strength_median_mps=_nanmedian(cols["strength_mps"][sel]),
            radius_median_m=_nanmedian(cols["radius_m"][sel]), base_median_m=_nanmedian(cols["base_m"][sel]),
            top_median_m=_nanmedian(cols["top_m"][sel]), by_hour=tuple(by_hour),
            by_month={m: k for m, k in zip(m_names, by_month_of[j]) if k}, hotspot=bool(hot), score=float(prob * n)))
    out.sort(key=lambda s: -s.score)
    return out
