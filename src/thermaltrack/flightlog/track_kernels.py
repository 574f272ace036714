"""The record cutting of :func:`.tracking.track_flight` compiled (numba): from the filter's
history to the spans that are thermals, in one pass a flight.

Why: on a 1,800-fix flight the reference (:func:`.tracking._near_span_bounds` and
:func:`.tracking._cut_records_fast`) is a few dozen numpy calls on short arrays and a loop
over the candidate spans, each with its own mean, diffs, ``arctan2`` and sum: about 0.3 us
per fix of ``thermaltrack map``'s pipeline, all fixed cost per call (docs/maps.md). The
reference stays the readable version and the one ``thermaltrack track`` runs (its start has
no numba); this is ``track_flight(..., run_backend="compiled")``, the archive path's.

Same bits: the distance is ``hypot`` (libm's, as numpy's ``np.hypot``); the ground track's
headings stay one numpy ``arctan2`` over the flight (numpy's vectorised transcendental
functions may differ from libm's in the last bit), their turns numpy's remainder; the means
and sums are numpy's pairwise summation (:mod:`thermaltrack.estimation.numpy_twins`). The
rules are those of :func:`.tracking._cut_records` (thesis 4.1: no full circle, no
observable centre). tests/test_track_kernels.py compares both on the synthetic archive and
the shared flights, record by record.
"""
from __future__ import annotations

import numpy as np

try:
    import numba as _numba

    NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without the 'fast' extra
    _numba = None
    NUMBA_AVAILABLE = False

from ..estimation.numpy_twins import add_reduce
from ..estimation.offline_passes import _median_of

__all__ = ["NUMBA_AVAILABLE", "record_spans", "recorded_steps", "turns", "circle_radius"]


def _jit(f):
    if _numba is None:  # pragma: no cover
        return f
    return _numba.njit(cache=True, nogil=True, error_model="numpy")(f)   # IEEE division, as numpy: no raise


#: the entries Python calls, built ahead of time for the map's workers (estimation/kernel_aot.py):
#: name -> numba signature, arrays C-contiguous as the JIT types the pipeline's; change it with the kernel
AOT_SIGNATURES = {
    "record_spans": "Tuple((i8[::1], i8[::1], f8[::1], f8[::1], f8[::1], f8[::1], b1[::1], i8))(f8[::1], f8[::1], f8[::1], "
                    "f8[::1], f8[:,::1], b1[::1], f8[::1], f8[::1], f8, f8, f8, f8, f8)",
    "recorded_steps": "Tuple((i8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], b1[::1], f8[::1], f8[::1], "
                      "b1[::1], f8[:,::1], f8[::1], f8[::1]))(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], "
                      "f8[::1], b1, f8, f8, f8)",
    "turns": "f8[::1](f8[::1])",
    "circle_radius": "f8(f8[::1], f8[::1], i8[::1], i8[::1])",
    "climb_matches": "UniTuple(f8[::1], 2)(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])",
}


@_jit
def _is_thermal(t, z, alt, dpsi, a, b, min_duration_s, min_strength_mps, min_turn_rad):
    """Whether steps ``a..b`` are a thermal by :func:`.tracking._cut_records`' rules (three steps
    or more lasting ``min_duration_s``, a height gain, the mean energy rate, a full turn net),
    and its gain and mean energy rate (np.mean's pairwise sum)."""
    if b - a < 2 or t[b] - t[a] < min_duration_s:
        return False, 0.0, 0.0
    g = alt[b] - alt[a]
    if not g > 0:
        return False, 0.0, 0.0
    mw = add_reduce(z, a, b - a + 1) / (b - a + 1)
    if mw < min_strength_mps or abs(add_reduce(dpsi, a + 1, b - a)) < min_turn_rad:
        return False, 0.0, 0.0
    return True, g, mw


@_jit
def _min_max(x, a, b):
    """``np.min`` and ``np.max`` of ``x[a:b + 1]`` (NaN if one is NaN)."""
    lo = hi = x[a]
    for j in range(a, b + 1):
        v = x[j]
        if v != v:
            return np.nan, np.nan
        if v < lo:
            lo = v
        elif v > hi:
            hi = v
    return lo, hi


@_jit
def record_spans(t, z, e, n, state, reset, alt, dpsi, near_distance_m, max_gap_s, min_duration_s, min_strength_mps,
                 min_turn_rad):
    """The thermal spans of a filter run of ``m`` steps.

    ``t, z, e, n [m]``: the steps' times, energy rates and aircraft positions (ENU [m]);
    ``state [m, 4]`` the reported W, R, east, north; ``reset [m]`` the soft resets;
    ``alt [m]`` the record altitude at each step; ``dpsi [m]`` the ground track's turn into
    each step (0 at the first two, ``_cut_records``' ``dpsi``). A step is near when the
    aircraft is within ``max(2 R, near_distance_m)`` of the centre; the runs of near steps,
    cut at soft resets and gaps over ``max_gap_s``, that last ``min_duration_s``, gain
    height, have a mean energy rate of ``min_strength_mps`` or more and turn by
    ``min_turn_rad`` net are thermals. Returns ``(first, last, gain, mean_w, base, top,
    in_thermal, count)``: the first ``count`` entries of the arrays are the thermals.
    """
    m = t.size
    first = np.empty(m, np.int64)
    last = np.empty(m, np.int64)
    gain = np.empty(m)
    mean_w = np.empty(m)
    base = np.empty(m)
    top = np.empty(m)
    in_thermal = np.zeros(m, np.bool_)
    count = 0
    piece = 0          # soft resets so far (np.cumsum of the flags)
    run_a = -1         # the open run's first step, its last, and its piece
    run_b = -1
    run_piece = -1
    k = 0
    while k <= m:
        close = k == m
        near = False
        if not close:
            if reset[k]:
                piece += 1
            lim = 2.0 * state[k, 1]
            if lim != lim:
                lim_ok = False          # np.maximum(NaN, .) is NaN: never near
            else:
                lim_ok = True
                if lim < near_distance_m:
                    lim = near_distance_m
            dx = e[k] - state[k, 2]
            dy = n[k] - state[k, 3]
            near = lim_ok and np.hypot(dx, dy) <= lim
            if near and run_a >= 0 and (piece != run_piece or t[k] - t[run_b] > max_gap_s):
                close = True
        if close and run_a >= 0:
            a, b = run_a, run_b
            ok, g, mw = _is_thermal(t, z, alt, dpsi, a, b, min_duration_s, min_strength_mps, min_turn_rad)
            if ok:
                in_thermal[a:b + 1] = True
                first[count], last[count], gain[count], mean_w[count] = a, b, g, mw
                base[count], top[count] = _min_max(alt, a, b)
                count += 1
            run_a = -1
        if k < m and near:
            if run_a < 0:
                run_a = k
                run_piece = piece
            run_b = k
        k += 1
    return first, last, gain, mean_w, base, top, in_thermal, count


@_jit
def recorded_steps(t_all, e_all, n_all, w_all, alt_all, de_all, dn_all, windy, max_w_hat_mps, max_position_m,
                   max_dt_s):
    """The filter steps of a recorded flight, as :func:`.tracking.track_flight`'s reference
    makes them (``_step_wind``, ``ThermalTracker._recorded_steps`` and ``run``, the filter's
    ``gate_inputs``; ``gap_reset_s`` infinite, ``nominal_dt_s`` 1 s, as track_flight's tracker).

    ``t_all, e_all, n_all, w_all, alt_all [n]``: the telemetry's times, ENU position, energy
    rate and record altitude; ``de_all, dn_all [n]`` the wind series' displacement (read only
    with ``windy``). A step is a sample with a finite energy rate and position. Returns
    ``(idx, t, e, n, z, alt, dt, gap, we, wn, known, g [4, m], d_east, d_north)``: the
    steps' samples and values, their lengths (a gap, the first step or time not increasing,
    takes the next step's length, else 1 s), the drift each step is given (0 at a gap or
    where the wind is not finite) and whether it was known, the gated inputs
    ``e, n, z, dt`` in ``g`` (outside the physical bounds NaN; dt capped), and the ground
    track's steps (NaN at the first).
    """
    size = t_all.size
    idx = np.empty(size, np.int64)
    m = 0
    for i in range(size):
        if np.isfinite(w_all[i]) and np.isfinite(e_all[i]) and np.isfinite(n_all[i]):
            idx[m] = i
            m += 1
    idx = idx[:m]
    t = np.empty(m)
    e = np.empty(m)
    n = np.empty(m)
    z = np.empty(m)
    alt = np.empty(m)
    for j in range(m):
        i = idx[j]
        t[j], e[j], n[j], z[j], alt[j] = t_all[i], e_all[i], n_all[i], w_all[i], alt_all[i]
    raw = np.empty(m)
    if m >= 2:
        raw[0] = t[0] - (t[0] - (t[1] - t[0]))   # np.diff(t, prepend=t[0] - (t[1] - t[0]))
    elif m == 1:
        raw[0] = np.nan
    for j in range(1, m):
        raw[j] = t[j] - t[j - 1]
    dt = np.empty(m)
    gap = np.empty(m, np.bool_)
    for j in range(m):
        gap[j] = not (raw[j] > 0.0) or j == 0
        if gap[j]:
            nxt = raw[j + 1] if j + 1 < m else 1.0
            dt[j] = nxt if nxt > 0.0 else 1.0
        else:
            dt[j] = raw[j]
    we = np.zeros(m)
    wn = np.zeros(m)
    known = np.ones(m, np.bool_)
    if windy:
        for j in range(m):
            if j == 0:
                ae = an = 0.0
            else:
                ae = (de_all[idx[j]] - de_all[idx[j - 1]]) / (t[j] - t[j - 1])
                an = (dn_all[idx[j]] - dn_all[idx[j - 1]]) / (t[j] - t[j - 1])
            known[j] = np.isfinite(ae) and np.isfinite(an)
            if known[j] and not gap[j]:
                we[j] = ae
                wn[j] = an
    g = np.empty((4, m))
    for j in range(m):
        if abs(z[j]) > max_w_hat_mps or abs(e[j]) > max_position_m or abs(n[j]) > max_position_m:
            g[0, j] = g[1, j] = g[2, j] = np.nan
        else:
            g[0, j], g[1, j], g[2, j] = e[j], n[j], z[j]
        g[3, j] = dt[j] if not (dt[j] > max_dt_s) else max_dt_s
    d_east = np.empty(m)
    d_north = np.empty(m)
    if m:
        d_east[0] = d_north[0] = np.nan
    for j in range(1, m):
        d_east[j] = e[j] - e[j - 1]
        d_north[j] = n[j] - n[j - 1]
    return idx, t, e, n, z, alt, dt, gap, we, wn, known, g, d_east, d_north


@_jit
def turns(heading):
    """``np.nan_to_num((np.diff(heading, prepend=np.nan) + pi) % (2 pi) - pi)``: the turn into
    each step [rad] (numba's float remainder is numpy's, fmod then the divisor's sign)."""
    m = heading.size
    out = np.empty(m)
    pi = np.pi
    two_pi = 2.0 * np.pi
    for j in range(m):
        if j == 0:
            out[j] = 0.0
            continue
        v = (heading[j] - heading[j - 1] + pi) % two_pi - pi
        out[j] = 0.0 if v != v else v
    return out


@_jit
def circle_radius(ea, na, starts, ends):
    """:func:`.tracking.circle_radius_m`'s loop: per circling segment ``starts[k]..ends[k]``
    (those of 4 fixes or more) the median distance of the air-frame positions ``ea, na`` from
    their mean, and the median of those; NaN without one (np.mean's pairwise sum, np.median's
    middle values and NaN rule)."""
    radii = np.empty(starts.size)
    nr = 0
    scratch = np.empty(ea.size)
    for k in range(starts.size):
        a, b = starts[k], ends[k]
        if b - a < 3:
            continue
        m = b + 1 - a
        me = add_reduce(ea, a, m) / m
        mn = add_reduce(na, a, m) / m
        for j in range(m):
            scratch[j] = np.hypot(ea[a + j] - me, na[a + j] - mn)
        radii[nr] = _median_of(scratch, m)
        nr += 1
    if nr == 0:
        return np.nan
    return _median_of(radii, nr)


@_jit
def climb_matches(t, east_m, north_m, c_start, c_end, c_east, c_north, r_start, r_end):
    """:func:`.tracking.match_climbs`' loops for a time-ordered run (``t`` non-decreasing, every
    time finite): per climb, the time the records cover of it and the distance from where the
    aircraft circled to the nearest overlapping record's mean centre over the overlap (steps
    ``searchsorted(t, lo, "left")`` to ``searchsorted(t, hi, "right")``, np.mean's pairwise
    sum; Python's ``max``/``min`` of the bounds). Returns ``(covered_s, best_m)``."""
    nc = c_start.size
    covered = np.zeros(nc)
    best = np.full(nc, np.inf)
    for i in range(nc):
        cov = 0.0
        b = np.inf
        for k in range(r_start.size):
            lo = r_start[k] if r_start[k] > c_start[i] else c_start[i]
            hi = r_end[k] if r_end[k] < c_end[i] else c_end[i]
            if hi <= lo:
                continue
            cov += hi - lo
            a = np.searchsorted(t, lo, "left")
            z = np.searchsorted(t, hi, "right")
            if z > a:
                d = np.hypot(add_reduce(east_m, a, z - a) / (z - a) - c_east[i],
                             add_reduce(north_m, a, z - a) / (z - a) - c_north[i])
                if d < b:
                    b = d
        covered[i] = cov
        best[i] = b
    return covered, best
