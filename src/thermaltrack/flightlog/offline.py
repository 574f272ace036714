"""Thermals of a recorded flight a pilot can trust: segmentation, smoothing, one fit per climb.

The filter (:mod:`.tracking`) runs forward, as it would in the air. For a recorded
flight the whole log is known, and this module uses it:

1. **Flights** within the file (:mod:`.segments`): take-off, landing, relaunch.
2. **Climbs** (:mod:`.climbs`): circling pieces, one per core, labelled *thermal*
   (mean climb and gain above the stated thresholds) or *circling without lift*.
3. **Smoothing**: the filter's history in the frame drifting with the air is run back
   through the unscented RTS smoother (Särkkä 2008; :mod:`thermaltrack.estimation.smoother`):
   each step's estimate then uses every sample of its piece between soft resets, after
   it as well as before.
4. **One fit per thermal** (:mod:`thermaltrack.estimation.thermal_fit`): W, R and the
   centre from all the climb's samples at once, started from the smoothed filter
   estimate, with the circles' centroid as the centre's prior (sd half a circle radius,
   truncated to the circled area unless the data exclude it), its covariance, and flags
   where the data did not determine W or R or the centre was bounded by the circles.

Centres are in the air-mass frame (a thermal drifts with the wind); on the ground the
centre at time ``t`` is ``c_air + D(t)``, ``D`` the wind's displacement since the first
fix; ``base_*`` is at the climb's start, ``top_*`` at its end, ``lat/lon`` at mid time.
The centre's covariance is the fit's; the wind's own error (about 0.5 m/s, drifting the
centre 0.5 m per second of climb) is not in it: it moves base and top, not the centre
at mid time, to first order.
"""
from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..estimation.smoother import urts_smooth
from ..estimation.thermal_fit import ThermalFit, ThermalFitConfig, _made, ellipse_axes, fit_thermal, fit_thermals
from ..presets import NOISE_SCALINGS
from .climbs import Climb, ClimbConfig, find_climbs
from .deferred import _Deferred, _GeodesyBatch, batched_geodesy, fill_each  # noqa: F401 (batched_geodesy: in __all__)
from .flight import Flight
from .segments import FlightSegment, SegmentConfig, flight_segments
from .tracking import ThermalSpan, TrackResult

__all__ = ["OfflineThermal", "OfflineResult", "offline_thermals", "batched_geodesy", "ELLIPSE_PROBABILITY", "MEASURED", "AT_BOUND",
           "NOT_DETERMINED", "segment_statistics"]

#: the probability of the reported centre ellipse (Gaussian, 2 dof: 2.45 sigma)
ELLIPSE_PROBABILITY = 0.95
MEASURED = "measured"
AT_BOUND = "at bound"
NOT_DETERMINED = "not determined"


def _status(at_bound: bool, determined: bool) -> str:
    return AT_BOUND if at_bound else (MEASURED if determined else NOT_DETERMINED)


@dataclass(frozen=True, eq=False)
class OfflineThermal(_Deferred, ThermalSpan):
    """One thermal (a climb in one core) with its fitted centre, W, R and what is known of them."""

    index: int
    flight: int                 #: flight segment number (1-based; 0 when outside every segment)
    start_s: float
    end_s: float
    start_utc: _dt.datetime | None
    end_utc: _dt.datetime | None
    lat_deg: float              #: centre at mid time (ground)
    lon_deg: float
    base_lat_deg: float
    base_lon_deg: float
    top_lat_deg: float
    top_lon_deg: float
    east_m: float               #: centre at mid time, local ENU (ground) [m]
    north_m: float
    strength_mps: float         #: W of the fit (see strength_status before using it)
    radius_m: float
    strength_sd_mps: float
    radius_sd_m: float
    strength_status: str        #: "measured", "at bound" or "not determined"
    radius_status: str
    centre_cov_m2: tuple[float, float, float]   #: (var_e, var_n, cov_en) [m^2]
    mean_climb_mps: float
    height_gain_m: float
    base_m: float
    top_m: float
    mean_w_hat_mps: float
    drift_east_mps: float
    drift_north_mps: float
    n_samples: int
    turns: float
    circle_radius_m: float
    circle_east_m: float        #: the circles' centroid at mid time (ground) [m]
    circle_north_m: float
    filtered_east_m: float      #: the forward filter's centre at the climb's end (ground, mid-time drift)
    filtered_north_m: float
    smoothed_east_m: float      #: the smoothed filter's centre at mid time (ground)
    smoothed_north_m: float
    fit: ThermalFit = field(repr=False)

    @property
    def ellipse_m(self) -> tuple[float, float, float]:
        """(semi-major, semi-minor [m], azimuth [deg]) of the ELLIPSE_PROBABILITY ellipse."""
        ve, vn, c = self.centre_cov_m2
        return ellipse_axes(np.array([[ve, c], [c, vn]]), ELLIPSE_PROBABILITY)

    @property
    def centre_status(self) -> str:
        """"fitted", "bounded by the circles" (the data's optimum lay outside the circled area,
        which they do not exclude: the centre is the area's best point) or "outside the circles"."""
        return self.fit.centre_status

    @property
    def strength_measured(self) -> bool:
        return self.strength_status == MEASURED

    @property
    def radius_measured(self) -> bool:
        return self.radius_status == MEASURED


@dataclass(frozen=True, eq=False)
class OfflineResult(_Deferred):
    thermals: list[OfflineThermal]
    no_lift: list[Climb]                #: circling without lift (never thermals)
    climbs: list[Climb]                 #: every circling piece, thermal or not
    segments: list[FlightSegment]
    climb_config: ClimbConfig
    smoothed_state: np.ndarray          #: [m, 4] smoothed filter state (ground frame), NaN outside smoothed pieces
    notes: tuple[str, ...] = ()


def _all_plus_zero(x: np.ndarray) -> bool:
    """Every value of ``x`` is +0.0 (not -0.0: x - (-0.0) turns a -0.0 into +0.0)."""
    return not (x.any() or np.signbit(x).any())


def _segment_of(segments: list[FlightSegment], t: float) -> int:
    for s in segments:
        if s.takeoff_s <= t <= s.landing_s:
            return s.index
    return 0


def offline_thermals(flight: Flight, result: TrackResult, *, w_fit_mps: np.ndarray | None = None,
                     climb_config: ClimbConfig = ClimbConfig(), fit_config: ThermalFitConfig = ThermalFitConfig(),
                     segment_config: SegmentConfig = SegmentConfig(), backend: str = "auto") -> OfflineResult:
    """Flights, climbs and one fitted thermal per climb (module docstring).

    ``w_fit_mps`` : ``[n]`` the energy rate the fits use, per telemetry sample: the rate
    *before* its low-pass (default: the filter's, ``result.w_hat_mps``). A first-order
    low-pass delays the once-per-circle signal of an off-centre core by
    ``atan(omega tau)``: 45 deg in a paraglider's 19 s circle at the netto's 3 s, 30 deg
    in a sailplane's 33 s one; fitted to the delayed signal, the centre comes out turned by
    that angle about the circles' centroid (``docs/flights.md``, "The low-pass's lag").

    ``backend``: ``"auto"`` runs the segments, the climbs, the smoother and the fits on the
    compiled kernels of :mod:`thermaltrack.estimation.offline_kernels` (their ahead-of-time
    build when there is one, else numba's JIT) when numba is installed, else the numpy
    references; ``"numpy"`` always the references. The two give the same thermals (the
    climbs and segments bit for bit, the fits within rounding; tests/test_offline_kernels.py).
    """
    if backend not in ("auto", "numpy"):
        raise ValueError(f"backend must be auto or numpy, got {backend!r}")
    tel = flight.telemetry
    t_all = tel.time_s
    disp = result.wind_displacement_m if result.flight is flight else None   # the run's, when it has it
    de_all, dn_all = disp if disp is not None else result.wind.displacement(t_all)
    if disp is None and _all_plus_zero(de_all) and _all_plus_zero(dn_all):
        # no wind (its displacement +0.0 everywhere): the air-mass frame is the ground's, the
        # very arrays (x - +0.0 is x, bit for bit), so the climbs take the ground track's
        # headings for the air's instead of computing them again
        ea, na = tel.east_m, tel.north_m
    else:
        ea = tel.east_m - de_all
        na = tel.north_m - dn_all
    alt = np.asarray(tel.alt_m, float)
    found: list = []

    def segments() -> list[FlightSegment]:   # the flights in the file, once (map never reads them)
        if not found:
            found.append(flight_segments(t_all, tel.east_m, tel.north_m, alt, config=segment_config, backend=backend))
        return found[0]

    climbs = find_climbs(t_all, ea, na, np.asarray(flight.climb_alt_m, float), east_m=tel.east_m,
                         north_m=tel.north_m, config=climb_config, backend=backend)
    idx = result.index
    if w_fit_mps is not None:
        w_fit_mps = np.asarray(w_fit_mps, float)
        if w_fit_mps.shape != t_all.shape:
            raise ValueError(f"w_fit_mps has shape {w_fit_mps.shape}, telemetry has {t_all.size} samples")
    w_all = np.full(t_all.size, np.nan)   # the fits' energy rate at the samples the filter used, NaN elsewhere
    if any(c.is_thermal for c in climbs):   # (only a thermal is fitted)
        w_all[idx] = result.w_hat_mps if w_fit_mps is None else w_fit_mps[idx]
    ok = _compiled_kernels(backend)
    if ok is None:   # the reference: the smoother piece by piece through urts_smooth, one fit_thermal a climb
        sm = _PieceSmoother(result, de_all[idx], dn_all[idx], backend)
        fitted, notes = _fit_climbs(climbs, result, sm, ea, na, alt, w_all, fit_config, backend)
        sm_ground = sm.smoothed.copy()
        sm_ground[:, 2] += de_all[idx]
        sm_ground[:, 3] += dn_all[idx]
    else:
        fitted, notes, sm_ground = _fit_climbs_compiled(ok, climbs, result, de_all[idx], dn_all[idx], ea, na, alt,
                                                        w_all, fit_config)
    if not fitted:   # no thermal to fit (four flights in ten on the synthetic archive): nothing more to find
        thermals = []
    else:
        thermals = _thermals(flight, fitted, result, ok, t_all, de_all, dn_all, alt, w_all)
    no_lift = [c for c in climbs if not c.is_thermal]
    if callable(sm_ground):   # the compiled path: the whole smoothed history and the flights in the file when read
        fill_each(thermals, "flight", lambda: [_segment_of(segments(), 0.5 * (th.start_s + th.end_s)) for th in thermals])
        return _made(OfflineResult, thermals=thermals, no_lift=no_lift, climbs=climbs, climb_config=climb_config,
                     notes=tuple(notes), _deferred={"smoothed_state": sm_ground,
                                                    "segments": lambda: {"segments": segments()}})
    for th in thermals:
        th.__dict__["flight"] = _segment_of(segments(), 0.5 * (th.start_s + th.end_s))
    return OfflineResult(thermals, no_lift, climbs, segments(), climb_config, sm_ground, tuple(notes))


def _thermals(flight: Flight, fitted: list[tuple], result: TrackResult, ok, t_all: np.ndarray, de_all: np.ndarray,
              dn_all: np.ndarray, alt: np.ndarray, w_all: np.ndarray) -> list[OfflineThermal]:
    """The records of the fitted climbs (:func:`_thermal`), their latitudes and longitudes with
    the open geodesy batch's, else now."""
    tel = flight.telemetry
    # the air's displacement at every thermal's start, mid and end time, and the centres
    # there on the ground, in one interpolation and one conversion for the flight
    tq = np.array([(c.start_s, 0.5 * (c.start_s + c.end_s), c.end_s) for c, *_ in fitted]).reshape(-1)
    drift = np.column_stack([np.interp(tq, t_all, de_all), np.interp(tq, t_all, dn_all)]).reshape(-1, 3, 2)
    centre = np.array([f.state[2:] for _, f, *_ in fitted]).reshape(-1, 1, 2) + drift
    we, wn = result.wind.at(tq[1::3])   # the wind at mid time
    drift, we, wn = drift.tolist(), we.tolist(), wn.tolist()
    if ok is None:
        stats = [_thermal_stats(a_sl, w_sl) for _, _, a_sl, w_sl, *_ in fitted]
    else:   # every thermal's base, top and mean energy rate in one call (the same bits)
        spans = np.array([(c.start, c.end) for c, *_ in fitted], np.int64).reshape(-1, 2)
        stats = ok.thermal_stats(alt, np.ascontiguousarray(w_all), spans, np.empty((spans.shape[0], 3))).tolist()
    thermals = [_thermal(flight, c, fit, i + 1, stats[i], x_end, x_mid, drift[i], we[i], wn[i])
                for i, (c, fit, _, _, x_end, x_mid) in enumerate(fitted)]
    _GeodesyBatch.current().add(centre[..., 0], centre[..., 1], tel.home, thermals)
    return thermals


def _compiled_kernels(backend: str):
    """The compiled offline kernels for ``backend`` (None: the numpy references)."""
    if backend == "numpy":
        return None
    from ..estimation.kernel_aot import offline_kernels

    ok = offline_kernels()  # built ahead of time when it is (no numba start), else the JIT's
    return ok if ok.NUMBA_AVAILABLE else None


def _climb_steps(cands: list[Climb], result: TrackResult, w_all: np.ndarray) -> tuple[list, list, list, list, list[str]]:
    """Every thermal's filter steps (start, end, mid), for the flight at once, and which of
    them have enough samples to fit (their indices in ``cands``; the others a note each)."""
    rt = result.time_s
    last = rt.size - 1
    st = np.array([c.start_s for c in cands])
    en = np.array([c.end_s for c in cands])
    j0s = np.searchsorted(rt, st).tolist()
    j1s = np.minimum(np.searchsorted(rt, en), last).tolist()
    jms = np.minimum(np.searchsorted(rt, 0.5 * (st + en)), last).tolist()
    fin = np.isfinite(w_all)   # the samples with an energy rate in each climb (a few climbs a flight)
    n_w = [int(np.count_nonzero(fin[c.start:c.end + 1])) for c in cands]
    keep, notes = [], []
    for i, c in enumerate(cands):
        if j1s[i] - j0s[i] < 5 or n_w[i] < 6:
            notes.append(f"climb at {c.start_s:.0f} s: fewer than 6 samples with an energy rate, not fitted")
        else:
            keep.append(i)
    return j0s, j1s, jms, keep, notes


def _fit_climbs_compiled(ok, climbs: list[Climb], result: TrackResult, de: np.ndarray, dn: np.ndarray, ea: np.ndarray,
                         na: np.ndarray, alt: np.ndarray, w_all: np.ndarray,
                         fit_config: ThermalFitConfig) -> tuple[list[tuple], list[str], Callable[[], dict]]:
    """:func:`_fit_climbs` and the smoothed history on the compiled kernels, in two calls a
    flight: :func:`~thermaltrack.estimation.offline_kernels.rts_pieces_frame` (the pieces the
    fitted climbs touch moved into the air-mass frame and smoothed, what ``_PieceSmoother``
    does with ``rts_pieces_means``) and :func:`~thermaltrack.estimation.thermal_fit.fit_thermals`
    (every climb's fit). The same numbers bit for bit (tests/test_offline_kernels.py). ``de``,
    ``dn``: the wind's displacement at each filter step. Returns _fit_climbs' pair and a
    function returning ``{"smoothed_state": ...}``, the smoothed state in the ground frame
    (NaN outside the smoothed pieces) for :class:`OfflineResult`'s deferred field: the fits
    need the smoothed state only at their mid times, so only the pieces holding one are
    smoothed first, and only from their end down to the earliest of them (half the steps on
    the synthetic archive); ``map`` never reads the rest."""
    T = result.time_s.size
    cands = [c for c in climbs if c.is_thermal]
    fitted: list[tuple] = []
    keep: list[int] = []
    notes: list[str] = []
    if cands:
        j0s, j1s, jms, keep, notes = _climb_steps(cands, result, w_all)
    # the pieces between soft resets that the fitted climbs' steps touch (_PieceSmoother.pieces):
    # [a, b, a] rows for the smoothed history, and for the fits' seeds now only the pieces
    # holding a mid time, from their end down to the earliest (the rest when it is read)
    pieces = np.zeros((0, 3), np.int64)
    preset = result.preset
    pn = np.ascontiguousarray(preset.process_noise, float)
    scaling = NOISE_SCALINGS.index(preset.process_noise_scaling)
    if keep:
        starts = np.concatenate([[0], np.flatnonzero(result.soft_reset[1:]) + 1, [T]])
        j0 = np.array([j0s[i] for i in keep])
        j1 = np.array([j1s[i] for i in keep])
        jm = np.array([jms[i] for i in keep])
        p0, p1, pm = np.searchsorted(starts, np.stack([j0, j1, jm]), side="right") - 1
        todo = sorted({p for a, b, lo in zip(p0.tolist(), p1.tolist(), (j1 >= j0).tolist()) if lo
                       for p in range(a, b + 1)})
        if todo:
            a = starts[todo]
            pieces = np.column_stack([a, starts[np.array(todo) + 1], a]).astype(np.int64)
        stop: dict[int, int] = {}
        for p, j in zip(pm.tolist(), jm.tolist()):
            stop[p] = min(stop.get(p, j), j)
        now = np.array([(starts[p], starts[p + 1], j) for p, j in sorted(stop.items())], np.int64).reshape(-1, 3)
        ms_air, ms_ground = np.empty((T, 4)), np.empty((T, 4))
        ok.rts_pieces_frame(result.state, result.covariance, result.time_s, de, dn, pn, scaling, now, ms_air, ms_ground)

    def smoothed_state() -> dict:   # the whole pieces, when read (rts_pieces_frame's rows: the same bits)
        air, ground = np.empty((T, 4)), np.empty((T, 4))
        ok.rts_pieces_frame(result.state, result.covariance, result.time_s, de, dn, pn, scaling, pieces, air, ground)
        return {"smoothed_state": ground}

    if not keep:
        return fitted, notes, smoothed_state
    sel = [cands[i] for i in keep]
    x_end = result.state[j1].copy()            # the filter's state at each climb's end, air-mass frame
    x_end[:, 2] -= de[j1]
    x_end[:, 3] -= dn[j1]
    x_mid = ms_air[jm]
    fits = fit_thermals(ea, na, w_all, np.array([(c.start, c.end) for c in sel], np.int64), seeds=x_mid,
                        circle_centres_m=np.array([(c.circle_east_m, c.circle_north_m) for c in sel]),
                        circle_radii_m=np.array([c.circle_radius_m for c in sel]), model=result.model,
                        noise_sd_mps=math.sqrt(result.preset.measurement_noise), config=fit_config)
    for c, fit, xe, xm in zip(sel, fits, x_end, x_mid):
        sl = slice(c.start, c.end + 1)
        fitted.append((c, fit, alt[sl], w_all[sl], xe, xm))
    return fitted, notes, smoothed_state


def _fit_climbs(climbs: list[Climb], result: TrackResult, sm: _PieceSmoother, ea: np.ndarray, na: np.ndarray,
                alt: np.ndarray, w_all: np.ndarray, fit_config: ThermalFitConfig,
                backend: str) -> tuple[list[tuple], list[str]]:
    """One fit per thermal climb with enough samples (the others a note each): the pieces
    of the smoothed history they need first, all at once, then each climb's fit started
    from the smoothed estimate at its mid time. Returns the fitted climbs' (climb, fit,
    heights, energy rates, filtered state at the end, smoothed state at mid time) and the
    notes."""
    fitted: list[tuple] = []
    cands = [c for c in climbs if c.is_thermal]
    if not cands:
        return fitted, []
    j0s, j1s, jms, keep, notes = _climb_steps(cands, result, w_all)
    noise_sd = math.sqrt(result.preset.measurement_noise)
    sm.smooth_all([(j0s[i], j1s[i]) for i in keep])   # every piece a fitted climb touches
    for i in keep:
        c, j1, jm = cands[i], j1s[i], jms[i]
        sl = slice(c.start, c.end + 1)
        fit = fit_thermal(ea[sl], na[sl], w_all[sl], seed=sm.smoothed[jm], circle_centre_m=(c.circle_east_m, c.circle_north_m),
                          circle_radius_m=c.circle_radius_m, model=result.model, noise_sd_mps=noise_sd,
                          config=fit_config, backend=backend)
        fitted.append((c, fit, alt[sl], w_all[sl], sm.x_air[j1], sm.smoothed[jm]))
    return fitted, notes


class _PieceSmoother:
    """The filter's history in the air-mass frame, smoothed (RTS) piece by piece between
    soft resets, each piece once and only where a thermal needs it.

    Only the smoothed means are kept (the stage reports them; the smoothed covariances
    are not used). With the compiled kernels (``backend`` not ``"numpy"``) the pieces go
    straight to :func:`~thermaltrack.estimation.offline_kernels.rts_pieces_means`, all of a
    flight's in one call, with the inputs :func:`~thermaltrack.estimation.smoother.urts_smooth`
    would give its compiled pass (the process noise and the zero drift computed once for the
    flight, not per piece): the same means, the same bits, without urts_smooth's per-call
    set-up and without the covariances' products; else through ``urts_smooth``."""

    def __init__(self, result: TrackResult, drift_east_m: np.ndarray, drift_north_m: np.ndarray,
                 backend: str = "auto"):
        t = result.time_s
        self.result = result
        self.x_air = result.state.copy()
        self.x_air[:, 2] -= drift_east_m
        self.x_air[:, 3] -= drift_north_m
        self.dt = np.diff(t, prepend=t[0] - (t[1] - t[0]) if t.size > 1 else 1.0)
        self.smoothed = np.full_like(self.x_air, np.nan)
        self.starts = np.concatenate([[0], np.flatnonzero(result.soft_reset[1:]) + 1, [t.size]])
        self.done: set[int] = set()
        self.backend = "numpy" if backend == "numpy" else "auto"
        self.ok = None
        if backend != "numpy":
            from ..estimation.kernel_aot import offline_kernels

            ok = offline_kernels()  # built ahead of time when it is (no numba start), else the JIT's
            if ok.NUMBA_AVAILABLE:
                self.ok = ok
                preset = result.preset
                # urts_smooth's q and drift (wind 0 in the air-mass frame: 0 * dt), for every step
                self.q = np.ascontiguousarray(np.asarray(preset.process_noise, float)
                                              * np.asarray(preset.noise_scale(self.dt), float)[:, None])
                self.drift = self.dt[:, None] * np.zeros(2)   # 0 * dt, as urts_smooth's zero wind
                self.cov = np.ascontiguousarray(result.covariance, float)

    def pieces(self, j0: int, j1: int) -> range:
        """The pieces that steps ``j0..j1`` touch (none when ``j1 < j0``)."""
        if j1 < j0:
            return range(0)
        p0, p1 = np.searchsorted(self.starts, [j0, j1], side="right") - 1
        return range(int(p0), int(p1) + 1)

    def smooth(self, j0: int, j1: int) -> None:
        """Smooth every piece that steps ``j0..j1`` touch (not done before)."""
        self.smooth_all([(j0, j1)])

    def smooth_all(self, spans: list[tuple[int, int]]) -> None:
        """Smooth every piece that the step spans ``(j0, j1)`` touch (not done before); with
        the compiled kernels all of them in one call."""
        todo = sorted({p for j0, j1 in spans for p in self.pieces(j0, j1)} - self.done)
        if not todo:
            return
        if self.ok is None:
            for p in todo:
                a, b = self.starts[p], self.starts[p + 1]
                sm = urts_smooth(self.x_air[a:b], self.result.covariance[a:b], self.dt[a:b], self.result.preset,
                                 soft_reset=np.zeros(b - a, bool), backend=self.backend)
                self.smoothed[a:b] = sm.state
        else:
            ab = np.column_stack([self.starts[todo], self.starts[np.array(todo) + 1]]).astype(np.int64)
            self.ok.rts_pieces_means(self.x_air, self.cov, self.q, self.drift, ab, self.smoothed)
        self.done.update(todo)


def _sqrt(x: float) -> float:
    """np.sqrt of a float (NaN below 0, not math.sqrt's error)."""
    return math.sqrt(x) if x >= 0.0 else math.nan


def _thermal_stats(alt_m: np.ndarray, w_hat_mps: np.ndarray) -> tuple[float, float, float]:
    """A thermal's base, top and mean energy rate from its samples (the reference of
    :func:`~thermaltrack.estimation.offline_kernels.thermal_stats`)."""
    finite = np.isfinite(w_hat_mps)
    if finite.any():   # np.nanmean's arithmetic: NaN as 0 in the sum, over the count of the rest
        wn_ = ~np.isnan(w_hat_mps)
        mean_w = float(np.where(wn_, w_hat_mps, 0.0).sum() / np.count_nonzero(wn_))
    else:
        mean_w = float("nan")
    return float(alt_m.min()), float(alt_m.max()), mean_w


def _thermal(flight: Flight, c: Climb, fit: ThermalFit, index: int, stats: tuple | list,
             filtered_air: np.ndarray, smoothed_air: np.ndarray,
             drift_m: list, wind_east_mps: float, wind_north_mps: float) -> OfflineThermal:
    """The record of one fitted climb: the air-mass centre moved to its start, mid and end times
    (``drift_m`` [3][2]: the air's displacement since the first fix at them; the wind at mid
    time); ``stats``: its base, top and mean energy rate (:func:`_thermal_stats`); its
    latitudes and longitudes come from :class:`_GeodesyBatch`, its flight segment number
    (``flight``) from the caller."""
    W, R, ce, cn = fit.state.tolist()
    (_, _), (dme, dmn), (_, _) = drift_m
    P = fit.covariance.tolist()
    base_m, top_m, mean_w = stats
    fe, fn = filtered_air[2:].tolist()
    se, sn = smoothed_air[2:].tolist()
    return _made(
        OfflineThermal, index=index, start_s=c.start_s, end_s=c.end_s,
        start_utc=flight.utc(c.start_s), end_utc=flight.utc(c.end_s),
        east_m=ce + dme, north_m=cn + dmn,
        strength_mps=W, radius_m=R, strength_sd_mps=_sqrt(P[0][0]), radius_sd_m=_sqrt(P[1][1]),
        strength_status=_status(fit.strength_at_bound, fit.strength_determined),
        radius_status=_status(fit.radius_at_bound, fit.radius_determined),
        centre_cov_m2=(P[2][2], P[3][3], P[2][3]),
        mean_climb_mps=c.mean_climb_mps, height_gain_m=c.height_gain_m,
        base_m=base_m, top_m=top_m,
        mean_w_hat_mps=mean_w,
        drift_east_mps=wind_east_mps, drift_north_mps=wind_north_mps, n_samples=fit.n_samples, turns=c.turns,
        circle_radius_m=c.circle_radius_m, circle_east_m=c.circle_east_m + dme,
        circle_north_m=c.circle_north_m + dmn,
        filtered_east_m=fe + dme, filtered_north_m=fn + dmn,
        smoothed_east_m=se + dme, smoothed_north_m=sn + dmn,
        fit=fit)


def segment_statistics(off: OfflineResult) -> list[dict]:
    """Per flight segment: times, heights, thermals, mean climb, time circling."""
    out = []
    for s in off.segments:
        ths = [th for th in off.thermals if th.flight == s.index]
        circ = [c for c in off.climbs if s.takeoff_s <= 0.5 * (c.start_s + c.end_s) <= s.landing_s]
        t_th = sum(th.duration_s for th in ths)
        out.append({
            "flight": s.index, "takeoff_s": round(s.takeoff_s, 1), "landing_s": round(s.landing_s, 1),
            "duration_s": round(s.duration_s, 1), "landed": s.landed, "takeoff_alt_m": round(s.takeoff_alt_m, 1),
            "landing_alt_m": round(s.landing_alt_m, 1), "max_alt_m": round(s.max_alt_m, 1),
            "thermals": len(ths), "circling_without_lift": sum(not c.is_thermal for c in circ),
            "time_in_thermals_s": round(t_th, 1),
            "mean_climb_mps": round(sum(th.height_gain_m for th in ths) / t_th, 3) if t_th > 0 else None,
            "height_gained_in_thermals_m": round(sum(th.height_gain_m for th in ths), 1),
        })
    return out
