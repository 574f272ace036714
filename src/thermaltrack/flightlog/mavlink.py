"""ArduPilot DataFlash ``.bin`` and MAVLink telemetry ``.tlog`` -> :class:`Flight`, via pymavlink.

The format is sniffed from the content; each has its own record reader, and both share
the one assembly into telemetry (:func:`.log_streams.assemble_flight`):

* ``.tlog``: MAVLink messages, decoded by the same decoder as the live link
  (:mod:`.mavlink_messages`), collected by :mod:`.tlog`;
* ``.bin``: DataFlash records (POS, GPS, XKF1/NKF1, ARSP, ATT, IMU, CTUN, XKF2/NKF2),
  read by :mod:`.dataflash`.

Both carry the autopilot's wind estimate (tlog WIND / WIND_COV, DataFlash XKF2/NKF2) into
the telemetry's ``wind_east_mps``/``wind_north_mps`` and :attr:`Flight.logged_wind`.
Without an airspeed stream the flight gets ``airspeed_mps = None``; the energy path then
falls back to the no-airspeed (wind-triangle) path of :mod:`.igc_energy` and says so.
Errors (naming the file): not a MAVLink/DataFlash log, no position stream with a fix,
fewer than 2 position samples.

Corrupt files: pymavlink's DataFlash reader can hand out records without moving through
the file (a broken FMT definition: issue 12's zeroed bytes 449-575 gave millions of empty
records at one offset until memory ran out), so the reading stops when the file offset has
not moved for ``_STUCK_RECORDS`` records, or after more records than the file has bytes,
and says where (the records read so far are used). pymavlink's own diagnostics (``bad
header``, ``Skipped N bad bytes``, printed to stdout/stderr) are counted into one note
instead of thousands of lines.
"""
from __future__ import annotations

import contextlib
import importlib
import io
import os
from collections.abc import Iterator
from typing import Any

from ..errors import InputError, MissingExtraError
from ._files import read_log_bytes
from .flight import Flight

__all__ = ["read_mavlink", "looks_like_dataflash", "looks_like_tlog"]

# per format: pymavlink's options for opening it, and its record reader (module, function):
# imported when a log of that kind is read, so sniffing an IGC file (load.py) does not pay
# for the DataFlash/tlog readers (issue 18, speed)
_READERS = {
    "dataflash": ({"zero_time_base": False}, ".dataflash", "read_dataflash_streams"),
    "tlog": ({}, ".tlog", "read_tlog_streams"),
}


#: records in a row at one file offset that mean the reader is stuck
_STUCK_RECORDS = 1000


class _Diagnostics(io.TextIOBase):
    """Counts the lines pymavlink prints while reading (keeps the first one)."""

    def __init__(self) -> None:
        self.n = 0
        self.first: str | None = None

    def writable(self) -> bool:
        return True

    def write(self, s: str) -> int:
        for line in s.splitlines():
            if line.strip():
                self.n += 1
                if self.first is None:
                    self.first = line.strip()[:120]
        return len(s)


@contextlib.contextmanager
def _captured_output(diag: _Diagnostics) -> Iterator[None]:
    """Everything printed meanwhile goes to ``diag``: Python's prints and the C indexer's
    (pymavlink's dfindexer writes ``bad header`` to the process's file descriptors 1 and 2)."""
    import sys
    import tempfile

    with tempfile.TemporaryFile(mode="w+b") as tmp, contextlib.redirect_stdout(diag), contextlib.redirect_stderr(diag):
        saved: list[tuple[int, int]] = []
        try:
            for fd in (1, 2):
                try:
                    saved.append((fd, os.dup(fd)))
                    os.dup2(tmp.fileno(), fd)
                except OSError:
                    pass  # no such descriptor (an embedded interpreter): Python-level capture only
            yield
        finally:
            for stream in (sys.__stdout__, sys.__stderr__):
                try:
                    if stream is not None:
                        stream.flush()
                except (OSError, ValueError):
                    pass
            for fd, old in saved:
                os.dup2(old, fd)
                os.close(old)
            tmp.seek(0)
            # bounded: count the lines of a possibly long transcript, keep the first
            for raw in tmp:
                diag.write(raw.decode("latin-1"))


def _advancing(conn: Any, size_bytes: int, stuck: list[str]) -> Iterator[Any]:
    """``conn``'s records, stopping (with a reason in ``stuck``) when it stops moving through the file."""
    last, same, n = -1, 0, 0
    while True:
        msg = conn.recv_match()
        if msg is None:
            return
        n += 1
        fh = getattr(conn, "f", None)  # a tlog: its file; DataFlash (DFReader): .offset into the data
        off = fh.tell() if fh is not None and hasattr(fh, "tell") else getattr(conn, "offset", None)
        if isinstance(off, int):
            same = same + 1 if off == last else 0
            last = off
            if same >= _STUCK_RECORDS:
                stuck.append(f"the reader stopped advancing at byte {off} of {size_bytes} "
                             f"({_STUCK_RECORDS} records at one place): the rest of the file is not read")
                return
        if n > size_bytes + _STUCK_RECORDS:  # every record takes at least one byte of the file
            stuck.append(f"more records than bytes in the file after byte {off}: the rest of the file is not read")
            return
        yield msg


def looks_like_dataflash(head: bytes) -> bool:
    """DataFlash binary logs start with the message header bytes 0xA3 0x95 (an FMT record)."""
    return len(head) >= 3 and head[0] == 0xA3 and head[1] == 0x95 and head[2] == 0x80


def looks_like_tlog(head: bytes) -> bool:
    """A tlog: an 8-byte big-endian microsecond timestamp, then a MAVLink v1/v2 frame."""
    if len(head) < 10 or head[8] not in (0xFE, 0xFD):
        return False
    t_us = int.from_bytes(head[:8], "big")
    return 946684800e6 < t_us < 4102444800e6  # 2000..2100


def read_mavlink(path: str | os.PathLike[str]) -> Flight:
    """Read a DataFlash ``.bin`` or MAVLink ``.tlog`` (kind sniffed from the content)."""
    try:
        from pymavlink import mavutil
    except ImportError as exc:  # pragma: no cover - the 'logs' extra
        raise MissingExtraError("pymavlink", "reading MAVLink logs", source=str(path)) from exc
    head, source = read_log_bytes(path, limit=64)
    if looks_like_dataflash(head):
        kind = "dataflash"
    elif looks_like_tlog(head):
        kind = "tlog"
    else:
        raise InputError("not a DataFlash .bin or MAVLink .tlog (no log header)", source=source, where="byte 0")
    options, module, func = _READERS[kind]
    reader = getattr(importlib.import_module(module, __package__), func)
    diag = _Diagnostics()
    stuck: list[str] = []
    try:
        size = os.stat(source).st_size
        with _captured_output(diag):
            conn = mavutil.mavlink_connection(source, dialect="ardupilotmega", robust_parsing=True, **options)
            try:
                streams, n_msgs, n_bad = reader(_advancing(conn, size, stuck))
            finally:
                conn.close()
        if diag.n:
            streams.notes.append(f"pymavlink reported {diag.n} problems reading the file (first: {diag.first})")
        if stuck:
            streams.notes.append(stuck[0])
            streams.skipped["unread after the reader stopped"] = 1
        if n_msgs == 0:
            why = f"; {stuck[0]}" if stuck else ""
            raise InputError(f"no MAVLink messages could be decoded ({n_bad} bad data blocks{why})", source=source)
        from .log_streams import assemble_flight

        return assemble_flight(streams, kind=kind, source=source)
    except InputError:
        raise
    except Exception as exc:  # pymavlink raises bare exceptions on corrupt data
        raise InputError(f"cannot decode the log ({type(exc).__name__}: {exc})", source=source) from exc


