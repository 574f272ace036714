"""Thermal records' fields computed later, and in bulk: the centres' latitudes and longitudes
of every flight of a ``map`` worker's batch in one conversion.

A record (:class:`.offline.OfflineThermal`, :class:`.tracking.ThermalRecord`) built by
:func:`~thermaltrack.estimation.thermal_fit._made` may leave fields out and say how to fill
them (:class:`_Deferred`); the geodesy of a batch's records waits in a :class:`_GeodesyBatch` (:func:`batched_geodesy`)
and is one call of :func:`~thermaltrack.geo.enu_to_geodetic` (pymap3d) for all of them:
the same numbers as one call a flight (tests/test_offline_passes.py,
tests/test_track_kernels.py). Nothing reads a field before it has its value.
"""
from __future__ import annotations

import contextlib
import threading

import numpy as np

from ..geo import enu_to_geodetic

__all__ = ["batched_geodesy"]


class _Deferred:
    """Fields computed on first read. A record built by
    :func:`~thermaltrack.estimation.thermal_fit._made` without some of its fields (not in its ``__dict__``) and with ``_deferred``: {field: a function that returns
    a dict of values for that field and any others}: reading any of them calls the
    function once and keeps what it gave (then they are plain fields). Nothing reads a
    value before it is there, so nothing can see a wrong one; pickling and copying compute
    them first. Why: the stage computes, for every flight, results that ``map`` never reads
    (the full smoothed history) or that cost a fixed price per call whatever their size and
    can be done for many flights at once (see :func:`.offline.offline_thermals`)."""

    def __getattr__(self, name: str):
        d = self.__dict__
        fill = d.get("_deferred", {}).get(name)
        if fill is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        d.update(fill())
        _settle(d)
        return d[name]

    def __getstate__(self) -> dict:
        for name in list(self.__dict__.get("_deferred", {})):
            getattr(self, name)
        return dict(self.__dict__)


def _settle(d: dict) -> None:
    """Drop from a record's ``_deferred`` the fields that now have their values (and the
    table itself once none is left)."""
    pending = {k: f for k, f in d.get("_deferred", {}).items() if k not in d}
    if pending:
        d["_deferred"] = pending
    else:
        d.pop("_deferred", None)


def fill_each(records: list, name: str, values) -> None:
    """Leave field ``name`` of every record for later: on the first read of it in any of
    them, ``values()`` gives the list of all of theirs (in order) at once."""
    def fill() -> dict:
        for r, v in zip(records, values()):
            d = r.__dict__
            if name not in d:
                d[name] = v
                _settle(d)
        return {}

    for r in records:
        r.__dict__.setdefault("_deferred", {})[name] = fill


#: a thermal's fields from its centre's conversion to latitude and longitude, at (start, mid, end)
_GEO_FIELDS = (("base_lat_deg", "base_lon_deg"), ("lat_deg", "lon_deg"), ("top_lat_deg", "top_lon_deg"))


class _GeodesyBatch:
    """The thermals' centres waiting for their latitudes and longitudes, converted together.

    pymap3d's ``enu2geodetic`` costs about 0.2 ms a call whatever the number of points (its
    array checks; docs/maps.md), the most of the trusted stage's per-flight glue, and a third
    of the filter's records'. While a batch is open in this thread (:func:`batched_geodesy`, as
    ``map``'s worker task opens it around the flights of a batch), the trusted stage
    (:func:`.offline.offline_thermals`) and the filter's record cutting
    (:func:`.tracking.track_flight`) leave the fields of ``_GEO_FIELDS`` out of their records
    (:class:`_Deferred`) and add their centres here; the first read of any of them,
    or the batch's close, converts every centre of the batch in one call of
    :func:`~thermaltrack.geo.enu_to_geodetic` with one home per point (the same bits as one
    call a flight: tests/test_offline_passes.py). Without an open batch, a flight's centres
    are converted at once, as one batch."""

    _local = threading.local()

    def __init__(self) -> None:
        self._items: list[tuple[np.ndarray, np.ndarray, tuple, list]] = []
        self._lock = threading.Lock()

    @classmethod
    def current(cls) -> _GeodesyBatch:
        """The batch open in this thread, else a batch of one (converted as its flight is added)."""
        return getattr(cls._local, "batch", None) or _GeodesyBatch._Now()

    def add(self, east_m: np.ndarray, north_m: np.ndarray, home: tuple, records: list) -> None:
        """The centres ``[k, 3]`` (start, mid, end of each of ``records``, the local ENU frame about ``home``)."""
        for r in records:   # beside any other field the record leaves for later
            r.__dict__.setdefault("_deferred", {}).update(dict.fromkeys((f for pair in _GEO_FIELDS for f in pair),
                                                                        self.resolve))
        with self._lock:
            self._items.append((east_m, north_m, tuple(home)[:3], records))

    def resolve(self) -> dict:
        """Convert every centre added so far in one call and put them into their records."""
        with self._lock:
            items, self._items = self._items, []
        if not items:
            return {}
        counts = [e.size for e, *_ in items]
        homes = np.repeat(np.array([h for *_, h, _ in items], float).reshape(-1, 3), counts, axis=0)
        east = np.concatenate([e.reshape(-1) for e, *_ in items])
        north = np.concatenate([n.reshape(-1) for _, n, *_ in items])
        lat, lon, _ = enu_to_geodetic(east, north, np.zeros(east.size), homes)
        lat, lon = np.asarray(lat, float).tolist(), np.asarray(lon, float).tolist()
        i = 0
        for *_, records in items:
            for r in records:
                d = r.__dict__
                for (f_lat, f_lon), la, lo in zip(_GEO_FIELDS, lat[i:i + 3], lon[i:i + 3]):
                    d[f_lat], d[f_lon] = la, lo
                i += 3
                _settle(d)
        return {}

    class _Now:
        def add(self, east_m, north_m, home, records) -> None:
            batch = _GeodesyBatch()
            batch.add(east_m, north_m, home, records)
            batch.resolve()


@contextlib.contextmanager
def batched_geodesy():
    """Convert the thermals' centres (trusted and the filter's records) of every flight analysed
    inside to latitude and longitude together (:class:`_GeodesyBatch`; the same numbers as flight by flight), when
    one is first read or at the end."""
    local = _GeodesyBatch._local
    outer = getattr(local, "batch", None)
    batch = local.batch = _GeodesyBatch()
    try:
        yield batch
    finally:
        local.batch = outer
        batch.resolve()


