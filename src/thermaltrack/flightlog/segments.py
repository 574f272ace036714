"""Flights within a file: take-off, landing and relaunch.

A logger left running through a landing and a relaunch (an outlanding and an aerotow
retrieve, a paraglider's second launch, a winch relaunch) records several flights in
one file. A fix is *on the ground* when, over a ``window_s`` (20 s) centred median,

* the ground speed is below ``max_ground_speed_mps`` (3 m/s: a glider rolling out, a
  pilot walking; every aircraft here flies faster over the ground except hovering into
  a wind), and
* the vertical speed is below ``max_vertical_speed_mps`` in magnitude (0.5 m/s: a
  paraglider hovering in ridge lift still climbs or sinks more than that over 20 s), and
* the aircraft is not higher than ``max_height_above_ground_m`` (100 m) above the
  altitude where it last stood on the ground (the take-off altitude before the first
  ground fix is known: the first fix's).

Ground stretches shorter than ``min_ground_s`` (60 s) do not split a flight (a touch
and go counts as one). A flight segment is a stretch between ground stretches lasting at
least ``min_flight_s`` (60 s) that gains or loses at least ``min_height_change_m``
(30 m, a climb-out or a glide down: a car drive is neither); its take-off is its first
fix, its landing the last.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..estimation.thermal_fit import _made

__all__ = ["SegmentConfig", "FlightSegment", "flight_segments", "on_ground"]


@dataclass(frozen=True)
class SegmentConfig:
    """The thresholds of the ground test and of a flight (module docstring says why each)."""

    window_s: float = 20.0                    #: the centred median window of the speeds [s]
    max_ground_speed_mps: float = 3.0         #: on the ground: median ground speed below this [m/s]
    max_vertical_speed_mps: float = 0.5       #: and median |vertical speed| below this [m/s]
    max_height_above_ground_m: float = 100.0  #: and at most this above where it last stood [m]
    min_ground_s: float = 60.0                #: a shorter ground stretch does not split a flight [s]
    min_flight_s: float = 60.0                #: a flight lasts at least this [s]
    min_height_change_m: float = 30.0         #: and gains or loses at least this [m]


@dataclass(frozen=True)
class FlightSegment:
    """One flight: fix indices ``[start, end]`` (inclusive), take-off and landing."""

    index: int
    start: int
    end: int
    takeoff_s: float
    landing_s: float
    takeoff_alt_m: float
    landing_alt_m: float
    max_alt_m: float
    landed: bool              #: the file shows it on the ground after (not cut off in the air)

    @property
    def duration_s(self) -> float:
        return self.landing_s - self.takeoff_s


def _centred_median(x: np.ndarray, t: np.ndarray, window_s: float) -> np.ndarray:
    """Running median over about ``window_s`` (in fixes: the window at the median interval)."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    half = max(int(round(0.5 * window_s / max(dt, 1e-9))), 1)
    if x.size < 2 * half + 1:
        return np.full(x.size, np.median(x))
    padded = np.pad(x, half, mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1), axis=-1)


def _kernels(backend: str):
    """The compiled kernels for ``backend`` (None: the numpy reference)."""
    if backend not in ("auto", "numpy", "compiled"):
        raise ValueError(f"backend must be auto, numpy or compiled, got {backend!r}")
    if backend == "numpy":
        return None
    from ..estimation.kernel_aot import offline_kernels

    ok = offline_kernels()  # built ahead of time when it is (no numba start), else the JIT's
    if ok.NUMBA_AVAILABLE:
        return ok
    if backend == "compiled":
        raise ValueError("no compiled segments pass: numba is not installed")
    return None


def on_ground(time_s: npt.ArrayLike, east_m: npt.ArrayLike, north_m: npt.ArrayLike, alt_m: npt.ArrayLike, *,
              config: SegmentConfig = SegmentConfig(), backend: str = "auto") -> np.ndarray:
    """``[n]`` bool: the aircraft stands (or rolls) on the ground (module docstring).

    ``backend``: ``"numpy"`` (the reference below), ``"compiled"`` (all of it as one pass,
    :func:`thermaltrack.estimation.offline_kernels.ground_pass`: the same result, tested;
    ``time_s`` increasing, as a :class:`~thermaltrack.telemetry.Telemetry`'s) or ``"auto"``
    (compiled when numba or its ahead-of-time build is there)."""
    ok = _kernels(backend)
    t = np.asarray(time_s, float)
    e = np.asarray(east_m, float)
    n = np.asarray(north_m, float)
    h = np.asarray(alt_m, float)
    if t.size < 3:
        return np.zeros(t.size, bool)
    if ok is not None:
        return _ground_compiled(ok, t, e, n, h, config)
    dt = np.diff(t)
    gs = np.hypot(np.diff(e), np.diff(n)) / dt
    vs = np.diff(h) / dt
    gs = np.concatenate([[gs[0]], 0.5 * (gs[1:] + gs[:-1]), [gs[-1]]])
    vs = np.concatenate([[vs[0]], 0.5 * (vs[1:] + vs[:-1]), [vs[-1]]])
    # the vertical speed over the window (not a median of 1 s differences of a 1 m
    # quantised altitude): the height change across it
    lo = np.searchsorted(t, t - 0.5 * config.window_s)
    hi = np.searchsorted(t, t + 0.5 * config.window_s, side="right") - 1
    span = np.maximum(t[hi] - t[lo], 1e-9)
    vz = np.where(hi > lo, (h[hi] - h[lo]) / span, vs)
    slow = (_centred_median(gs, t, config.window_s) < config.max_ground_speed_mps) & \
           (np.abs(vz) < config.max_vertical_speed_mps)
    ground = np.zeros(t.size, bool)
    ref = h[0]
    # the reference height moves only at ground fixes, which are slow ones: the slow fixes
    # alone, in order (not a Python loop over every fix of the flight)
    for k in np.flatnonzero(slow).tolist():
        if h[k] <= ref + config.max_height_above_ground_m:
            ground[k] = True
            ref = h[k]
    return ground


def _ground_compiled(ok, t, e, n, h, config: SegmentConfig) -> np.ndarray:
    c = np.ascontiguousarray
    return ok.ground_pass(c(t), c(e), c(n), c(h), float(config.window_s), float(config.max_ground_speed_mps),
                          float(config.max_vertical_speed_mps), float(config.max_height_above_ground_m),
                          np.zeros(t.size, bool))


def flight_segments(time_s: npt.ArrayLike, east_m: npt.ArrayLike, north_m: npt.ArrayLike, alt_m: npt.ArrayLike, *,
                    config: SegmentConfig = SegmentConfig(), backend: str = "auto") -> list[FlightSegment]:
    """The flights in a file (module docstring); a file that is all flight is one segment.
    ``backend``: :func:`on_ground`'s."""
    t = np.asarray(time_s, float)
    h = np.asarray(alt_m, float)
    if t.size < 3:
        return []
    ok = _kernels(backend)
    if ok is not None:   # on_ground and the stretches below as two compiled passes (the same segments)
        ground = _ground_compiled(ok, t, np.asarray(east_m, float), np.asarray(north_m, float), h, config)
        rows = np.empty((t.size // 2 + 1, 8))
        k = ok.segment_rows(np.ascontiguousarray(t), np.ascontiguousarray(h), ground, float(config.window_s),
                            float(config.min_ground_s), float(config.min_flight_s), float(config.min_height_change_m),
                            rows)
        return [_made(FlightSegment, index=i + 1, start=int(a), end=int(b), takeoff_s=t0, landing_s=t1,
                      takeoff_alt_m=h0, landing_alt_m=h1, max_alt_m=top, landed=bool(landed))
                for i, (a, b, t0, t1, h0, h1, top, landed) in enumerate(rows[:k].tolist())]
    ground = on_ground(t, east_m, north_m, h, config=config, backend="numpy")
    # ground stretches shorter than min_ground_s do not count
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ground.astype(np.int8), [0]])))
    real_ground = np.zeros(t.size, bool)
    for a, b in zip(edges[::2], edges[1::2] - 1):
        at_edge = a == 0 or b == t.size - 1
        if t[b] - t[a] >= config.min_ground_s or (at_edge and t[b] - t[a] >= 0.5 * config.window_s):
            real_ground[a:b + 1] = True
    air = ~real_ground
    edges = np.flatnonzero(np.diff(np.concatenate([[0], air.astype(np.int8), [0]])))
    out: list[FlightSegment] = []
    for a, b in zip(edges[::2], edges[1::2] - 1):
        if t[b] - t[a] < config.min_flight_s:
            continue
        seg_h = h[a:b + 1]
        if np.nanmax(seg_h) - min(seg_h[0], seg_h[-1]) < config.min_height_change_m:
            continue
        out.append(FlightSegment(len(out) + 1, int(a), int(b), float(t[a]), float(t[b]), float(h[a]), float(h[b]),
                                 float(np.nanmax(seg_h)), bool(b < t.size - 1)))
    return out
