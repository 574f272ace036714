"""The thesis's 16-column "superlog" (Appendix A.1): one row per filter step.

Column order is the MATLAB loop's (Appendix A.1, ``superlog(k,:) = [...]``):

====  ====================  ==========================================================
 #    name                  meaning [unit]
====  ====================  ==========================================================
 1    ``time_s``            time [s]: UNIX epoch seconds (UTC) when the source knows
                            its date (IGC, MAVLink, live link), else seconds since start
 2    ``soaring_latch``     soaring latch (the autopilot's "Brakes" flag in the
                            thesis; 1 = soaring enabled / circling, 0 = not) [-]
 3    ``thermal_lat_deg``   estimated thermal centre latitude [deg]
 4    ``thermal_lon_deg``   estimated thermal centre longitude [deg]
 5    ``strength_mps``      estimated strength W [m/s] (``ukf_state(1)``)
 6    ``radius_m``          estimated radius R [m] (``ukf_state(2)``)
 7    ``w_hat_mps``         observed energy rate (atmospheric specific power) [m/s]
 8    ``cov_north_m2``      variance of the centre's northing [m^2] (``ukf_cov(4)``)
 9    ``cov_east_m2``       variance of the centre's easting [m^2] (``ukf_cov(3)``)
10    ``cov_strength_m2ps2`` variance of W [(m/s)^2] (``ukf_cov(1)``)
11    ``cov_radius_m2``     variance of R [m^2] (``ukf_cov(2)``)
12    ``cov_trace``         trace of the covariance (sum of 8-11, mixed units)
13    ``alt_m``             aircraft altitude [m] (the thesis: GPS ``Alt84``)
14    ``airspeed_mps``      aircraft true airspeed [m/s] (NaN when unknown)
15    ``lat_deg``           aircraft latitude [deg]
16    ``lon_deg``           aircraft longitude [deg]
====  ====================  ==========================================================

Two columns follow the thesis's sixteen (:data:`SUPERLOG_WIND_COLUMNS`):

====  ====================  ==========================================================
17    ``wind_east_mps``     the wind at this step, east and north (the air mass's
18    ``wind_north_mps``    velocity over the ground, ENU) [m/s]: the tracker's wind
                            when it uses one, else the source's own estimate
                            (autopilot WIND, log); ``nan`` when there was none
====  ====================  ==========================================================

The file is CSV with one header line of these names (``read_superlog`` also accepts the
headerless numeric matrix MATLAB's ``dlmwrite`` would write, and files of the sixteen
thesis columns only, written before the wind columns). NaN is written as ``nan``.

:class:`SuperlogWriter` streams: it appends rows and flushes to the operating system at
least every ``flush_interval_s`` (1 s by default), so a live link's log survives a crash
up to the last second and can be watched with ``tail -f``. A stream cannot be written
atomically; for a finished table use :func:`write_superlog`, which writes a temporary
file in the same directory and renames it over the target.
"""
from __future__ import annotations

import csv
import io
import math
import os
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..fileio import atomic_path, write_atomic
from ..errors import InputError
from ._files import read_log_bytes

__all__ = [
    "SUPERLOG_COLUMNS",
    "SUPERLOG_WIND_COLUMNS",
    "SUPERLOG_ALL_COLUMNS",
    "SuperlogRow",
    "SuperlogWriter",
    "Superlog",
    "read_superlog",
    "write_superlog",
    "looks_like_superlog",
]


@dataclass(frozen=True)
class SuperlogRow:
    """One superlog row in Appendix A.1's column order (the number beside each field);
    the module docstring's table gives each column's meaning."""

    time_s: float                    #: 1, [s] (UNIX UTC when the source knows its date)
    soaring_latch: float             #: 2, 1 = soaring enabled, 0 = not
    thermal_lat_deg: float           #: 3, estimated centre [deg]
    thermal_lon_deg: float           #: 4, estimated centre [deg]
    strength_mps: float              #: 5, W [m/s], ``ukf_state(1)``
    radius_m: float                  #: 6, R [m], ``ukf_state(2)``
    w_hat_mps: float                 #: 7, observed energy rate [m/s]
    cov_north_m2: float              #: 8, ``ukf_cov(4)`` [m^2]
    cov_east_m2: float               #: 9, ``ukf_cov(3)`` [m^2]
    cov_strength_m2ps2: float        #: 10, ``ukf_cov(1)`` [(m/s)^2]
    cov_radius_m2: float             #: 11, ``ukf_cov(2)`` [m^2]
    cov_trace: float                 #: 12, sum of 8-11 (mixed units)
    alt_m: float                     #: 13, aircraft altitude [m]
    airspeed_mps: float              #: 14, true airspeed [m/s] (NaN when unknown)
    lat_deg: float                   #: 15, aircraft [deg]
    lon_deg: float                   #: 16, aircraft [deg]
    wind_east_mps: float | None = None   #: 17 (ours), the step's wind east [m/s]
    wind_north_mps: float | None = None  #: 18 (ours), the step's wind north [m/s]

    @classmethod
    def from_filter(
        cls,
        *,
        time_s: float,
        soaring_latch: float,
        thermal_lat_deg: float,
        thermal_lon_deg: float,
        state: Sequence[float],
        covariance: Any,
        w_hat_mps: float,
        alt_m: float,
        airspeed_mps: float | None,
        lat_deg: float,
        lon_deg: float,
        wind_east_mps: float | None = None,
        wind_north_mps: float | None = None,
    ) -> SuperlogRow:
        """Row from a filter's state [W, R, x_east, y_north] (eq. 3.29) and its 4x4 covariance.

        ``covariance`` may be the full 4x4 matrix or its diagonal; the trace is its sum,
        as the thesis's ``sum(ukf_cov)`` (the MATLAB code kept the diagonal only).
        """
        c = np.asarray(covariance, dtype=float)
        d = np.diag(c) if c.ndim == 2 else c.reshape(4)
        return cls(
            float(time_s), float(soaring_latch), float(thermal_lat_deg), float(thermal_lon_deg),
            float(state[0]), float(state[1]), float(w_hat_mps),
            float(d[3]), float(d[2]), float(d[0]), float(d[1]), float(np.sum(d)),
            float(alt_m), float("nan") if airspeed_mps is None else float(airspeed_mps),
            float(lat_deg), float(lon_deg),
            None if wind_east_mps is None else float(wind_east_mps),
            None if wind_north_mps is None else float(wind_north_mps),
        )


#: Column names in the thesis's order (Appendix A.1).
SUPERLOG_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(SuperlogRow))[:16]
#: The wind columns after them (optional when reading: older files have 16 columns).
SUPERLOG_WIND_COLUMNS: tuple[str, ...] = ("wind_east_mps", "wind_north_mps")
#: Every column a superlog is written with.
SUPERLOG_ALL_COLUMNS: tuple[str, ...] = SUPERLOG_COLUMNS + SUPERLOG_WIND_COLUMNS


def _format(v: float) -> str:
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return repr(float(v))  # shortest repr that round-trips exactly


def _float(v: float | None) -> float:
    return math.nan if v is None else float(v)


_ROW_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(SuperlogRow))


def _as_values(row: SuperlogRow | Sequence[float] | Mapping[str, float]) -> tuple[float, ...]:
    """All 18 values of a row (the wind ``nan`` when a row of the 16 thesis columns is given)."""
    if isinstance(row, SuperlogRow):
        # the fields one by one: dataclasses.astuple deep-copies each value (70 % of the
        # time of writing a 4,000-row superlog)
        return tuple(_float(getattr(row, name)) for name in _ROW_FIELDS)
    if isinstance(row, Mapping):
        missing = [c for c in SUPERLOG_COLUMNS if c not in row]
        if missing:
            raise InputError(f"superlog row lacks columns {missing}")
        return tuple(_float(row.get(c)) for c in SUPERLOG_ALL_COLUMNS)
    values = tuple(float(v) for v in row)
    if len(values) == len(SUPERLOG_COLUMNS):
        values += (math.nan, math.nan)
    if len(values) != len(SUPERLOG_ALL_COLUMNS):
        raise InputError(f"superlog row needs {len(SUPERLOG_COLUMNS)} or {len(SUPERLOG_ALL_COLUMNS)} values, "
                         f"got {len(values)}")
    return values


class SuperlogWriter:
    """Stream superlog rows to a CSV file, flushing at least every ``flush_interval_s``.

    Parameters
    ----------
    path : str or Path
        File to write (created or truncated; its directory must exist).
    flush_interval_s : float
        Longest time [s] a written row may sit in Python's buffer (default 1 s). A write
        flushes when the interval has passed since the last flush; otherwise a one-shot
        timer flushes the pending rows when it runs out, so rows reach the OS within the
        interval even when the stream pauses. ``0`` flushes every row.
    fsync : bool
        Also ask the OS to put the data on disk at each flush (slower; default False).
    clock : callable
        Monotonic clock [s] (injectable for tests).

    Examples
    --------
    >>> with SuperlogWriter("superlog.csv") as log:          # doctest: +SKIP
    ...     log.write(SuperlogRow.from_filter(...))
    """

    def __init__(self, path: str | os.PathLike[str], *, flush_interval_s: float = 1.0,
                 fsync: bool = False, clock: Any = time.monotonic) -> None:
        if not (flush_interval_s >= 0 and math.isfinite(flush_interval_s)):
            raise ValueError(f"flush_interval_s must be >= 0, got {flush_interval_s}")
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self._fsync = bool(fsync)
        self._clock = clock
        self._lock = threading.Lock()
        self._timer: threading.Timer | None = None
        self._fh: io.TextIOWrapper | None = open(self.path, "w", encoding="ascii", newline="")
        self._fh.write(",".join(SUPERLOG_ALL_COLUMNS) + "\n")
        self.n_rows = 0
        self.flush()

    @property
    def closed(self) -> bool:
        return self._fh is None

    def write(self, row: SuperlogRow | Sequence[float] | Mapping[str, float]) -> None:
        """Append one row (a :class:`SuperlogRow`, 16 or 18 numbers in column order, or a mapping)."""
        if self._fh is None:
            raise ValueError(f"superlog {self.path} is closed")
        line = ",".join(_format(v) for v in _as_values(row)) + "\n"
        with self._lock:
            self._fh.write(line)
            self.n_rows += 1
            due = self._clock() - self._last_flush >= self.flush_interval_s
        if due:
            self.flush()
        elif self._timer is None:
            # a pause in the stream must not leave this row in the buffer
            self._timer = threading.Timer(self.flush_interval_s, self.flush)
            self._timer.daemon = True
            self._timer.start()

    def write_many(self, rows: Iterable[SuperlogRow | Sequence[float]]) -> None:
        for row in rows:
            self.write(row)

    def flush(self) -> None:
        """Push buffered rows to the OS (and to disk with ``fsync=True``)."""
        with self._lock:
            timer, self._timer = self._timer, None
            if self._fh is None:
                return
            self._fh.flush()
            if self._fsync:
                os.fsync(self._fh.fileno())
            self._last_flush = self._clock()
        if timer is not None and timer is not threading.current_thread():
            timer.cancel()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        self.flush()
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None

    def __enter__(self) -> SuperlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten close still leaves a complete file
        try:
            self.close()
        except Exception:
            pass


def _superlog_array(table: Any) -> np.ndarray:
    """``table`` as an ``[N, 18]`` float array (the wind ``nan`` for a table of 16 columns)."""
    a = np.asarray(table, dtype=float)
    if a.ndim != 2 or a.shape[1] not in (len(SUPERLOG_COLUMNS), len(SUPERLOG_ALL_COLUMNS)):
        raise InputError(f"a superlog table needs {len(SUPERLOG_COLUMNS)} or {len(SUPERLOG_ALL_COLUMNS)} columns, "
                         f"got shape {a.shape}")
    if a.shape[1] == len(SUPERLOG_COLUMNS):
        a = np.hstack([a, np.full((len(a), 2), np.nan)])
    return a


#: the superlog's header line
SUPERLOG_HEADER = ",".join(SUPERLOG_ALL_COLUMNS) + "\n"


def format_superlog_rows(table: Any) -> str:
    """The CSV lines of the rows of ``table`` (an ``[N, 18]`` or ``[N, 16]`` array), without
    the header: :func:`format_superlog_table` is the header and this, and the lines of a
    table's consecutive blocks put together are the whole table's (``thermaltrack track``
    formats two blocks at once, in two processes)."""
    a = _superlog_array(table)
    # one "%r" per value over the row's template repeated: every float's repr in one C loop
    # (the same text as ",".join(map(repr, row)) per row; 15 % less time than the nested
    # list's repr with its two replaces, which was a third of the per-row join's: docs/flights.md, "Speed")
    return (_ROW_TEMPLATE * len(a)) % tuple(a.ravel().tolist())


#: one row's line: 18 values' repr, comma-separated
_ROW_TEMPLATE = ",".join(["%r"] * len(SUPERLOG_ALL_COLUMNS)) + "\n"


def format_superlog_table(table: Any) -> str:
    """The CSV text of a whole superlog given as an ``[N, 18]`` (or ``[N, 16]``) array in
    :data:`SUPERLOG_ALL_COLUMNS` order, header included; the same text, value for value, as
    :class:`SuperlogWriter` writes row by row (``repr`` of each float is what ``_format``
    gives, ``nan``/``inf`` included), at about a tenth of the time."""
    return SUPERLOG_HEADER + format_superlog_rows(table)


def write_superlog_text(path: str | os.PathLike[str], rows_text: str) -> Path:
    """Write a superlog atomically from its rows' lines (:func:`format_superlog_rows`)."""
    target = Path(path)
    write_atomic(target, SUPERLOG_HEADER + rows_text, encoding="ascii")
    return target


def write_superlog(path: str | os.PathLike[str], rows: Iterable[SuperlogRow | Sequence[float]] | np.ndarray) -> Path:
    """Write a whole superlog atomically (temporary file in the same directory, then rename).

    ``rows``: :class:`SuperlogRow` objects or sequences of numbers, or one ``[N, 18]`` array
    (:func:`format_superlog_table`; what a recorded flight's whole run gives at once)."""
    target = Path(path)
    if isinstance(rows, np.ndarray):
        write_atomic(target, format_superlog_table(rows), encoding="ascii")
        return target
    with atomic_path(target) as tmp:
        with SuperlogWriter(tmp, flush_interval_s=1.0) as log:
            log.write_many(rows)
    return target


@dataclass(frozen=True, eq=False)
class Superlog:
    """A superlog read back: one float64 array per column (names as :data:`SUPERLOG_ALL_COLUMNS`;
    the wind columns are NaN when the file has only the 16 thesis columns).

    Access columns as attributes (``log.w_hat_mps``) or ``log["w_hat_mps"]``;
    ``log.rows(k)`` gives one :class:`SuperlogRow`. ``n_skipped`` counts blank lines.
    """

    data: dict[str, np.ndarray]
    source: str
    n_skipped: int = 0

    def __getattr__(self, name: str) -> np.ndarray:
        data = object.__getattribute__(self, "data")
        if name in data:
            return data[name]
        raise AttributeError(name)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def __len__(self) -> int:
        return int(self.data["time_s"].shape[0])

    def row(self, k: int) -> SuperlogRow:
        """Row ``k``; a NaN wind (or a file without the wind columns) gives ``None`` there."""
        wind = [float(self.data[c][k]) for c in SUPERLOG_WIND_COLUMNS]
        return SuperlogRow(*(float(self.data[c][k]) for c in SUPERLOG_COLUMNS),
                           *(None if math.isnan(v) else v for v in wind))

    @property
    def has_wind(self) -> bool:
        """True when the file has the wind columns with at least one value."""
        return bool(np.any(np.isfinite(self.data["wind_east_mps"])))

    @property
    def time_is_epoch(self) -> bool:
        """True when column 1 holds UNIX epoch seconds (any time after 1973 counts)."""
        return bool(len(self) and np.nanmin(self.data["time_s"]) > 1.0e8)


def looks_like_superlog(head: bytes) -> bool:
    """Content sniff: a header naming the 16 (or 18) columns, or a first line of 16 (or 18) numbers."""
    try:
        text = head.decode("ascii")
    except UnicodeDecodeError:
        return False
    first = text.splitlines()[0].strip() if text.strip() else ""
    if first.replace(" ", "") in (",".join(SUPERLOG_COLUMNS), ",".join(SUPERLOG_ALL_COLUMNS)):
        return True
    parts = first.split(",")
    if len(parts) not in (len(SUPERLOG_COLUMNS), len(SUPERLOG_ALL_COLUMNS)):
        return False
    try:
        [float(p) for p in parts]
    except ValueError:
        return False
    return True


def read_superlog(path: str | os.PathLike[str]) -> Superlog:
    """Read a superlog CSV (with the header line, or a headerless 16- or 18-column matrix).

    Raises
    ------
    InputError
        Naming the file and the line: wrong header, wrong number of fields, a value that
        is not a number, time not strictly increasing, or no rows at all.
    """
    raw, source = read_log_bytes(path, what="superlog")
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise InputError("not a superlog: non-text bytes", source=source, where=f"line {line}") from exc
    rows: list[list[float]] = []
    n_blank = 0
    columns: tuple[str, ...] | None = None
    # CR LF, LF and a bare CR (old Mac line ends, or a stray CR) all end a line; the csv
    # module would raise on a CR inside an unquoted field
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    for lineno, fields_ in _csv_rows(text, source):
        if not fields_ or all(not f.strip() for f in fields_):
            n_blank += 1
            continue
        if lineno == 1 and not _numeric(fields_[0]):
            names = tuple(f.strip() for f in fields_)
            if names not in (SUPERLOG_COLUMNS, SUPERLOG_ALL_COLUMNS):
                raise InputError(
                    f"superlog header does not match the 16 columns of Appendix A.1 and the wind "
                    f"(expected {','.join(SUPERLOG_ALL_COLUMNS)})", source=source, where="line 1")
            columns = names
            continue
        if columns is None:  # headerless: the first row says which form
            columns = SUPERLOG_ALL_COLUMNS if len(fields_) == len(SUPERLOG_ALL_COLUMNS) else SUPERLOG_COLUMNS
        if len(fields_) != len(columns):
            raise InputError(f"expected {len(columns)} fields, got {len(fields_)} (truncated row?)",
                             source=source, where=f"line {lineno}")
        try:
            values = [float(f) for f in fields_]
        except ValueError as exc:
            raise InputError(f"value is not a number ({exc})", source=source, where=f"line {lineno}") from exc
        if not math.isfinite(values[0]):
            raise InputError(f"time is {values[0]}", source=source, where=f"line {lineno}")
        if rows and values[0] <= rows[-1][0]:
            raise InputError(f"time does not increase ({rows[-1][0]!r} then {values[0]!r} s)",
                             source=source, where=f"line {lineno}")
        rows.append(values)
    if not rows:
        raise InputError("superlog has no data rows", source=source)
    arr = np.array(rows, dtype=float)
    data = {name: arr[:, k].copy() for k, name in enumerate(columns or SUPERLOG_COLUMNS)}
    for name in SUPERLOG_WIND_COLUMNS:  # a file of the 16 thesis columns: no wind known
        data.setdefault(name, np.full(arr.shape[0], np.nan))
    for v in data.values():
        v.setflags(write=False)
    return Superlog(data=data, source=source, n_skipped=n_blank)


def _csv_rows(text: str, source: str) -> Iterator[tuple[int, list[str]]]:
    """(line number, fields) of each CSV row; a row the csv module cannot split is an InputError."""
    reader = csv.reader(io.StringIO(text))
    lineno = 0
    while True:
        try:
            fields_ = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            raise InputError(f"not a CSV row ({exc})", source=source, where=f"line {reader.line_num}") from None
        lineno += 1
        yield lineno, fields_


def _numeric(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False
