"""Wind for recorded flights: from the drift of circling flight, or from the log.

Circling drift (what glide computers such as XCSoar's circling wind do): while the
aircraft circles at a steady airspeed ``V``, its ground velocity is ``v_g = v_air + w``
with ``v_air`` of constant length turning round; the ground-velocity points lie on a
circle whose centre is the wind ``w`` and whose radius is ``V``. We fit that circle
(algebraic least squares, Kasa) to one full turn at a time.

The ground velocities come from positions: the chord velocity ``(p_{k+1} - p_k) / dt``
between fixes. A chord of a turn at rate ``omega`` is shorter than the arc, so the
rotating part shrinks by ``s = sin(omega dt / 2) / (omega dt / 2)`` (0.84 for an 8 s
logger in a 25 s circle) while the constant wind part does not: the fitted centre is
unbiased and the fitted radius is divided by ``s`` to give the airspeed.

A fit is kept when the turn covers at least 300 deg of heading, the airspeed is
between 3 and 90 m/s, and the rms residual is below 25 % of the airspeed; the wind at
any time is interpolated linearly between the kept fits (held constant before the first
and after the last). Without any kept fit the wind is zero and a note says so.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .circling import CirclingSegment
from .flight import LoggedWind

__all__ = ["WindFit", "WindSeries", "fit_velocity_circle", "circling_wind", "wind_from_log", "chord_velocities"]


@dataclass(frozen=True)
class WindFit:
    """One circle fit: wind (the air's velocity over the ground) and airspeed."""

    time_s: float
    east_mps: float
    north_mps: float
    airspeed_mps: float
    residual_mps: float


@dataclass(frozen=True, eq=False)
class WindSeries:
    """Wind as a function of time: samples ``time_s`` -> (east, north) [m/s], linear in between."""

    time_s: np.ndarray
    east_mps: np.ndarray
    north_mps: np.ndarray
    origin: str

    @classmethod
    def zero(cls, origin: str = "none (assumed calm)") -> WindSeries:
        return cls(np.array([0.0]), np.array([0.0]), np.array([0.0]), origin)

    def at(self, time_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Wind (east, north) [m/s] at the given times."""
        t = np.asarray(time_s, float)
        return (np.interp(t, self.time_s, self.east_mps), np.interp(t, self.time_s, self.north_mps))

    def displacement(self, time_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Air-mass displacement since ``time_s[0]``: the integral of the wind [m] (trapezoids).

        ``p_air = p_ground - displacement`` is the aircraft's position in a frame that
        drifts with the air, where a thermal carried by the wind stands still.
        """
        t = np.asarray(time_s, float)
        we, wn = self.at(t)
        dt = np.diff(t)
        de = np.concatenate([[0.0], np.cumsum(0.5 * (we[1:] + we[:-1]) * dt)])
        dn = np.concatenate([[0.0], np.cumsum(0.5 * (wn[1:] + wn[:-1]) * dt)])
        return de, dn

    @property
    def is_calm_assumption(self) -> bool:
        return self.origin.startswith("none")

    def median_speed_mps(self) -> float:
        return float(np.median(np.hypot(self.east_mps, self.north_mps)))


def chord_velocities(time_s: npt.ArrayLike, east_m: npt.ArrayLike, north_m: npt.ArrayLike) -> tuple[np.ndarray, ...]:
    """Chord velocities between consecutive fixes: (t_mid, v_east, v_north, dt) [s, m/s, m/s, s]."""
    t = np.asarray(time_s, float)
    e = np.asarray(east_m, float)
    n = np.asarray(north_m, float)
    dt = np.diff(t)
    return 0.5 * (t[1:] + t[:-1]), np.diff(e) / dt, np.diff(n) / dt, dt


def fit_velocity_circle(v_east: npt.ArrayLike, v_north: npt.ArrayLike) -> tuple[float, float, float, float]:
    """Least-squares circle (Kasa) through velocity points: (centre_e, centre_n, radius, rms residual)."""
    x = np.asarray(v_east, float)
    y = np.asarray(v_north, float)
    if x.size < 3:
        return (np.nan,) * 4  # type: ignore[return-value]
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + cx * cx + cy * cy
    if not r2 > 0:
        return (np.nan,) * 4  # type: ignore[return-value]
    r = float(np.sqrt(r2))
    res = float(np.sqrt(np.mean((np.hypot(x - cx, y - cy) - r) ** 2)))
    return float(cx), float(cy), r, res


def circling_wind(time_s: npt.ArrayLike, east_m: npt.ArrayLike, north_m: npt.ArrayLike,
                  segments: list[CirclingSegment], *, min_coverage_deg: float = 300.0) -> tuple[WindSeries, list[WindFit]]:
    """Wind from circling drift: one circle fit per full turn of each circling segment."""
    t = np.asarray(time_s, float)
    tm, ve, vn, dt = chord_velocities(t, east_m, north_m)
    fits: list[WindFit] = []
    for seg in segments:
        legs = np.arange(seg.start, seg.end)          # chord k joins fix k and k+1
        if legs.size < 4:
            continue
        heading = np.unwrap(np.arctan2(ve[legs], vn[legs]))
        k0 = 0
        while k0 < legs.size - 3:
            turned = np.abs(heading[k0:] - heading[k0])
            full = np.flatnonzero(turned >= np.radians(360.0))
            if full.size == 0:
                break
            k1 = k0 + int(full[0])
            sel = legs[k0:k1 + 1]
            if np.degrees(abs(heading[k1] - heading[k0])) >= min_coverage_deg and sel.size >= 4:
                cx, cy, r, res = fit_velocity_circle(ve[sel], vn[sel])
                span = t[seg.start + k1 + 1] - t[seg.start + k0]
                omega = abs(heading[k1] - heading[k0]) / max(tm[sel[-1]] - tm[sel[0]], 1e-9)
                half = 0.5 * omega * float(np.median(dt[sel]))
                shrink = np.sin(half) / half if half > 1e-6 else 1.0
                v_air = r / shrink if shrink > 0.2 else np.nan
                if np.isfinite(v_air) and 3.0 <= v_air <= 90.0 and res <= 0.25 * v_air and span > 0:
                    fits.append(WindFit(float(np.mean(tm[sel])), cx, cy, float(v_air), res))
            k0 = k1
    if not fits:
        return WindSeries.zero(), []
    order = np.argsort([f.time_s for f in fits])
    fits = [fits[i] for i in order]
    # robust against a bad turn: each fit replaced by the median of itself and its neighbours
    e = np.array([f.east_mps for f in fits])
    n = np.array([f.north_mps for f in fits])
    if len(fits) >= 3:
        e = np.array([np.median(e[max(i - 1, 0):i + 2]) for i in range(e.size)])
        n = np.array([np.median(n[max(i - 1, 0):i + 2]) for i in range(n.size)])
    ts = np.array([f.time_s for f in fits])
    keep = np.concatenate([[True], np.diff(ts) > 0])
    return WindSeries(ts[keep], e[keep], n[keep], origin=f"circling drift ({len(fits)} turns)"), fits


def wind_from_log(logged: LoggedWind) -> WindSeries:
    """A :class:`WindSeries` from wind the logger wrote (K records, MAVLink WIND)."""
    return WindSeries(np.asarray(logged.time_s, float), np.asarray(logged.east_mps, float),
                      np.asarray(logged.north_mps, float), origin=logged.origin)
