"""A plain circling detector (the rule igc_lib uses), the yardstick for thermal records.

The bearing of the ground track between consecutive fixes; its rate of change at fix
``k`` is taken against the latest fix at least ``min_bearing_dt_s`` (5 s) earlier, so
1 s loggers and 8 s loggers see the same smoothing. A fix is *circling* when that rate
exceeds ``min_rate_deg_s`` (6 deg/s) in magnitude; a run of circling fixes lasting at
least ``min_duration_s`` (60 s) is a circling segment; its mean climb is height gained
over its duration. Fixes slower than ``min_ground_speed_mps`` have no meaningful bearing
and count as not circling (on the ground, or hovering into a strong wind).

This is deliberately the simple rule (igc_lib adds a Viterbi smoother); it is the
independent reference the tracker's thermals are compared against (docs/flights.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import ConfigurationError

__all__ = ["CirclingSegment", "bearing_rate_deg_s", "detect_circling"]


@dataclass(frozen=True)
class CirclingSegment:
    """One circling segment: fix indices ``[start, end]`` (inclusive) and its numbers."""

    start: int
    end: int
    start_s: float
    end_s: float
    mean_climb_mps: float  #: (alt[end] - alt[start]) / duration
    height_gain_m: float
    east_m: float  #: mean aircraft position over the segment (local ENU) [m]
    north_m: float
    turn_direction: int  #: +1 right (clockwise seen from above), -1 left

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def bearing_rate_deg_s(time_s: npt.ArrayLike, east_m: npt.ArrayLike, north_m: npt.ArrayLike, *,
                       min_bearing_dt_s: float = 5.0, min_ground_speed_mps: float = 2.0) -> np.ndarray:
    """Bearing-change rate [deg/s] at each fix (positive = turning right); NaN where undefined."""
    t = np.asarray(time_s, float)
    e = np.asarray(east_m, float)
    n = np.asarray(north_m, float)
    if t.size < 3:
        return np.full(t.size, np.nan)
    de, dn, dt = np.diff(e), np.diff(n), np.diff(t)
    speed = np.hypot(de, dn) / dt
    bearing = np.degrees(np.arctan2(de, dn))                  # of the leg ending at fix k+1
    bearing = np.where(speed >= min_ground_speed_mps, bearing, np.nan)
    t_leg = t[1:]
    # for each leg, the latest leg at least min_bearing_dt_s earlier
    j = np.searchsorted(t_leg, t_leg - min_bearing_dt_s, side="right") - 1
    valid = j >= 0
    jj = np.maximum(j, 0)
    d = (bearing - bearing[jj] + 180.0) % 360.0 - 180.0
    rate = np.where(valid, d / np.where(valid, t_leg - t_leg[jj], 1.0), np.nan)
    return np.concatenate([[np.nan], rate])


def detect_circling(time_s: npt.ArrayLike, east_m: npt.ArrayLike, north_m: npt.ArrayLike, alt_m: npt.ArrayLike, *,
                    min_rate_deg_s: float = 6.0, min_duration_s: float = 60.0, min_bearing_dt_s: float = 5.0,
                    min_ground_speed_mps: float = 2.0, backend: str = "numpy") -> list[CirclingSegment]:
    """Circling segments: |bearing rate| > ``min_rate_deg_s`` held for ``min_duration_s``.

    ``backend``: ``"numpy"`` (the loop below) or ``"compiled"`` (the bearing rate and the loop
    over runs as numba passes, :func:`.front_kernels.bearing_rate` and
    :func:`.front_kernels.circling_runs`, for increasing times: the same segments, bit for
    bit; numpy when numba is missing).
    """
    if backend not in ("numpy", "compiled"):
        raise ConfigurationError(f"backend must be numpy or compiled, got {backend!r}")
    t = np.asarray(time_s, float)
    e = np.asarray(east_m, float)
    n = np.asarray(north_m, float)
    h = np.asarray(alt_m, float)
    fk = None
    if backend == "compiled":
        from ..estimation.kernel_aot import compiled

        fk = compiled("thermaltrack.flightlog.front_kernels")   # built ahead of time, else the JIT's

        fk = fk if fk.NUMBA_AVAILABLE else None
    if fk is None:
        rate = bearing_rate_deg_s(t, e, n, min_bearing_dt_s=min_bearing_dt_s, min_ground_speed_mps=min_ground_speed_mps)
    else:   # the bearings' arctan2 numpy's (libm's may differ in the last bit), the rest compiled
        course = np.arctan2(e[1:] - e[:-1], n[1:] - n[:-1]) if t.size >= 3 else np.zeros(0)   # np.diff's arithmetic
        rate = fk.bearing_rate(t, e, n, course, float(min_bearing_dt_s), float(min_ground_speed_mps))
    with np.errstate(invalid="ignore"):
        circ = np.abs(rate) > min_rate_deg_s
    if fk is not None:
        runs = fk.circling_runs(t, e, n, h, rate, circ, float(min_duration_s))
        return [CirclingSegment(a0, b, float(t[a0]), float(t[b]), g / d, g, me, mn, sg)
                for a0, b, d, g, me, mn, sg in zip(*(c.tolist() for c in runs))]
    out: list[CirclingSegment] = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], circ.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2] - 1):
        # the rate at fix a was measured over the leg into a: the turn began a fix earlier
        a0 = max(a - 1, 0)
        if t[b] - t[a0] < min_duration_s:
            continue
        dur = t[b] - t[a0]
        gain = h[b] - h[a0]
        out.append(CirclingSegment(int(a0), int(b), float(t[a0]), float(t[b]), float(gain / dur), float(gain),
                                   float(np.mean(e[a0:b + 1])), float(np.mean(n[a0:b + 1])),
                                   int(np.sign(np.nanmean(rate[a:b + 1])))))
    return out
