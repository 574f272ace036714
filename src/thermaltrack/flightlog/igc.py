"""IGC flight records (the FAI format of glider and paraglider loggers) -> :class:`Flight`.

Parsing is aerofiles' (``aerofiles.igc``): the header (``HFDTE`` UTC date, glider type...),
the I/J extension definitions and each B (fix) record through its ``LowLevelReader``
decoders, one line at a time so a bad line is reported with its line number. K records
are cut out by the J-record byte positions here, because aerofiles 1.5 slices them one
byte off (it returns ``'76'`` for a WDI field of ``276``).

What is read
------------
* B records: UTC time of day, latitude, longitude, validity (A = 3D fix, V = 2D/no fix),
  pressure altitude and GNSS altitude [m]; extensions TAS, IAS (airspeed), ENL, MOP
  (engine). The UTC date comes from the ``HFDTE`` header; a time of day that goes back by
  more than 12 h is the midnight rollover (the next UTC day).
* K records with WDI (wind direction, degrees, *from*) and WVE (wind speed) when the
  J record defines them: :attr:`Flight.logged_wind`, and interpolated onto the fixes as
  the telemetry's ``wind_east_mps``/``wind_north_mps`` (NaN more than
  :data:`K_WIND_MAX_GAP_S` from a record).

Units of extensions: the IGC TLCs for speeds are km/h with three integer digits; loggers
that write more bytes add decimals (LX loggers write TAS in 5 bytes: 09345 = 93.45 km/h).
So a field of ``n`` bytes is read as ``int / 10**(n - 3)`` km/h.

Documented skips (counted in :attr:`Flight.skipped`, never silent):
``malformed B record`` (a line that does not decode), ``time not increasing`` (a repeated
or earlier fix time -- loggers repeat fixes at power-up and after GPS resets -- or one
more than 12 h after the last good fix, which is how an earlier fix from before
midnight would otherwise look),
``invalid fix (V)``, ``position jump`` (a fix implying more than 150 m/s over the ground
or 50 m/s vertically from the last good fix: a corrupted record, not a flight), and
``no altitude``. Errors (:class:`~thermaltrack.errors.InputError`, naming the file and the
record): not a text file, no B records, no HFDTE date (``require_date=True``, the default;
without a date the fix times cannot be placed in UTC), fewer than 10 good fixes.
Pressure altitude missing or constant (some loggers write 0): GNSS altitude is used for
climb and a note says so; GNSS altitude missing: pressure altitude is used for ``alt_m``.
"""
from __future__ import annotations

import array
import datetime as _dt
import io
import math
import os
import re
from collections.abc import Iterator

import numpy as np

from ..constants import MAX_AIRSPEED_MPS, MAX_WIND_MPS, MEAN_EARTH_RADIUS_M
from ..errors import InputError, MissingExtraError
from ..telemetry import Telemetry
from ._files import open_log_file
from .flight import Flight, LoggedWind
from .log_streams import Series, resample

__all__ = ["read_igc", "looks_like_igc", "MAX_GROUND_SPEED_MPS", "MAX_VERTICAL_SPEED_MPS"]

#: Plausibility limits for a fix relative to the last good one (a glider dives at < 80 m/s).
MAX_GROUND_SPEED_MPS = 150.0
MAX_VERTICAL_SPEED_MPS = 50.0
#: K-record wind is interpolated between records at most this far apart, and held this
#: long before the first and after the last [s] (LX loggers write one every ~3 minutes).
K_WIND_MAX_GAP_S = 600.0
_B_RE = re.compile(rb"^B\d{6}\d{7}[NS]\d{8}[EW][AV]", re.M)
_KMH = 1.0 / 3.6
#: bytes read at a time by the streamed reader (issue 12: the file is never held whole)
_CHUNK_BYTES = 1 << 20
_TEXT_BYTES = bytes(range(32, 127)) + b"\r\n\t"
#: whole-array minimum and maximum, one C call each (what ``np.ptp`` takes the difference of)
_min, _max = np.minimum.reduce, np.maximum.reduce


def _binary_fraction(data: bytes) -> float:
    """Share of bytes that are neither printable ASCII nor line/tab characters."""
    if not data:
        return 0.0
    text = data.translate(None, _TEXT_BYTES)
    return len(text) / len(data)


class _Lines:
    """The lines of an open IGC file, streamed: what ``data.decode("latin-1").splitlines()``
    gives, chunk by chunk (the last piece of a chunk waits for the next one, so a CR LF or a
    line split across chunks is one line), counting the bytes that are not text on the way
    (:func:`_binary_fraction` of the whole file). Iterating rewinds the file first."""

    def __init__(self, fh) -> None:
        self.fh = fh
        self.n_bytes = 0
        self.n_binary = 0

    def __iter__(self) -> Iterator[str]:
        self.fh.seek(0)
        self.n_bytes = self.n_binary = 0
        pending = ""
        while True:
            block = self.fh.read(_CHUNK_BYTES)
            if not block:
                break
            self.n_bytes += len(block)
            self.n_binary += len(block.translate(None, _TEXT_BYTES))
            parts = (pending + block.decode("latin-1")).splitlines(keepends=True)
            pending = parts.pop()
            for part in parts:
                yield part.splitlines()[0]
        if pending:
            yield pending.splitlines()[0]

    @property
    def binary_fraction(self) -> float:
        return self.n_binary / self.n_bytes if self.n_bytes else 0.0


def looks_like_igc(head: bytes) -> bool:
    """Content sniff: mostly text, with an IGC B (fix) record among the first lines.

    A few stray bytes (a flipped bit in a record) do not make it binary: those records
    are skipped and counted by the reader.
    """
    return _binary_fraction(head) <= 0.05 and _B_RE.search(head) is not None


def _speed_field(value: str, nbytes: int) -> float:
    """An IGC speed extension [km/h, 3 integer digits] -> m/s (NaN if not a number)."""
    try:
        v = int(value)
    except ValueError:
        return math.nan
    return v / 10.0 ** max(nbytes - 3, 0) * _KMH


def read_igc(path: str | os.PathLike[str], *, require_date: bool = True) -> Flight:
    """Read an IGC file into a :class:`Flight` (see the module docstring for the rules).

    Streamed (issue 12): the file is read twice, 1 MiB at a time, never held whole; the
    first pass keeps only the lines that are not B records (header, I/J, K...), the second
    decodes the B records one at a time into packed float columns (8 bytes a value, no
    Python object per fix). Memory is that of the result, not of the text
    (docs/reliability.md: the peak on a generated 200 MB file of 5.8 M fixes).

    Parameters
    ----------
    path : str or Path
    require_date : bool
        Refuse a file without the ``HFDTE`` UTC date header (default). With False, the
        flight gets ``start_utc = None`` and relative times, and a note.
    """
    try:
        from aerofiles.igc.reader import LowLevelReader, Reader
    except ImportError as exc:  # pragma: no cover - the 'logs' extra
        raise MissingExtraError("aerofiles", "reading IGC", source=str(path)) from exc

    with open_log_file(path) as (fh, source):
        return _read_igc_stream(_Lines(fh), source, require_date, LowLevelReader, Reader)


def _read_igc_stream(lines: _Lines, source: str, require_date: bool, LowLevelReader, Reader) -> Flight:
    """The two passes of :func:`read_igc` over ``lines``: the header, then the B and K records."""
    head_lines, n_before_b = _non_fix_lines(lines, source)
    # the header is the lines before the first B record, which are all non-B lines: the
    # same line numbers as in the file
    utc_date = _hfdte_date(head_lines if n_before_b is None else head_lines[:n_before_b], source)
    header, b_ext, k_ext, notes = _parse_header(head_lines, source, Reader)
    if utc_date is None:
        if require_date:
            raise InputError("no UTC date header (HFDTE record): fix times cannot be placed in UTC",
                             source=source, where="H records")
        notes.append("no HFDTE date header: times are relative to the first fix")
    fixes = _FixColumns(b_ext)
    fixes.read(lines, LowLevelReader)
    fixes.check_usable(source, notes)
    t_abs = fixes.column("t")
    lat = fixes.column("lat")
    lon = fixes.column("lon")
    palt = fixes.column("palt")
    galt = fixes.column("galt")
    return finish_flight(t_abs, lat, lon, palt, galt, fixes.column, utc_date, fixes.k_lines, k_ext, header,
                         fixes.skipped, notes, source)


def _non_fix_lines(lines: _Lines, source: str) -> tuple[list[str], int | None]:
    """Pass 1: the lines that are not B records, and how many come before the first B record
    (None: there is none); refused when the share of bytes that are not text says binary."""
    head_lines: list[str] = []
    n_before_b = None
    for line in lines:
        if line.startswith("B"):
            if n_before_b is None:
                n_before_b = len(head_lines)
        else:
            head_lines.append(line)
    if lines.binary_fraction > 0.05:
        raise InputError("not an IGC file: binary data", source=source, where="start of file")
    return head_lines, n_before_b


#: record types _parse_header does not give aerofiles: their results (aerofiles' task,
#: k_records, event, satellite, security, comment and DGPS lists) are not read
_UNUSED_RECORDS = frozenset("CKEFGLD")


def _parse_header(head_lines: list[str], source: str, Reader) -> tuple[dict, list, list, list[str]]:
    """Header and extension definitions through aerofiles' full reader, on the non-B lines
    (fast, and its B-record error handling would hide line numbers): (header, the I record's
    B extensions, the J record's K extensions, notes)."""
    # without the records whose aerofiles result is not used here and whose decoding cannot
    # fail the read (each goes into its own list; K, E, F decode a time each: 86 strptime
    # calls on xcsoar_0asljd01.igc); the K records are decoded by the fix pass, and the
    # HFDTE date by _hfdte_date (aerofiles' strptime of it, the first of the process, with
    # _strptime's import and locale tables, was 1-2 ms of `track`'s start; its result, the
    # header's utc_date, is not read, and a bad date is one of the header's errors, not raised)
    used = [ln for ln in head_lines if ln[:1] not in _UNUSED_RECORDS and not (ln[:1] == "H" and ln[2:5] == "DTE")]
    try:
        parsed = Reader().read(io.StringIO("\n".join(used) + "\n"))
    except Exception as exc:  # aerofiles raises bare exceptions on some malformed headers
        raise InputError(f"cannot parse the IGC header ({type(exc).__name__}: {exc})", source=source) from exc
    header = parsed["header"][1] or {}
    b_ext = parsed["fix_record_extensions"][1] or []
    k_ext = parsed["k_record_extensions"][1] or []
    notes: list[str] = []
    if parsed["fix_record_extensions"][0]:
        notes.append("I record could not be decoded: B-record extensions (TAS, ENL...) ignored")
        b_ext = []
    return header, b_ext, k_ext, notes


class _FixColumns:
    """Pass 2: the B records decoded one at a time into packed float columns (8 bytes a
    value; an extension the I record does not define is all NaN, not stored per fix), the
    documented skips counted with their first line, and the K records kept for the wind."""

    def __init__(self, b_ext: list) -> None:
        self.b_ext = b_ext
        self.ext_bytes = {e["extension_type"]: e["bytes"][1] - e["bytes"][0] + 1 for e in b_ext}
        self.skipped = {"malformed B record": 0, "time not increasing": 0, "invalid fix (V)": 0,
                        "position jump": 0, "no altitude": 0}
        self.first_bad: dict[str, int] = {}
        ext_keys = [k for k, tlc in (("tas", "TAS"), ("ias", "IAS"), ("enl", "ENL"), ("mop", "MOP"))
                    if tlc in self.ext_bytes]
        self.cols: dict[str, array.array] = {k: array.array("d") for k in ["t", "lat", "lon", "palt", "galt"] + ext_keys}
        self.day = 0
        self.last_tod: float | None = None
        self.last_good: tuple[float, float, float, float] | None = None  # t, lat, lon, alt
        self.k_lines: list[tuple[int, str, int, float | None]] = []
        self.n_b = 0
        self.n = 0  # the fixes kept (set by check_usable)

    def _skip(self, why: str, lineno: int) -> None:
        self.skipped[why] += 1
        self.first_bad.setdefault(why, lineno)

    def read(self, lines: _Lines, LowLevelReader) -> None:
        """Every B record, kept or skipped (module docstring); the K records noted with their day."""
        for lineno, line in enumerate(lines, start=1):
            if line.startswith("K"):
                # its day is the B records' day at this place in the file (a K record after
                # midnight follows B records after midnight), not a count of its own
                self.k_lines.append((lineno, line, self.day, self.last_tod))
            elif line.startswith("B"):
                self.n_b += 1
                self._fix(lineno, line, LowLevelReader)

    def _fix(self, lineno: int, line: str, LowLevelReader) -> None:
        """One B record: decoded, placed in time (midnight rollover), checked, appended."""
        try:
            rec = LowLevelReader.process_B_record(LowLevelReader.decode_B_record(line.rstrip()), self.b_ext)
            tod = rec["time"].hour * 3600 + rec["time"].minute * 60 + rec["time"].second
            lat, lon = float(rec["lat"]), float(rec["lon"])
            if not (-90 <= lat <= 90 and -180 <= lon <= 180) or rec["validity"] not in "AV":
                raise ValueError("coordinates out of range")
        except Exception:
            self._skip("malformed B record", lineno)
            return
        cols = self.cols
        if self.last_tod is not None and tod < self.last_tod - 43200:
            self.day += 1  # midnight rollover (UTC)
        t_abs = self.day * 86400.0 + tod
        if cols["t"] and not (0.0 < t_abs - cols["t"][-1] <= 43200.0):
            # repeated, earlier, or "12 h later": an earlier fix from before midnight
            # would otherwise look like a jump forward by a day
            self._skip("time not increasing", lineno)
            return
        if rec["validity"] == "V":
            self._skip("invalid fix (V)", lineno)
            return
        palt = float(rec["pressure_alt"])
        galt = float(rec["gps_alt"])
        alt_check = galt if galt != 0 else palt
        if self.last_good is not None:
            last = self.last_good
            dt = t_abs - last[0]
            dist = _flat_distance_m(last[1], last[2], lat, lon)
            if dist > MAX_GROUND_SPEED_MPS * dt or abs(alt_check - last[3]) > MAX_VERTICAL_SPEED_MPS * dt + 20.0:
                self._skip("position jump", lineno)
                return
        self.last_tod = tod
        self.last_good = (t_abs, lat, lon, alt_check)
        cols["t"].append(t_abs)
        cols["lat"].append(lat)
        cols["lon"].append(lon)
        cols["palt"].append(palt)
        cols["galt"].append(galt)
        for tlc, key in (("TAS", "tas"), ("IAS", "ias")):
            if key in cols:
                v = rec.get(tlc)
                cols[key].append(math.nan if v is None else _speed_field(str(v), self.ext_bytes[tlc]))
        if "enl" in cols:
            cols["enl"].append(float(rec.get("ENL", math.nan)))
        if "mop" in cols:
            cols["mop"].append(float(rec.get("MOP", math.nan)))

    def check_usable(self, source: str, notes: list[str]) -> None:
        """Refuse a file without B records or with fewer than 10 good fixes; note every skip."""
        if self.n_b == 0:
            raise InputError("not an IGC flight: no B (fix) records", source=source)
        self.n = n = len(self.cols["t"])
        skipped, first_bad = self.skipped, self.first_bad
        if n < 10:
            why = "; ".join(f"{c} {k} (first at line {first_bad[k]})" for k, c in skipped.items() if c)
            raise InputError(f"only {n} usable fixes out of {self.n_b} B records" + (f": {why}" if why else ""),
                             source=source,
                             where=f"line {first_bad[min(first_bad, key=first_bad.get)]}" if first_bad else None)
        for k, c in skipped.items():
            if c:
                notes.append(f"skipped {c} fixes: {k} (first at line {first_bad[k]})")

    def column(self, key: str) -> np.ndarray:
        """A column as a float array, the packed one freed (NaN for an undefined extension)."""
        n = self.n
        c = self.cols.pop(key, None)
        return np.full(n, np.nan) if c is None else np.frombuffer(c, dtype=float).copy()


#: No IGC file is older than the format (approved by the IGC in March 1995): a two-digit
#: year YY is 19YY from 95 on, 20YY below (what Python's %y would read as 1969-1994 is 2069-2094).
IGC_FIRST_YEAR = 1995



def finish_flight(t_abs, lat, lon, palt, galt, column, utc_date, k_lines, k_ext, header, skipped, notes,
                  source, *, compiled: bool = False) -> Flight:
    """The end both IGC readers share (this one and :mod:`.igc_fast`), from the accepted fixes'
    absolute times [s of the UTC day], positions and altitudes: the altitude chosen, the
    airspeed (IAS converted to TAS), the engine flag from ENL/MOP, the K-record wind on the
    fixes' times, the Telemetry and the Flight. ``column(key)`` gives an extension's values
    at the accepted fixes (``tas``, ``ias``, ``enl``, ``mop``; NaN where undefined), or None
    for an extension the file does not define (the same as all NaN, without the array).
    ``compiled``: the velocity from the track by the compiled pass (the archive reader's;
    ``Telemetry.from_geodetic(velocity_backend="compiled")``, the same bits)."""
    n = t_abs.size
    # np.ptp's arithmetic (maximum less minimum) by the two reductions themselves, without its wrappers
    gps_ok = _max(galt) - _min(galt) > 0 and np.count_nonzero(galt) > 0.9 * n
    p_ok = _max(palt) - _min(palt) > 0 and np.count_nonzero(palt) > 0.9 * n
    if not gps_ok and not p_ok:
        raise InputError("neither GNSS nor pressure altitude varies: no altitude in this file", source=source)
    if not p_ok:
        notes.append("pressure altitude missing or constant: GNSS altitude used for climb")
    if not gps_ok:
        notes.append("GNSS altitude missing: pressure altitude used as altitude")
    alt = galt if gps_ok else palt
    start = None
    if utc_date is not None:
        start = _dt.datetime.combine(utc_date, _dt.time(0), tzinfo=_dt.timezone.utc) + _dt.timedelta(seconds=float(t_abs[0]))
    t = t_abs - t_abs[0]
    airspeed = None
    for key, tlc in (("tas", "TAS"), ("ias", "IAS")):
        a = column(key)
        if a is not None and np.any(np.isfinite(a) & (a > 5.0)):
            a = np.where(a > 0, a, np.nan)  # 0 = no reading (on the ground, pitot not connected)
            airspeed = np.clip(a, 0.0, MAX_AIRSPEED_MPS)
            if tlc == "IAS":
                # the polar and the TE term want true airspeed: IAS -> TAS with the ISA density
                # at the fix's pressure altitude (GNSS altitude without one; atmosphere.py)
                from ..atmosphere import tas_from_ias

                airspeed = tas_from_ias(airspeed, palt if p_ok else alt)
                notes.append("airspeed from the IAS extension, converted to TAS with the standard atmosphere at "
                             f"the {'pressure' if p_ok else 'GNSS'} altitude")
            else:
                notes.append("airspeed from the TAS extension")
            break
    noise = [a for a in (column("enl"), column("mop")) if a is not None]
    engine = None
    if any(np.any(np.isfinite(a)) for a in noise):
        # ENL/MOP are 0..999; above 500 is an engine running (IGC specification's guidance
        # puts quiet gliding below about 200 and an engine near the top of the range); an
        # undefined one is NaN throughout (nan_to_num: 0, not running)
        engine = np.zeros(n, bool)
        for a in noise:
            engine |= np.nan_to_num(a) > 500
    wind = _k_record_wind(k_lines, k_ext, t_abs[0], source)
    wind_cols: dict[str, np.ndarray] = {}
    if wind is not None:
        notes.append(f"K-record wind: {wind.time_s.size} records")
        # the logger's estimate between its K records (every few minutes), held at most
        # K_WIND_MAX_GAP_S beyond them; NaN where it had none
        w = resample(Series(wind.time_s, np.column_stack([wind.east_mps, wind.north_mps]), wind.origin),
                     np.asarray(t, float), max_gap_s=K_WIND_MAX_GAP_S)
        wind_cols = {"wind_east_mps": w[:, 0], "wind_north_mps": w[:, 1]}
    # the readers' columns are this call's own (fresh arrays): read-only, the Telemetry keeps
    # them as they are instead of copying each (palt may also be the Flight's pressure altitude)
    for col in (t, lat, lon) + ((alt,) if alt is not palt else ()):
        if col.base is None and col.dtype == np.float64:
            col.setflags(write=False)
    tel = Telemetry.from_geodetic(time_s=t, lat_deg=lat, lon_deg=lon, alt_m=alt, source=source,
                                  airspeed_mps=airspeed, velocity_backend="compiled" if compiled else "numpy",
                                  **wind_cols)
    meta = {k: header.get(k) for k in ("pilot", "glider_model", "glider_registration", "competition_class",
                                        "logger_manufacturer", "logger_model") if header.get(k)}
    return Flight(telemetry=tel, kind="igc", start_utc=start, pressure_alt_m=palt if p_ok else None,
                  logged_wind=wind, engine_on=engine, skipped={k: c for k, c in skipped.items() if c},
                  notes=tuple(notes), meta=meta)

def _hfdte_date(lines: list[str], source: str) -> _dt.date | None:
    """The UTC date of the ``HFDTE`` header (``HFDTEDDMMYY`` or ``HFDTEDATE:DDMMYY,NN``).

    None when there is no such header; an :class:`InputError` naming the header when it
    is there but not a possible date (day 32, month 13, a year in the future).
    """
    for lineno, line in enumerate(lines, start=1):
        if not (len(line) >= 5 and line[0] == "H" and line[2:5] == "DTE"):
            if line.startswith("B"):
                break  # the header is over
            continue
        body = line[5:].strip()
        if body.upper().startswith("DATE:"):
            body = body[5:]
        digits = body[:6]
        where = f"line {lineno} ({line.strip()[:30]})"
        if digits == "000000":
            return None
        if len(digits) != 6 or not digits.isdigit():
            raise InputError(f"the HFDTE date header is not DDMMYY: {body[:12]!r}", source=source, where=where)
        dd, mm, yy = int(digits[:2]), int(digits[2:4]), int(digits[4:6])
        year = 1900 + yy if 1900 + yy >= IGC_FIRST_YEAR else 2000 + yy
        try:
            d = _dt.date(year, mm, dd)
        except ValueError:
            raise InputError(f"impossible date in the HFDTE header: day {dd}, month {mm}, year {year}",
                             source=source, where=where) from None
        today = _dt.datetime.now(_dt.timezone.utc).date()
        if d > today + _dt.timedelta(days=1):
            raise InputError(f"the HFDTE date header is in the future: {d.isoformat()} (two-digit years read as "
                             f"{IGC_FIRST_YEAR}-{IGC_FIRST_YEAR + 99}, the IGC format being from 1995)",
                             source=source, where=where)
        return d
    return None


def _flat_distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Equirectangular distance [m]; plenty for a plausibility check between fixes."""
    dlon = (lon2 - lon1 + 180.0) % 360.0 - 180.0  # across the antimeridian: 179.99 to -179.99 is 0.02 deg
    x = math.radians(dlon) * math.cos(math.radians(0.5 * (lat1 + lat2)))
    y = math.radians(lat2 - lat1)
    return MEAN_EARTH_RADIUS_M * math.hypot(x, y)


def _k_record_wind(k_lines: list[tuple[int, str, int, float | None]], k_ext: list[dict], t0_abs: float,
                   source: str) -> LoggedWind | None:
    """WDI/WVE from K records by the J-record byte positions (1-based, inclusive).

    Each K record's time of day is placed on the B records' clock: the day of the B record
    before it, moved a day on (or back) when its time is more than 12 h after (or before)
    that record's, as the B records roll over midnight.
    """
    pos = {e["extension_type"]: e["bytes"] for e in k_ext}
    if "WDI" not in pos or "WVE" not in pos or not k_lines:
        return None
    times, east, north = [], [], []
    first_tod = t0_abs % 86400.0
    for _, line, day, b_tod in k_lines:
        try:
            tod = int(line[1:3]) * 3600 + int(line[3:5]) * 60 + int(line[5:7])
            a, b = pos["WDI"]
            wdi = float(int(line[a - 1:b]))
            a, b = pos["WVE"]
            wve = _speed_field(line[a - 1:b], b - a + 1)
        except (ValueError, IndexError):
            continue  # a K record is optional data; a bad one only loses one wind sample
        ref = first_tod if b_tod is None else b_tod  # before the first B record: the first fix
        if tod < ref - 43200:
            day += 1
        elif tod > ref + 43200:
            day -= 1
        t = day * 86400.0 + tod - t0_abs
        if not (0 <= wdi <= 360 and math.isfinite(wve) and 0 <= wve <= MAX_WIND_MPS) or (times and t <= times[-1]):
            continue
        d = math.radians(wdi)  # direction the wind comes FROM; the air moves the other way
        times.append(t)
        east.append(-wve * math.sin(d))
        north.append(-wve * math.cos(d))
    if not times:
        return None
    return LoggedWind(np.array(times), np.array(east), np.array(north), origin="IGC K record (WDI/WVE)")
