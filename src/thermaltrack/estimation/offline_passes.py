"""Compiled passes of the trusted-thermal stage's climbs and segments (numba), numpy's arithmetic.

The numba twins of :func:`thermaltrack.flightlog.climbs.find_climbs`' per-run, per-turn and
per-piece loops (:func:`climb_runs`: the bearing rate, the joined circling runs, the unwrapped
air-frame heading, from numpy's ``arctan2`` of each leg, as libm's differs in the last bit;
:func:`climb_pieces`: cores, lift and each piece's numbers) and of
:func:`thermaltrack.flightlog.segments.on_ground` (:func:`ground_pass`, with
:func:`centred_median`) and ``flight_segments`` (:func:`segment_rows`). The numpy code stays
the reference (``backend="numpy"``). numpy's own arithmetic is used (its pairwise summation
for every mean, :func:`_sum`; the sorted middle for every median, :func:`_median_of`; the
float remainder as ``np.mod``), so the results are the references' bit for bit
(``tests/test_offline_passes.py``). No function here is recursive: numba's cache cannot
reload a recursive function (a second process aborts loading it). :mod:`.offline_kernels`
re-exports the entries (one interface for :mod:`.kernel_aot`'s ahead-of-time build).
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

from .numpy_twins import add_reduce as _sum, unwrap as _unwrap   # a[lo:lo + n].sum(); np.unwrap

__all__ = ["NUMBA_AVAILABLE", "climb_runs", "climb_pieces", "centred_median", "ground_pass", "segment_rows", "thermal_stats"]


def _jit(f):
    if _numba is None:  # pragma: no cover
        return f
    return _numba.njit(cache=True, fastmath=False, nogil=True)(f)


#: the entries Python calls, built ahead of time with the one-filter loops (estimation/kernel_aot.py):
#: name -> numba signature (any array layout, as these were first built); change it with the kernel
AOT_SIGNATURES = {
    "climb_runs": "i8(f8[:], f8[:], f8[:], f8[:], f8[:], f8, f8, f8, f8, f8[:], i8[:,:])",
    "climb_pieces": "i8(f8[:], f8[:], f8[:], f8[:], f8[:], i8[:,:], f8, f8, f8, f8, f8, f8[:,:])",
    "ground_pass": "b1[:](f8[:], f8[:], f8[:], f8[:], f8, f8, f8, f8, b1[:])",
    "segment_rows": "i8(f8[:], f8[:], b1[:], f8, f8, f8, f8, f8[:,:])",
    "thermal_stats": "f8[:,:](f8[:], f8[:], i8[:,:], f8[:,:])",
}


#: 2 pi and 1.5 pi as the references compute them (``2 * np.pi``, ``1.5 * np.pi``)
_TWO_PI = 2.0 * math.pi
_ONE_HALF_PI = 1.5 * math.pi


@_jit
def _median_of(x, n):
    """``np.median(x[:n])``: the middle value or the mean of the two middle ones; NaN when
    there is a NaN or nothing. Up to 32 values an insertion sort in place (numba's sort
    costs microseconds a call), above numba's ``np.median`` (a selection; the same values
    as numpy's, tested)."""
    if n == 0:
        return math.nan
    for i in range(n):
        if math.isnan(x[i]):
            return math.nan
    if n > 32:
        return np.median(x[:n])
    for i in range(1, n):
        v = x[i]
        j = i - 1
        while j >= 0 and x[j] > v:
            x[j + 1] = x[j]
            j -= 1
        x[j + 1] = v
    m = n // 2
    if n % 2:
        return x[m]
    return (x[m - 1] + x[m]) / 2.0


@_jit
def _circle_stats(ea, na, s0, s1, buf):
    """The circles' centroid (numpy's mean) and radius (median distance) of fixes ``s0..s1``."""
    n = s1 - s0 + 1
    ce = _sum(ea, s0, n) / n
    cn = _sum(na, s0, n) / n
    for i in range(n):
        buf[i] = math.hypot(ea[s0 + i] - ce, na[s0 + i] - cn)
    return ce, cn, _median_of(buf, n)


@_jit
def _turned(hd, s0, s1):
    """climbs._turned: net heading change [rad] over the legs of fixes ``s0..s1``."""
    j1 = min(s1 - 1, hd.size - 1)
    return abs(hd[j1] - hd[s0]) if j1 > s0 else 0.0


@_jit
def _turns(hd, a, b, out):
    """climbs._turns into ``out [k, 2]``; returns k."""
    k = a
    nt = 0
    while k < b:
        q = -1
        for j in range(k, b):
            if abs(hd[j] - hd[k]) >= _TWO_PI:
                q = j - k
                break
        if q < 0:
            out[nt, 0] = k
            out[nt, 1] = b
            nt += 1
            break
        k1 = k + q + 1
        out[nt, 0] = k
        out[nt, 1] = min(k1, b)
        nt += 1
        k = k1
    return nt


@_jit
def _circling_span(hd, a, b):
    """climbs._circling_span: the circles of the run ``[a, b]`` without approach and exit."""
    m = b - a
    if m == 0:
        return a, b
    end = -1
    for j in range(m):
        if abs(hd[a + j] - hd[a]) >= _TWO_PI:
            end = j
            break
    if end < 0:
        return a, b
    start = 0
    for i in range(end, -1, -1):
        if abs(hd[a + end] - hd[a + i]) >= _TWO_PI:
            start = i
            break
    lo_run = hd[a]
    hi_run = hd[a]
    j_end = 0
    for j in range(m):
        v = hd[a + j]
        lo_run = min(lo_run, v)
        hi_run = max(hi_run, v)
        if v - lo_run >= _TWO_PI or hi_run - v >= _TWO_PI:
            j_end = j
    last = 0
    for i in range(j_end, -1, -1):
        if abs(hd[a + j_end] - hd[a + i]) >= _TWO_PI:
            last = i
            break
    stop = last
    for j in range(last, m):
        if abs(hd[a + j] - hd[a + last]) >= _TWO_PI:
            stop = j
            break
    return a + start, a + stop + 1


@_jit
def _split_cores(ea, na, hd, a, b, core_jump_factor, min_core_jump_m, turns, acc_e, acc_n, radii, buf, out):
    """climbs._split_cores into ``out [k, 2]``; returns k."""
    nt = _turns(hd, a, b, turns)
    if nt < 2:
        out[0, 0] = a
        out[0, 1] = b
        return 1
    npc = 0
    p0 = turns[0, 0]
    na_ = 0
    for i in range(nt):
        s0 = turns[i, 0]
        s1 = turns[i, 1]
        ce, cn, r = _circle_stats(ea, na, s0, s1, buf)
        full = _turned(hd, s0, s1) >= _ONE_HALF_PI
        if na_ > 0 and full:
            # climbs._average with unit weights: sum(a * 1) / sum(1), the count exactly
            me = _sum(acc_e, 0, na_) / float(na_)
            mn = _sum(acc_n, 0, na_) / float(na_)
            for j in range(na_):
                buf[j] = radii[j]
            lim = max(core_jump_factor * _median_of(buf, na_), min_core_jump_m)
            if math.hypot(ce - me, cn - mn) > lim:
                out[npc, 0] = p0
                out[npc, 1] = s0
                npc += 1
                p0 = s0
                na_ = 0
        if full:
            acc_e[na_] = ce
            acc_n[na_] = cn
            radii[na_] = r
            na_ += 1
    out[npc, 0] = p0
    out[npc, 1] = b
    return npc + 1


@_jit
def _split_lift(t, h, hd, a, b, min_mean_climb_mps, turns, lift, out):
    """climbs._split_lift into ``out [k, 2]``; returns k."""
    nt = _turns(hd, a, b, turns)
    if nt < 3:
        out[0, 0] = a
        out[0, 1] = b
        return 1
    for i in range(nt):
        s0 = turns[i, 0]
        s1 = turns[i, 1]
        lift[i] = (h[s1] - h[s0]) / max(t[s1] - t[s0], 1e-9) >= min_mean_climb_mps
    if _turned(hd, turns[nt - 1, 0], turns[nt - 1, 1]) < _ONE_HALF_PI:
        lift[nt - 1] = lift[nt - 2]            # a partial last turn goes with the one before
    prev = lift[0]
    for i in range(1, nt - 1):                 # the flips of the labels before any flip
        cur = lift[i]
        if prev == lift[i + 1] and cur != prev:
            lift[i] = not cur
        prev = cur
    npc = 0
    p0 = turns[0, 0]
    for i in range(1, nt):
        if lift[i] != lift[i - 1]:
            out[npc, 0] = p0
            out[npc, 1] = turns[i, 0]
            npc += 1
            p0 = turns[i, 0]
    out[npc, 0] = p0
    out[npc, 1] = b
    return npc + 1


@_jit
def climb_pieces(t, ea, na, h, hd, runs, min_turns, core_jump_factor, min_core_jump_m, min_mean_climb_mps,
                 min_gain_m, out):
    """find_climbs' loop over the joined circling runs ``runs [k, 2]`` (module section above):
    cores, then lift, then each piece's numbers, into ``out [m, 10]`` rows
    (start, end, mean climb, gain, turns, circle east, north, radius, thermal, direction);
    returns the number of rows (``out`` needs ``t.size`` rows at most)."""
    n = t.size
    turns = np.empty((n + 1, 2), np.int64)
    cores = np.empty((n + 1, 2), np.int64)
    lifts = np.empty((n + 1, 2), np.int64)
    lift = np.empty(n + 1, np.bool_)
    acc_e = np.empty(n + 1)
    acc_n = np.empty(n + 1)
    radii = np.empty(n + 1)
    buf = np.empty(n + 1)
    m = 0
    for r in range(runs.shape[0]):
        a = runs[r, 0]
        b = runs[r, 1]
        if b - a < 3:
            continue
        ca, cb = _circling_span(hd, a, b)
        nc = _split_cores(ea, na, hd, a, b, core_jump_factor, min_core_jump_m, turns, acc_e, acc_n, radii, buf, cores)
        for c in range(nc):
            nl = _split_lift(t, h, hd, cores[c, 0], cores[c, 1], min_mean_climb_mps, turns, lift, lifts)
            for q in range(nl):
                s0 = lifts[q, 0]
                s1 = lifts[q, 1]
                turned = _turned(hd, s0, s1) / _TWO_PI
                if turned < min_turns:
                    continue
                dur = t[s1] - t[s0]
                if dur <= 0:
                    continue
                gain = h[s1] - h[s0]
                mc = gain / dur
                c0 = max(s0, ca)
                c1 = min(s1, cb)
                if c1 - c0 < 3:
                    c0 = s0
                    c1 = s1
                ce, cn, rad = _circle_stats(ea, na, c0, c1, buf)
                dh = hd[min(s1 - 1, hd.size - 1)] - hd[s0]
                out[m, 0] = s0
                out[m, 1] = s1
                out[m, 2] = mc
                out[m, 3] = gain
                out[m, 4] = turned
                out[m, 5] = ce
                out[m, 6] = cn
                out[m, 7] = rad
                out[m, 8] = 1.0 if (mc >= min_mean_climb_mps and gain >= min_gain_m) else 0.0
                out[m, 9] = -1.0 if dh < 0 else 1.0     # int(np.sign(dh)) or 1
                m += 1
    return m


@_jit
def _run_end(mask, i, value):
    """The last index of the run of ``value`` in ``mask`` that starts at ``i``."""
    m = mask.size
    while i + 1 < m and mask[i + 1] == value:
        i += 1
    return i


@_jit
def _insert_sorted(win, k, v):
    """``v`` into the sorted ``win[:k]`` (after any equal values); returns the new count."""
    q = k
    while q > 0 and win[q - 1] > v:
        win[q] = win[q - 1]
        q -= 1
    win[q] = v
    return k + 1


@_jit
def centred_median(x, half, out):
    """segments._centred_median's window pass: the median of ``x`` over ``2 half + 1`` fixes
    centred on each (the ends padded with the end values, ``np.pad(mode="edge")``), NaN
    where the window holds a NaN. A sorted copy of the window slides along: one value out,
    one in, each placed by a scan (the median of an odd count is one of the values: the
    same bits as np.median)."""
    n = x.size
    w = 2 * half + 1
    win = np.empty(w)
    nn = 0          # NaNs in the window (kept out of the sorted values)
    k = 0           # sorted non-NaN values in win[:k]
    for j in range(w):
        v = x[min(max(j - half, 0), n - 1)]
        if math.isnan(v):
            nn += 1
        else:
            k = _insert_sorted(win, k, v)
    for i in range(n):
        if i > 0:
            v_out = x[min(max(i - 1 - half, 0), n - 1)]
            v_in = x[min(max(i + half, 0), n - 1)]
            if math.isnan(v_out):
                nn -= 1
            else:
                p = 0
                while win[p] != v_out:      # present: it went in
                    p += 1
                for q in range(p, k - 1):
                    win[q] = win[q + 1]
                k -= 1
            if math.isnan(v_in):
                nn += 1
            else:
                k = _insert_sorted(win, k, v_in)
        out[i] = math.nan if nn > 0 else win[half]
    return out


@_jit
def _median_below(x, half, limit):
    """``centred_median(x, half) < limit`` without the medians: the median of the window's
    ``2 half + 1`` values (the ends padded with the end values) is below ``limit`` exactly
    when at least ``half + 1`` of them are (the median of an odd count is its middle value),
    and a window holding a NaN has a NaN median (never below). Two running counts instead of
    a sorted window: the same booleans (tests/test_offline_passes.py)."""
    n = x.size
    below = 0       # values < limit in the window
    nn = 0          # NaNs in the window
    for j in range(2 * half + 1):
        v = x[min(max(j - half, 0), n - 1)]
        if math.isnan(v):
            nn += 1
        elif v < limit:
            below += 1
    out = np.empty(n, np.bool_)
    for i in range(n):
        if i > 0:
            v_out = x[min(max(i - 1 - half, 0), n - 1)]
            v_in = x[min(max(i + half, 0), n - 1)]
            if math.isnan(v_out):
                nn -= 1
            elif v_out < limit:
                below -= 1
            if math.isnan(v_in):
                nn += 1
            elif v_in < limit:
                below += 1
        out[i] = nn == 0 and below >= half + 1
    return out


@_jit
def ground_pass(t, e, n, h, window_s, max_ground_speed_mps, max_vertical_speed_mps, max_height_above_ground_m,
                ground):
    """segments.on_ground in one pass (``t.size >= 3``, ``t`` increasing as a Telemetry's):
    the fixes' ground and vertical speeds, the height change over the window, where the running
    median of the ground speed (:func:`centred_median`) is below the limit (counted,
    :func:`_median_below`), and the slow fixes no higher than
    ``max_height_above_ground_m`` above where the aircraft last stood; into ``ground``."""
    m = t.size
    gs = np.empty(m)
    vs = np.empty(m)
    g_prev = 0.0
    v_prev = 0.0
    for i in range(m - 1):
        dt = t[i + 1] - t[i]
        g = math.hypot(e[i + 1] - e[i], n[i + 1] - n[i]) / dt
        v = (h[i + 1] - h[i]) / dt
        if i == 0:
            gs[0] = g
            vs[0] = v
        else:
            gs[i] = 0.5 * (g + g_prev)
            vs[i] = 0.5 * (v + v_prev)
        g_prev = g
        v_prev = v
    gs[m - 1] = g_prev
    vs[m - 1] = v_prev
    # the median fix interval and the window in fixes (Python's round: half to even)
    d = np.empty(m - 1)
    for i in range(m - 1):
        d[i] = t[i + 1] - t[i]
    dt_med = _median_of(d, m - 1)
    half = max(int(np.rint(0.5 * window_s / max(dt_med, 1e-9))), 1)
    if m < 2 * half + 1:
        c = gs.copy()
        v_all = _median_of(c, m)
        slow_gs = np.full(m, v_all < max_ground_speed_mps)
    else:
        slow_gs = _median_below(gs, half, max_ground_speed_mps)
    # the height change across the window (two pointers: t increases)
    hw = 0.5 * window_s
    lo = 0
    hi = 0
    ref = h[0]
    for i in range(m):
        a = t[i] - hw
        while lo < m and t[lo] < a:          # searchsorted(t, t - hw, "left")
            lo += 1
        b = t[i] + hw
        while hi < m and t[hi] <= b:         # searchsorted(t, t + hw, "right")
            hi += 1
        j = hi - 1
        if j > lo:
            vz = (h[j] - h[lo]) / max(t[j] - t[lo], 1e-9)
        else:
            vz = vs[i]
        slow = slow_gs[i] and abs(vz) < max_vertical_speed_mps
        ground[i] = False
        if slow and h[i] <= ref + max_height_above_ground_m:
            ground[i] = True
            ref = h[i]
    return ground


@_jit
def segment_rows(t, h, ground, window_s, min_ground_s, min_flight_s, min_height_change_m, out):
    """segments.flight_segments after on_ground: ground stretches shorter than
    ``min_ground_s`` dropped (at the file's ends half a window suffices), then the air
    stretches that last ``min_flight_s`` and climb or sink ``min_height_change_m``, as rows
    ``out [k, 8]`` (start, end, take-off s, landing s, take-off alt, landing alt, max alt,
    landed); returns k."""
    m = t.size
    real = np.zeros(m, np.bool_)
    i = 0
    while i < m:
        if not ground[i]:
            i += 1
            continue
        a = i
        b = i = _run_end(ground, i, True)
        at_edge = a == 0 or b == m - 1
        if t[b] - t[a] >= min_ground_s or (at_edge and t[b] - t[a] >= 0.5 * window_s):
            for j in range(a, b + 1):
                real[j] = True
        i += 1
    k = 0
    i = 0
    while i < m:
        if real[i]:
            i += 1
            continue
        a = i
        b = i = _run_end(real, i, False)
        i += 1
        if t[b] - t[a] < min_flight_s:
            continue
        top = math.nan                      # np.nanmax (NaN when all are NaN)
        for j in range(a, b + 1):
            v = h[j]
            if not math.isnan(v) and (math.isnan(top) or v > top):
                top = v
        low = h[a]
        if h[b] < low:                      # Python's min(h[a], h[b])
            low = h[b]
        if top - low < min_height_change_m:
            continue
        out[k, 0] = a
        out[k, 1] = b
        out[k, 2] = t[a]
        out[k, 3] = t[b]
        out[k, 4] = h[a]
        out[k, 5] = h[b]
        out[k, 6] = top
        out[k, 7] = 1.0 if b < m - 1 else 0.0
        k += 1
    return k


@_jit
def climb_runs(t, east_m, north_m, course_rad, course_air_rad, min_bearing_dt_s, min_ground_speed_mps,
               min_turn_rate_deg_s, max_straight_s, hd, runs):
    """find_climbs before its loop over runs: ``bearing_rate_deg_s`` on the ground positions
    (its operations in its order, from numpy's ``course_rad``), the circling fixes, their runs
    joined over ``max_straight_s`` into ``runs [k, 2]`` and ``np.unwrap(course_air_rad)`` into
    ``hd``; ``t`` increasing (a Telemetry's). Returns k."""
    m = t.size
    legs = m - 1
    bearing = np.empty(legs)
    for i in range(legs):
        dt = t[i + 1] - t[i]
        speed = math.hypot(east_m[i + 1] - east_m[i], north_m[i + 1] - north_m[i]) / dt
        bearing[i] = course_rad[i] * (180.0 / math.pi) if speed >= min_ground_speed_mps else math.nan
    # the rate at fix i + 1 over leg i and the latest leg at least min_bearing_dt_s earlier
    circ = np.zeros(m, np.bool_)
    j = 0
    for i in range(legs):
        lim = t[i + 1] - min_bearing_dt_s
        while j < legs and t[j + 1] <= lim:     # searchsorted(t_leg, t_leg - dt, "right")
            j += 1
        jj = j - 1
        if jj >= 0:
            d = (bearing[i] - bearing[jj] + 180.0) % 360.0 - 180.0
            rate = d / (t[i + 1] - t[jj + 1])
            circ[i + 1] = abs(rate) > min_turn_rate_deg_s
    k = 0
    i = 0
    while i < m:
        if not circ[i]:
            i += 1
            continue
        a = i
        b = i = _run_end(circ, i, True)
        i += 1
        a = max(a - 1, 0)                       # the rate at a was measured over the leg into a
        if k > 0 and t[a] - t[runs[k - 1, 1]] <= max_straight_s:
            runs[k - 1, 1] = b
        else:
            runs[k, 0] = a
            runs[k, 1] = b
            k += 1
    hd[:legs] = _unwrap(course_air_rad[:legs])
    return k


@_jit
def thermal_stats(alt, w, spans, out):
    """The trusted thermals' numbers from their samples ``spans[c, 0]..spans[c, 1]``
    (inclusive), as ``offline._thermal`` took them with numpy, bit for bit: ``out[c]`` =
    (base: ``alt.min()``, top: ``alt.max()``, NaN if one is NaN; the mean energy rate as
    np.nanmean's arithmetic: the NaNs as 0 in numpy's pairwise sum over the count of the
    others, NaN when no value is finite)."""
    L = 1
    for c in range(spans.shape[0]):
        L = max(L, spans[c, 1] - spans[c, 0] + 1)
    buf = np.empty(L)
    for c in range(spans.shape[0]):
        a = spans[c, 0]
        b = spans[c, 1] + 1
        lo = alt[a]
        hi = alt[a]
        finite = False
        count = 0
        for i in range(a, b):
            v = alt[i]
            if math.isnan(v) or math.isnan(lo):
                lo = math.nan
                hi = math.nan
            else:
                if v < lo:
                    lo = v
                if v > hi:
                    hi = v
            x = w[i]
            if math.isfinite(x):
                finite = True
            if math.isnan(x):
                buf[i - a] = 0.0
            else:
                buf[i - a] = x
                count += 1
        out[c, 0] = lo
        out[c, 1] = hi
        out[c, 2] = _sum(buf, 0, b - a) / count if finite else math.nan
    return out
