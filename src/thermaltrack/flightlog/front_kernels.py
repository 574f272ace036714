"""The loops of the front of the per-flight chain compiled (numba): circling segments, the
full turns of the circling wind, the netto's steps between its transcendental functions
(their whole-array passes in :mod:`.front_passes`).

Why: on a 1,700-fix flight these stages were mostly fixed costs, numpy calls on short
slices and Python loops per segment or per turn (``sensing.wind._full_turns`` searched
the rest of a segment once per turn), about 2 us per fix of ``thermaltrack map``'s
per-flight pipeline before the filter (docs/maps.md). The readable numpy functions stay
the reference (:func:`.circling.detect_circling`, :func:`thermaltrack.sensing.wind.circling_wind`,
:func:`.igc_energy.netto_from_flight` with ``backend="numpy"``, their default); these
kernels are their ``backend="compiled"``, used by the archive path (whose workers load
numba anyway). ``thermaltrack track`` keeps numpy and its start without numba.

Same bits: the elementwise transcendental functions (``arctan2``, ``sin``...) stay numpy
calls over the whole flight (numpy's vectorised versions may differ from libm's in the
last bit); the kernels do the rest with numpy's operations in numpy's order, including
its pairwise summation for ``np.mean`` (:func:`_pairwise_sum`) and its float remainder for
``np.unwrap``. tests/test_front_kernels.py compares both backends bit for bit on the
synthetic archive and the shared flights.
"""
from __future__ import annotations

import numpy as np

try:
    import numba as _numba

    NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without the 'fast' extra
    _numba = None
    NUMBA_AVAILABLE = False

from ..estimation.numpy_twins import pairwise_sum as _pairwise_sum, unwrap  # noqa: F401 (unwrap: re-exported)

__all__ = ["NUMBA_AVAILABLE", "bearing_rate", "circling_runs", "full_turns", "fit_turns", "unwrap", "median_above", "lowpass_blocks",
           "lowpass_sums", "lowpass_prepare", "lowpass_apply"]


def _jit(f):
    if _numba is None:  # pragma: no cover
        return f
    return _numba.njit(cache=True, nogil=True, error_model="numpy")(f)   # IEEE division, as numpy: no raise


#: the entries Python calls, built ahead of time for the map's workers (estimation/kernel_aot.py):
#: name -> numba signature, arrays C-contiguous as the JIT types the pipeline's; change it with the kernel
AOT_SIGNATURES = {
    "circling_runs": "Tuple((i8[::1], i8[::1], f8[::1], f8[::1], f8[::1], f8[::1], i8[::1]))"
                     "(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], b1[::1], f8)",
    "bearing_rate": "f8[::1](f8[::1], f8[::1], f8[::1], f8[::1], f8, f8)",
    "full_turns": "Tuple((i8[::1], i8[::1], f8[::1]))(f8[::1], i8[::1], i8[::1], f8, f8)",
    "median_above": "b1[::1](f8[::1], f8[::1], f8, f8)",
    "lowpass_prepare": "Tuple((i8[::1], f8[::1], i8[::1], f8[::1], f8[::1], f8[::1]))(f8[::1], f8[::1], f8, f8)",
    "lowpass_apply": "f8[::1](i8, i8[::1], f8[::1], f8[::1], f8[::1], f8[::1], i8[::1])",
    "fit_turns": "UniTuple(f8[::1], 6)(f8[::1], f8[::1], f8[::1], f8[::1], i8[::1], i8[::1])",
    "unwrap": "f8[::1](f8[::1])",
}


@_jit
def circling_runs(t, e, n, h, rate, circ, min_duration_s):
    """:func:`.circling.detect_circling`'s loop over runs of circling fixes: per kept run
    (index ``a0`` a fix before the run's first, ``b`` its last, lasting ``min_duration_s`` or
    more) the start, end, duration, height gain, mean position (np.mean's sum) and the sign
    of the mean bearing rate. Returns the arrays and their count."""
    size = circ.size
    a0s = np.empty(size, np.int64)
    bs = np.empty(size, np.int64)
    dur = np.empty(size)
    gain = np.empty(size)
    me = np.empty(size)
    mn = np.empty(size)
    sgn = np.empty(size, np.int64)
    k = 0
    i = 0
    while i < size:
        if not circ[i]:
            i += 1
            continue
        a = i
        while i < size and circ[i]:
            i += 1
        b = i - 1
        a0 = a - 1 if a > 0 else 0
        if t[b] - t[a0] < min_duration_s:
            continue
        a0s[k] = a0
        bs[k] = b
        dur[k] = t[b] - t[a0]
        gain[k] = h[b] - h[a0]
        m = b + 1 - a0
        me[k] = _pairwise_sum(e, a0, m) / m
        mn[k] = _pairwise_sum(n, a0, m) / m
        # np.nanmean of the rate over the run: every rate there is finite (|rate| > the threshold)
        r = _pairwise_sum(rate, a, b + 1 - a) / (b + 1 - a)
        sgn[k] = 1 if r > 0 else (-1 if r < 0 else 0)
        k += 1
    return a0s[:k], bs[:k], dur[:k], gain[:k], me[:k], mn[:k], sgn[:k]


@_jit
def bearing_rate(t, e, n, course, min_bearing_dt_s, min_ground_speed_mps):
    """:func:`.circling.bearing_rate_deg_s` given ``course = arctan2(diff(e), diff(n))`` (numpy's):
    each leg's bearing (NaN below ``min_ground_speed_mps``), its change against the latest leg
    at least ``min_bearing_dt_s`` earlier (two pointers: ``np.searchsorted(..., "right") - 1``),
    wrapped to +-180 deg by numpy's remainder (numba's float ``%`` is CPython's, the same)."""
    size = t.size
    rate = np.full(size, np.nan)
    if size < 3:
        return rate
    legs = size - 1
    bearing = np.empty(legs)
    to_deg = 180.0 / np.pi        # np.degrees: x * (180 / pi)
    for k in range(legs):
        de = e[k + 1] - e[k]
        dn = n[k + 1] - n[k]
        speed = np.hypot(de, dn) / (t[k + 1] - t[k])
        bearing[k] = course[k] * to_deg if speed >= min_ground_speed_mps else np.nan
    j = -1
    for k in range(legs):
        v = t[k + 1] - min_bearing_dt_s
        while j + 1 < legs and t[j + 2] <= v:
            j += 1
        if j >= 0:
            d = bearing[k] - bearing[j] + 180.0
            if not (0.0 < d < 360.0):   # x % 360 is x within (0, 360): fmod is exact there
                d = d % 360.0
            d = d - 180.0
            rate[k + 1] = d / (t[k + 1] - t[j + 1])
    return rate


@_jit
def full_turns(course, seg_start, seg_end, full_rad, min_coverage_deg):
    """:func:`thermaltrack.sensing.wind._full_turns` over every segment: ``course`` is
    ``arctan2(v_east, v_north)`` of every chord, unwrapped here per segment as ``np.unwrap``
    does (its remainder, boundary rule and cumulative sum, in its order); a turn ends at the
    first chord whose course has turned ``full_rad`` from the turn's first. Returns the turns'
    first and last chords, the heading swept, and their count."""
    size = course.size
    first = np.empty(size, np.int64)
    last = np.empty(size, np.int64)
    swept = np.empty(size)
    heading = np.empty(size)
    pi = np.pi
    two_pi = 2.0 * np.pi
    k = 0
    for s in range(seg_start.size):
        a, b = seg_start[s], seg_end[s]
        if b - a < 4:
            continue
        m = b - a
        heading[0] = course[a]
        cum = 0.0
        for j in range(1, m):
            dd = course[a + j] - course[a + j - 1]
            corr = 0.0
            if not abs(dd) < pi:   # else the correction is 0.0 whatever the remainder (np.unwrap's rule)
                ddmod = (dd + pi) % two_pi - pi   # numba's float % is CPython's: fmod, then the sign of the divisor, as np.mod
                if ddmod == -pi and dd > 0:
                    ddmod = pi
                corr = ddmod - dd
            cum = corr if j == 1 else cum + corr   # np.cumsum: the first term as it is
            heading[j] = course[a + j] + cum
        k0 = 0
        while k0 < m - 3:
            k1 = -1
            for j in range(k0, m):
                if abs(heading[j] - heading[k0]) >= full_rad:
                    k1 = j
                    break
            if k1 < 0:
                break
            sw = abs(heading[k1] - heading[k0])
            if sw * (180.0 / pi) >= min_coverage_deg and k1 - k0 + 1 >= 4:
                first[k] = a + k0
                last[k] = a + k1
                swept[k] = sw
                k += 1
            k0 = k1
    return first[:k], last[:k], swept[:k]


@_jit
def median_above(x, t, window_s, threshold):
    """:func:`.igc_energy._median_above`: whether the median of ``x`` over each fix's window
    ``t +- window_s / 2`` exceeds ``threshold``, False for a window with a NaN. The windows by
    two pointers (``t`` increasing: the indices ``np.searchsorted`` gives); more than half of a
    window above decides, and only an even window with exactly half above is sorted (its
    median the mean of the two middle values, as ``np.median``)."""
    n = t.size
    out = np.zeros(n, np.bool_)
    c_above = np.zeros(n + 1, np.int64)
    c_nan = np.zeros(n + 1, np.int64)
    for i in range(n):
        c_above[i + 1] = c_above[i] + (1 if x[i] > threshold else 0)
        c_nan[i + 1] = c_nan[i] + (1 if np.isnan(x[i]) else 0)
    lo = 0
    hi = 0
    half = 0.5 * window_s
    for k in range(n):
        v_lo = t[k] - half
        while lo < n and t[lo] < v_lo:      # searchsorted(t, v, side="left")
            lo += 1
        v_hi = t[k] + half
        while hi < n and t[hi] <= v_hi:     # side="right"
            hi += 1
        if c_nan[hi] - c_nan[lo] != 0:
            continue
        m = hi - lo
        above = c_above[hi] - c_above[lo]
        if 2 * above > m:
            out[k] = True
        elif 2 * above == m and m % 2 == 0 and m > 0:
            w = np.sort(x[lo:hi])
            out[k] = (w[m // 2 - 1] + w[m // 2]) / 2.0 > threshold
    return out


@_jit
def lowpass_blocks(tg, span_s):
    """The blocks of :func:`thermaltrack.sensing.lowpass.lowpass_series` over the finite
    samples' times ``tg``: for each sample after the first, the index of its block's anchor
    (the last sample of the block before), each block reaching ``span_s`` past its anchor
    (``np.searchsorted(..., side="right")``) and holding one sample at least."""
    g = tg.size
    anchor = np.empty(max(g - 1, 0), np.int64)
    a = 1
    while a < g:
        v = tg[a - 1] + span_s
        b = a
        while b < g and tg[b] <= v:
            b += 1
        if b < a + 1:
            b = a + 1
        if b > g:
            b = g
        for j in range(a, b):
            anchor[j - 1] = a - 1
        a = b
    return anchor


@_jit
def lowpass_sums(x0, weight, xg, e_pos, anchor):
    """The recurrence of :func:`thermaltrack.sensing.lowpass.lowpass_series` given its
    exponentials: per block ``y = e^A (y_anchor + cumsum(e^-A a x))`` (``weight = e^-A a``),
    the sum restarted at each block, in numpy's order."""
    g = xg.size
    y = np.empty(g)
    y[0] = x0
    s = 0.0
    for j in range(1, g):
        term = weight[j - 1] * xg[j]
        a = anchor[j - 1]
        s = term if (j == 1 or anchor[j - 2] != a) else s + term
        y[j] = e_pos[j - 1] * (y[a] + s)
    return y


@_jit
def lowpass_prepare(t, x, tau_s, block_taus):
    """:func:`thermaltrack.flightlog.igc_energy._lowpass_compiled` up to its exponentials: the
    finite samples (index, time, value), their blocks' anchors (:func:`lowpass_blocks`), and the
    exponents ``A_j = max(-(t_j - t_anchor) / tau, -block_taus)``, ``-A_j`` and ``-(dt_j / tau)``
    (the gain's ``expm1`` argument), each as :func:`~thermaltrack.sensing.lowpass.lowpass_series`'s
    numpy expressions compute it."""
    size = x.size
    g = 0
    for k in range(size):
        if np.isfinite(x[k]):
            g += 1
    good = np.empty(g, np.int64)
    tg = np.empty(g)
    xg = np.empty(g)
    j = 0
    for k in range(size):
        if np.isfinite(x[k]):
            good[j] = k
            tg[j] = t[k]
            xg[j] = x[k]
            j += 1
    anchor = lowpass_blocks(tg, block_taus * tau_s)
    m = max(g - 1, 0)
    big_a = np.empty(m)
    neg_a = np.empty(m)
    neg_z = np.empty(m)
    for k in range(m):
        a = -(tg[k + 1] - tg[anchor[k]]) / tau_s
        if not a >= -block_taus:   # np.maximum: NaN wins
            a = a if np.isnan(a) else -block_taus
        big_a[k] = a
        neg_a[k] = -a
        neg_z[k] = -((tg[k + 1] - tg[k]) / tau_s)
    return good, xg, anchor, big_a, neg_a, neg_z


@_jit
def lowpass_apply(size, good, xg, e_neg, expm1_neg_z, e_pos, anchor):
    """The low-passed series at every sample (NaN where the input is not finite): the weights
    ``e^-A a`` (``a = -expm1(-z)``) and :func:`lowpass_sums` over the finite samples."""
    g = xg.size
    out = np.full(size, np.nan)
    if g == 0:
        return out
    weight = np.empty(max(g - 1, 0))
    for k in range(g - 1):
        weight[k] = e_neg[k] * (-expm1_neg_z[k])
    y = lowpass_sums(xg[0], weight, xg, e_pos, anchor)
    for k in range(g):
        out[good[k]] = y[k]
    return out


@_jit
def fit_turns(ve, vn, dt, tm, first, last):
    """:func:`thermaltrack.sensing.wind._fit_circles` on each turn's chord velocities (chords
    ``first[g]..last[g]``), with the turn's median chord interval and mean chord time: the
    Kasa fit about the turn's mean point by its normal equations, every sum in order from
    0.0 as ``np.bincount`` sums, the same operations in numpy's order. Returns (cx, cy, r,
    rms residual, median dt, mean time) per turn; NaN where the fit is degenerate."""
    m = first.size
    cx = np.empty(m)
    cy = np.empty(m)
    r = np.empty(m)
    res = np.empty(m)
    med = np.empty(m)
    t_fit = np.empty(m)
    for g in range(m):
        lo, hi = first[g], last[g] + 1
        npts = hi - lo
        sx = 0.0
        sy = 0.0
        st = 0.0
        for i in range(lo, hi):
            sx += ve[i]
            sy += vn[i]
            st += tm[i]
        mx = sx / npts
        my = sy / npts
        t_fit[g] = st / npts
        suu = 0.0
        svv = 0.0
        suv = 0.0
        sub = 0.0
        svb = 0.0
        sb = 0.0
        for i in range(lo, hi):
            u = ve[i] - mx
            v = vn[i] - my
            b = u * u + v * v
            suu += u * u
            svv += v * v
            suv += u * v
            sub += u * b
            svb += v * b
            sb += b
        det = suu * svv - suv * suv
        cu = 0.5 * ((svv * sub - suv * svb) / det)
        cv = 0.5 * ((suu * svb - suv * sub) / det)
        r2 = sb / npts + cu * cu + cv * cv
        bad = not (r2 > 0) or not np.isfinite(det) or det <= 0
        rg = np.nan if bad else np.sqrt(r2)
        ss = 0.0
        for i in range(lo, hi):
            d = np.hypot((ve[i] - mx) - cu, (vn[i] - my) - cv) - rg
            ss += d * d
        r[g] = rg
        if bad:
            cx[g] = np.nan
            cy[g] = np.nan
            res[g] = np.nan
        else:
            cx[g] = cu + mx
            cy[g] = cv + my
            res[g] = np.sqrt(ss / npts)
        w = np.sort(dt[lo:hi])
        med[g] = 0.5 * (w[(npts - 1) // 2] + w[npts // 2])
    return cx, cy, r, res, med, t_fit

