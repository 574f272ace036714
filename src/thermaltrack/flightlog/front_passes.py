"""Whole-array passes of the front of the per-flight chain compiled (numba), beside
:mod:`.front_kernels`' loops: the netto's steps between its transcendental functions
(:func:`netto_chords`, :func:`netto_turn`, :func:`netto_speed`, :func:`netto_energy`), the
velocity from a track (:func:`velocity_from_track`: ``np.gradient``), the thinning of a
track before its H3 cells (:func:`track_mid_latitudes`, :func:`track_samples`), and the
circling wind's kept turns and series (:func:`turn_half`, :func:`kept_turns`).

Why: on an archive's 1,800-fix flight each of these was tens of numpy calls on short arrays,
a fixed cost per flight well above the arithmetic (docs/maps.md). The references stay the
readable numpy code, the default everywhere: :func:`.igc_energy.netto_from_flight`
(``backend="numpy"``), :meth:`thermaltrack.telemetry.Telemetry.from_geodetic`
(``velocity_backend="numpy"``), :func:`thermaltrack.maps.h3cells.track_cells`
(``backend="numpy"``); the archive path (``thermaltrack map``, whose workers load numba
anyway) takes these. ``thermaltrack track`` keeps numpy and its start without numba.

Same bits, as :mod:`.front_kernels`: the transcendental functions stay numpy calls over the
whole flight between the passes; the passes do numpy's arithmetic in numpy's order, with
numpy's rules for ``np.interp`` (:func:`_interp_sorted`) and ``np.gradient``
(:func:`_gradient_into`: its uniform and uneven forms). tests/test_front_kernels.py compares
them with the references bit for bit on the synthetic archive and the shared real flights.
"""
from __future__ import annotations

import numpy as np

from .front_kernels import NUMBA_AVAILABLE, _jit, median_above, unwrap

__all__ = ["NUMBA_AVAILABLE", "velocity_from_track", "netto_chords", "netto_turn", "netto_speed", "netto_energy",
           "track_mid_latitudes", "track_samples", "turn_half", "kept_turns", "speeds_above"]


#: the entries Python calls, built ahead of time for the map's workers (estimation/kernel_aot.py):
#: name -> numba signature, arrays C-contiguous as the JIT types the pipeline's; change it with the kernel
AOT_SIGNATURES = {
    "velocity_from_track": "f8[:,::1](f8[::1], f8[::1], f8[::1], f8[::1])",
    "netto_chords": "UniTuple(f8[::1], 6)(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])",
    "netto_turn": "UniTuple(f8[::1], 3)(f8[::1], f8[::1], f8[::1], i8)",
    "netto_speed": "Tuple((f8[::1], f8[::1], b1))(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8, f8, "
                   "f8[::1], f8)",
    "netto_energy": "Tuple((f8[::1], b1[::1]))(f8[::1], f8, f8[::1], f8[::1], f8[::1], f8, f8[::1], f8[::1], f8[::1], f8, f8)",
    "track_mid_latitudes": "UniTuple(f8[::1], 3)(f8[::1], f8[::1])",
    "track_samples": "i8[::1](f8[::1], f8[::1], f8[::1], f8, f8)",
    "turn_half": "UniTuple(f8[::1], 2)(f8[::1], f8[::1], i8[::1], i8[::1], f8[::1], f8[::1])",
    "kept_turns": "Tuple((i8[::1], f8[::1], b1, f8[::1], f8[::1], f8[::1]))(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], "
                  "f8[::1], f8[::1], f8[::1])",
    "speeds_above": "f8[::1](f8[::1], f8[::1], f8[::1], f8)",
}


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


@_jit
def turn_half(t, tm, first, last, swept, dt_med):
    """:func:`thermaltrack.sensing.wind.circling_wind` after the circle fits: each turn's time span
    ``t[last + 1] - t[first]`` and half the heading turned over its median chord,
    ``0.5 * omega * dt`` with ``omega = swept / max(tm[last] - tm[first], 1e-9)``. Returns ``span, half``."""
    m = first.size
    span = np.empty(m)
    half = np.empty(m)
    for g in range(m):
        span[g] = t[last[g] + 1] - t[first[g]]
        d = tm[last[g]] - tm[first[g]]
        if not d >= 1e-9:   # np.maximum: NaN wins
            d = d if np.isnan(d) else 1e-9
        half[g] = 0.5 * (swept[g] / d) * dt_med[g]
    return span, half


@_jit
def _nan_min(a, b):
    return a if (a < b or np.isnan(a)) else b


@_jit
def _nan_max(a, b):
    return a if (a > b or np.isnan(a)) else b


@_jit
def _median_of_neighbours(x):
    """:func:`thermaltrack.sensing.wind._median_of_neighbours` (``np.maximum``/``np.minimum``: NaN wins)."""
    k = x.size
    out = np.empty(k)
    out[0] = 0.5 * (x[0] + x[1])
    out[k - 1] = 0.5 * (x[k - 2] + x[k - 1])
    for j in range(1, k - 1):
        a, b, c = x[j - 1], x[j], x[j + 1]
        out[j] = _nan_max(_nan_min(a, b), _nan_min(_nan_max(a, b), c))
    return out


@_jit
def kept_turns(sin_half, half, r, res, span, t_fit, cx, cy):
    """The turns :func:`thermaltrack.sensing.wind.circling_wind` keeps and its series from them:
    the airspeed ``r / shrink`` (shrink ``sin(half) / half``, ``sin_half`` numpy's sine; a shrink
    of 0.2 or less is no airspeed), kept at 3..90 m/s with a residual of a quarter of it at most
    and a positive span. Returns the kept turns' indices and airspeeds, whether their times
    increase strictly (as a rule; else the caller sorts them as numpy does), and then the series:
    the times and each wind component replaced by the median of itself and its neighbours (3
    turns or more; two at the ends: their mean)."""
    m = half.size
    v_air = np.empty(m)
    kept = np.empty(m, np.int64)
    k = 0
    for g in range(m):
        h = half[g]
        shrink = sin_half[g] / h if h > 1e-6 else 1.0
        v = r[g] / shrink if shrink > 0.2 else np.nan
        v_air[g] = v
        if np.isfinite(v) and v >= 3.0 and v <= 90.0 and res[g] <= 0.25 * v and span[g] > 0:
            kept[k] = g
            k += 1
    kept = kept[:k]
    increasing = True
    for j in range(1, k):
        if not t_fit[kept[j]] - t_fit[kept[j - 1]] > 0:
            increasing = False
    ts = np.empty(k)
    e = np.empty(k)
    n = np.empty(k)
    for j in range(k):
        ts[j] = t_fit[kept[j]]
        e[j] = cx[kept[j]]
        n[j] = cy[kept[j]]
    if increasing and k >= 3:
        e = _median_of_neighbours(e)
        n = _median_of_neighbours(n)
    va = np.empty(k)
    for j in range(k):
        va[j] = v_air[kept[j]]
    return kept, va, increasing, ts, e, n


@_jit
def speeds_above(t, e, n, v_min):
    """:func:`.igc_energy.guess_polar`'s chord speeds (``hypot`` of the chord velocities,
    :func:`thermaltrack.sensing.wind.chord_velocities`) above ``v_min``, in order."""
    m = t.size - 1
    out = np.empty(max(m, 0))
    k = 0
    for j in range(m):
        d = t[j + 1] - t[j]
        s = np.hypot((e[j + 1] - e[j]) / d, (n[j + 1] - n[j]) / d)
        if s > v_min:
            out[k] = s
            k += 1
    return out[:k]
