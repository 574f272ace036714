"""A vectorised IGC reader: the same :class:`Flight` as :func:`.igc.read_igc`, numpy over the bytes.

:func:`read_igc` in :mod:`.igc` decodes each B record through aerofiles'
``LowLevelReader`` (about 15-20 us per fix). A B record is fixed columns (IGC
specification, section A4.1: ``B HHMMSS DDMMmmmN DDDMMmmmE V PPPPP GGGGG`` then the
I-record extensions), so here the whole file is one ``uint8`` array, the B lines are
cut by their newline positions, and every field is decoded as a column of digits at once.

Same result, by construction and by test (tests/test_maps_igc_fast.py compares every
field on every IGC in ``../shared/flightdata/`` and on the synthetic archives):

* a B line whose fields are plain digits (``-`` allowed as an altitude's sign), with
  ``N``/``S``, ``E``/``W``, only printable ASCII and its extension columns present is
  decoded here with aerofiles' arithmetic (``deg + (mmmmm / 1000) / 60``), its range
  checks and ``strptime``'s (hour < 24, minute and second < 60);
* any other B line (short, odd characters, a sign inside a field...) goes through
  aerofiles' own decoder, one line at a time, exactly as in :func:`.igc.read_igc`; so do
  files with line separators other than ``\\n``, ``\\r\\n`` and ``\\r``, whole;
* the sequential rules of :func:`.igc.read_igc` (time not increasing, midnight rollover,
  position jump from the last *good* fix) are applied as a vectorised pass that assumes
  every fix is good, finds the first one that is not, and restarts after it: the loop
  runs once per rejected fix, not per fix.

The header, the I/J extension definitions and K records are the few non-B lines and go
through aerofiles' ``Reader`` as in :mod:`.igc`; the errors are the same
(:class:`~thermaltrack.errors.InputError` naming the file and the line).
"""
from __future__ import annotations

import functools
import os

import numpy as np

from ..constants import MEAN_EARTH_RADIUS_M
from ..errors import InputError, MissingExtraError
from ._files import read_log_bytes
from .flight import Flight
from .igc import (
    MAX_GROUND_SPEED_MPS,
    MAX_VERTICAL_SPEED_MPS,
    _TEXT_BYTES,
    _binary_fraction,
    _hfdte_date,
    _parse_header,
    finish_flight,
    read_igc,
)

__all__ = ["read_igc_fast", "decode_b_records"]

_KMH = 1.0 / 3.6
#: line separators str.splitlines() knows beyond \n, \r\n, \r (latin-1): such files take the reference path
_ODD_SEPARATORS = (b"\x0b", b"\x0c", b"\x1c", b"\x1d", b"\x1e", b"\x85")
#: the compiled scan's byte classes: 0 text (:func:`.igc._binary_fraction`'s), 1 not text, 2 not text and an odd separator
_BYTE_CLASS = np.ones(256, np.int64)
_BYTE_CLASS[np.frombuffer(_TEXT_BYTES, np.uint8)] = 0
_BYTE_CLASS[[s[0] for s in _ODD_SEPARATORS]] = 3   # bit 2: odd (none of them is text)
_SKIP_KEYS = ("malformed B record", "time not increasing", "invalid fix (V)", "position jump", "no altitude")


def decode_b_records(data: np.ndarray, starts: np.ndarray, ends: np.ndarray, b_ext: list[dict], *,
                     decoder: str = "numpy") -> dict[str, np.ndarray]:
    """Decode the B lines ``data[starts[i]:ends[i]]`` (``data`` the file's bytes as uint8) column-wise.

    Returns arrays ``tod`` (s of day), ``lat``, ``lon``, ``valid`` (bool: A), ``palt``,
    ``galt``, ``tas``, ``ias``, ``enl``, ``mop`` (NaN when absent) and ``bad`` (the line
    does not decode: aerofiles raises, or validity not A/V), in the lines' order.
    Lines the column decoder cannot vouch for go through aerofiles (module docstring).
    ``decoder``: ``"numpy"`` (digit matrices) or ``"compiled"`` (:mod:`.igc_fast_kernel`,
    the same decisions and arithmetic line by line; numpy when numba is missing).
    """
    if decoder not in ("numpy", "compiled"):
        raise ValueError(f"decoder must be numpy or compiled, got {decoder!r}")
    n = starts.size
    ext, ext_bytes, used, need = _b_layout(b_ext)
    if n and decoder == "compiled":
        out = _decode_compiled(data, starts, ends, need, used, ext, ext_bytes)
        if out is not None:
            _reference_lines(data, starts, ends, out.pop("simple"), b_ext, ext_bytes, out)
            return out
    out = {k: np.full(n, np.nan) for k in ("tod", "lat", "lon", "palt", "galt", "tas", "ias", "enl", "mop")}
    out["valid"] = np.zeros(n, bool)
    out["bad"] = np.zeros(n, bool)
    if n == 0:
        return out
    lens = ends - starts
    # the first `need` bytes of every B line (past a short line's end: masked out below). The
    # last needed byte is a digit, so aerofiles' rstrip() cannot reach the needed columns.
    m = data[np.minimum(starts[:, None] + np.arange(need), data.size - 1)]
    printable = np.all((m >= 32) & (m <= 126), axis=1)
    ns, ew, val = m[:, 14], m[:, 23], m[:, 24]
    neg_p, neg_g = m[:, 25] == ord("-"), m[:, 30] == ord("-")   # int() takes a sign
    d = m.astype(np.int16) - 48
    d[neg_p, 25] = 0
    d[neg_g, 30] = 0
    is_digit = (d >= 0) & (d <= 9)
    # every field by place value, column by column over all lines (integers, exact; no BLAS
    # product: a threaded dgemm on a loaded machine cost more than the rest of the reader)
    fields = [("hh", 1, 3), ("mi", 3, 5), ("ss", 5, 7), ("lat_d", 7, 9), ("lat_m", 9, 14), ("lon_d", 15, 18),
              ("lon_m", 18, 23), ("palt", 25, 30), ("galt", 30, 35)] + [(k, ext[k][0] - 1, ext[k][1]) for k in used]
    dd = np.asfortranarray(np.where(is_digit, d, 0).astype(np.int64))
    f = {}
    for name, a, b in fields:
        v = dd[:, a].copy()
        for c in range(a + 1, b):
            v *= 10
            v += dd[:, c]
        f[name] = v.astype(float)
    digit_cols = np.array(sorted({c for _, a, b in fields for c in range(a, b)}))  # np.unique's, without numpy.ma
    digits_ok = is_digit[:, digit_cols].all(axis=1)
    simple = (printable & (lens >= need) & digits_ok
              & ((ns == ord("N")) | (ns == ord("S"))) & ((ew == ord("E")) | (ew == ord("W"))))
    if used:
        simple &= m[:, 35] != ord(" ")   # aerofiles strips the extension string: a leading blank shifts it
    hh, mi, ss, lat_d, lat_m, lon_d, lon_m = (f[k] for k in ("hh", "mi", "ss", "lat_d", "lat_m", "lon_d", "lon_m"))
    palt = np.where(neg_p, -f["palt"], f["palt"])
    galt = np.where(neg_g, -f["galt"], f["galt"])
    ext_val = {k: f[k] for k in used}
    # aerofiles' arithmetic, in its order (decode_latitude/longitude)
    lat = lat_d + (lat_m / 1000.0) / 60.0
    lon = lon_d + (lon_m / 1000.0) / 60.0
    bad = (hh > 23) | (mi > 59) | (ss > 59) | (lat > 90.0) | (lon > 180.0) | ((val != ord("A")) & (val != ord("V")))
    out["tod"] = np.where(simple, hh * 3600 + mi * 60 + ss, np.nan)
    out["lat"] = np.where(ns == ord("S"), -lat, lat)
    out["lon"] = np.where(ew == ord("W"), -lon, lon)
    out["valid"] = val == ord("A")
    out["palt"] = palt.astype(float)
    out["galt"] = galt.astype(float)
    for k in used:
        v = ext_val[k].astype(float)
        out[k.lower()] = v / 10.0 ** max(ext_bytes[k] - 3, 0) * _KMH if k in ("TAS", "IAS") else v
    out["bad"] = simple & bad
    _reference_lines(data, starts, ends, simple, b_ext, ext_bytes, out)
    return out


def _b_layout(b_ext: list[dict]) -> tuple[dict[str, tuple[int, int]], dict[str, int], list[str], int]:
    """The B lines' extensions (the I record): each one's first and last byte and its width,
    those the reader uses, and the bytes a line needs to be decoded column-wise."""
    ext = {e["extension_type"]: e["bytes"] for e in b_ext}
    ext_bytes = {k: b[1] - b[0] + 1 for k, b in ext.items()}
    used = [k for k in ("TAS", "IAS", "ENL", "MOP") if k in ext]
    return ext, ext_bytes, used, max([35] + [ext[k][1] for k in used])


def _decode_compiled(data: np.ndarray, starts: np.ndarray, ends: np.ndarray, need: int, used: list[str],
                     ext: dict[str, tuple[int, int]], ext_bytes: dict[str, int]) -> dict[str, np.ndarray] | None:
    """The column pass compiled (:mod:`.igc_fast_kernel`): :func:`decode_b_records`' columns
    and ``simple``, in fresh arrays; None without numba."""
    from ..estimation.kernel_aot import compiled

    kern = compiled("thermaltrack.flightlog.igc_fast_kernel")   # built ahead of time, else the JIT's

    if not kern.NUMBA_AVAILABLE:
        return None
    cols, div, is_speed = _extension_layout(tuple((k, ext[k][0], ext[k][1], ext_bytes[k]) for k in used))
    return _columns(kern.decode_lines(data, starts.astype(np.int64, copy=False), ends.astype(np.int64, copy=False), need,
                                      cols, div, is_speed, _KMH, bool(used)), used, starts.size)


def _columns(decoded: tuple, used: list[str], n: int) -> dict[str, np.ndarray]:
    """The compiled column pass's outputs (:func:`.igc_fast_kernel.decode_lines`' nine) as
    :func:`decode_b_records`' columns, with ``simple``."""
    tod, lat, lon, valid, palt, galt, ext_out, bad, simple = decoded
    out = {"tod": tod, "lat": lat, "lon": lon, "palt": palt, "galt": galt, "valid": valid, "bad": bad, "simple": simple}
    absent = [k for k in ("TAS", "IAS", "ENL", "MOP") if k not in used]
    # an extension the file does not define: NaN throughout (one array, a row each)
    nan_rows = np.full((len(absent), n), np.nan) if absent else None
    for k in ("TAS", "IAS", "ENL", "MOP"):
        out[k.lower()] = ext_out[used.index(k)] if k in used else nan_rows[absent.index(k)]
    return out


@functools.lru_cache(maxsize=64)
def _extension_layout(spec: tuple[tuple[str, int, int, int], ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The compiled column pass's description of the used extensions ``(name, first byte, last
    byte, width)``: their 0-based column ranges, divisors and whether each is a speed. Files of
    one logger share it, so it is worked out once (the kernel only reads these arrays)."""
    cols = np.array([(a - 1, b) for _, a, b, _ in spec], np.int64).reshape(-1, 2)
    div = np.array([10.0 ** max(w - 3, 0) for _, _, _, w in spec])
    is_speed = np.array([k in ("TAS", "IAS") for k, _, _, _ in spec], bool)
    return cols, div, is_speed


def _reference_lines(data: np.ndarray, starts: np.ndarray, ends: np.ndarray, simple: np.ndarray, b_ext: list[dict],
                     ext_bytes: dict[str, int], out: dict[str, np.ndarray]) -> None:
    """The lines the column pass did not vouch for, through aerofiles (module docstring)."""
    if np.logical_and.reduce(simple):   # every line vouched for (the rule): nothing to do
        return
    raw = data.tobytes()
    for i in np.flatnonzero(~simple):
        _decode_one_reference(raw[starts[i]:ends[i]], b_ext, ext_bytes, out, int(i))


def _decode_one_reference(raw: bytes, b_ext: list[dict], ext_bytes: dict[str, int], out: dict[str, np.ndarray],
                          i: int) -> None:
    """One B line through aerofiles, with :func:`.igc.read_igc`'s checks (its loop body)."""
    from aerofiles.igc.reader import LowLevelReader

    from .igc import _speed_field

    line = raw.decode("latin-1")
    try:
        rec = LowLevelReader.process_B_record(LowLevelReader.decode_B_record(line.rstrip()), b_ext)
        tod = rec["time"].hour * 3600 + rec["time"].minute * 60 + rec["time"].second
        lat, lon = float(rec["lat"]), float(rec["lon"])
        if not (-90 <= lat <= 90 and -180 <= lon <= 180) or rec["validity"] not in "AV":
            raise ValueError("coordinates out of range")
        palt, galt = float(rec["pressure_alt"]), float(rec["gps_alt"])
    except Exception:
        out["bad"][i] = True
        return
    out["bad"][i] = False
    out["tod"][i], out["lat"][i], out["lon"][i] = tod, lat, lon
    out["valid"][i] = rec["validity"] == "A"
    out["palt"][i], out["galt"][i] = palt, galt
    for tlc in ("TAS", "IAS"):
        v = rec.get(tlc)
        out[tlc.lower()][i] = np.nan if v is None else _speed_field(str(v), ext_bytes[tlc])
    out["enl"][i] = float(rec.get("ENL", np.nan))
    out["mop"][i] = float(rec.get("MOP", np.nan))


def _compiled_kernels(decoder: str):
    """:mod:`.igc_fast_kernel` for ``decoder="compiled"`` when numba is there, else None (the numpy path)."""
    if decoder != "compiled":
        return None
    from ..estimation.kernel_aot import compiled

    kern = compiled("thermaltrack.flightlog.igc_fast_kernel")   # built ahead of time, else the JIT's

    return kern if kern.NUMBA_AVAILABLE else None


def _accept_compiled(rec: dict[str, np.ndarray], good: np.ndarray, lineno: np.ndarray, skipped: dict[str, int],
                     first_bad: dict[str, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_accept` by :func:`.igc_fast_kernel.accept_decoded` (one pass, no restarts) over the
    decodable lines ``good`` of the decoded columns ``rec``: the same kept fixes, times, day
    counters, counts and first lines (tests/test_maps_igc_fast.py). ``lineno``: the decodable
    lines' numbers."""
    from ..estimation.kernel_aot import compiled

    kern = compiled("thermaltrack.flightlog.igc_fast_kernel")   # built ahead of time, else the JIT's

    idx, t_kept, day_after, code = kern.accept_decoded(rec["tod"], rec["lat"], rec["lon"], rec["galt"], rec["palt"],
                                                       rec["valid"], good, good.size == rec["tod"].size,
                                                       MAX_GROUND_SPEED_MPS, MAX_VERTICAL_SPEED_MPS, MEAN_EARTH_RADIUS_M)
    _count_rejected(idx, code, lineno, skipped, first_bad)
    return idx, t_kept, day_after


def _count_rejected(idx: np.ndarray, code: np.ndarray, lineno: np.ndarray, skipped: dict[str, int],
                    first_bad: dict[str, int]) -> None:
    """The compiled acceptance's rejected fixes (``code``: 1 time, 2 validity, 3 jump) counted,
    with the first one's line (``lineno``: the decodable lines' numbers)."""
    if idx.size < code.size:
        for c, why in ((1, "time not increasing"), (2, "invalid fix (V)"), (3, "position jump")):
            at = np.flatnonzero(code == c)
            if at.size:
                skipped[why] += int(at.size)
                first_bad.setdefault(why, int(lineno[at[0]]))


def _decode_accept(kern, data: np.ndarray, starts: np.ndarray, ends: np.ndarray, b_ext: list[dict]):
    """:func:`decode_b_records` (compiled) and, when every line is a plain fix, the acceptance of
    :func:`_accept_compiled` over all of them, in one kernel call
    (:func:`.igc_fast_kernel.decode_accept`; the same columns and the same kept fixes). Returns
    the columns and ``(kept index, absolute times, day counters, codes)``, or None for the
    acceptance when a line is malformed or not plain (those lines have then been through
    aerofiles, as decode_b_records does: the caller accepts as usual)."""
    ext, ext_bytes, used, need = _b_layout(b_ext)
    cols, div, is_speed = _extension_layout(tuple((k, ext[k][0], ext[k][1], ext_bytes[k]) for k in used))
    *decoded, plain, idx, t_kept, day_after, code = kern.decode_accept(
        data, starts.astype(np.int64, copy=False), ends.astype(np.int64, copy=False), need, cols, div, is_speed, _KMH,
        bool(used), MAX_GROUND_SPEED_MPS, MAX_VERTICAL_SPEED_MPS, MEAN_EARTH_RADIUS_M)
    out = _columns(tuple(decoded), used, starts.size)
    simple = out.pop("simple")
    if plain:
        return out, (idx, t_kept, day_after, code)
    _reference_lines(data, starts, ends, simple, b_ext, ext_bytes, out)
    return out, None


def _accept(tod: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt_check: np.ndarray, valid: np.ndarray,
            lineno: np.ndarray, skipped: dict[str, int],
            first_bad: dict[str, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """read_igc's sequential rules over decodable fixes; returns (kept index, absolute time [s],
    the day counter after each decodable fix: what a K record after it is dated by).

    State after a kept fix: its time of day, absolute time, position and altitude; a
    rejected fix changes nothing but the day counter (read_igc counts a rollover before
    its other checks). Vectorised from the current fix on, assuming all are kept; the
    first one that fails is rejected and the pass restarts after it.
    """
    n = tod.size
    keep = np.zeros(n, bool)
    t_abs_all = np.zeros(n)
    day_after = np.zeros(n, np.int64)
    day = 0
    last: tuple[float, float, float, float, float] | None = None   # tod, t_abs, lat, lon, alt
    j = 0
    while j < n:
        prev_tod = np.concatenate([[last[0] if last else np.nan], tod[j:-1]])
        with np.errstate(invalid="ignore"):
            roll = prev_tod - 43200 > tod[j:]
        days = day + np.cumsum(roll)
        t_abs = days * 86400.0 + tod[j:]
        prev_t = np.concatenate([[last[1] if last else np.nan], t_abs[:-1]])
        dtt = t_abs - prev_t
        time_bad = ~((dtt > 0.0) & (dtt <= 43200.0))
        if last is None:
            time_bad[0] = False
        v_bad = ~valid[j:]
        prev_lat = np.concatenate([[last[2] if last else np.nan], lat[j:-1]])
        prev_lon = np.concatenate([[last[3] if last else np.nan], lon[j:-1]])
        prev_alt = np.concatenate([[last[4] if last else np.nan], alt_check[j:-1]])
        dlon = (lon[j:] - prev_lon + 180.0) % 360.0 - 180.0   # across the antimeridian (igc._flat_distance_m)
        x = np.radians(dlon) * np.cos(np.radians(0.5 * (prev_lat + lat[j:])))
        y = np.radians(lat[j:] - prev_lat)
        dist = MEAN_EARTH_RADIUS_M * np.hypot(x, y)
        with np.errstate(invalid="ignore"):
            jump = (dist > MAX_GROUND_SPEED_MPS * dtt) | (np.abs(alt_check[j:] - prev_alt) > MAX_VERTICAL_SPEED_MPS * dtt + 20.0)
        if last is None:
            jump[0] = False
        fail = time_bad | v_bad | jump
        k = int(np.argmax(fail)) if fail.any() else n - j
        keep[j:j + k] = True
        t_abs_all[j:j + k] = t_abs[:k]
        day_after[j:j + k + 1] = days[:k + 1]
        if k == n - j:
            break
        i = j + k
        day = int(days[k])
        if k > 0:
            last = (float(tod[i - 1]), float(t_abs[k - 1]), float(lat[i - 1]), float(lon[i - 1]), float(alt_check[i - 1]))
        why = "time not increasing" if time_bad[k] else ("invalid fix (V)" if v_bad[k] else "position jump")
        skipped[why] += 1
        first_bad.setdefault(why, int(lineno[i]))
        j = i + 1
    idx = np.flatnonzero(keep)
    return idx, t_abs_all[idx], day_after


def read_igc_fast(path: str | os.PathLike[str], *, require_date: bool = True, data: bytes | None = None,
                  decoder: str = "numpy") -> Flight:
    """Read an IGC file as :func:`.igc.read_igc` does (same Flight), with the column decoder.

    ``data``: the file's bytes when already read (an archive member; ``path`` names the source).
    ``decoder``: ``"numpy"`` or ``"compiled"`` (numba; ``map``'s), :func:`decode_b_records`.
    """
    try:
        from aerofiles.igc.reader import Reader
    except ImportError as exc:  # pragma: no cover - the 'logs' extra
        raise MissingExtraError("aerofiles", "reading IGC", source=str(path)) from exc
    raw, source = read_log_bytes(path) if data is None else (data, str(path))
    kern = _compiled_kernels(decoder)
    if kern is not None:   # the byte checks below in one compiled pass, the same counts
        n_bin, has_odd, n_cr, n_crlf, nl = kern.scan_bytes(np.frombuffer(raw, np.uint8), _BYTE_CLASS)
        binary, odd = (n_bin / len(raw) if raw else 0.0) > 0.05, bool(has_odd)
    else:
        binary, odd = _binary_fraction(raw) > 0.05, any(s in raw for s in _ODD_SEPARATORS)
        n_cr = raw.count(b"\r")
        n_crlf = raw.count(b"\r\n") if n_cr else 0
    if binary:
        raise InputError("not an IGC file: binary data", source=source, where="start of file")
    if odd:   # str.splitlines() would split there too
        if data is None:
            return read_igc(path, require_date=require_date)
        return _read_igc_bytes(raw, source, require_date)
    arr, starts, ends, b_idx, other = _split_lines(raw, nl if kern is not None else None, n_cr, n_crlf)
    # the header is the lines before the first B record (read_igc: its own HFDTE parser, the
    # same line numbers and errors)
    first_b = int(b_idx[0]) if b_idx.size else len(starts)
    utc_date = _hfdte_date([ln for i, ln in other if i < first_b], source)
    header, b_ext, k_ext, notes = _parse_header([ln for _, ln in other], source, Reader)  # read_igc's, the same errors
    if utc_date is None:
        if require_date:
            raise InputError("no UTC date header (HFDTE record): fix times cannot be placed in UTC",
                             source=source, where="H records")
        notes.append("no HFDTE date header: times are relative to the first fix")

    n_b = b_idx.size
    if n_b == 0:
        raise InputError("not an IGC flight: no B (fix) records", source=source)
    rec, keep, t_abs, day_after, good_line, skipped, first_bad = _fixes(arr, starts, ends, b_idx, b_ext, kern, decoder)
    at_keep = (lambda a: a) if keep.size == n_b else (lambda a: a[keep])   # the columns are this call's own
    k_lines = (_k_lines(other, good_line, day_after, b_idx[keep], rec["tod"][keep])
               if any(ln.startswith("K") for _, ln in other) else [])
    n = keep.size
    if n < 10:
        why = "; ".join(f"{c} {k} (first at line {first_bad[k]})" for k, c in skipped.items() if c)
        raise InputError(f"only {n} usable fixes out of {n_b} B records" + (f": {why}" if why else ""),
                         source=source, where=f"line {first_bad[min(first_bad, key=first_bad.get)]}" if first_bad else None)
    for k, c in skipped.items():
        if c:
            notes.append(f"skipped {c} fixes: {k} (first at line {first_bad[k]})")
    lat, lon = at_keep(rec["lat"]), at_keep(rec["lon"])
    palt, galt = at_keep(rec["palt"]), at_keep(rec["galt"])
    defined = {e["extension_type"].lower() for e in b_ext}   # the others are NaN at every fix
    return finish_flight(t_abs, lat, lon, palt, galt, lambda key: at_keep(rec[key]) if key in defined else None,
                         utc_date, k_lines, k_ext, header, skipped, notes, source, compiled=kern is not None)


def _fixes(arr: np.ndarray, starts: np.ndarray, ends: np.ndarray, b_idx: np.ndarray, b_ext: list[dict], kern,
           decoder: str):
    """:func:`read_igc_fast`'s B lines decoded and read_igc's rules applied: the columns, the kept
    fixes (indices into the B lines), their absolute times, the day counter after each decodable
    line, the decodable lines' indices in the file, and the skips with their first lines."""
    n_b = b_idx.size
    if kern is not None:
        rec, accepted = _decode_accept(kern, arr, starts[b_idx], ends[b_idx], b_ext)
    else:
        rec, accepted = decode_b_records(arr, starts[b_idx], ends[b_idx], b_ext, decoder=decoder), None
    skipped = dict.fromkeys(_SKIP_KEYS, 0)
    first_bad: dict[str, int] = {}
    lineno = b_idx + 1
    if accepted is not None:   # every line a plain fix, accepted in the decoder's call (all decodable)
        keep, t_abs, day_after, code = accepted
        _count_rejected(keep, code, lineno, skipped, first_bad)
        return rec, keep, t_abs, day_after, b_idx, skipped, first_bad
    bad = rec["bad"]
    if bad.any():
        skipped["malformed B record"] = int(bad.sum())
        first_bad["malformed B record"] = int(lineno[np.argmax(bad)])
    good = np.flatnonzero(~bad)
    # every line decodable (the rule): the columns themselves, not copies of them by index
    at_good = (lambda a: a) if good.size == n_b else (lambda a: a[good])
    if kern is None:
        alt_check = np.where(rec["galt"] != 0, rec["galt"], rec["palt"])
        sel, t_abs, day_after = _accept(at_good(rec["tod"]), at_good(rec["lat"]), at_good(rec["lon"]),
                                        at_good(alt_check), at_good(rec["valid"]), at_good(lineno), skipped, first_bad)
    else:
        sel, t_abs, day_after = _accept_compiled(rec, good, at_good(lineno), skipped, first_bad)
    return rec, good[sel], t_abs, day_after, b_idx[good], skipped, first_bad


def _split_lines(raw: bytes, nl: np.ndarray | None, n_cr: int, n_crlf: int):
    """The file's lines as :func:`.igc.read_igc` sees them (``\n``, ``\r\n`` and ``\r`` end a
    line): the bytes as uint8 (CR and CRLF made ``\n`` unless every CR is a CRLF's), each line's
    start and end (before its ``\r``), the B lines' indices and the other lines as (index, text).
    ``nl``: the scan's ``\n`` positions in ``raw`` (None: found here)."""
    data = raw if n_cr == n_crlf else raw.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    arr = np.frombuffer(data, np.uint8)
    if nl is not None:   # the compiled scan's: the same arithmetic in one pass (igc_fast_kernel.line_bounds)
        from ..estimation.kernel_aot import compiled

        kern = compiled("thermaltrack.flightlog.igc_fast_kernel")   # built ahead of time, else the JIT's

        if data is not raw:
            nl = np.flatnonzero(arr == 10)
        starts, ends, b_idx, o_idx = kern.line_bounds(arr, nl, bool(n_cr))
        other = [(i, data[starts[i]:ends[i]].decode("latin-1")) for i in o_idx.tolist()]
        return arr, starts, ends, b_idx, other
    nl = np.flatnonzero(arr == 10)
    ends = np.concatenate([nl, [arr.size]]) if (arr.size and arr[-1] != 10) else nl
    starts = np.concatenate([[0], ends[:-1] + 1]) if ends.size else ends
    if n_cr and ends.size:   # CRLF: the line ends before its \r
        ends = ends - (arr[np.maximum(ends - 1, 0)] == 13)
    first = arr[np.minimum(starts, max(arr.size - 1, 0))] if arr.size else np.zeros(0, np.uint8)
    is_b = (first == ord("B")) & (ends > starts)
    other = [(int(i), data[starts[i]:ends[i]].decode("latin-1")) for i in np.flatnonzero(~is_b)]
    return arr, starts, ends, np.flatnonzero(is_b), other


def _k_lines(other: list[tuple[int, str]], good_line: np.ndarray, day_after: np.ndarray, kept_line: np.ndarray,
             kept_tod: np.ndarray) -> list[tuple[int, str, int, float | None]]:
    """K records as read_igc collects them: (line number, text, the B records' day counter at
    that place in the file, the time of day of the last kept fix before it or None)."""
    k = [(i, ln) for i, ln in other if ln.startswith("K")]
    if not k:
        return []
    at = np.array([i for i, _ in k])
    g = np.searchsorted(good_line, at) - 1   # the last decodable fix before each K record
    c = np.searchsorted(kept_line, at) - 1   # the last kept one
    return [(i + 1, ln, int(day_after[gi]) if gi >= 0 else 0, float(kept_tod[ci]) if ci >= 0 else None)
            for (i, ln), gi, ci in zip(k, g, c)]


def _read_igc_bytes(raw: bytes, source: str, require_date: bool) -> Flight:
    """read_igc on bytes (through a temporary file: read_igc takes a path)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, os.path.basename(source) or "flight.igc")
        with open(p, "wb") as fh:
            fh.write(raw)
        try:
            fl = read_igc(p, require_date=require_date)
        except InputError as exc:
            raise InputError(str(exc).replace(p, source)) from exc
    return Flight(**{**{k: getattr(fl, k) for k in fl.__dataclass_fields__},
                     "telemetry": fl.telemetry.replace(source=source)})
