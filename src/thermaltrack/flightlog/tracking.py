"""Whole-flight thermal tracking: the thermal filter with its reset logic over a recorded
flight, and thermal records out.

The filter (:class:`~thermaltrack.estimation.ThermalUKF`) runs on every fix with a finite
energy rate, with the preset's clamps and soft reset (Appendix A.1: reset to the aircraft
when it is farther than max(3 R_hat, 300 m) from the estimated centre).

One pipeline. The run is :meth:`thermaltrack.control.tracker.ThermalTracker.run`, the
tracker the aircraft flies with (the closed loop, the live link), in its whole-array form:
the same filter and wind code, the compiled whole-flight filter path.

Wind. Thermals drift with the wind (chapter 5: the thesis pushed its estimate downwind
with the autopilot's wind and over-compensated). When a wind is known the filter's
predict step moves the centre with it (:mod:`thermaltrack.estimation.contract`): each
step is given the wind over that step, the wind series' displacement between the two
fixes divided by their spacing, so the estimate is the thermal's ground position at each
fix (the same as running the still-air filter in the frame drifting with the air, the
air-mass frame, to rounding). The wind source is recorded (:attr:`TrackResult.wind_source`:
``"telemetry"`` for a logged wind, ``"estimated"`` for the circling drift, ``"none"``).
The record's centre drifts over its life: ``base_lat/lon`` is where it was at the record's
start (the bottom of the climb), ``top_lat/lon`` at its end.

Records. The run is cut at every soft reset; within a piece, the samples where the
aircraft is within ``max(2 R_hat, near_distance_m)`` of the current estimate are "in the thermal".
(``near_distance_m``, default half the preset's minimum reset distance, when larger).
Each run of such samples (gaps up to ``max_gap_s`` bridged) yields a record when it
lasts at least ``min_duration_s``, the aircraft gains height over that span, the
mean energy rate there is above ``min_strength_mps``, and the ground track turns by at
least ``min_turn_deg`` (one full circle, net): in straight flight the centre is not
observable (section 4.1), and a straight climb is a winch launch or a tow, not a thermal. Reported: start/end time, centre
(mid-time, base, top), W, R and their standard deviations, the 2x2 covariance of the
centre (for the 2-sigma ellipse), mean climb, height gained, base and top altitudes.
"""
from __future__ import annotations

import datetime as _dt
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .._numeric import median
from ..errors import ConfigurationError
from ..estimation.contract import STATE_FIELDS, ThermalEstimate
from ..estimation.kernel_aot import compiled   # the compiled kernels: built ahead of time, else the JIT's
from ..estimation.thermal_fit import _made
from ..geo import enu_to_geodetic
from ..presets import RECORDED_FLIGHT, RECORDED_FLIGHT_SLOW, ThermalFilterPreset, get_preset
from .circling import CirclingSegment
from .deferred import _Deferred, _GeodesyBatch
from .flight import Flight
from .superlog import SuperlogRow
from .wind import WindSeries

__all__ = ["RECORDED_FLIGHT", "RECORDED_FLIGHT_SLOW", "SLOW_CIRCLE_RADIUS_M", "circle_radius_m",
           "recorded_flight_preset", "ThermalRecord", "TrackResult", "track_flight", "match_climbs", "ClimbMatch"]

#: circling radius [m] below which :func:`recorded_flight_preset` picks RECORDED_FLIGHT_SLOW
SLOW_CIRCLE_RADIUS_M = 60.0
#: filter steps per kernel call of a run without a progress bar (track_flight)
_ONE_CALL_STEPS = 1_000_000


def circle_radius_m(time_s: np.ndarray, east_m: np.ndarray, north_m: np.ndarray,
                    segments: list[CirclingSegment], wind: WindSeries | None = None, backend: str = "numpy") -> float:
    """Median circling radius of a flight [m].

    Per circling segment, the positions in the frame drifting with the air (``wind``; the
    ground frame without one) lie on the flown circle: the radius is the median distance
    from their centroid. Positions, not heading rates: a paraglider's 19 s circle logged
    every 8 s turns 150-250 deg between fixes, which aliases any rate taken from chord
    headings. Without a wind the drift widens the spread, so the radius reads large
    (the sailplane preset, the safe side). NaN without circling. ``backend="compiled"``: the
    loop over the segments in one compiled pass (:func:`.track_kernels.circle_radius`, the
    same bits: tests/test_track_kernels.py), the archive path's.
    """
    if backend not in ("numpy", "compiled"):
        raise ConfigurationError(f"backend must be numpy or compiled, got {backend!r}")
    # the very array (asarray(, float) may give a new view): the wind's memo then serves track_flight
    t = time_s if type(time_s) is np.ndarray and time_s.dtype == np.float64 else np.asarray(time_s, float)
    de, dn = (wind if wind is not None else WindSeries.zero()).displacement(t)
    ea, na = np.asarray(east_m, float) - de, np.asarray(north_m, float) - dn
    if backend == "compiled":
        tk = compiled("thermaltrack.flightlog.track_kernels")
        if tk.NUMBA_AVAILABLE:
            bounds = np.array([(seg.start, seg.end) for seg in segments], dtype=np.int64).reshape(-1, 2)
            return float(tk.circle_radius(ea, na, np.ascontiguousarray(bounds[:, 0]), np.ascontiguousarray(bounds[:, 1])))
    radii = []
    for seg in segments:
        sl = slice(seg.start, seg.end + 1)
        if seg.end - seg.start < 3:
            continue
        radii.append(median(np.hypot(ea[sl] - np.mean(ea[sl]), na[sl] - np.mean(na[sl]))))
    return median(radii) if radii else float("nan")


def recorded_flight_preset(flight: Flight, segments: list[CirclingSegment],
                           wind: WindSeries | None = None, backend: str = "numpy") -> tuple[ThermalFilterPreset, str]:
    """RECORDED_FLIGHT, or RECORDED_FLIGHT_SLOW when the flight circles tighter than 60 m
    (``backend``: :func:`circle_radius_m`'s)."""
    tel = flight.telemetry
    r = circle_radius_m(tel.time_s, tel.east_m, tel.north_m, segments, wind, backend=backend)
    if np.isfinite(r) and r < SLOW_CIRCLE_RADIUS_M:
        return RECORDED_FLIGHT_SLOW, f"median circle radius {r:.0f} m < {SLOW_CIRCLE_RADIUS_M:.0f} m"
    why = f"median circle radius {r:.0f} m" if np.isfinite(r) else "no circling to measure"
    return RECORDED_FLIGHT, why


class ThermalSpan:
    """What every thermal record has from its times and centre covariance (the filter's
    :class:`ThermalRecord` and the offline :class:`~.offline.OfflineThermal`)."""

    start_s: float
    end_s: float
    centre_cov_m2: tuple[float, float, float]

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def sigma_m(self) -> float:
        """Position uncertainty, sqrt of the larger eigenvalue of the centre covariance [m]."""
        ve, vn, c = self.centre_cov_m2
        return float(np.sqrt(0.5 * (ve + vn) + np.hypot(0.5 * (ve - vn), c)))


@dataclass(frozen=True)
class ThermalRecord(_Deferred, ThermalSpan):
    """One thermal found in a flight (times on the flight clock [s]; UTC when known). Built by
    the record cutting, its latitudes and longitudes may come later, in bulk (:mod:`.deferred`)."""

    index: int
    start_s: float
    end_s: float
    start_utc: _dt.datetime | None
    end_utc: _dt.datetime | None
    lat_deg: float            #: centre at the record's mid time
    lon_deg: float
    base_lat_deg: float       #: centre at the start (bottom of the climb)
    base_lon_deg: float
    top_lat_deg: float        #: centre at the end (top of the climb)
    top_lon_deg: float
    east_m: float             #: centre at mid time, local ENU [m]
    north_m: float
    strength_mps: float       #: filter W at the end of the record
    radius_m: float           #: filter R at the end
    strength_sd_mps: float
    radius_sd_m: float
    centre_cov_m2: tuple[float, float, float]  #: (var east, var north, cov east-north) [m^2]
    mean_climb_mps: float
    height_gain_m: float
    base_m: float
    top_m: float
    mean_w_hat_mps: float
    drift_east_mps: float     #: wind used for the drift [m/s]
    drift_north_mps: float
    n_samples: int
    wind_source: str = "none"  #: where that wind came from (control.tracker.WIND_SOURCES)


@dataclass(frozen=True, eq=False)
class TrackResult(_Deferred):
    """Everything one tracking run produced, per used sample ``[m]`` and per thermal. The compiled
    run's records and in-thermal flags are cut when first read (:class:`.deferred._Deferred`)."""

    flight: Flight
    index: np.ndarray          #: telemetry sample index of each filter step [m]
    time_s: np.ndarray
    w_hat_mps: np.ndarray
    state: np.ndarray          #: [m, 4] reported W, R and the centre in the *ground* frame (east, north)
    covariance: np.ndarray     #: [m, 4, 4]
    soft_reset: np.ndarray     #: [m] bool
    in_thermal: np.ndarray     #: [m] bool (the superlog's soaring latch)
    thermals: list[ThermalRecord]
    wind: WindSeries
    preset: ThermalFilterPreset
    model: str
    notes: tuple[str, ...] = field(default_factory=tuple)
    wind_source: str = "none"  #: the tracker's wind source (control.tracker.WIND_SOURCES)
    drift_mps: np.ndarray | None = None  #: [m, 2] the wind each filter step drifted with (east, north) [m/s]
    #: with ``track_flight(memory=...)``: the thermal memory after the flight
    #: (:class:`~thermaltrack.estimation.memory.ThermalMemory`), and its size after each step [m]
    memory: object | None = None
    memory_count: np.ndarray | None = None
    #: ``(east, north)`` [n] the wind's displacement since the first fix at every telemetry
    #: sample [m] (``wind.displacement(flight.telemetry.time_s)``) when there is a wind (the run
    #: computes it; the trusted stage reuses it); None without one
    wind_displacement_m: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def estimate(self) -> ThermalEstimate:
        """The filter's estimates by name, fields ``[m]`` (centre in the ground frame)."""
        return ThermalEstimate.from_array(self.state, self.covariance)

    def centre_geodetic(self) -> tuple[np.ndarray, np.ndarray]:
        tel = self.flight.telemetry
        est = self.estimate
        lat, lon, _ = enu_to_geodetic(est.east_m, est.north_m, np.zeros(len(self.time_s)), tel.home)
        return lat, lon

    def superlog_table(self) -> np.ndarray:
        """The thesis's log (Appendix A.1) plus the drift columns, one row per filter step:
        ``[n, 18]`` in :data:`~thermaltrack.flightlog.superlog.SUPERLOG_ALL_COLUMNS` order,
        built by column from the estimate's named fields (what ``write_superlog`` takes)."""
        tel = self.flight.telemetry
        est = self.estimate
        lat_c, lon_c = self.centre_geodetic()
        k = self.index
        cov = np.asarray(self.covariance, float)
        var = np.diagonal(cov, axis1=-2, axis2=-1) if cov.ndim == 3 else cov.reshape(len(k), 4)
        i_w, i_r, i_e, i_n = (STATE_FIELDS.index(f) for f in ("strength_mps", "radius_m", "east_m", "north_m"))
        nan = np.full(len(k), np.nan)
        drift = (nan, nan) if self.drift_mps is None else (self.drift_mps[:, 0], self.drift_mps[:, 1])
        cols = [self.flight.epoch_s(self.time_s), self.in_thermal.astype(float), lat_c, lon_c,
                est.strength_mps, est.radius_m, self.w_hat_mps,
                var[:, i_n], var[:, i_e], var[:, i_w], var[:, i_r], var.sum(axis=1),
                tel.alt_m[k], nan if tel.airspeed_mps is None else tel.airspeed_mps[k],
                tel.lat_deg[k], tel.lon_deg[k], drift[0], drift[1]]
        return np.column_stack([np.asarray(c, float).reshape(len(k)) for c in cols])

    def superlog_rows(self) -> list[SuperlogRow]:
        """The rows of :meth:`superlog_table` as :class:`SuperlogRow` records."""
        return [SuperlogRow(*(float(v) for v in r)) for r in self.superlog_table().tolist()]


def _wind_source_of(wind: WindSeries | None) -> str:
    """The tracker's wind source for a flight's wind series: none, a logged wind, or estimated."""
    if wind is None or wind.is_calm_assumption:
        return "none"
    return "estimated" if wind.origin.startswith("circling") else "telemetry"


def track_flight(flight: Flight, w_hat_mps: np.ndarray, *, wind: WindSeries | None = None,
                 preset: ThermalFilterPreset | str = RECORDED_FLIGHT, model: str = "wharington",
                 min_duration_s: float = 45.0, min_strength_mps: float = 0.3, near_distance_m: float | None = None,
                 max_gap_s: float = 20.0, min_turn_deg: float = 360.0,
                 progress: Callable[[int], None] | None = None, chunk: int = 1000,
                 wind_source: str | None = None, backend: str = "auto", memory=None,
                 run_backend: str = "numpy") -> TrackResult:
    """Run the thermal tracker over a flight and cut thermal records (module docstring).

    Parameters
    ----------
    flight : Flight
    w_hat_mps : [n]
        Energy rate at every telemetry sample [m/s]; NaN samples are left out (the next
        step's dt spans them).
    wind : WindSeries, optional
        The wind the thermals drift with; None: no drift.
    wind_source : the name recorded for it (default: ``"telemetry"`` for a logged wind,
        ``"estimated"`` for the circling drift, ``"none"``)
    progress : callable, optional
        Called with the number of samples done after each chunk (a progress bar).
    backend : the filter's backend (``"auto"``, ``"numba"``, ``"numpy"``; the results agree
        to 1e-9, ``docs/numerics.md``)
    memory : :class:`~thermaltrack.estimation.memory.MemoryParams`, optional
        Run the thermal memory in the same pipeline (``ThermalTracker(memory=...)``): the
        result's ``memory`` holds what it remembered, merged, disproved and returned to.
    run_backend : ``"numpy"`` (the reference: :meth:`ThermalTracker.run` and the numpy record
        cutting; ``track``'s) or ``"compiled"`` (the archive path's: the filter straight in its
        compiled loop, :func:`~thermaltrack.control.tracker.run_recorded_compiled`, and the
        records' spans in one compiled pass, :mod:`.track_kernels`; the same result bit for
        bit, tests/test_track_kernels.py). A run with a memory or a progress bar, the numpy
        filter, or a model the kernels do not have takes the reference.
    """
    from ..control.tracker import ThermalTracker

    preset = get_preset(preset)
    tel = flight.telemetry
    w = np.asarray(w_hat_mps, float)
    if w.shape != (len(tel),):
        raise ValueError(f"w_hat_mps has shape {w.shape}, telemetry has {len(tel)} samples")
    ok = np.isfinite(w) & np.isfinite(tel.east_m) & np.isfinite(tel.north_m)
    idx = np.flatnonzero(ok)
    notes: list[str] = []
    if idx.size < 3:
        raise ValueError(f"{tel.source}: fewer than 3 samples with an energy rate: nothing to track")
    if idx.size < len(tel):
        notes.append(f"{len(tel) - idx.size} samples without an energy rate left out (not flying, engine, or NaN)")
    if run_backend not in ("numpy", "compiled"):
        raise ConfigurationError(f"run_backend must be numpy or compiled, got {run_backend!r}")
    source = wind_source if wind_source is not None else _wind_source_of(wind)
    wind = wind if wind is not None else WindSeries.zero()
    if near_distance_m is None:
        near_distance_m = 0.5 * preset.reset_min_distance_m if preset.reset_min_distance_m else 150.0
    rules = (min_duration_s, min_strength_mps, min_turn_deg)
    # the air's displacement at every fix, once for the flight (the trusted stage reuses it)
    displacement = None if wind.is_calm_assumption else wind.displacement(tel.time_s)
    if run_backend == "compiled" and _compiled_run_fits(memory, progress, backend, model, idx.size):
        from .track_compiled import cut_records_compiled, run_compiled

        run, _ = run_compiled(preset, model, tel, w, wind, source, displacement)

        def records() -> dict:   # the record cutting, when first read (map's trusted thermals never read it)
            th, flags = cut_records_compiled(flight, run, wind, near_distance_m, max_gap_s, rules)
            return {"thermals": th, "in_thermal": flags}

        return _made(TrackResult, **_result_fields(flight, idx, run, wind, preset, model, notes, displacement),
                     _deferred={"thermals": records, "in_thermal": records})
    tracker = ThermalTracker(preset, model, wind_source=source, backend=backend, memory=memory)
    # without a progress bar the chunks only split the kernel calls (the same numbers; each call
    # costs its wrappers ~0.1 ms): one call a flight, below the JIT's threshold (kernel_aot.py)
    run = tracker.run(tel, w_hat_mps=w, wind_mps=_step_wind(tel.time_s, idx, wind, displacement), progress=progress,
                      chunk=chunk if progress is not None else max(chunk, min(idx.size, _ONE_CALL_STEPS)))
    est = run.estimate
    dist = est.distance_m(tel.east_m[idx], tel.north_m[idx])
    near = dist <= np.maximum(2.0 * est.radius_m, near_distance_m)
    first, last = _near_span_bounds(run.time_s, near, run.soft_reset, max_gap_s)
    records, in_thermal = _cut_records_fast(flight, idx, run, first, last, wind, rules)
    return TrackResult(**_result_fields(flight, idx, run, wind, preset, model, notes, displacement),
                       thermals=records, in_thermal=in_thermal)


def _result_fields(flight: Flight, idx: np.ndarray, run, wind: WindSeries, preset: ThermalFilterPreset, model,
                   notes: list[str], displacement) -> dict:
    """The fields of track_flight's TrackResult from the run (all but the records and the in-thermal flags)."""
    return dict(flight=flight, index=idx, time_s=run.time_s, w_hat_mps=run.w_hat_mps, state=run.state,
                covariance=run.covariance, soft_reset=run.soft_reset, wind=wind, preset=preset, model=str(model),
                notes=tuple(notes), wind_source=run.wind_source,
                drift_mps=np.column_stack([run.wind_east_mps, run.wind_north_mps]),
                memory=run.memory, memory_count=run.memory_count, wind_displacement_m=displacement)


def _compiled_run_fits(memory, progress, backend: str, model, n_steps: int) -> bool:
    """Whether ``track_flight(run_backend="compiled")`` can take the compiled run: no memory,
    no progress bar, one kernel call (the reference's chunking), the compiled filter
    available for the model (else the reference runs, with its own choice of backend)."""
    if memory is not None or progress is not None or backend == "numpy" or n_steps > _ONE_CALL_STEPS:
        return False
    if model not in ("wharington", "gedeon"):
        return False
    return compiled("thermaltrack.flightlog.track_kernels").NUMBA_AVAILABLE   # built, or numba there


def _step_wind(time_s: np.ndarray, idx: np.ndarray, wind: WindSeries,
               displacement: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray | None:
    """The wind over each filter step [n, 2] (ENU [m/s]): the series' displacement between
    the two fixes over their spacing (``displacement``, at every fix, when the caller has it);
    None for no wind (no drift)."""
    if wind.is_calm_assumption:
        return None
    de_all, dn_all = displacement if displacement is not None else wind.displacement(time_s)
    t_used = time_s[idx]
    wind_mps = np.full((time_s.size, 2), np.nan)
    wind_mps[idx[1:], 0] = np.diff(de_all[idx]) / np.diff(t_used)
    wind_mps[idx[1:], 1] = np.diff(dn_all[idx]) / np.diff(t_used)
    wind_mps[idx[0]] = 0.0
    return wind_mps


def _near_spans(t: np.ndarray, near: np.ndarray, reset: np.ndarray, max_gap_s: float) -> list[tuple[int, int]]:
    """Runs of "near" steps (first, last), cut at every soft reset, gaps up to ``max_gap_s`` bridged
    (:func:`_near_span_bounds` as a list of pairs)."""
    first, last = _near_span_bounds(t, near, reset, max_gap_s)
    return list(zip(first.tolist(), last.tolist()))


def _near_span_bounds(t: np.ndarray, near: np.ndarray, reset: np.ndarray, max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The first and last steps [k] of the runs of "near" steps, cut at every soft reset, gaps up
    to ``max_gap_s`` bridged.

    In one pass over the near steps (a flight has hundreds of soft resets: a loop over the
    pieces between them cost more than the filter, docs/maps.md): a run starts at the first
    near step, after a reset (its piece, the count of resets so far, changes) or after a gap.
    """
    sel = np.flatnonzero(near)
    if sel.size == 0:
        return sel, sel
    piece = np.cumsum(np.asarray(reset, bool))[sel]
    new = np.ones(sel.size, bool)
    new[1:] = (piece[1:] != piece[:-1]) | (np.diff(t[sel]) > max_gap_s)
    first = np.flatnonzero(new)
    last = np.append(first[1:] - 1, sel.size - 1)
    return sel[first], sel[last]


def _cut_records_fast(flight: Flight, idx: np.ndarray, run, first: np.ndarray, last: np.ndarray, wind: WindSeries,
                      rules: tuple[float, float, float]) -> tuple[list[ThermalRecord], np.ndarray]:
    """:func:`_cut_records` (the reference, the same records bit for bit: tests/test_maps_records.py)
    with its per-flight passes cut to the spans that can be thermals: of a flight's ~130 spans
    (most a few steps after a soft reset) a handful pass the length rules, so the height gain
    is taken at their ends only, the turn from the headings inside them only (the same element
    arithmetic as the whole-flight pass, so the same sums), and the records are built in one go."""
    min_duration_s, min_strength_mps, min_turn_deg = rules
    tel = flight.telemetry
    t, z = run.time_s, run.w_hat_mps
    in_thermal = np.zeros(idx.size, bool)
    long_enough = (last - first >= 2) & ~(t[last] - t[first] < min_duration_s)
    s0, s1 = first[long_enough], last[long_enough]
    alt = np.asarray(tel.alt_m, float)   # the records' one datum (_cut_records)
    gain = alt[idx[s1]] - alt[idx[s0]]
    climbing = gain > 0
    s0, s1, gain = s0[climbing], s1[climbing], gain[climbing]
    east, north = tel.east_m, tel.north_m
    min_turn_rad = np.radians(min_turn_deg)
    kept: list[tuple[int, int, float, float]] = []
    for a, b, g in zip(s0.tolist(), s1.tolist(), gain.tolist()):
        mean_w = float(np.mean(z[a:b + 1]))
        if mean_w < min_strength_mps:
            continue
        # the ground track's headings at steps a..b (step 0 has none: NaN, as in _cut_records)
        # and the turns between them at a+1..b
        k = idx[max(a - 1, 0):b + 1]
        heading = np.arctan2(np.diff(east[k]), np.diff(north[k]))
        if a == 0:
            heading = np.concatenate([[np.nan], heading])
        dpsi = np.nan_to_num((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
        if abs(np.sum(dpsi)) < min_turn_rad:
            continue  # no full circle: the centre is not observable (thesis 4.1), e.g. a launch
        in_thermal[a:b + 1] = True
        kept.append((a, b, g, mean_w))
    return _records(flight, idx, run, kept, wind), in_thermal


def _records(flight: Flight, idx: np.ndarray, run, kept: list[tuple[int, int, float, float]],
             wind: WindSeries) -> list[ThermalRecord]:
    """:func:`_record` for every kept span at once: each number by the same arithmetic on the
    records' arrays, then the records built from plain floats."""
    if not kept:
        return []
    alt = np.asarray(flight.telemetry.alt_m)
    s0 = np.array([k[0] for k in kept], dtype=np.int64)
    s1 = np.array([k[1] for k in kept], dtype=np.int64)
    base = [float(np.min(alt[idx[a:b + 1]])) for a, b in zip(s0.tolist(), s1.tolist())]
    top = [float(np.max(alt[idx[a:b + 1]])) for a, b in zip(s0.tolist(), s1.tolist())]
    return _records_of(flight, run, s0, s1, [k[2] for k in kept], [k[3] for k in kept], base, top, wind)


def _records_of(flight: Flight, run, s0: np.ndarray, s1: np.ndarray, gain, mean_w, base, top,
                wind: WindSeries) -> list[ThermalRecord]:
    """The records of steps ``s0[k]..s1[k]`` with their height gain, mean energy rate, base and
    top (:func:`_records`, :func:`.track_compiled.cut_records_compiled`): every number from the records'
    arrays, then the records built from plain floats."""
    if len(s0) == 0:
        return []
    tel = flight.telemetry
    s0, s1 = np.asarray(s0, np.int64), np.asarray(s1, np.int64)
    pts_e, pts_n = _record_points_at(run, s0, s1)
    t, state, cov = run.time_s, np.asarray(run.state, float), run.covariance
    Pc = cov[s1]
    we, wn = wind.at(0.5 * (t[s0] + t[s1]))
    as_list = (lambda v: v.tolist() if isinstance(v, np.ndarray) else list(v))
    cols = zip(t[s0].tolist(), t[s1].tolist(), pts_e[:, 1].tolist(), pts_n[:, 1].tolist(),
               state[s1, 0].tolist(), state[s1, 1].tolist(), np.sqrt(Pc[:, 0, 0]).tolist(), np.sqrt(Pc[:, 1, 1]).tolist(),
               Pc[:, 2, 2].tolist(), Pc[:, 3, 3].tolist(), Pc[:, 2, 3].tolist(), as_list(base), as_list(top), we.tolist(),
               wn.tolist(), s0.tolist(), s1.tolist(), as_list(gain), as_list(mean_w))
    source = run.wind_source
    utc = flight.utc
    # built without the generated __init__ (_made), their latitudes and longitudes (base, mid,
    # top) left to the open geodesy batch (map's: one conversion for a worker's batch), else now
    out = [_made(ThermalRecord, index=k + 1, start_s=t0, end_s=t1, start_utc=utc(t0), end_utc=utc(t1),
                 east_m=e_m, north_m=n_m, strength_mps=W, radius_m=R, strength_sd_mps=sw, radius_sd_m=sr,
                 centre_cov_m2=(ve, vn, c), mean_climb_mps=g / (t1 - t0), height_gain_m=g, base_m=lo_m, top_m=hi_m,
                 mean_w_hat_mps=mw, drift_east_mps=w_e, drift_north_mps=w_n, n_samples=b - a + 1, wind_source=source)
           for k, (t0, t1, e_m, n_m, W, R, sw, sr, ve, vn, c, lo_m, hi_m, w_e, w_n, a, b, g, mw) in enumerate(cols)]
    _GeodesyBatch.current().add(pts_e, pts_n, tel.home, out)
    return out


def _cut_records(flight: Flight, idx: np.ndarray, run, spans: list[tuple[int, int]], wind: WindSeries,
                 rules: tuple[float, float, float]) -> tuple[list[ThermalRecord], np.ndarray]:
    """The spans that are thermals (long enough, climbing, lift, a full circle) as records,
    and the in-thermal flag per step (the superlog's soaring latch).

    The readable reference of :func:`_cut_records_fast`, which :func:`track_flight` runs."""
    min_duration_s, min_strength_mps, min_turn_deg = rules
    tel = flight.telemetry
    t, z = run.time_s, run.w_hat_mps
    # record altitudes (gain, mean climb, base, top) all from alt_m (GNSS, MSL, when the log
    # has it): one datum for the four numbers and for KML/CUP, which want MSL heights
    h_climb = np.asarray(tel.alt_m, float)[idx]
    # net turn of the ground track between used samples [rad], for the "circled" test
    heading = np.arctan2(np.diff(tel.east_m[idx], prepend=np.nan), np.diff(tel.north_m[idx], prepend=np.nan))
    dpsi = np.nan_to_num((np.diff(heading, prepend=np.nan) + np.pi) % (2 * np.pi) - np.pi)
    in_thermal = np.zeros(idx.size, bool)
    kept: list[tuple[int, int, float, float]] = []
    # most spans are a few steps after a soft reset: the length and duration rules for all at once
    se = np.array(spans, dtype=np.int64).reshape(-1, 2)
    long_enough = (se[:, 1] - se[:, 0] >= 2) & ~(t[se[:, 1]] - t[se[:, 0]] < min_duration_s)
    for s0, s1 in se[long_enough].tolist():
        gain = h_climb[s1] - h_climb[s0]
        mean_w = float(np.mean(z[s0:s1 + 1]))
        if gain <= 0 or mean_w < min_strength_mps:
            continue
        if abs(np.sum(dpsi[s0 + 1:s1 + 1])) < np.radians(min_turn_deg):
            continue  # no full circle: the centre is not observable (thesis 4.1), e.g. a launch
        in_thermal[s0:s1 + 1] = True
        kept.append((s0, s1, float(gain), mean_w))
    # every record's three centres (base, mid, top) on the ground in one conversion for the flight
    pts_e, pts_n = _record_points(run, kept)
    lat, lon, _ = enu_to_geodetic(pts_e, pts_n, np.zeros(pts_e.shape), tel.home)
    records = [_record(flight, idx, run, s0, s1, k + 1, gain, mean_w, wind, pts_e[k], pts_n[k], lat[k], lon[k])
               for k, (s0, s1, gain, mean_w) in enumerate(kept)]
    return records, in_thermal


def _record_points(run, kept: list[tuple[int, int, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """``[k, 3]`` east and north [m] of each record's centre at its start, mid time and end: the
    filter's estimate at the end, in the air-mass frame, moved by the drift to those times."""
    return _record_points_at(run, np.array([k[0] for k in kept], dtype=np.int64),
                             np.array([k[1] for k in kept], dtype=np.int64))


def _record_points_at(run, s0: np.ndarray, s1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_record_points` of the records of steps ``s0[k]..s1[k]``."""
    t, est = run.time_s, run.estimate
    drift = run.drift_m
    de, dn = drift[:, 0], drift[:, 1]  # the air mass's displacement since the first fix [m]
    ge, gn = np.asarray(est.east_m, float)[s1], np.asarray(est.north_m, float)[s1]
    ce, cn = ge - de[s1], gn - dn[s1]  # the centre in the air-mass frame, moved to the record's times
    tm = 0.5 * (t[s0] + t[s1])
    return (np.column_stack([ce + de[s0], ce + np.interp(tm, t, de), ge]).reshape(-1, 3),
            np.column_stack([cn + dn[s0], cn + np.interp(tm, t, dn), gn]).reshape(-1, 3))


def _record(flight: Flight, idx: np.ndarray, run, s0: int, s1: int, index: int, gain: float, mean_w: float,
            wind: WindSeries, pts_e: np.ndarray, pts_n: np.ndarray, lat: np.ndarray, lon: np.ndarray) -> ThermalRecord:
    """One record of steps ``s0..s1``: the filter's estimate at its end, the centre drifting over it
    (``pts_*``, ``lat``/``lon`` [3]: the centre at its start, mid time and end, :func:`_record_points`)."""
    tel = flight.telemetry
    t, est = run.time_s, run.estimate
    W, R = (float(getattr(est, k)[s1]) for k in ("strength_mps", "radius_m"))
    tm = 0.5 * (t[s0] + t[s1])
    Pc = run.covariance[s1]
    alt = tel.alt_m[idx[s0:s1 + 1]]
    we, wn = wind.at(tm)
    dur = float(t[s1] - t[s0])
    return ThermalRecord(
        index=index, start_s=float(t[s0]), end_s=float(t[s1]),
        start_utc=flight.utc(t[s0]), end_utc=flight.utc(t[s1]),
        lat_deg=float(lat[1]), lon_deg=float(lon[1]), base_lat_deg=float(lat[0]), base_lon_deg=float(lon[0]),
        top_lat_deg=float(lat[2]), top_lon_deg=float(lon[2]), east_m=float(pts_e[1]), north_m=float(pts_n[1]),
        strength_mps=float(W), radius_m=float(R), strength_sd_mps=float(np.sqrt(Pc[0, 0])),
        radius_sd_m=float(np.sqrt(Pc[1, 1])), centre_cov_m2=(float(Pc[2, 2]), float(Pc[3, 3]), float(Pc[2, 3])),
        mean_climb_mps=gain / dur, height_gain_m=gain, base_m=float(np.min(alt)), top_m=float(np.max(alt)),
        mean_w_hat_mps=mean_w, drift_east_mps=float(we), drift_north_mps=float(wn), n_samples=int(s1 - s0 + 1),
        wind_source=run.wind_source)


@dataclass(frozen=True)
class ClimbMatch:
    """A circling climb and whether a thermal record matched it."""

    climb: CirclingSegment
    matched: bool
    overlap_fraction: float
    distance_m: float   #: from the climb's mean aircraft position to the nearest overlapping record's centre


def match_climbs(climbs: list[CirclingSegment], result: TrackResult, *, min_overlap: float = 0.5,
                 max_distance_m: float = 600.0, backend: str = "numpy") -> list[ClimbMatch]:
    """Match circling climbs to thermal records.

    A climb is matched when the thermal records cover at least ``min_overlap`` of its
    duration and the nearest overlapping record's centre track (ground frame, at the
    climb's times) passes within ``max_distance_m`` of where the aircraft circled.
    ``backend="compiled"``: the loops over climbs and records in one compiled pass
    (:func:`.track_kernels.climb_matches`, the same numbers: tests/test_track_kernels.py; a
    run whose times are not ordered and finite takes this reference), the archive path's.
    """
    if backend not in ("numpy", "compiled"):
        raise ConfigurationError(f"backend must be numpy or compiled, got {backend!r}")
    out = []
    t = result.time_s
    est = result.estimate
    # the steps of [lo, hi] are a slice of a time-ordered run (the same steps, so the same means)
    ordered = bool(np.all(np.diff(t) >= 0)) if climbs and result.thermals else False
    if ordered and backend == "compiled":
        tk = compiled("thermaltrack.flightlog.track_kernels")
        c_t = np.array([(c.start_s, c.end_s, c.east_m, c.north_m) for c in climbs], float).reshape(-1, 4)
        r_t = np.array([(r.start_s, r.end_s) for r in result.thermals], float).reshape(-1, 2)
        if tk.NUMBA_AVAILABLE and np.all(np.isfinite(t)) and np.all(np.isfinite(c_t[:, :2])) and np.all(np.isfinite(r_t)):
            covered, best = tk.climb_matches(t, np.ascontiguousarray(est.east_m, float), np.ascontiguousarray(est.north_m, float),
                                          *(np.ascontiguousarray(c_t[:, j]) for j in range(4)),
                                          np.ascontiguousarray(r_t[:, 0]), np.ascontiguousarray(r_t[:, 1]))
            for c, cov, b in zip(climbs, covered.tolist(), best.tolist()):
                frac = cov / c.duration_s if c.duration_s > 0 else 0.0
                out.append(ClimbMatch(c, bool(frac >= min_overlap and b <= max_distance_m), float(frac), float(b)))
            return out
    for c in climbs:
        covered = 0.0
        best = np.inf
        for r in result.thermals:
            lo, hi = max(c.start_s, r.start_s), min(c.end_s, r.end_s)
            if hi <= lo:
                continue
            covered += hi - lo
            if ordered:
                m = slice(int(np.searchsorted(t, lo, "left")), int(np.searchsorted(t, hi, "right")))
            else:
                m = (t >= lo) & (t <= hi)
            ce = est.east_m[m]
            cn = est.north_m[m]
            if ce.size:
                best = min(best, float(np.hypot(np.mean(ce) - c.east_m, np.mean(cn) - c.north_m)))
        frac = covered / c.duration_s if c.duration_s > 0 else 0.0
        out.append(ClimbMatch(c, bool(frac >= min_overlap and best <= max_distance_m), float(frac), float(best)))
    return out
