"""The one assembly of an autopilot log's streams into a :class:`Flight` (tlog and DataFlash).

A log holds each quantity as its own stream at its own rate. The record readers
(:mod:`.tlog` for MAVLink telemetry logs, :mod:`.dataflash` for DataFlash ``.bin``)
only decode records into :class:`LogStreams`, time series on the vehicle's clock in SI
units and the project's frames; :func:`assemble_flight` puts them on one clock:

* the position stream's times are the samples' times (sorted; repeated or backwards
  times dropped and counted);
* every other stream is interpolated linearly onto them, and left NaN where it has a
  gap longer than its ``max_gap_s`` (2 s; 5 s for the wind, which autopilots send more
  slowly) or does not cover the time;
* yaw is unwrapped before interpolating (a heading going through north is not
  interpolated the long way round) and given in [0, 2 pi);
* a wind faster than :data:`~thermaltrack.constants.MAX_WIND_MPS` is NaN and counted.
"""
from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field

import numpy as np

from ..constants import MAX_AIRSPEED_MPS, MAX_WIND_MPS
from ..errors import InputError
from ..telemetry import Telemetry
from .flight import Flight, LoggedWind

__all__ = ["Series", "SeriesBuilder", "SeriesCollector", "RecordCount", "LogStreams", "assemble_flight", "resample"]

#: Largest gap [s] a stream is interpolated over (the wind's is longer: it is sent slowly).
MAX_GAP_S = 2.0
WIND_MAX_GAP_S = 5.0


@dataclass(frozen=True, eq=False)
class Series:
    """One stream: times [s, vehicle clock] ``[k]``, values ``[k]`` or ``[k, c]``, and where it came from."""

    time_s: np.ndarray
    values: np.ndarray
    origin: str


class SeriesBuilder:
    """Appends (time, values) pairs of one stream while a log is read."""

    def __init__(self, origin: str) -> None:
        self.origin = origin
        self._t: list[float] = []
        self._v: list[object] = []

    def add(self, time_s: float, values: object) -> None:
        self._t.append(float(time_s))
        self._v.append(values)

    def __len__(self) -> int:
        return len(self._t)

    def build(self) -> Series:
        return Series(np.asarray(self._t, float), np.asarray(self._v, float), self.origin)


class RecordCount:
    """What a record reader saw: the records pymavlink decoded and the data blocks it could
    not (``BAD_DATA``), counted while :meth:`records` yields the decoded ones."""

    def __init__(self) -> None:
        self.n_records = 0
        self.n_bad = 0

    def records(self, messages):
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                self.n_bad += 1
                continue
            self.n_records += 1
            yield msg


class SeriesCollector:
    """Every stream of one log while it is read: a :class:`SeriesBuilder` per key (made at
    the key's first reading, with that reading's origin); what the record readers share."""

    def __init__(self) -> None:
        self._builders: dict[object, SeriesBuilder] = {}

    def add(self, key: object, origin: str, time_s: float, values: object) -> None:
        builder = self._builders.get(key)
        if builder is None:
            builder = self._builders[key] = SeriesBuilder(origin)
        builder.add(time_s, values)

    def __contains__(self, key: object) -> bool:
        return key in self._builders

    def keys(self):
        return self._builders.keys()

    def build(self, key: object) -> Series | None:
        """The stream under ``key``, or None when the log had none."""
        return self._builders[key].build() if key in self._builders else None


@dataclass
class LogStreams:
    """What a record reader found, before assembly (units and frames of :class:`Telemetry`),
    each stream's columns beside it (None: the log had none)."""

    position: Series | None = None   #: (lat_deg, lon_deg, alt_m) [deg, deg, m]
    velocity: Series | None = None   #: NED ground velocity (Vn, Ve, Vd) [m/s]
    airspeed: Series | None = None   #: true airspeed [m/s]
    attitude: Series | None = None   #: (roll, pitch, yaw) [rad]
    accel: Series | None = None      #: body specific force (x fwd, y right, z down) [m/s^2]
    throttle: Series | None = None   #: throttle setting 0..1
    wind: Series | None = None       #: the autopilot's wind estimate (east, north) [m/s]
    utc_anchor: tuple[float, float] | None = None   #: (log time [s], UNIX time [s]) of one instant
    notes: list[str] = field(default_factory=list)  #: what the reader noticed, into Flight.notes
    skipped: dict[str, int] = field(default_factory=dict)  #: records left out, counted by reason (Flight.skipped)
    meta: dict[str, object] = field(default_factory=dict)  #: what the log says of itself (e.g. the vehicle), into Flight.meta


def resample(series: Series | None, t: np.ndarray, max_gap_s: float = MAX_GAP_S) -> np.ndarray | None:
    """``series`` interpolated onto the times ``t``; NaN over gaps longer than ``max_gap_s`` and outside it."""
    if series is None or series.time_s.size == 0:
        return None
    ts, vs = series.time_s, series.values
    order = np.argsort(ts, kind="stable")
    ts, vs = ts[order], vs[order]
    keep = np.concatenate([[True], np.diff(ts) > 0])
    ts, vs = ts[keep], vs[keep]
    if vs.ndim == 1:
        vs = vs[:, None]
    out = np.column_stack([np.interp(t, ts, vs[:, j]) for j in range(vs.shape[1])])
    j = np.clip(np.searchsorted(ts, t), 1, max(ts.size - 1, 1))
    gap = (ts[j] - ts[j - 1]) if ts.size > 1 else np.zeros_like(t)
    # a time the stream has a value at is never in a gap (the position stream's own velocity)
    # np.isin(t, ts) by a search in the sorted, distinct ts (np.isin sorts with np.unique,
    # which imports numpy.ma: 8 ms of `thermaltrack track`'s start)
    at = np.minimum(np.searchsorted(ts, t), ts.size - 1)
    bad = ((t < ts[0] - max_gap_s) | (t > ts[-1] + max_gap_s) | (gap > max_gap_s)) & (ts[at] != t)
    out[bad] = np.nan
    return out[:, 0] if out.shape[1] == 1 else out


def _attitude(series: Series | None, t: np.ndarray) -> np.ndarray | None:
    if series is None or series.time_s.size == 0:
        return None
    order = np.argsort(series.time_s, kind="stable")
    v = np.array(series.values[order], dtype=float)
    v[:, 2] = np.unwrap(v[:, 2])
    euler = resample(Series(series.time_s[order], v, series.origin), t)
    euler[:, 2] = np.mod(euler[:, 2], 2.0 * np.pi)
    return euler


def assemble_flight(streams: LogStreams, *, kind: str, source: str) -> Flight:
    """Put a log's streams on the position stream's clock and return the :class:`Flight`.

    Raises
    ------
    InputError
        Naming ``source``: no position stream, fewer than 2 position samples.
    """
    skipped = dict(streams.skipped)
    notes = list(streams.notes)
    if streams.position is None or streams.position.time_s.size == 0:
        raise InputError("no position stream with a 3D fix (POS/GPS or GLOBAL_POSITION_INT/GPS_RAW_INT)",
                         source=source)
    tp = streams.position.time_s
    order = np.argsort(tp, kind="stable")
    tp = tp[order]
    P = streams.position.values[order]
    keep = np.concatenate([[True], np.diff(tp) > 0])
    if (~keep).any():
        skipped["repeated or backwards time"] = int((~keep).sum())
    tp, P = tp[keep], P[keep]
    if tp.size < 2:
        raise InputError(f"only {tp.size} position sample(s): not a flight", source=source)
    vel = resample(streams.velocity, tp)
    airspeed = resample(streams.airspeed, tp)
    if airspeed is None:
        notes.append("no airspeed stream (ARSP / VFR_HUD): the no-airspeed energy path is used")
    else:
        airspeed = np.clip(airspeed, 0.0, MAX_AIRSPEED_MPS)
    throttle = resample(streams.throttle, tp)
    if throttle is not None:
        throttle = np.clip(throttle, 0.0, 1.0)
    euler = _attitude(streams.attitude, tp)
    accel = resample(streams.accel, tp)
    wind_cols: dict[str, np.ndarray] = {}
    logged = None
    if streams.wind is not None and streams.wind.time_s.size:
        w = resample(streams.wind, tp, max_gap_s=WIND_MAX_GAP_S)
        with np.errstate(invalid="ignore"):
            absurd = np.hypot(w[:, 0], w[:, 1]) > MAX_WIND_MPS
        if absurd.any():
            skipped["wind above the plausible speed"] = int(absurd.sum())
            w[absurd] = np.nan
        wind_cols = {"wind_east_mps": w[:, 0], "wind_north_mps": w[:, 1]}
        ws = streams.wind
        o = np.argsort(ws.time_s, kind="stable")
        tw, vw = ws.time_s[o], ws.values[o]
        inc = np.concatenate([[True], np.diff(tw) > 0])
        logged = LoggedWind(tw[inc] - tp[0], vw[inc, 0], vw[inc, 1], origin=ws.origin)
        notes.append(f"logged wind: {ws.origin}, {ws.time_s.size} records")
    start = None
    if streams.utc_anchor is not None:
        t_anchor, epoch = streams.utc_anchor
        if np.isfinite(epoch) and epoch > 1e8:
            start = _dt.datetime.fromtimestamp(epoch - (t_anchor - tp[0]), tz=_dt.timezone.utc)
    tel = Telemetry.from_geodetic(time_s=tp - tp[0], lat_deg=P[:, 0], lon_deg=P[:, 1], alt_m=P[:, 2],
                                  vel_ned_mps=vel, source=source, airspeed_mps=airspeed, euler_rad=euler,
                                  accel_body_mps2=accel, throttle=throttle, **wind_cols)
    engine = None if throttle is None else np.nan_to_num(throttle) > 0.05
    return Flight(telemetry=tel, kind=kind, start_utc=start, logged_wind=logged, engine_on=engine,
                  skipped={k: v for k, v in skipped.items() if v}, notes=tuple(notes), meta=dict(streams.meta))
