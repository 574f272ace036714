"""Wind from the aircraft's own motion: the one place for wind estimators.

A wind here is the air mass's horizontal velocity over the ground, (east, north) [m/s]
(ENU; the direction it blows *to*). Two estimators, each streaming
(``update(sample: TelemetrySample) -> WindEstimate``) and in array form over a
:class:`~thermaltrack.telemetry.Telemetry` (``run(tel) -> WindEstimateSeries``):

:class:`WindTriangleEstimator` -- what an autopilot does (ArduPilot's AHRS wind, the
Piccolo's): the wind triangle ``w = v_ground - v_air`` with ``v_ground`` the GPS velocity
and ``v_air = TAS cos(pitch) (sin yaw, cos yaw)`` (no sideslip, pitch taken as the air-path
angle: the error is ``1 - cos(alpha)``, 0.4 % of TAS at 5 deg), smoothed by a Kalman filter
on a random-walk wind (one scalar variance for both axes). With the default noise
(measurement 0.5 m/s per axis, random walk 0.05 m/s per sqrt(s)) at 1 Hz the steady gain is
0.095: the lag (mean delay of the exponential filter) is about 9.5 s and the steady 1-sigma
error from white measurement noise 0.15 m/s per axis; :meth:`WindTriangleConfig.steady_state`
gives the numbers for any rate. The estimate's ``std_mps`` is the filter's sigma.

:class:`CirclingWindEstimator` -- what glide computers do without an airspeed sensor
(XCSoar's circling wind): while the aircraft circles at a steady airspeed ``V`` its ground
velocity ``v_g = v_air + w`` runs round a circle of radius ``V`` about the wind ``w``. Once
the ground course has turned a full circle the ground-velocity points of that turn are
fitted with a circle (algebraic least squares, Kasa: :func:`fit_velocity_circle`); a fit is
kept when the airspeed (the radius) is between 3 and 90 m/s and the rms residual is below 25 %
of it, and the estimate is the per-axis median of the last three kept fits. Its ``std_mps``
is ``sqrt(2 res^2 / n + s^2)`` (the centre's sampling error from the fit's residual over its
``n`` points, plus the spread ``s`` of the kept fits). Ground velocities come from the GPS
velocity, or, where a sample has none, from the chord between fixes (:func:`chord_velocities`;
the chord of a turn is shorter than the arc, which shrinks the radius, not the centre).

Bad input never propagates: a sample with a non-finite value the estimator needs, a
non-increasing time, or a wind beyond :data:`thermaltrack.constants.MAX_WIND_MPS` is skipped
(the estimate is unchanged), counted in ``skipped`` by reason, and the returned estimate
says why in ``reason``.

:class:`ThermalDriftEstimator` -- ours, the tracker's ``"estimated"`` wind source: the
thermal's drift, which is what the filter's predict step needs (eq. 3.30 with the centre
moving with the air mass). It starts from the aircraft's own wind triangle (above; in
straight flight, before any circle, from the third sample) and, while the aircraft orbits a
thermal the filter tracks, takes the drift the thermal itself shows: the least-squares slope
of the filter's centre estimate over the last ``window_s`` (after ``settle_s`` of tracking, so
the first convergence is not read as drift), shrunk towards the triangle where the
difference is at the level of the slope's own noise. Why both: the triangle is the wind *at the
aircraft*; under shear the column drifts with the wind of its own layer and leans with height
(:mod:`thermaltrack.models.wind`), so at the aircraft's height the thermal moves at
``wind(h_ref) + lean'(h) dh/dt``, not at ``wind(h)``; the slope measures that motion
directly. A slope further than ``max_correction_mps`` from the triangle is refused (a lost
or jumping estimate is not drift). Without airspeed and attitude (an IGC flight) the prior is
the circling fit (:class:`CirclingWindEstimator`). The tracker feeds it the filter's centre
after every step (:meth:`ThermalDriftEstimator.observe_thermal`).

The array form of the recorded-flight circle fit, :func:`circling_wind` (one fit per full
turn of given circling segments, then a median of neighbours), lives here too;
:mod:`thermaltrack.flightlog.wind` uses it.

Why this module is long: it is the one place for wind estimators, and the three build on
each other (the thermal-drift estimator starts from the wind triangle, or without airspeed
from the circling fit, and shares their estimate and skip records); split, each part would
import the others' internals.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
import numpy.typing as npt

from ..config_meta import check_ranges, param
from ..constants import MAX_WIND_MPS
from ..errors import ConfigurationError
from ..telemetry import Telemetry, TelemetrySample

__all__ = [
    "WindEstimate", "WindEstimateSeries", "WindTriangleConfig", "WindTriangleEstimator",
    "CirclingWindConfig", "CirclingWindEstimator", "ThermalDriftConfig", "ThermalDriftEstimator",
    "WindFit", "WindSeries", "fit_velocity_circle", "circling_wind", "chord_velocities",
]


@dataclass(frozen=True)
class WindEstimate:
    """A wind estimate (floats for one aircraft, ``[M]`` arrays for a batch).

    east_mps, north_mps : the wind (the air's velocity over the ground), ENU [m/s]; NaN
        before the estimator has any
    std_mps : its 1-sigma error per axis [m/s] (``inf`` before any estimate)
    valid : whether the estimate may be used (converged, not stale)
    source : the estimator's name (``"wind triangle"``, ``"circling"``)
    time_s : the sample's time [s]
    reason : why this sample was not used ("" when it was; e.g. ``"absurd wind"``)
    """

    east_mps: float | np.ndarray
    north_mps: float | np.ndarray
    std_mps: float | np.ndarray
    valid: bool | np.ndarray
    source: str
    time_s: float | np.ndarray = math.nan
    reason: str | np.ndarray = ""


@dataclass(frozen=True, eq=False)
class WindEstimateSeries:
    """The estimates of one estimator over a whole :class:`~thermaltrack.telemetry.Telemetry` (arrays ``[n]``)."""

    time_s: np.ndarray
    east_mps: np.ndarray
    north_mps: np.ndarray
    std_mps: np.ndarray
    valid: np.ndarray
    reason: tuple[str, ...]
    source: str

    @property
    def n_skipped(self) -> int:
        return sum(1 for r in self.reason if r)

    def skipped(self) -> Counter:
        return Counter(r for r in self.reason if r)

    def wind_series(self) -> "WindSeries":
        """The valid estimates as a :class:`WindSeries` (zero, "none ...", when there are none)."""
        ok = np.asarray(self.valid, bool) & np.isfinite(self.east_mps) & np.isfinite(self.north_mps)
        if not ok.any():
            return WindSeries.zero(f"none ({self.source}: no valid estimate)")
        return WindSeries(self.time_s[ok], self.east_mps[ok], self.north_mps[ok], origin=f"{self.source} estimate")


def _skip_reason_wind(we: float, wn: float) -> str:
    if not (math.isfinite(we) and math.isfinite(wn)):
        return "non-finite wind"
    if math.hypot(we, wn) > MAX_WIND_MPS:
        return f"absurd wind (> {MAX_WIND_MPS:g} m/s)"
    return ""


# --------------------------------------------------------------------------------------
# wind triangle (airspeed + attitude + GPS velocity), a small Kalman filter
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WindTriangleConfig:
    """Noise model of :class:`WindTriangleEstimator` (a Kalman filter on the wind, per axis)."""

    measurement_sigma_mps: float = param(
        0.5, "1-sigma error of one raw triangle per axis (GPS velocity, TAS and heading errors together, "
        "plus unmodelled sideslip)", units="m/s", lo=0.0, lo_open=True)
    process_sigma_mps_per_sqrt_s: float = param(
        0.05, "random-walk rate of the true wind: larger follows changes faster and averages noise less",
        units="m/s/sqrt(s)", lo=0.0, lo_open=True)
    valid_sigma_mps: float = param(0.3, "the estimate is valid once its 1-sigma is at most this", units="m/s",
                                   lo=0.0, lo_open=True)
    max_gap_s: float = param(30.0, "a gap longer than this between used samples restarts the filter", units="s",
                             lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_ranges(self)  # each field's own range, from its metadata (docs/parameters.md)

    def steady_state(self, dt_s: float) -> dict:
        """Steady gain, 1-sigma error [m/s] and lag [s] at the sample interval ``dt_s`` [s]."""
        q = self.process_sigma_mps_per_sqrt_s**2 * dt_s
        r = self.measurement_sigma_mps**2
        p_prior = 0.5 * (q + math.sqrt(q * q + 4.0 * q * r))
        k = p_prior / (p_prior + r)
        return {"gain": k, "sigma_mps": math.sqrt((1.0 - k) * p_prior), "lag_s": (1.0 - k) / k * dt_s}


class WindTriangleEstimator:
    """Streaming wind from the wind triangle for ``batch`` aircraft (module docstring).

    ``update(sample)`` for one aircraft; ``update_arrays(...)`` for a batch (the simulator);
    ``run(tel)`` over a whole record.
    """

    source = "wind triangle"

    def __init__(self, config: WindTriangleConfig = WindTriangleConfig(), batch: int = 1):
        if not (int(batch) == batch and batch >= 1):
            raise ConfigurationError(f"WindTriangleEstimator: batch must be a positive integer, got {batch!r}")
        self.config = config
        self.batch = int(batch)
        self.reset()

    def reset(self) -> None:
        m = self.batch
        self._w = np.full((m, 2), np.nan)
        self._p = np.full(m, np.inf)
        self._t = np.full(m, np.nan)
        #: samples not used, by reason
        self.skipped: Counter[str] = Counter()

    def update_arrays(self, time_s: npt.ArrayLike, vel_ned_mps: npt.ArrayLike, airspeed_mps: npt.ArrayLike,
                      euler_rad: npt.ArrayLike) -> WindEstimate:
        """One sample per aircraft: ``time_s [M]``, ``vel_ned_mps [M, 3]``, ``airspeed_mps [M]``,
        ``euler_rad [M, 3]`` (roll, pitch, yaw). Returns a :class:`WindEstimate` of ``[M]`` arrays."""
        m, c = self.batch, self.config
        t = np.broadcast_to(np.asarray(time_s, float), (m,))
        v = np.asarray(vel_ned_mps, float).reshape(m, 3)
        tas = np.broadcast_to(np.asarray(airspeed_mps, float), (m,))
        eul = np.asarray(euler_rad, float).reshape(m, 3)
        vh_air = tas * np.cos(eul[:, 1])
        with np.errstate(invalid="ignore"):
            we = v[:, 1] - vh_air * np.sin(eul[:, 2])
            wn = v[:, 0] - vh_air * np.cos(eul[:, 2])
        reason = np.full(m, "", dtype=object)
        finite_in = np.isfinite(t) & np.isfinite(v[:, :2]).all(axis=1) & np.isfinite(tas) & np.isfinite(eul[:, 1:]).all(axis=1)
        reason[~finite_in] = "non-finite input"
        with np.errstate(invalid="ignore"):
            absurd = finite_in & (np.hypot(we, wn) > MAX_WIND_MPS)
            backwards = finite_in & ~absurd & (t <= self._t)
        reason[absurd] = f"absurd wind (> {MAX_WIND_MPS:g} m/s)"
        reason[backwards] = "time not increasing"
        use = finite_in & ~absurd & ~backwards
        dt = t - self._t
        fresh = use & ~(np.isfinite(self._p) & (dt <= c.max_gap_s))
        r = c.measurement_sigma_mps**2
        z = np.column_stack([we, wn])
        # start: the first raw triangle, with its own variance
        self._w[fresh] = z[fresh]
        self._p[fresh] = r
        # predict (random walk) and update, per aircraft, same scalar variance for both axes
        go = use & ~fresh
        if np.any(go):
            pp = self._p[go] + c.process_sigma_mps_per_sqrt_s**2 * dt[go]
            k = pp / (pp + r)
            self._w[go] = self._w[go] + k[:, None] * (z[go] - self._w[go])
            self._p[go] = (1.0 - k) * pp
        self._t = np.where(use, t, self._t)
        for rs in reason[~use]:
            self.skipped[rs] += 1
        std = np.sqrt(self._p)
        return WindEstimate(self._w[:, 0].copy(), self._w[:, 1].copy(), std, std <= c.valid_sigma_mps, self.source, t.copy(),
                            reason)

    def update(self, sample: TelemetrySample) -> WindEstimate:
        """One :class:`~thermaltrack.telemetry.TelemetrySample` (``batch=1``): a float estimate.

        A sample without airspeed or attitude is skipped (``reason`` says which).
        """
        if self.batch != 1:
            raise ConfigurationError("WindTriangleEstimator.update takes one sample: use update_arrays for a batch")
        if sample.airspeed_mps is None or sample.euler_rad is None:
            why = "no airspeed" if sample.airspeed_mps is None else "no attitude"
            self.skipped[why] += 1
            return self._single(sample.time_s, why)
        est = self.update_arrays([sample.time_s], [sample.vel_ned_mps], [sample.airspeed_mps], [sample.euler_rad])
        return _first(est)

    def _single(self, time_s: float, reason: str) -> WindEstimate:
        std = float(np.sqrt(self._p[0]))
        return WindEstimate(float(self._w[0, 0]), float(self._w[0, 1]), std, bool(std <= self.config.valid_sigma_mps),
                            self.source, float(time_s), reason)

    def run(self, tel: Telemetry) -> WindEstimateSeries:
        """A fresh estimator (this one's configuration) over every sample of ``tel``."""
        est = WindTriangleEstimator(self.config)
        n = len(tel.time_s)
        if tel.airspeed_mps is None or tel.euler_rad is None:
            why = "no airspeed" if tel.airspeed_mps is None else "no attitude"
            nan = np.full(n, np.nan)
            return WindEstimateSeries(np.asarray(tel.time_s, float), nan, nan.copy(), np.full(n, np.inf), np.zeros(n, bool),
                                      (why,) * n, self.source)
        out = [_first(est.update_arrays(tel.time_s[k:k + 1], tel.vel_ned_mps[k:k + 1], tel.airspeed_mps[k:k + 1],
                                        tel.euler_rad[k:k + 1])) for k in range(n)]
        return _series(out, self.source)


def _first(est: WindEstimate) -> WindEstimate:
    return WindEstimate(float(est.east_mps[0]), float(est.north_mps[0]), float(est.std_mps[0]), bool(est.valid[0]),
                        est.source, float(est.time_s[0]), str(est.reason[0]))


def _series(out: Sequence[WindEstimate], source: str) -> WindEstimateSeries:
    def col(name, dtype=float):
        return np.array([getattr(e, name) for e in out], dtype=dtype)
    return WindEstimateSeries(col("time_s"), col("east_mps"), col("north_mps"), col("std_mps"), col("valid", bool),
                              tuple(e.reason for e in out), source)


# --------------------------------------------------------------------------------------
# circling drift: ground-velocity circle fit (no airspeed needed)
# --------------------------------------------------------------------------------------
def chord_velocities(time_s: npt.ArrayLike, east_m: npt.ArrayLike, north_m: npt.ArrayLike) -> tuple[np.ndarray, ...]:
    """Chord velocities between consecutive fixes: (t_mid, v_east, v_north, dt) [s, m/s, m/s, s]."""
    t = np.asarray(time_s, float)
    e = np.asarray(east_m, float)
    n = np.asarray(north_m, float)
    dt = t[1:] - t[:-1]   # np.diff's arithmetic, without its wrapper (three calls a flight)
    return 0.5 * (t[1:] + t[:-1]), (e[1:] - e[:-1]) / dt, (n[1:] - n[:-1]) / dt, dt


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


def _chord_shrink(omega_radps: float, dt_s: float) -> float:
    """How much a chord of a turn at ``omega`` over ``dt`` shortens the arc: sin(x)/x, x = omega dt / 2."""
    half = 0.5 * omega_radps * dt_s
    return math.sin(half) / half if half > 1e-6 else 1.0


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

    def __post_init__(self) -> None:
        # read-only copies (a series is a few samples, one per turn): nothing can change a
        # series after it is made, so what displacement() remembers stays right
        for name in ("time_s", "east_mps", "north_mps"):
            col = np.array(getattr(self, name), dtype=float)
            col.setflags(write=False)
            object.__setattr__(self, name, col)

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
        memo = self.__dict__.get("_displacement_memo")
        if memo is not None and memo[0] is time_s:
            return memo[1], memo[2]
        t = np.asarray(time_s, float)
        if self.is_still() and t.size and np.isfinite(t).all() and np.all(np.diff(t) >= 0):
            # no wind at all (the calm assumption) over finite, increasing times: the
            # trapezoids below are +0.0 * dt, their sums +0.0 exactly
            de, dn = np.zeros(t.size), np.zeros(t.size)
        else:
            we, wn = self.at(t)
            dt = np.diff(t)
            de = np.concatenate([[0.0], np.cumsum(0.5 * (we[1:] + we[:-1]) * dt)])
            dn = np.concatenate([[0.0], np.cumsum(0.5 * (wn[1:] + wn[:-1]) * dt)])
        if (type(time_s) is np.ndarray and time_s.dtype == np.float64 and not time_s.flags.writeable
                and time_s.base is None):
            # the pipeline asks this for the flight's own (read-only) times three times (the
            # preset's radius, the filter, the trusted stage): computed once, kept with the very
            # array it was asked for (nothing can change either), handed out read-only
            de.setflags(write=False)
            dn.setflags(write=False)
            object.__setattr__(self, "_displacement_memo", (time_s, de, dn))
        return de, dn

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_displacement_memo", None)   # a cache, not the series
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__post_init__()   # read-only again (unpickled arrays are writable)

    def is_still(self) -> bool:
        """One sample of exactly +0.0 both ways (``zero()``): the wind is +0.0 at every time."""
        e, n = self.east_mps, self.north_mps
        return (e.size == 1 and n.size == 1 and e[0] == 0.0 and n[0] == 0.0
                and not np.signbit(e[0]) and not np.signbit(n[0]))

    @property
    def is_calm_assumption(self) -> bool:
        return self.origin.startswith("none")

    def median_speed_mps(self) -> float:
        return float(np.median(np.hypot(self.east_mps, self.north_mps)))


class _Segment(Protocol):
    start: int
    end: int


def circling_wind(time_s: npt.ArrayLike, east_m: npt.ArrayLike, north_m: npt.ArrayLike,
                  segments: Sequence[_Segment], *, min_coverage_deg: float = 300.0,
                  backend: str = "numpy", fits: bool = True) -> tuple[WindSeries, list[WindFit]]:
    """Wind from circling drift over a recorded track: one circle fit per full turn of each segment.

    ``segments`` are circling segments given by fix indices ``start, end`` (e.g.
    :class:`thermaltrack.flightlog.circling.CirclingSegment`). The ground velocities are chord
    velocities between fixes; the fitted radius is divided by the chord shrink (module
    docstring). Kept fits (300 deg of heading or more, 3-90 m/s, residual below 25 %) are
    each replaced by the median of itself and its neighbours; the wind at any time is
    interpolated linearly between them (held before the first and after the last). Without
    any kept fit the wind is zero and its origin says so.

    Whole-array (issue 15: an archive is millions of turns): the turns are found per segment,
    then every turn's Kasa fit is solved at once (:func:`_fit_circles`); the same fits as
    :func:`fit_velocity_circle` turn by turn to rounding (tests/test_wind.py: 1e-9 m/s).
    ``backend``: ``"numpy"`` (this module's turn search) or ``"compiled"`` (the search in one
    numba pass, :func:`thermaltrack.flightlog.front_kernels.full_turns`: the same turns, bit
    for bit; numpy when numba is missing); with it the kept turns and the series are a compiled
    pass too (:func:`~thermaltrack.flightlog.front_passes.kept_turns`, the same bits).
    ``fits=False``: the list of fits is left empty (the series is the same; ``analyse_flight``
    keeps only the series).
    """
    if backend not in ("numpy", "compiled"):
        raise ConfigurationError(f"backend must be numpy or compiled, got {backend!r}")
    t = np.asarray(time_s, float)
    tm, ve, vn, dt = chord_velocities(t, east_m, north_m)
    fk = _front_kernels() if backend == "compiled" else None
    if fk is None:
        turns = _full_turns(ve, vn, segments, min_coverage_deg)
        if not turns:
            return WindSeries.zero(), []
        first, last, swept = (np.array(c) for c in zip(*turns))   # chord indices of each turn (inclusive), heading swept
        n_pts = last - first + 1
        tid = np.repeat(np.arange(first.size), n_pts)
        legs = np.arange(tid.size) - np.repeat(np.cumsum(n_pts) - n_pts, n_pts) + first[tid]
        cx, cy, r, res = _fit_circles(ve[legs], vn[legs], tid, n_pts)
        dt_med = _group_median(dt[legs], tid, n_pts)
        t_fit = np.bincount(tid, tm[legs], minlength=first.size) / n_pts
    else:   # the turns and their fits compiled (the same bits): no per-turn index arrays
        first, last, swept = _full_turns_compiled(fk, ve, vn, segments, min_coverage_deg)
        if not first.size:
            return WindSeries.zero(), []
        cx, cy, r, res, dt_med, t_fit = fk.fit_turns(ve, vn, dt, tm, first, last)
        from ..estimation.kernel_aot import compiled

        fp = compiled("thermaltrack.flightlog.front_passes")   # built ahead of time, else the JIT's

        span, half = fp.turn_half(t, tm, first, last, swept, dt_med)
        with np.errstate(invalid="ignore", divide="ignore"):
            kept, v_kept, increasing, ts, e, n = fp.kept_turns(np.sin(half), half, r, res, span, t_fit, cx, cy)
        if not kept.size:
            return WindSeries.zero(), []
        if increasing:   # the rule: the turns come in time order (else numpy's sort below)
            out = [WindFit(*row) for row in zip(ts.tolist(), cx[kept].tolist(), cy[kept].tolist(), v_kept.tolist(),
                                                res[kept].tolist())] if fits else []
            return WindSeries(ts, e, n, origin=f"circling drift ({kept.size} turns)"), out
    span = t[last + 1] - t[first]
    omega = swept / np.maximum(tm[last] - tm[first], 1e-9)
    half = 0.5 * omega * dt_med
    with np.errstate(invalid="ignore", divide="ignore"):
        shrink = np.where(half > 1e-6, np.sin(half) / half, 1.0)
        v_air = np.where(shrink > 0.2, r / shrink, np.nan)
        ok = np.isfinite(v_air) & (v_air >= 3.0) & (v_air <= 90.0) & (res <= 0.25 * v_air) & (span > 0)
    kept = np.flatnonzero(ok)
    if not kept.size:
        return WindSeries.zero(), []
    ts, e, n = t_fit[kept], cx[kept], cy[kept]
    if not np.all(np.diff(ts) > 0):   # the turns come in time order: sorted already, as a rule
        order = np.argsort(ts)
        kept, ts, e, n = kept[order], ts[order], e[order], n[order]
    fit_list = [WindFit(*row) for row in zip(ts.tolist(), e.tolist(), n.tolist(), v_air[kept].tolist(),
                                             res[kept].tolist())]
    # robust against a bad turn: each fit replaced by the median of itself and its neighbours
    if len(fit_list) >= 3:
        e, n = _median_of_neighbours(e), _median_of_neighbours(n)
    keep = np.concatenate([[True], np.diff(ts) > 0])
    return (WindSeries(ts[keep], e[keep], n[keep], origin=f"circling drift ({len(fit_list)} turns)"),
            fit_list if fits else [])


def _full_turns(ve: np.ndarray, vn: np.ndarray, segments: Sequence[_Segment],
                min_coverage_deg: float) -> list[tuple[int, int, float]]:
    """(first chord, last chord, heading swept [rad]) of every full turn of the segments that
    sweeps ``min_coverage_deg`` with 4 chords or more; a turn ends where the ground course
    has turned 360 deg from its first chord, and the next starts there."""
    turns = []
    full_rad = np.radians(360.0)
    for seg in segments:
        if seg.end - seg.start < 4:
            continue
        heading = np.unwrap(np.arctan2(ve[seg.start:seg.end], vn[seg.start:seg.end]))
        k0 = 0
        while k0 < heading.size - 3:
            full = np.flatnonzero(np.abs(heading[k0:] - heading[k0]) >= full_rad)
            if full.size == 0:
                break
            k1 = k0 + int(full[0])
            swept = abs(heading[k1] - heading[k0])
            if np.degrees(swept) >= min_coverage_deg and k1 - k0 + 1 >= 4:
                turns.append((seg.start + k0, seg.start + k1, float(swept)))
            k0 = k1
    return turns


def _front_kernels():
    """:mod:`thermaltrack.flightlog.front_kernels` when numba is there, else None (the numpy path)."""
    from ..estimation.kernel_aot import compiled

    fk = compiled("thermaltrack.flightlog.front_kernels")   # built ahead of time, else the JIT's

    return fk if fk.NUMBA_AVAILABLE else None


def _full_turns_compiled(fk, ve: np.ndarray, vn: np.ndarray, segments: Sequence[_Segment],
                         min_coverage_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_full_turns` as arrays (first chord, last chord, swept) by the compiled search
    (``fk``: :mod:`thermaltrack.flightlog.front_kernels`). The course of every chord is one
    numpy ``arctan2`` call (the values ``_full_turns`` takes per segment); the unwrapping and
    the search are the kernel's."""
    starts = np.array([seg.start for seg in segments], np.int64)
    ends = np.array([seg.end for seg in segments], np.int64)
    return fk.full_turns(np.arctan2(ve, vn), starts, ends, float(np.radians(360.0)), float(min_coverage_deg))


def _fit_circles(x: np.ndarray, y: np.ndarray, group: np.ndarray,
                 n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fit_velocity_circle` on every group of points at once: (cx, cy, r, rms residual).

    The Kasa fit ``x^2 + y^2 = 2 cx x + 2 cy y + c`` solved by its normal equations about each
    group's mean point (there the 3x3 system is block diagonal: the mean column decouples, so
    the 2x2 block is as well conditioned as the points' spread), not by lstsq one group at a time.
    """
    m = len(n)
    mx = np.bincount(group, x, minlength=m) / n
    my = np.bincount(group, y, minlength=m) / n
    u, v = x - mx[group], y - my[group]
    b = u * u + v * v
    suu, svv, suv = (np.bincount(group, w, minlength=m) for w in (u * u, v * v, u * v))
    sub, svb, sb = (np.bincount(group, w, minlength=m) for w in (u * b, v * b, b))
    det = suu * svv - suv * suv
    with np.errstate(invalid="ignore", divide="ignore"):
        a1 = (svv * sub - suv * svb) / det      # 2 cx' (centred)
        a2 = (suu * svb - suv * sub) / det      # 2 cy'
        cu, cv = 0.5 * a1, 0.5 * a2
        r2 = sb / n + cu * cu + cv * cv          # c' = mean(b) (the mean column's equation, sums of u, v are 0)
        bad = ~(r2 > 0) | ~np.isfinite(det) | (det <= 0)
        r = np.sqrt(np.where(bad, np.nan, r2))
        d = np.hypot(u - cu[group], v - cv[group]) - r[group]
        res = np.sqrt(np.bincount(group, d * d, minlength=m) / n)
    cx, cy = cu + mx, cv + my
    cx[bad] = cy[bad] = res[bad] = np.nan
    return cx, cy, r, res


def _group_median(x: np.ndarray, group: np.ndarray, n: np.ndarray) -> np.ndarray:
    """np.median of each contiguous group (``group`` sorted, sizes ``n``): the middle of the sorted values."""
    s = x[np.lexsort((x, group))]
    off = np.cumsum(n) - n
    return 0.5 * (s[off + (n - 1) // 2] + s[off + n // 2])


def _median_of_neighbours(x: np.ndarray) -> np.ndarray:
    """Each value replaced by the median of itself and its neighbours (two at the ends: their mean)."""
    a, b, c = x[:-2], x[1:-1], x[2:]
    mid = np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))
    return np.concatenate([[0.5 * (x[0] + x[1])], mid, [0.5 * (x[-2] + x[-1])]])


@dataclass(frozen=True)
class CirclingWindConfig:
    """Settings of :class:`CirclingWindEstimator` (a circle fitted to each turn's ground velocities)."""

    min_airspeed_mps: float = param(3.0, "a fit's radius (the airspeed) must be at least this", units="m/s",
                                    lo=0.0, lo_open=True)
    max_airspeed_mps: float = param(90.0, "a fit's radius (the airspeed) must be at most this", units="m/s",
                                    lo=0.0, lo_open=True)
    max_residual_fraction: float = param(0.25, "a fit's rms residual must be at most this fraction of its radius",
                                         lo=0.0, lo_open=True)
    max_turn_s: float = param(90.0, "samples older than this are dropped from the turn being collected (straight "
                              "flight never completes a turn)", units="s", lo=0.0, lo_open=True)
    n_fits: int = param(3, "the estimate is the per-axis median of the last n_fits kept fits", lo=1, integer=True)
    max_age_s: float = param(600.0, "the estimate is valid for this long after the last kept fit", units="s",
                             lo=0.0, lo_open=True)
    min_points: int = param(6, "a turn needs at least this many ground velocities", lo=4, integer=True)

    def __post_init__(self) -> None:
        check_ranges(self)  # each field's own range, from its metadata (docs/parameters.md)
        if not self.min_airspeed_mps < self.max_airspeed_mps:
            raise ConfigurationError("CirclingWindConfig: need 0 < min_airspeed_mps < max_airspeed_mps")


class CirclingWindEstimator:
    """Streaming wind from the drift of circling flight (module docstring); no airspeed needed."""

    source = "circling"

    def __init__(self, config: CirclingWindConfig = CirclingWindConfig()):
        self.config = config
        self.reset()

    def reset(self) -> None:
        self._buf: deque[tuple[float, float, float, float, float]] = deque()  # t, ve, vn, course (unwrapped), dt
        self._last: tuple[float, float, float] | None = None  # t, east, north of the previous sample
        self._fits: deque[WindFit] = deque(maxlen=self.config.n_fits)
        self._fit_sigma: deque[float] = deque(maxlen=self.config.n_fits)
        self._estimate = (math.nan, math.nan, math.inf)
        self._last_fit_s = math.nan
        #: every kept fit, in order (for reports)
        self.fits: list[WindFit] = []
        #: samples not used, by reason
        self.skipped: Counter[str] = Counter()
        #: full turns whose fit was not kept, by reason
        self.rejected_turns: Counter[str] = Counter()

    def _ground_velocity(self, s: TelemetrySample) -> tuple[float, float, float, bool] | str:
        """(v_east, v_north, dt, from_gps) or the reason there is none."""
        t = s.time_s
        if not math.isfinite(t):
            return "non-finite input"
        prev = self._last
        if prev is not None and t <= prev[0]:
            return "time not increasing"
        vn, ve = s.vel_ned_mps[0], s.vel_ned_mps[1]
        pos_ok = math.isfinite(s.east_m) and math.isfinite(s.north_m)
        if pos_ok:
            self._last = (t, s.east_m, s.north_m)
        if math.isfinite(vn) and math.isfinite(ve):
            return ve, vn, (t - prev[0]) if prev is not None else math.nan, True
        if prev is None or not pos_ok:
            return "non-finite input"
        dt = t - prev[0]
        return (s.east_m - prev[1]) / dt, (s.north_m - prev[2]) / dt, dt, False

    def update(self, sample: TelemetrySample) -> WindEstimate:
        """One sample: adds its ground velocity to the turn being collected; fits once the turn is full."""
        c = self.config
        g = self._ground_velocity(sample)
        t = float(sample.time_s)
        if isinstance(g, str):
            self.skipped[g] += 1
            return self._out(t, g)
        ve, vn, dt, from_gps = g
        if math.hypot(ve, vn) > MAX_WIND_MPS + c.max_airspeed_mps:
            why = f"absurd ground speed (> {MAX_WIND_MPS + c.max_airspeed_mps:g} m/s)"
            self.skipped[why] += 1
            return self._out(t, why)
        course = math.atan2(ve, vn)
        if self._buf:
            prev_course = self._buf[-1][3]
            course = prev_course + (course - prev_course + math.pi) % (2.0 * math.pi) - math.pi  # unwrap
        self._buf.append((t, ve, vn, course, dt if not from_gps else 0.0))
        while self._buf and t - self._buf[0][0] > c.max_turn_s:
            self._buf.popleft()
        reason = ""
        if len(self._buf) >= c.min_points and abs(self._buf[-1][3] - self._buf[0][3]) >= 2.0 * math.pi:
            why = self._fit_turn()
            if why.startswith(("absurd", "non-finite")):
                reason = why            # bad input: the sample's fit is skipped
                self.skipped[why] += 1
            elif why:
                self.rejected_turns[why] += 1
        return self._out(t, reason)

    def _fit_turn(self) -> str:
        c = self.config
        b = np.array(self._buf)
        self._buf.clear()
        self._buf.append(tuple(b[-1]))   # the last point starts the next turn
        cx, cy, r, res = fit_velocity_circle(b[:, 1], b[:, 2])
        if not np.isfinite(r):
            return "turn not fitted"
        chord_dt = b[:, 4][b[:, 4] > 0]
        if chord_dt.size:
            omega = abs(b[-1, 3] - b[0, 3]) / max(b[-1, 0] - b[0, 0], 1e-9)
            r = r / max(_chord_shrink(omega, float(np.median(chord_dt))), 0.2)
        if not (c.min_airspeed_mps <= r <= c.max_airspeed_mps and res <= c.max_residual_fraction * r):
            return "turn rejected (airspeed or residual)"
        why = _skip_reason_wind(cx, cy)
        if why:
            return why
        fit = WindFit(float(np.mean(b[:, 0])), cx, cy, float(r), res)
        self._fits.append(fit)
        self._fit_sigma.append(res * math.sqrt(2.0 / b.shape[0]))
        self.fits.append(fit)
        e = np.array([f.east_mps for f in self._fits])
        n = np.array([f.north_mps for f in self._fits])
        spread2 = 0.5 * (np.var(e) + np.var(n)) if e.size >= 2 else 0.0
        self._estimate = (float(np.median(e)), float(np.median(n)), math.sqrt(self._fit_sigma[-1] ** 2 + spread2))
        self._last_fit_s = float(b[-1, 0])
        return ""

    def _out(self, t: float, reason: str) -> WindEstimate:
        e, n, std = self._estimate
        valid = math.isfinite(e) and (t - self._last_fit_s) <= self.config.max_age_s
        return WindEstimate(e, n, std, bool(valid), self.source, t, reason)

    def run(self, tel: Telemetry) -> WindEstimateSeries:
        """A fresh estimator (this one's configuration) over every sample of ``tel``."""
        est = CirclingWindEstimator(self.config)
        return _series([est.update(tel[k]) for k in range(len(tel.time_s))], self.source)


# --------------------------------------------------------------------------------------
# ours: the wind triangle refined by the thermal's own drift
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ThermalDriftConfig:
    """Settings of :class:`ThermalDriftEstimator`: the wind triangle refined by the thermal's own drift.

    ``triangle`` is the wind triangle's noise model (the prior), slower than an autopilot's
    (random walk 0.01 instead of 0.05 m/s per sqrt(s): at 1 Hz a lag of about 50 s and a
    steady 1-sigma of 0.07 m/s instead of 9.5 s and 0.15 m/s): a thermal drifts with the mean
    wind, not with the gusts an autopilot's estimate follows. ``circling`` is the circling
    fit's settings (the prior without airspeed or attitude).

    ``window_s`` is about six orbits of the thesis's 50 m circle at 11 m/s, so the orbit's
    phase averages out and the filter's wander of a few metres makes a slope error of a few
    cm/s; a shorter window feeds that wander back into the drift: 120 s gave a 0.2 m larger
    converged error in uniform wind (docs/wind.md). ``significance_mps`` shrinks the
    correction ``d = slope - prior`` towards zero, ``d (1 - (s / |d|)^2)`` and none when
    ``|d| <= s`` (a positive-part James-Stein shrinkage): a correction at the level of the
    slope's own noise is not used, one of several times it nearly wholly.
    """

    triangle: WindTriangleConfig = WindTriangleConfig(process_sigma_mps_per_sqrt_s=0.01)
    circling: CirclingWindConfig = CirclingWindConfig()
    settle_s: float = param(30.0, "tracking time left out of the drift fit after the filter starts on a thermal",
                            units="s", lo=0.0)
    window_s: float = param(180.0, "the drift is the slope of the filter's centre over this long", units="s",
                            lo=0.0, lo_open=True)
    min_span_s: float = param(90.0, "the fit needs at least this much of the window", units="s", lo=0.0,
                              lo_open=True)
    max_correction_mps: float = param(3.0, "a drift further than this from the prior is refused", units="m/s",
                                      lo=0.0)
    significance_mps: float = param(0.1, "the slope's noise level s: a correction d is used as d (1 - (s/|d|)^2), "
                                    "none when |d| <= s", units="m/s", lo=0.0)

    def __post_init__(self) -> None:
        check_ranges(self)  # each field's own range, from its metadata (docs/parameters.md)
        if not self.min_span_s <= self.window_s:
            raise ConfigurationError("ThermalDriftConfig: need min_span_s <= window_s")


class ThermalDriftEstimator:
    """Streaming drift for the thermal filter: wind triangle, refined by the thermal's own drift (module docstring).

    ``update(sample) -> WindEstimate`` (the drift for the next filter step; ``source`` says
    which part gave it: ``"wind triangle"``, ``"circling"`` or ``"thermal drift"``) and
    ``observe_thermal(time_s, centre_east_m, centre_north_m, tracking)`` after each filter step.
    """

    source = "wind triangle + thermal drift"

    def __init__(self, config: ThermalDriftConfig = ThermalDriftConfig()):
        self.config = config
        self.reset()

    def reset(self) -> None:
        c = self.config
        self.triangle = WindTriangleEstimator(c.triangle)
        self.circling = CirclingWindEstimator(c.circling)
        self._buf: deque[tuple[float, float, float]] = deque()  # t, east, north of the filter's centre
        self._track_start_s = math.nan
        self._slope: tuple[float, float] | None = None
        self._prior = (math.nan, math.nan)
        #: samples not used, by reason (the prior's)
        self.skipped: Counter[str] = Counter()
        #: drift fits refused, by reason
        self.refused: Counter[str] = Counter()
        #: drift fits used
        self.n_drift_fits = 0

    def update(self, sample: TelemetrySample) -> WindEstimate:
        has_air = sample.airspeed_mps is not None and sample.euler_rad is not None
        prior = self.triangle.update(sample) if has_air else self.circling.update(sample)
        if prior.reason:
            self.skipped[str(prior.reason)] += 1
        self._prior = pe, pn = (float(prior.east_mps), float(prior.north_mps)) if prior.valid else (math.nan, math.nan)
        if self._slope is not None and math.isfinite(pe):
            de, dn = self._slope[0] - pe, self._slope[1] - pn
            d = math.hypot(de, dn)
            f = max(0.0, 1.0 - (self.config.significance_mps / d) ** 2) if d > 0 else 0.0
            return WindEstimate(pe + f * de, pn + f * dn, float(prior.std_mps), True, "thermal drift",
                                float(sample.time_s), str(prior.reason))
        return prior

    def observe_thermal(self, time_s: float, centre_east_m: float, centre_north_m: float, tracking: bool) -> None:
        """The filter's centre after a step; ``tracking``: the aircraft orbits it and the filter was
        neither restarted nor soft-reset this step (otherwise the fit starts again)."""
        c = self.config
        t, e, n = float(time_s), float(centre_east_m), float(centre_north_m)
        if not (tracking and math.isfinite(t) and math.isfinite(e) and math.isfinite(n)):
            self._buf.clear()
            self._track_start_s = math.nan
            self._slope = None
            return
        if not math.isfinite(self._track_start_s):
            self._track_start_s = t
        if t - self._track_start_s < c.settle_s:
            return
        self._buf.append((t, e, n))
        while self._buf and t - self._buf[0][0] > c.window_s:
            self._buf.popleft()
        if t - self._buf[0][0] < c.min_span_s or len(self._buf) < 4:
            return
        b = np.array(self._buf)
        tt = b[:, 0] - b[:, 0].mean()
        den = float(np.dot(tt, tt))
        ve = float(np.dot(tt, b[:, 1] - b[:, 1].mean()) / den)
        vn = float(np.dot(tt, b[:, 2] - b[:, 2].mean()) / den)
        pe, pn = self._prior
        why = _skip_reason_wind(ve, vn)
        if not why and math.isfinite(pe) and math.hypot(ve - pe, vn - pn) > c.max_correction_mps:
            why = f"drift more than {c.max_correction_mps:g} m/s from the wind triangle"
        if why:
            self.refused[why] += 1
            self._slope = None
            return
        self._slope = (ve, vn)
        self.n_drift_fits += 1

    def run(self, tel: Telemetry) -> WindEstimateSeries:
        """The prior alone over a whole record (a record has no filter feeding it back)."""
        est = ThermalDriftEstimator(self.config)
        return _series([est.update(tel[k]) for k in range(len(tel.time_s))], self.source)
