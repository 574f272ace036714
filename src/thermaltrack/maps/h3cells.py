"""H3 cells (Uber's hexagonal grid, the ``h3`` package) for tracks, thermals and hotspots.

Cells are 64-bit H3 indexes held as ``uint64`` (h3's ``numpy_int`` API); a cell's parent
at a coarser resolution is computed on the whole array from the index layout of the H3
specification (resolution in bits 52-55, one 3-bit digit per finer resolution, digits
below the resolution set to 7), checked against ``h3.cell_to_parent`` in the tests.

A flight's passes: its fixes thinned to one point per ``spacing`` of track (half the
cell's edge, so no cell the track crosses by more than a corner is missed), then one h3
call per point: per cell crossed, not per fix.
"""
from __future__ import annotations

import functools
import itertools

import numpy as np

from ..constants import MEAN_EARTH_RADIUS_M

__all__ = ["DEFAULT_PASS_RESOLUTION", "track_cells", "points_to_cells", "parent_cells", "cell_resolution",
           "edge_length_m"]

#: resolution at which the catalogue stores the cells a flight flew through (H3 res 8:
#: 0.74 km^2 hexagons, 0.53 km edge); maps are built at this resolution or coarser
DEFAULT_PASS_RESOLUTION = 8


@functools.lru_cache(maxsize=None)
def edge_length_m(res: int) -> float:
    import h3

    return float(h3.average_hexagon_edge_length(res, unit="m"))


@functools.lru_cache(maxsize=None)
def _latlng_to_cell():
    """h3's point -> cell: the Cython function ``h3.api.basic_int.latlng_to_cell`` wraps (its
    integer as it is: basic_int's output conversion is the identity), a Python frame less per
    point (0.32 against 0.40 us a call); basic_int's own where the package is laid out otherwise."""
    import h3.api.basic_int as h3b

    try:
        from h3._cy import latlng_to_cell
    except ImportError:   # pragma: no cover - another h3 layout
        return h3b.latlng_to_cell
    return latlng_to_cell


def points_to_cells(lat_deg: np.ndarray, lon_deg: np.ndarray, res: int) -> np.ndarray:
    """H3 cells (uint64) of points; one h3 call per point (h3 has no array form of it), mapped
    over plain floats: no Python frame per point (a generator's cost 40 % of the calls')."""
    lat = np.asarray(lat_deg, float).ravel()
    lon = np.asarray(lon_deg, float).ravel()
    return np.fromiter(map(_latlng_to_cell(), lat.tolist(), lon.tolist(), itertools.repeat(res, lat.size)),
                       np.uint64, lat.size)


def track_cells(lat_deg: np.ndarray, lon_deg: np.ndarray, res: int, *, backend: str = "numpy") -> list[int]:
    """Sorted distinct cells a track passes through (module docstring).

    ``backend``: ``"numpy"`` (the steps below, the reference) or ``"compiled"`` (the thinning in
    two numba passes around numpy's cosine, :func:`thermaltrack.flightlog.front_passes.track_samples`:
    the same points, so the same cells; ``map``'s; numpy when numba is missing)."""
    if backend not in ("numpy", "compiled"):
        raise ValueError(f"backend must be numpy or compiled, got {backend!r}")
    if backend == "compiled":
        from ..estimation.kernel_aot import compiled

        fp = compiled("thermaltrack.flightlog.front_passes")   # built ahead of time, else the JIT's

        if fp.NUMBA_AVAILABLE:
            lat, lon, mid = fp.track_mid_latitudes(np.asarray(lat_deg, float), np.asarray(lon_deg, float))
            if lat.size == 0:
                return []
            k = fp.track_samples(lat, lon, np.cos(mid), MEAN_EARTH_RADIUS_M, edge_length_m(res) / 2.0)
            return _sorted_distinct(points_to_cells(lat[k], lon[k], res))
    lat = np.asarray(lat_deg, float)
    lon = np.asarray(lon_deg, float)
    ok = np.isfinite(lat) & np.isfinite(lon)
    lat, lon = lat[ok], lon[ok]
    if lat.size == 0:
        return []
    x = np.radians(np.diff(lon)) * np.cos(np.radians(0.5 * (lat[1:] + lat[:-1])))
    y = np.radians(np.diff(lat))
    s = np.concatenate([[0.0], np.cumsum(MEAN_EARTH_RADIUS_M * np.hypot(x, y))])
    spacing = edge_length_m(res) / 2.0
    # first fix of every spacing-long stretch of track, plus the last fix
    k = np.unique(np.concatenate([np.searchsorted(s, np.arange(0.0, s[-1], spacing)), [lat.size - 1]]))
    return _sorted_distinct(points_to_cells(lat[k], lon[k], res))


def _sorted_distinct(cells: np.ndarray) -> list[int]:
    """``np.unique(cells).tolist()`` of a fresh 1-D array (sorted in place): each value once, in
    order, as Python ints; a sort and one comparison instead of np.unique's Python layers."""
    if cells.size == 0:
        return []
    cells.sort()
    first = np.empty(cells.size, bool)
    first[0] = True
    np.not_equal(cells[1:], cells[:-1], out=first[1:])
    return cells[first].tolist()


def cell_resolution(cells: np.ndarray) -> np.ndarray:
    return ((np.asarray(cells, np.uint64) >> np.uint64(52)) & np.uint64(0xF)).astype(np.int64)


def parent_cells(cells: np.ndarray, res: int) -> np.ndarray:
    """Parents at resolution ``res`` of cells at ``res`` or finer (whole-array bit arithmetic)."""
    c = np.asarray(cells, np.uint64)
    if c.size == 0:
        return c
    r = cell_resolution(c)
    if np.any(r < res):
        raise ValueError(f"cells of resolution {int(r.min())} have no parent at resolution {res}")
    out = (c & ~np.uint64(0xF << 52)) | np.uint64(res << 52)
    for d in range(res + 1, 16):   # digit of resolution d sits at bits 3 * (15 - d)
        out |= np.uint64(7 << (3 * (15 - d)))
    return out
