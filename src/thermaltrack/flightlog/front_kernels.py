"""The loops of the front of the per-flight chain compiled (numba): circling segments, the
full turns of the circling wind, the netto's steps between its transcendental functions
(chords and wind, turn rate, airspeed, total energy and the flying test), the velocity from
the track (``np.gradient``) and the thinning of a track before its H3 cells.

Why: on a 1,700-fix flight these stages were mostly fixed costs, numpy calls on short
slices and Python loops per segment or per turn (``sensing.wind._full_turns`` searched
the rest of a segment once per turn), about 2 us per fix of ``thermaltrack map``'s
per-flight pipeline before the filter (docs/maps.md). The readable numpy functions stay
the reference (:func:`.circling.detect_circling`, :func:`thermaltrack.sensing.wind.circling_wind`,
:func:`.igc_energy.netto_from_flight` with ``backend="numpy"``, their default); these
kernels are their ``backend="compiled"``, used by the archive path (whose workers load
numba anyway). ``thermaltrack track`` keeps numpy and its start without numba.
Further references: ``Telemetry.from_geodetic(velocity_backend="numpy")``
(:func:`velocity_from_track`) and :func:`thermaltrack.maps.h3cells.track_cells` (:func:`track_samples`).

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
           "velocity_from_track", "netto_chords", "netto_turn", "netto_speed", "netto_energy", "track_mid_latitudes",
           "track_samples",
           "lowpass_sums"]


def _jit(f):
    if _numba is None:  # pragma: no cover
        return f
    return _numba.njit(cache=True, nogil=True, error_model="numpy")(f)   # IEEE division, as numpy: no raise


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
            d = (bearing[k] - bearing[j] + 180.0) % 360.0 - 180.0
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
            ddmod = (dd + pi) % two_pi - pi   # numba's float % is CPython's: fmod, then the sign of the divisor, as np.mod
            if ddmod == -pi and dd > 0:
                ddmod = pi
            corr = ddmod - dd
            if abs(dd) < pi:
                corr = 0.0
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


@_jit
def _interp_sorted(x, xp, fp, out):
    """``out[:] = np.interp(x, xp, fp)`` for increasing ``x`` and strictly increasing ``xp``, bit
    for bit: numpy's rules (left/right the end values; at a node its value; else its slope times
    the offset plus the node value, the other node's form where that is NaN), the node found by
    a pointer moving with ``x`` (the index numpy's binary search returns)."""
    m = xp.size
    j = 0
    for i in range(x.size):
        xv = x[i]
        if np.isnan(xv):
            out[i] = xv
            continue
        if m == 1:
            out[i] = fp[0]
            continue
        if xv > xp[m - 1]:
            out[i] = fp[m - 1]
            continue
        if xv < xp[0]:
            out[i] = fp[0]
            continue
        while j + 1 < m and xp[j + 1] <= xv:
            j += 1
        while j > 0 and xp[j] > xv:   # x not increasing after all: step back (the same index)
            j -= 1
        if j == m - 1 or xp[j] == xv:
            out[i] = fp[j]
            continue
        slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
        r = slope * (xv - xp[j]) + fp[j]
        if np.isnan(r):
            r = slope * (xv - xp[j + 1]) + fp[j + 1]
            if np.isnan(r) and fp[j] == fp[j + 1]:
                r = fp[j]
        out[i] = r


@_jit
def _gradient_into(f, t, edge_order, out):
    """``out[:] = np.gradient(f, t, edge_order=edge_order)`` of a 1-D ``f`` (``f.size >= edge_order
    + 1``), bit for bit: numpy's uniform form when every spacing equals the first (its test),
    else its three-point coefficients, each in numpy's order."""
    n = f.size
    uniform = True
    d0 = t[1] - t[0]
    for k in range(1, n - 1):
        if t[k + 1] - t[k] != d0:
            uniform = False
            break
    if uniform:
        two_dx = 2.0 * d0
        for k in range(1, n - 1):
            out[k] = (f[k + 1] - f[k - 1]) / two_dx
    else:
        for k in range(1, n - 1):
            dx1 = t[k] - t[k - 1]
            dx2 = t[k + 1] - t[k]
            a = -(dx2) / (dx1 * (dx1 + dx2))
            b = (dx2 - dx1) / (dx1 * dx2)
            c = dx1 / (dx2 * (dx1 + dx2))
            out[k] = a * f[k - 1] + b * f[k] + c * f[k + 1]
    if edge_order == 1:
        dx_0 = d0
        dx_n = d0 if uniform else t[n - 1] - t[n - 2]
        out[0] = (f[1] - f[0]) / dx_0
        out[n - 1] = (f[n - 1] - f[n - 2]) / dx_n
    else:
        if uniform:
            a0, b0, c0 = -1.5 / d0, 2. / d0, -0.5 / d0
            a1, b1, c1 = 0.5 / d0, -2. / d0, 1.5 / d0
        else:
            dx1 = t[1] - t[0]
            dx2 = t[2] - t[1]
            a0 = -(2. * dx1 + dx2) / (dx1 * (dx1 + dx2))
            b0 = (dx1 + dx2) / (dx1 * dx2)
            c0 = - dx1 / (dx2 * (dx1 + dx2))
            dx1 = t[n - 2] - t[n - 3]
            dx2 = t[n - 1] - t[n - 2]
            a1 = (dx2) / (dx1 * (dx1 + dx2))
            b1 = - (dx2 + dx1) / (dx1 * dx2)
            c1 = (2. * dx2 + dx1) / (dx2 * (dx1 + dx2))
        out[0] = a0 * f[0] + b0 * f[1] + c0 * f[2]
        out[n - 1] = a1 * f[n - 3] + b1 * f[n - 2] + c1 * f[n - 1]


@_jit
def velocity_from_track(t, e, n, u):
    """:func:`thermaltrack.telemetry._velocity_from_track` for 2 samples or more: NED velocity
    ``(vn, ve, -vu)`` [n, 3] by ``np.gradient`` along time (second-order edges from 3 samples
    on), :func:`_gradient_into` per axis."""
    size = t.size
    edge = 2 if size >= 3 else 1
    ve = np.empty(size)
    vn = np.empty(size)
    vu = np.empty(size)
    _gradient_into(e, t, edge, ve)
    _gradient_into(n, t, edge, vn)
    _gradient_into(u, t, edge, vu)
    vel = np.empty((size, 3))
    for k in range(size):
        vel[k, 0] = vn[k]
        vel[k, 1] = ve[k]
        vel[k, 2] = -vu[k]
    return vel


@_jit
def netto_chords(t, e, n, wind_t, wind_e, wind_n):
    """:func:`.igc_energy.netto_from_flight` up to the air-relative course: the chord velocities
    (:func:`thermaltrack.sensing.wind.chord_velocities`) and the air velocity ``v_g - w`` with the
    wind interpolated at the chords' mid-times (``WindSeries.at``). Returns ``tm, ve, vn, dt, ae, an``."""
    m = t.size - 1
    tm = np.empty(m)
    ve = np.empty(m)
    vn = np.empty(m)
    dt = np.empty(m)
    for k in range(m):
        d = t[k + 1] - t[k]
        dt[k] = d
        tm[k] = 0.5 * (t[k + 1] + t[k])
        ve[k] = (e[k + 1] - e[k]) / d
        vn[k] = (n[k + 1] - n[k]) / d
    we = np.empty(m)
    wn = np.empty(m)
    _interp_sorted(tm, wind_t, wind_e, we)
    _interp_sorted(tm, wind_t, wind_n, wn)
    ae = np.empty(m)
    an = np.empty(m)
    for k in range(m):
        ae[k] = ve[k] - we[k]
        an[k] = vn[k] - wn[k]
    return tm, ve, vn, dt, ae, an


@_jit
def netto_turn(course, tm, dt, size):
    """The turn rate at each of ``size`` fixes (the heading, ``np.unwrap`` of the air course, its
    change between the chords either side) and per chord the half turn ``|omega| dt / 2`` with
    its value clipped at pi/2 (``np.minimum``: what the chord shrink's sine takes). Returns
    ``omega, half, half_clipped``."""
    heading = unwrap(course)
    omega = np.zeros(size)
    if size >= 3:
        for k in range(size - 2):
            omega[k + 1] = (heading[k + 1] - heading[k]) / (tm[k + 1] - tm[k])
        omega[0] = omega[1]
        omega[size - 1] = omega[size - 2]
    m = size - 1
    half = np.empty(m)
    hc = np.empty(m)
    p2 = np.pi / 2
    for k in range(m):
        om = 0.5 * (omega[k + 1] + omega[k])
        h = 0.5 * np.abs(om) * dt[k]
        half[k] = h
        hc[k] = p2 if h > p2 else h
    return omega, half, hc


@_jit
def netto_speed(sin_hc, half, ae, an, t, tm, tas, v_lo, v_hi, omega, g):
    """The airspeed of :func:`.igc_energy.netto_from_flight`: the chord speed over the chord shrink
    ``sin(half) / half`` (``sin_hc`` numpy's sine of the clipped half turn), interpolated at the
    fixes, the logged TAS where it is good when it is good at more than half the fixes (``tas``
    empty: none), clipped to the polar's range. Returns ``v_pol``, the bank's tangent argument
    ``v_pol omega / g`` and whether the logged airspeed was used."""
    m = half.size
    v_chord = np.empty(m)
    for k in range(m):
        h = half[k]
        shrink = sin_hc[k] / h if h > 1e-6 else 1.0   # np.maximum(h, 1e-12) is h there
        v_chord[k] = np.hypot(ae[k], an[k]) / shrink
    size = t.size
    v = np.empty(size)
    _interp_sorted(t, tm, v_chord, v)
    used = False
    if tas.size == size:
        good = 0
        for k in range(size):
            if np.isfinite(tas[k]) and tas[k] > 5.0:
                good += 1
        if good / size > 0.5:
            used = True
            for k in range(size):
                if np.isfinite(tas[k]) and tas[k] > 5.0:
                    v[k] = tas[k]
    arg = np.empty(size)
    for k in range(size):
        x = v[k]
        if x < v_lo:
            x = v_lo
        if x > v_hi:
            x = v_hi
        v[k] = x
        arg[k] = x * omega[k] / g
    return v, arg, used


@_jit
def netto_energy(bank, bank_max, h, v_pol, t, two_g, ve, vn, tm, window_s, v_fly):
    """The bank clipped to +-``bank_max`` (in place), the total-energy rate ``d(h + V^2 / 2g)/dt``
    (``np.gradient``, first-order edges) and the flying test (the ground speed at the fixes over a
    running median, :func:`median_above`). Returns ``te, flying``."""
    size = t.size
    for k in range(size):
        b = bank[k]
        if b < -bank_max:
            b = -bank_max
        if b > bank_max:
            b = bank_max
        bank[k] = b
    te = np.zeros(size)
    if size >= 2:
        he = np.empty(size)
        for k in range(size):
            he[k] = h[k] + v_pol[k] * v_pol[k] / two_g
        _gradient_into(he, t, 1, te)
    m = tm.size
    sp = np.empty(m)
    for k in range(m):
        sp[k] = np.hypot(ve[k], vn[k])
    gs = np.zeros(size)
    if size >= 2:
        _interp_sorted(t, tm, sp, gs)
    return te, median_above(gs, t, window_s, v_fly)


@_jit
def track_mid_latitudes(lat, lon):
    """:func:`thermaltrack.maps.h3cells.track_cells` up to its cosine: the fixes with a finite
    position (the arrays themselves when all are) and each leg's mid latitude in radians
    (``np.radians(0.5 * (lat[1:] + lat[:-1]))``: ``x * (pi / 180)``)."""
    size = lat.size
    ok = 0
    for k in range(size):
        if np.isfinite(lat[k]) and np.isfinite(lon[k]):
            ok += 1
    if ok == size:
        la = lat.copy()
        lo = lon.copy()
    else:
        la = np.empty(ok)
        lo = np.empty(ok)
        j = 0
        for k in range(size):
            if np.isfinite(lat[k]) and np.isfinite(lon[k]):
                la[j] = lat[k]
                lo[j] = lon[k]
                j += 1
    deg = np.pi / 180.0
    mid = np.empty(max(ok - 1, 0))
    for k in range(ok - 1):
        mid[k] = (0.5 * (la[k + 1] + la[k])) * deg
    return la, lo, mid


@_jit
def track_samples(lat, lon, cos_mid, radius_m, spacing_m):
    """The fixes :func:`thermaltrack.maps.h3cells.track_cells` takes (``cos_mid``: numpy's cosine
    of :func:`track_mid_latitudes`' mid latitudes): the distance along the track (each leg's flat
    length ``R hypot(dlon cos(mid), dlat)`` in radians, summed in order as ``np.cumsum``), then the
    first fix at or past every multiple of ``spacing_m`` (``np.searchsorted`` on ``np.arange``'s
    values ``i * spacing_m``) and the last fix, sorted and distinct (``np.unique``)."""
    size = lat.size
    deg = np.pi / 180.0
    s = np.empty(size)
    s[0] = 0.0
    acc = 0.0
    for k in range(size - 1):
        x = ((lon[k + 1] - lon[k]) * deg) * cos_mid[k]
        y = (lat[k + 1] - lat[k]) * deg
        d = radius_m * np.hypot(x, y)
        acc = d if k == 0 else acc + d
        s[k + 1] = acc
    total = s[size - 1]
    count = int(np.ceil(total / spacing_m)) if total > 0.0 else 0
    out = np.empty(count + 1, np.int64)
    m = 0
    j = 0
    for i in range(count):
        v = i * spacing_m
        while j < size and s[j] < v:
            j += 1
        if m == 0 or out[m - 1] != j:
            out[m] = j
            m += 1
    if m == 0 or out[m - 1] != size - 1:
        out[m] = size - 1
        m += 1
    return out[:m]
