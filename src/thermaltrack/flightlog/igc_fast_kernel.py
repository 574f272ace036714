"""The IGC B-record column decoder compiled (numba): :func:`.igc_fast.decode_b_records`'s
numpy column pass, one line at a time in machine code, with the same arithmetic.

Why: the numpy pass builds digit matrices of every line's first 35+ bytes (three copies,
int16 and int64); at about 0.7 us per fix it was most of the reader's time in
``thermaltrack map`` (docs/maps.md). This kernel reads each byte once. It decides
exactly what the numpy pass decides (which lines are *simple*, i.e. plain digits in every
field, N/S, E/W, printable, long enough; which of those are out of range) and computes the
fields with the same floating-point operations in the same order, so the results are the
same bits (tested against the numpy pass on every IGC file of the shared flight data, the
synthetic archives and the corrupted files of tests/test_maps_igc_fast.py). Lines that are
not simple go through aerofiles afterwards, as with the numpy pass.

Used by the archive path (``read_igc_fast(..., decoder="compiled")`` from
:mod:`thermaltrack.maps.flights`, whose workers load numba anyway); ``thermaltrack track``
keeps the numpy pass and its start without numba.
"""
from __future__ import annotations

import math

import numpy as np

try:
    import numba as _numba

    NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without the 'fast' extra
    _numba = None
    NUMBA_AVAILABLE = False

__all__ = ["NUMBA_AVAILABLE", "decode_columns", "scan_bytes", "accept_fixes", "line_bounds", "decode_lines", "accept_decoded",
           "decode_accept"]


def _jit(f):
    if _numba is None:  # pragma: no cover
        return f
    return _numba.njit(cache=True, nogil=True)(f)


#: the entries Python calls, built ahead of time for the map's workers (estimation/kernel_aot.py):
#: name -> numba signature, arrays C-contiguous as the JIT types the pipeline's; change it with the kernel
AOT_SIGNATURES = {
    "decode_lines": "Tuple((f8[::1], f8[::1], f8[::1], b1[::1], f8[::1], f8[::1], f8[:,::1], b1[::1], b1[::1]))"
                    "(u1[::1], i8[::1], i8[::1], i8, i8[:,::1], f8[::1], b1[::1], f8, b1)",
    "scan_bytes": "Tuple((i8, b1, i8, i8, i8[::1]))(u1[::1], i8[::1])",
    "line_bounds": "UniTuple(i8[::1], 4)(u1[::1], i8[::1], b1)",
    "accept_decoded": "Tuple((i8[::1], f8[::1], i8[::1], i1[::1]))(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], b1[::1], "
                      "i8[::1], b1, f8, f8, f8)",
    "decode_accept": "Tuple((f8[::1], f8[::1], f8[::1], b1[::1], f8[::1], f8[::1], f8[:,::1], b1[::1], b1[::1], b1, i8[::1], "
                     "f8[::1], i8[::1], i1[::1]))(u1[::1], i8[::1], i8[::1], i8, i8[:,::1], f8[::1], b1[::1], f8, b1, f8, f8, f8)",
}


@_jit
def _field(data, p, a, b, last, clamp):
    """Place value of the digit columns ``a..b-1`` of the line at ``p`` (-1: a non-digit);
    ``clamp``: a column past the data's ``last`` index reads that byte (a line shorter than the
    rule), else every column is inside the data."""
    v = 0
    for c in range(a, b):
        q = p + c
        if clamp and q > last:
            q = last
        d = np.int64(data[q]) - 48
        if d < 0 or d > 9:
            return -1
        v = v * 10 + d
    return v


@_jit
def _line_fields(data, i, p, neg_p, neg_g, clamp, ext_cols, ext_div, ext_kmh, kmh, ext_out):
    """A B line's fields (time, latitude, longitude, the two altitudes: -1 where not digits)
    and its extensions into ``ext_out[:, i]`` (NaN where not digits); and whether all are digits."""
    last = data.size - 1
    hh = _field(data, p, 1, 3, last, clamp)
    mi = _field(data, p, 3, 5, last, clamp)
    ss = _field(data, p, 5, 7, last, clamp)
    lat_d = _field(data, p, 7, 9, last, clamp)
    lat_m = _field(data, p, 9, 14, last, clamp)
    lon_d = _field(data, p, 15, 18, last, clamp)
    lon_m = _field(data, p, 18, 23, last, clamp)
    pa = _field(data, p, 26 if neg_p else 25, 30, last, clamp)
    ga = _field(data, p, 31 if neg_g else 30, 35, last, clamp)
    digits = min(hh, mi, ss, lat_d, lat_m, lon_d, lon_m, pa, ga) >= 0
    for k in range(ext_cols.shape[0]):
        v = _field(data, p, ext_cols[k, 0], ext_cols[k, 1], last, clamp)
        if v < 0:
            digits = False
            ext_out[k, i] = np.nan
        else:
            fv = float(v)
            ext_out[k, i] = fv / ext_div[k] * kmh if ext_kmh[k] else fv
    return hh, mi, ss, lat_d, lat_m, lon_d, lon_m, pa, ga, digits


@_jit
def _unchecked_columns(need, ext_cols):
    """The columns ``0..need-1`` that no field's digits cover (the record letter, N/S, E/W, the
    validity, the altitudes' sign places, and any column beyond 35 outside the extensions): with
    every field decoded as digits, these are the only columns whose printability is still open."""
    covered = np.zeros(need, np.bool_)
    for a, b in ((1, 14), (15, 23), (26, 30), (31, 35)):
        for c in range(a, b):
            covered[c] = True
    for k in range(ext_cols.shape[0]):
        for c in range(ext_cols[k, 0], ext_cols[k, 1]):
            if c < need:
                covered[c] = True
    m = 0
    for c in range(need):
        if not covered[c]:
            m += 1
    out = np.empty(m, np.int64)
    m = 0
    for c in range(need):
        if not covered[c]:
            out[m] = c
            m += 1
    return out


@_jit
def _store_line(i, s, hh, mi, ss, lat_d, lat_m, lon_d, lon_m, ns, ew, val, pa, ga, neg_p, neg_g,
                tod, lat, lon, palt, galt, bad, valid, simple):
    """Line ``i``'s decision (``s``: simple) and, for a simple line, its decoded fields into the
    columns (both paths of :func:`decode_columns`)."""
    simple[i] = s
    valid[i] = val == 65
    if not s:   # not decoded here: NaN fields (aerofiles' pass fills them), not out of range
        bad[i] = False
        tod[i] = np.nan
        lat[i] = np.nan
        lon[i] = np.nan
        palt[i] = np.nan
        galt[i] = np.nan
        return
    la = float(lat_d) + (float(lat_m) / 1000.0) / 60.0
    lo = float(lon_d) + (float(lon_m) / 1000.0) / 60.0
    fh, fm, fs = float(hh), float(mi), float(ss)
    bad[i] = hh > 23 or mi > 59 or ss > 59 or la > 90.0 or lo > 180.0 or (val != 65 and val != 86)
    tod[i] = fh * 3600 + fm * 60 + fs
    lat[i] = -la if ns == 83 else la
    lon[i] = -lo if ew == 87 else lo
    palt[i] = -float(pa) if neg_p else float(pa)
    galt[i] = -float(ga) if neg_g else float(ga)


@_jit
def decode_columns(data, starts, ends, need, ext_cols, ext_div, ext_kmh, kmh, check_blank,
                   tod, lat, lon, valid, palt, galt, ext_out, bad, simple):
    """Fill the output columns for every line (the numpy pass's rules, module docstring).

    ``ext_cols [k, 2]``: the used extensions' 0-based column ranges ``[a, b)``; ``ext_div``,
    ``ext_kmh`` [k]: each one's divisor and whether it is a speed (km/h -> m/s by ``kmh``);
    ``check_blank``: extensions are used (aerofiles strips the extension string: a blank at
    column 35 shifts it, so such a line is not simple). ``ext_out [k, n]``.

    A line of ``need`` bytes or more (the rule) is decided without a printability test of every
    byte: its fields first; only when all are digits and N/S, E/W are right, the columns the
    digits do not cover (:func:`_unchecked_columns`) are tested. The same decision as testing
    every byte first (a digit is printable), and the same values: :func:`_decode_short` is the
    per-byte form, kept for the lines shorter than ``need``.
    """
    size = data.size
    n = starts.size
    rest = _unchecked_columns(need, ext_cols)
    for i in range(n):
        p = starts[i]
        if ends[i] - p < need or p + need > size:
            _decode_short(data, i, p, ends[i], need, ext_cols, ext_div, ext_kmh, kmh, check_blank,
                          tod, lat, lon, valid, palt, galt, ext_out, bad, simple)
            continue
        ns, ew, val = data[p + 14], data[p + 23], data[p + 24]
        neg_p = data[p + 25] == 45     # '-': int() takes a sign
        neg_g = data[p + 30] == 45
        hh, mi, ss, lat_d, lat_m, lon_d, lon_m, pa, ga, digits = _line_fields(
            data, i, p, neg_p, neg_g, False, ext_cols, ext_div, ext_kmh, kmh, ext_out)
        s = digits and (ns == 78 or ns == 83) and (ew == 69 or ew == 87)
        if s:
            for j in range(rest.size):
                x = data[p + rest[j]]
                if x < 32 or x > 126:
                    s = False
                    break
        _store_line(i, s and not (check_blank and data[min(p + 35, size - 1)] == 32), hh, mi, ss, lat_d, lat_m,
                    lon_d, lon_m, ns, ew, val, pa, ga, neg_p, neg_g, tod, lat, lon, palt, galt, bad, valid, simple)


@_jit
def decode_lines(data, starts, ends, need, ext_cols, ext_div, ext_kmh, kmh, check_blank):
    """:func:`decode_columns` into fresh columns: ``tod, lat, lon, palt, galt`` (NaN where not
    decoded), ``valid``, ``ext_out [k, n]`` (NaN where not decoded), ``bad`` and ``simple``. Every
    entry is written line by line (NaN and False included), so the columns start empty."""
    n = starts.size
    tod = np.empty(n)
    lat = np.empty(n)
    lon = np.empty(n)
    palt = np.empty(n)
    galt = np.empty(n)
    valid = np.empty(n, np.bool_)
    bad = np.empty(n, np.bool_)
    simple = np.empty(n, np.bool_)
    ext_out = np.empty((ext_cols.shape[0], n))
    decode_columns(data, starts, ends, need, ext_cols, ext_div, ext_kmh, kmh, check_blank,
                   tod, lat, lon, valid, palt, galt, ext_out, bad, simple)
    return tod, lat, lon, valid, palt, galt, ext_out, bad, simple


@_jit
def _decode_short(data, i, p, end, need, ext_cols, ext_div, ext_kmh, kmh, check_blank,
                  tod, lat, lon, valid, palt, galt, ext_out, bad, simple):
    """One line of :func:`decode_columns` byte by byte, every column clamped to the data (a line
    shorter than ``need``: never simple, its extension values and validity still set)."""
    size = data.size
    ok = end - p >= need
    for c in range(need):
        q = p + c
        if q > size - 1:
            q = size - 1
        x = data[q]
        if x < 32 or x > 126:
            ok = False
    q14 = min(p + 14, size - 1)
    q23 = min(p + 23, size - 1)
    q24 = min(p + 24, size - 1)
    ns, ew, val = data[q14], data[q23], data[q24]
    neg_p = data[min(p + 25, size - 1)] == 45     # '-': int() takes a sign
    neg_g = data[min(p + 30, size - 1)] == 45
    hh, mi, ss, lat_d, lat_m, lon_d, lon_m, pa, ga, digits = _line_fields(
        data, i, p, neg_p, neg_g, True, ext_cols, ext_div, ext_kmh, kmh, ext_out)
    s = ok and digits and (ns == 78 or ns == 83) and (ew == 69 or ew == 87)
    _store_line(i, s and not (check_blank and data[min(p + 35, size - 1)] == 32), hh, mi, ss, lat_d, lat_m,
                lon_d, lon_m, ns, ew, val, pa, ga, neg_p, neg_g, tod, lat, lon, palt, galt, bad, valid, simple)


#: 8-byte words (SWAR, "bit twiddling hacks"' hasless / hasmore): 32 and 1 in every byte, each byte's high bit
_W32 = np.uint64(0x2020202020202020)
_W1 = np.uint64(0x0101010101010101)
_WHIGH = np.uint64(0x8080808080808080)


@_jit
def scan_bytes(data, byte_class):
    """One pass over a file's bytes for :func:`.igc_fast.read_igc_fast`'s checks. ``byte_class[b]``:
    0 text, 1 not text (:func:`.igc._binary_fraction`'s numerator), 2 not text and a line
    separator ``str.splitlines`` knows beyond CR/LF. Returns the count of bytes that are not
    text, whether an odd separator occurs, the counts of ``\\r`` and of ``\\r\\n``, and the positions
    of every ``\\n``: integer counts, exactly what ``bytes.translate``, ``in``, ``bytes.count``
    and ``flatnonzero(arr == 10)`` give (:func:`scan_bytes_reference`, byte by byte).

    Eight bytes at a time: a word with no byte below 32 and none above 126 is printable text
    with no line end (every byte class 0, nothing to count), decided by two word operations
    (exact tests of "some byte < 32" and "some byte > 126"); only the other words, about one in
    five of an IGC file's (each line's ``\\r\\n``), and the last few bytes take the byte rule."""
    n = data.size
    nl = np.empty(n, np.int64)
    n_nl = 0
    n_bin = 0
    n_cr = 0
    n_crlf = 0
    odd = 0
    words = n // 8
    w8 = data[:words * 8].view(np.uint64)
    w = 0
    i = 0
    while i < n:
        if w < words:
            x = w8[w]
            w += 1
            if ((((x - _W32) & ~x) | ((x + _W1) | x)) & _WHIGH) == 0:
                i += 8
                continue
            stop = i + 8
        else:
            stop = n
        while i < stop:
            b = data[i]
            c = byte_class[b]
            if c != 0:
                n_bin += 1
                odd |= c & 2
            elif b < 32:   # text below 32: \t, \n, \r
                if b == 10:
                    nl[n_nl] = i
                    n_nl += 1
                elif b == 13:
                    n_cr += 1
                    if i + 1 < n and data[i + 1] == 10:
                        n_crlf += 1
            i += 1
    return n_bin, odd != 0, n_cr, n_crlf, nl[:n_nl].copy()


def scan_bytes_reference(data, byte_class):
    """:func:`scan_bytes` a byte at a time, in Python (its reference in the tests)."""
    n = data.size
    nl = []
    n_bin = n_cr = n_crlf = odd = 0
    for i in range(n):
        b = int(data[i])
        c = int(byte_class[b])
        if c != 0:
            n_bin += 1
            odd |= c & 2
        elif b == 10:
            nl.append(i)
        elif b == 13:
            n_cr += 1
            if i + 1 < n and data[i + 1] == 10:
                n_crlf += 1
    return n_bin, odd != 0, n_cr, n_crlf, np.array(nl, np.int64)


@_jit
def line_bounds(data, nl, has_cr):
    """:func:`.igc_fast._split_lines`' arithmetic over the ``\\n`` positions ``nl`` of ``data``: each
    line's start and end (a last line without ``\\n`` too; with ``has_cr`` the end before a
    closing ``\\r``), and the indices of the B lines (``B`` first, not empty) and of the others."""
    size = data.size
    extra = 1 if (size > 0 and data[size - 1] != 10) else 0
    m = nl.size + extra
    starts = np.empty(m, np.int64)
    ends = np.empty(m, np.int64)
    for k in range(nl.size):
        ends[k] = nl[k]
    if extra:
        ends[m - 1] = size
    for k in range(m):
        starts[k] = 0 if k == 0 else ends[k - 1] + 1
    if has_cr:
        for k in range(m):
            e = ends[k]
            if data[max(e - 1, 0)] == 13:
                ends[k] = e - 1
    is_b = np.zeros(m, np.bool_)
    n_b = 0
    last = max(size - 1, 0)
    for k in range(m):
        if data[min(starts[k], last)] == 66 and ends[k] > starts[k]:
            is_b[k] = True
            n_b += 1
    b_idx = np.empty(n_b, np.int64)
    o_idx = np.empty(m - n_b, np.int64)
    j = 0
    o = 0
    for k in range(m):
        if is_b[k]:
            b_idx[j] = k
            j += 1
        else:
            o_idx[o] = k
            o += 1
    return starts, ends, b_idx, o_idx


@_jit
def accept_decoded(tod, lat, lon, galt, palt, valid, good, all_good, max_ground_mps, max_vertical_mps, radius_m):
    """:func:`accept_fixes` over the decodable lines ``good`` (all of them when ``all_good``), the
    check altitude each one's GNSS altitude, its pressure altitude where that is 0 (read_igc's
    rule), in fresh arrays. Returns the kept fixes' indices into the decodable ones, their
    absolute times, the day counter after each decodable fix and each one's fail code."""
    m = tod.size if all_good else good.size
    al = np.empty(m)
    if all_good:   # the columns themselves (only read), the check altitude chosen per fix
        t_, la, lo, va = tod, lat, lon, valid
        for j in range(m):
            al[j] = galt[j] if galt[j] != 0 else palt[j]
    else:
        t_ = np.empty(m)
        la = np.empty(m)
        lo = np.empty(m)
        va = np.empty(m, np.bool_)
        for j in range(m):
            i = good[j]
            t_[j] = tod[i]
            la[j] = lat[i]
            lo[j] = lon[i]
            al[j] = galt[i] if galt[i] != 0 else palt[i]
            va[j] = valid[i]
    keep = np.zeros(m, np.bool_)
    t_abs = np.zeros(m)
    day_after = np.zeros(m, np.int64)
    code = np.zeros(m, np.int8)
    accept_fixes(t_, la, lo, al, va, max_ground_mps, max_vertical_mps, radius_m, keep, t_abs, day_after, code)
    k = 0
    for j in range(m):
        if keep[j]:
            k += 1
    idx = np.empty(k, np.int64)
    t_kept = np.empty(k)
    k = 0
    for j in range(m):
        if keep[j]:
            idx[k] = j
            t_kept[k] = t_abs[j]
            k += 1
    return idx, t_kept, day_after, code


@_jit
def decode_accept(data, starts, ends, need, ext_cols, ext_div, ext_kmh, kmh, check_blank, max_ground_mps,
                  max_vertical_mps, radius_m):
    """:func:`decode_lines`, then, when every line is a plain fix (simple, none out of range: the
    usual file), :func:`accept_decoded` over all of them in the same call. Returns decode_lines'
    nine columns, whether the lines were plain, and accept_decoded's four arrays (empty when
    not: the caller sends the other lines through aerofiles first and accepts after)."""
    tod, lat, lon, valid, palt, galt, ext_out, bad, simple = decode_lines(data, starts, ends, need, ext_cols, ext_div,
                                                                           ext_kmh, kmh, check_blank)
    plain = True
    for i in range(starts.size):
        if bad[i] or not simple[i]:
            plain = False
            break
    if plain:
        idx, t_kept, day_after, code = accept_decoded(tod, lat, lon, galt, palt, valid, np.empty(0, np.int64), True,
                                                      max_ground_mps, max_vertical_mps, radius_m)
    else:
        idx = np.empty(0, np.int64)
        t_kept = np.empty(0)
        day_after = np.empty(0, np.int64)
        code = np.empty(0, np.int8)
    return tod, lat, lon, valid, palt, galt, ext_out, bad, simple, plain, idx, t_kept, day_after, code


@_jit
def accept_fixes(tod, lat, lon, alt, valid, max_ground_mps, max_vertical_mps, radius_m, keep, t_abs_out, day_after,
                 fail_code):
    """:func:`.igc_fast._accept`'s rules one fix at a time (what its vectorised passes do between
    two rejected fixes): the state is the last *kept* fix (time of day, absolute time,
    position, altitude); each fix first counts a midnight rollover against it, then is
    checked for time (0 < dt <= 12 h), validity (A) and a jump (ground distance or height
    change beyond the limits over dt). ``fail_code[i]``: 0 kept, 1 time not increasing,
    2 invalid fix (V), 3 position jump. The arithmetic is the vectorised pass's, in its
    order; only the jump test's cosine is libm's rather than numpy's (a decision, not a
    value: the two differ at most in the last bit)."""
    n = tod.size
    have = False
    l_tod = 0.0
    l_t = 0.0
    l_lat = 0.0
    l_lon = 0.0
    l_alt = 0.0
    day = 0
    deg = np.pi / 180.0
    for i in range(n):
        if have and l_tod - 43200 > tod[i]:
            day += 1
        t_abs = day * 86400.0 + tod[i]
        day_after[i] = day
        code = 0
        if have:
            dtt = t_abs - l_t
            if not (dtt > 0.0 and dtt <= 43200.0):
                code = 1
            elif not valid[i]:
                code = 2
            else:
                dlon = lon[i] - l_lon + 180.0
                if not (0.0 < dlon < 360.0):   # x % 360 is x within (0, 360): fmod is exact there
                    dlon = dlon % 360.0
                dlon = dlon - 180.0
                x0 = dlon * deg
                y = (lat[i] - l_lat) * deg
                reach = max_ground_mps * dtt
                # the rule: far within reach. |x| <= |x0| (the cosine is at most 1) and hypot is
                # at most the sum of its sides, so below this bound (a margin far above rounding)
                # the distance cannot exceed the reach: the same decision without cos and hypot
                if radius_m * (abs(x0) + abs(y)) * (1.0 + 1e-9) <= reach:
                    far = False
                else:
                    x = x0 * math.cos((0.5 * (l_lat + lat[i])) * deg)
                    far = radius_m * math.hypot(x, y) > reach
                if far or abs(alt[i] - l_alt) > max_vertical_mps * dtt + 20.0:
                    code = 3
        elif not valid[i]:
            code = 2
        fail_code[i] = code
        if code == 0:
            keep[i] = True
            t_abs_out[i] = t_abs
            have = True
            l_tod, l_t, l_lat, l_lon, l_alt = tod[i], t_abs, lat[i], lon[i], alt[i]
