"""The thesis's block diagram as one streaming object: telemetry in, orbit decision out.

```
TelemetrySample -> EnergyRate (eq. 2.14) -> ThermalUKF (section 3.5) -> SoaringController
                      w_hat                   estimate, P                 orbit centre, radius, reason
                   wind source -----------> (drift)
```

:class:`ThermalTracker` is that pipeline, written once for every telemetry source: the
closed-loop simulation (a batch of ``M`` aircraft, one per noise seed), the live MAVLink
companion (one aircraft) and recorded flights (:meth:`ThermalTracker.run`, the
whole-array form that :func:`thermaltrack.flightlog.tracking.track_flight` uses). Per
sample it

1. restarts the energy-rate low-pass and the filter at the aircraft when the sample is the
   first, or follows a gap longer than ``gap_reset_s`` (or time went backwards: a reboot);
2. turns the sample into w_hat (:class:`~thermaltrack.sensing.energy_rate.EnergyRate`; a
   sample the sensor cannot use gives NaN, which the filter skips);
3. takes the wind from the chosen source (``wind_source``, below) and updates the thermal
   UKF at the aircraft's position, the centre drifting with that wind (the filter's
   predict step, :mod:`thermaltrack.estimation.contract`);
4. asks the :class:`~thermaltrack.control.soaring.SoaringController`, and restarts the
   filter where the controller's automatic rule says (a thermal found);
5. with a thermal memory (``memory=``, :mod:`thermaltrack.estimation.memory`): hands it
   the filter's estimate, the energy rate, the aircraft's position and the same drift, so
   it remembers found thermals, drifts and ages them, merges and disproves them;

and returns a :class:`TrackerStep`. Positions are local ENU [m] about the source's home.

Wind sources (``wind_source``), as a real aircraft has them:

- ``"none"``: no drift, the thesis's filter (eq. 3.30 over the ground);
- ``"telemetry"``: the source's own wind estimate, ``sample.wind_east_mps,
  wind_north_mps`` (the autopilot's WIND / EKF wind, an IGC K record, the simulated
  autopilot's estimate): ArduPilot's AP_Soaring way;
- ``"estimated"``: our own estimator from :mod:`thermaltrack.sensing.wind`, one per
  aircraft, fed every sample (``wind_estimator`` chooses which); the default,
  :class:`~thermaltrack.sensing.wind.ThermalDriftEstimator`, starts from the aircraft's own
  wind triangle and, while it orbits a thermal the filter tracks, takes the thermal's own
  drift (the tracker hands it the filter's centre after every step through
  ``observe_thermal``, as it does for any estimator that has that method);
- ``"oracle"``: the true wind, given by a simulator with each call
  (``update(..., wind_mps=[M, 2])``), for comparison only.

A wind that is not known for a sample (no estimate yet, NaN, an invalid estimate) is no
drift for that step and counted in :attr:`ThermalTracker.n_wind_unknown`; the filter
itself refuses a non-finite or absurd value (``n_bad_wind``). The source's name is in
every step (:attr:`TrackerStep.wind_source`) and every output built on it.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError
from ..estimation.contract import ThermalEstimate
from ..estimation.thermal_ukf import ThermalUKF
from ..presets import ThermalFilterPreset, get_preset
from ..sensing.energy_rate import ENERGY_RATE_DEFAULT, EnergyRate, EnergyRateConfig
from ..telemetry import Telemetry, TelemetrySample
if TYPE_CHECKING:  # imported in ThermalTracker.__init__ when a memory is given
    from ..estimation.memory import MemoryParams, ThermalMemory
from .soaring import (
    AreaParams,
    AutoSoaring,
    AutoSoaringParams,
    ManualSwitch,
    OrbitParams,
    Reason,
    ScheduleSwitch,
    SoaringController,
    SoaringDecision,
)

__all__ = ["TrackerStep", "TrackerRun", "ThermalTracker", "WIND_SOURCES"]

#: the tracker's wind sources (module docstring)
WIND_SOURCES = ("none", "telemetry", "estimated", "oracle")


def _from_decision(name: str, doc: str) -> property:
    """A read-only property of a step that is the field ``name`` of its decision."""
    return property(lambda self: getattr(self.decision, name), doc=doc)


@dataclass(frozen=True)
class TrackerStep:
    """One pass of the pipeline for ``M`` aircraft (arrays ``[M]`` unless said), each field's
    meaning beside it; the controller's decision's fields are also read through the step
    (``soaring``, ``reason``, ``phase``, ``centre_east_m``, ``centre_north_m``, ``radius_m``).
    """

    time_s: NDArray                  #: sample time [s]
    dt_s: NDArray                    #: the step the filter took [s]
    w_hat_mps: NDArray               #: the energy rate the filter was given [m/s] (NaN: unusable sample, skipped)
    state: NDArray                   #: filter state ``[M, 4]`` (W [m/s], R [m], east [m], north [m]) after this step
    covariance: NDArray              #: its covariance ``[M, 4, 4]`` (order W, R, east, north)
    soft_reset: NDArray              #: bool: the filter's own soft reset (aircraft beyond its reset distance)
    fresh_start: NDArray             #: bool: filter and energy low-pass restarted (a first sample or a gap)
    restarted: NDArray               #: bool: the controller restarted the filter at the aircraft (a thermal found)
    decision: SoaringDecision        #: the controller's decision this step
    estimate: ThermalEstimate        #: ``state`` and ``covariance`` by name (fields ``[M]``)
    wind_east_mps: NDArray           #: the drift the filter was given, east [m/s] (0 where unknown)
    wind_north_mps: NDArray          #: the drift the filter was given, north [m/s] (0 where unknown)
    wind_known: NDArray              #: bool: the wind source had a wind for this sample
    wind_source: str = "none"        #: the tracker's wind source (one of ``WIND_SOURCES``)
    memory_found: NDArray | None = None  #: bool: the estimate was a thermal found this step (None: no memory)

    # the controller's decision's fields, read through the step
    soaring = _from_decision("soaring", "soaring on ``[M]``")
    reason = _from_decision("reason", "the controller's :class:`~thermaltrack.control.soaring.Reason` ``[M]``")
    phase = _from_decision("phase", "the automatic rule's :class:`~thermaltrack.control.soaring.Phase` ``[M]``")
    centre_east_m = _from_decision("centre_east_m", "orbit centre east ``[M]`` [m]")
    centre_north_m = _from_decision("centre_north_m", "orbit centre north ``[M]`` [m]")
    radius_m = _from_decision("radius_m", "orbit radius ``[M]`` [m]")

    def reason_name(self, i: int = 0) -> str:
        return Reason(int(self.decision.reason[i])).name


@dataclass(frozen=True, eq=False)
class TrackerRun:
    """A whole recorded flight through :meth:`ThermalTracker.run` (one aircraft), per used
    sample ``[m]`` (ground frame), each field's meaning beside it."""

    index: NDArray                   #: telemetry sample index of each filter step
    time_s: NDArray                  #: the step's sample time [s] ``[m]``
    dt_s: NDArray                    #: the step's length [s] ``[m]``
    w_hat_mps: NDArray               #: the energy rate given to the filter [m/s] ``[m]``
    state: NDArray                   #: the filter after each step ``[m, 4]`` (W, R, east, north)
    covariance: NDArray              #: its covariance ``[m, 4, 4]``
    soft_reset: NDArray              #: bool ``[m]``: the filter's soft reset
    fresh_start: NDArray             #: bool ``[m]``: a restart at a gap (``gap_reset_s``)
    wind_east_mps: NDArray           #: drift east each step was given [m/s] ``[m]`` (0 where unknown)
    wind_north_mps: NDArray          #: drift north each step was given [m/s] ``[m]`` (0 where unknown)
    wind_known: NDArray              #: bool ``[m]``: the wind source had a wind
    wind_source: str                 #: the tracker's wind source
    #: with ``ThermalTracker(memory=...)``: the memory after the flight (its events log what
    #: it remembered, when); None without one
    memory: ThermalMemory | None = None
    memory_count: NDArray | None = None  #: remembered thermals after each step ``[m]`` (None: no memory)

    @property
    def estimate(self) -> ThermalEstimate:
        """The estimates by name, fields ``[m]``."""
        return ThermalEstimate.from_array(self.state, self.covariance)

    @property
    def drift_m(self) -> NDArray:
        """The air mass's displacement ``[m, 2]`` (east, north) [m] since the first step: the
        sum of the drift each step was given (wind x dt)."""
        d = np.column_stack([self.wind_east_mps * self.dt_s, self.wind_north_mps * self.dt_s])
        d[0] = 0.0
        return np.cumsum(d, axis=0)


class ThermalTracker:
    """Telemetry -> energy rate -> thermal UKF -> soaring decision, for ``batch`` aircraft.

    Parameters
    ----------
    preset, model : the thermal filter (:class:`~thermaltrack.estimation.ThermalUKF`)
    energy_rate : the energy-rate sensor's configuration (its polar is also the
        automatic rule's polar)
    switch : ``"manual"`` (set with :meth:`set_switch`; the thesis's button),
        a :class:`~thermaltrack.control.soaring.ScheduleSwitch`, or ``"auto"``
    auto : :class:`~thermaltrack.control.soaring.AutoSoaringParams` (``switch="auto"``)
    orbit : the orbit rule; default: the preset's (Table 4.4), capped at
        ``auto.max_orbit_radius_m`` with the automatic rule
    batch : number of aircraft ``M``
    nominal_dt_s : the filter's step for a first sample or after a gap [s]
    gap_reset_s : a gap longer than this between samples restarts the filter [s]
        (``inf``: never)
    sources : names for the energy-rate sensors' messages (one per aircraft)
    wind_source : ``"none"``, ``"telemetry"``, ``"estimated"`` or ``"oracle"`` (module docstring)
    wind_estimator : with ``"estimated"``: a callable returning a new streaming wind
        estimator (``update(sample) -> WindEstimate``, optionally ``observe_thermal(time_s,
        centre_east_m, centre_north_m, tracking)``) for each aircraft; default
        :mod:`thermaltrack.sensing.wind`'s ``ThermalDriftEstimator`` (the wind triangle, or the
        circling fit without airspeed, refined by the thermal's drift)
    area : :class:`~thermaltrack.control.soaring.AreaParams`, the area the drifting orbit must
        stay in (the controller leaves with ``DRIFT_OUT_OF_AREA``); default none. With a wind
        source the controller is given the drift (the orbit centre moves with it).
    backend : the filter's backend (:class:`~thermaltrack.estimation.thermal_ukf.ThermalUKF`):
        ``"auto"`` (compiled when numba is there), ``"numba"`` or ``"numpy"``
    memory : a :class:`~thermaltrack.estimation.memory.MemoryParams` (a memory of ``batch``
        aircraft is made) or a :class:`~thermaltrack.estimation.memory.ThermalMemory`; fed
        every step (``update``) and over a whole flight (``run``) with the filter's estimate
        and the same drift; default none
    """

    def __init__(
        self,
        preset: ThermalFilterPreset | str = "TABLE_4_4_WHARINGTON",
        model: str = "wharington",
        *,
        energy_rate: EnergyRateConfig = ENERGY_RATE_DEFAULT,
        switch: str | ScheduleSwitch = "manual",
        auto: AutoSoaringParams = AutoSoaringParams(),
        orbit: OrbitParams | None = None,
        batch: int = 1,
        nominal_dt_s: float = 1.0,
        gap_reset_s: float = math.inf,
        sources: Sequence[str] | None = None,
        wind_source: str = "none",
        wind_estimator=None,
        area: AreaParams | None = None,
        backend: str = "auto",
        memory: MemoryParams | ThermalMemory | None = None,
    ) -> None:
        if not (int(batch) == batch and batch >= 1):
            raise ConfigurationError(f"ThermalTracker: batch must be a positive integer, got {batch!r}")
        if not (nominal_dt_s > 0 and gap_reset_s > 0):
            raise ConfigurationError("ThermalTracker: nominal_dt_s and gap_reset_s must be > 0")
        self.batch = m = int(batch)
        self.preset = get_preset(preset)
        self.filter = ThermalUKF(preset=self.preset, model=model, batch=m, backend=backend)
        names = list(sources) if sources is not None else [f"aircraft {i}" for i in range(m)]
        if len(names) != m:
            raise ConfigurationError(f"ThermalTracker: {len(names)} source names for {m} aircraft")
        self.energy = [EnergyRate(energy_rate, source=s) for s in names]
        if switch == "manual":
            sw: object = ManualSwitch(m)
        elif switch == "auto":
            sw = AutoSoaring(auto, energy_rate.polar, batch=m)
        elif isinstance(switch, ScheduleSwitch):
            sw = switch
        else:
            raise ConfigurationError(f"ThermalTracker: switch must be 'manual', 'auto' or a ScheduleSwitch, got {switch!r}")
        if orbit is None:
            cap = auto.max_orbit_radius_m if switch == "auto" else math.inf
            orbit = OrbitParams.for_model(model, max_orbit_radius_m=cap)  # Table 4.4, by model
        self.controller = SoaringController(sw, orbit, area=area)
        self.nominal_dt_s = float(nominal_dt_s)
        self.gap_reset_s = float(gap_reset_s)
        self.last_time_s = np.full(m, np.nan)
        #: samples the energy-rate sensor could not use, by reason (counted, never raised)
        self.unusable: Counter[str] = Counter()
        if wind_source not in WIND_SOURCES:
            raise ConfigurationError(f"ThermalTracker: wind_source must be one of {', '.join(WIND_SOURCES)}, "
                                     f"got {wind_source!r}")  # fmt: skip
        self.wind_source = wind_source
        self._wind_factory = wind_estimator
        #: with ``"estimated"``: each aircraft's wind estimator (made on the first sample)
        self.wind_estimators = None
        #: samples per aircraft whose wind the source did not know (no drift then)
        self.n_wind_unknown = np.zeros(m, dtype=np.int64)
        #: the thermal memory (:mod:`thermaltrack.estimation.memory`), or None
        if memory is not None:  # the memory module only when one is asked for (track runs without)
            from ..estimation.memory import MemoryParams, ThermalMemory
        if memory is None or isinstance(memory, ThermalMemory):
            self.memory = memory
        elif isinstance(memory, MemoryParams):
            self.memory = ThermalMemory(memory, batch=m)
        else:
            raise ConfigurationError(f"ThermalTracker: memory must be MemoryParams, a ThermalMemory or None, got {memory!r}")
        if self.memory is not None and self.memory.batch != m:
            raise ConfigurationError(f"ThermalTracker: the memory is for {self.memory.batch} aircraft, the tracker for {m}")

    def _new_wind_estimator(self):
        if self._wind_factory is not None:
            return self._wind_factory()
        try:
            from ..sensing.wind import ThermalDriftEstimator
        except ImportError as exc:
            raise ConfigurationError("ThermalTracker: wind_source 'estimated' needs thermaltrack.sensing.wind "
                                     f"(ThermalDriftEstimator), which is not available: {exc}") from exc  # fmt: skip
        return ThermalDriftEstimator()

    # -- inputs besides telemetry ------------------------------------------------------
    @property
    def automatic(self) -> bool:
        return self.controller.automatic

    def set_switch(self, on: ArrayLike) -> None:
        """Set the manual switch (``switch="manual"``)."""
        sw = self.controller.switch
        if not isinstance(sw, ManualSwitch):
            raise ConfigurationError("ThermalTracker.set_switch: the switch is not manual")
        sw.set(on)

    # -- the pipeline ------------------------------------------------------------------
    def _winds(self, ss: list[TelemetrySample], wind_mps: ArrayLike | None) -> tuple[NDArray, NDArray, NDArray]:
        """(east, north, known) ``[M]`` for this sample from the wind source; 0 where unknown."""
        m = self.batch
        we = np.zeros(m)
        wn = np.zeros(m)
        if self.wind_source == "none":
            return we, wn, np.ones(m, dtype=bool)
        if self.wind_source == "oracle":
            if wind_mps is None:
                w = np.full((m, 2), np.nan)
            else:
                w = np.asarray(wind_mps, dtype=float)
                w = np.broadcast_to(w.reshape(-1, 2) if w.size == 2 else w.reshape(m, 2), (m, 2))
            we, wn = w[:, 0].copy(), w[:, 1].copy()
        elif self.wind_source == "telemetry":
            for i, s in enumerate(ss):
                e_, n_ = getattr(s, "wind_east_mps", None), getattr(s, "wind_north_mps", None)
                we[i] = np.nan if e_ is None else float(e_)
                wn[i] = np.nan if n_ is None else float(n_)
        else:  # estimated: every sample goes to the aircraft's own estimator
            if self.wind_estimators is None:
                self.wind_estimators = [self._new_wind_estimator() for _ in range(m)]
            for i, s in enumerate(ss):
                try:
                    est = self.wind_estimators[i].update(s)
                except ValueError:  # a sample the estimator cannot use: no wind this step
                    we[i] = wn[i] = np.nan
                    continue
                ok = bool(getattr(est, "valid", True))
                we[i] = float(est.east_mps) if ok else np.nan
                wn[i] = float(est.north_mps) if ok else np.nan
        known = np.isfinite(we) & np.isfinite(wn)
        self.n_wind_unknown += ~known
        return np.where(known, we, 0.0), np.where(known, wn, 0.0), known

    def update(self, samples: TelemetrySample | Sequence[TelemetrySample],
               height_m: ArrayLike | None = None, wind_mps: ArrayLike | None = None) -> TrackerStep:
        """One sample per aircraft through the pipeline.

        Parameters
        ----------
        samples : a :class:`~thermaltrack.telemetry.TelemetrySample` (``batch=1``) or ``M`` of them
        height_m : height above home [m] for the controller (default: each sample's ``up_m``)
        wind_mps : ``[M, 2]`` (east, north) [m/s], the true wind, for ``wind_source="oracle"``
            (ignored otherwise)
        """
        ss = [samples] if isinstance(samples, TelemetrySample) else list(samples)
        m = self.batch
        if len(ss) != m:
            raise ValueError(f"ThermalTracker.update: {len(ss)} samples for {m} aircraft")
        t = np.array([s.time_s for s in ss], dtype=float)
        e = np.array([s.east_m for s in ss], dtype=float)
        n = np.array([s.north_m for s in ss], dtype=float)
        vel = np.array([s.vel_ned_mps for s in ss], dtype=float).reshape(m, 3)
        h = (np.array([s.up_m for s in ss], dtype=float) if height_m is None
             else np.broadcast_to(np.asarray(height_m, dtype=float), (m,)).copy())

        dt = t - self.last_time_s
        fresh = ~(np.isfinite(dt) & (dt > 0.0) & (dt <= self.gap_reset_s))
        fresh &= np.isfinite(e) & np.isfinite(n)
        if np.any(fresh):
            for i in np.flatnonzero(fresh):
                self.energy[i].reset()
            self.filter.reset(np.where(fresh, e, 0.0), np.where(fresh, n, 0.0), mask=fresh)
        dt = np.where(fresh | ~(dt > 0.0), self.nominal_dt_s, dt)
        self.last_time_s = np.where(np.isfinite(t), t, self.last_time_s)

        w = np.full(m, np.nan)
        for i, s in enumerate(ss):
            try:
                w[i] = self.energy[i].update(s).w_hat_mps
            except ValueError as exc:
                self.unusable[type(exc).__name__] += 1
        we, wn, known = self._winds(ss, wind_mps)
        # a filter just placed at the aircraft is where the thermal is now: nothing to drift
        we, wn = np.where(fresh, 0.0, we), np.where(fresh, 0.0, wn)
        if self.wind_source == "none":
            info = self.filter.step(e, n, w, dt)
        else:
            info = self.filter.step(e, n, w, dt, wind_east_mps=we, wind_north_mps=wn)
        course = np.arctan2(vel[:, 1], vel[:, 0])
        est = info.estimate
        state = np.atleast_2d(info.state)
        cov = np.asarray(info.covariance).reshape(m, 4, 4)
        # the controller's drift: the orbit centre moves with it, and the area test looks ahead with it
        drift = {} if self.wind_source == "none" else {"wind_east_mps": we, "wind_north_mps": wn}
        dec = self.controller.decide(t, dt, est, w, h, covariance=cov, east_m=e, north_m=n, course_rad=course, **drift)
        found = None
        if self.memory is not None:
            # the same drift as the filter's; the estimate before any restart (what was learnt)
            found = self.memory.step(t, dt, e, n, w, est, wind_east_mps=we, wind_north_mps=wn, covariance=cov)
        restarted = np.asarray(dec.restart, dtype=bool)
        if np.any(restarted):
            self.filter.reset(np.where(restarted, dec.restart_east_m, 0.0), np.where(restarted, dec.restart_north_m, 0.0),
                              mask=restarted)
            est = self.filter.estimate
            state = np.atleast_2d(self.filter.state)
            cov = np.asarray(self.filter.covariance).reshape(m, 4, 4)
        soft = np.atleast_1d(np.asarray(info.soft_reset, dtype=bool))
        if self.wind_estimators is not None:
            # the thermal's own drift for estimators that use it: the centre of a thermal being orbited
            tracking = np.asarray(dec.soaring, dtype=bool) & ~restarted & ~soft & ~fresh
            ce, cn = np.broadcast_to(est.east_m, (m,)), np.broadcast_to(est.north_m, (m,))
            for i, we_i in enumerate(self.wind_estimators):
                obs = getattr(we_i, "observe_thermal", None)
                if obs is not None:
                    obs(float(t[i]), float(ce[i]), float(cn[i]), bool(tracking[i]))
        return TrackerStep(t, dt, w, state, cov, soft, fresh,
                           restarted, dec, est, we, wn, known, self.wind_source, found)

    # -- a whole recorded flight ---------------------------------------------------------
    def run(self, telemetry: Telemetry, *, w_hat_mps: ArrayLike | None = None, wind_mps: ArrayLike | None = None,
            progress=None, chunk: int = 1000) -> TrackerRun:  # fmt: skip
        """A whole recorded flight (``batch=1``) through the same energy-rate, wind and filter
        code as :meth:`update`, the filter in its compiled whole-array form (one kernel call
        per ``chunk`` steps, no Python loop per fix). No controller: a log is not flown.

        Parameters
        ----------
        telemetry : the flight's :class:`~thermaltrack.telemetry.Telemetry`
        w_hat_mps : ``[n]`` energy rate per sample [m/s] (default: this tracker's
            :class:`~thermaltrack.sensing.energy_rate.EnergyRate` over the telemetry)
        wind_mps : ``[n, 2]`` the wind during the step that ends at each sample (ENU
            [m/s]; NaN where unknown), the source's wind given by the caller (a recorded
            flight's wind series, or the truth with ``"oracle"``); default: from the wind
            source (``"telemetry"``: the telemetry's wind columns; ``"estimated"``:
            the estimator fed sample by sample; ``"none"``: no drift)
        progress : called with the number of samples done after each chunk

        Samples without an energy rate or position are left out (the next step's ``dt``
        spans them). The first step's ``dt`` is the spacing to the next used sample (a
        recorded flight knows it), as is the step after a gap longer than ``gap_reset_s``
        (which restarts the filter there).
        """
        if self.batch != 1:
            raise ConfigurationError("ThermalTracker.run: a recorded flight is one aircraft (batch=1)")
        idx, t, e, n, z, dt, gap = self._recorded_steps(telemetry, w_hat_mps)
        wa = self._recorded_wind(telemetry, idx, wind_mps)
        if wa is not None:
            known = np.all(np.isfinite(wa), axis=1)
            self.n_wind_unknown[0] += int(np.count_nonzero(~known))
            # a filter (re)started at a sample is placed where the thermal is then: no drift
            we, wn = np.where(known & ~gap, wa[:, 0], 0.0), np.where(known & ~gap, wa[:, 1], 0.0)
        else:
            known = np.ones(idx.size, dtype=bool)
            we = wn = np.zeros(idx.size)
        X, PP, resets = self._run_filter(e, n, z, dt, gap, None if wa is None else (we, wn), progress, chunk)
        self.last_time_s[0] = t[-1]
        mem_count = None
        if self.memory is not None:
            # the memory, fed step by step with the filter's history and the same drift
            mem, mem_count = self.memory, np.zeros(idx.size, dtype=np.int64)
            for k in range(idx.size):
                est_k = ThermalEstimate(X[k, 0], X[k, 1], X[k, 2], X[k, 3], PP[k])
                mem.step(t[k], dt[k], e[k], n[k], z[k], est_k, wind_east_mps=we[k], wind_north_mps=wn[k])
                mem_count[k] = mem.alive[0].sum()
        return TrackerRun(idx, t, dt, z, X, PP, resets, gap, we, wn, known, self.wind_source, self.memory, mem_count)

    def _recorded_steps(self, tel: Telemetry, w_hat_mps: ArrayLike | None):
        """The samples of a recorded flight the filter uses (an energy rate and a position) and
        their steps: ``(idx, time_s, east_m, north_m, w_hat_mps, dt_s, gap)``. A gap (the first
        step, a time not increasing, or longer than ``gap_reset_s``) restarts the filter and takes
        the spacing to the next used sample as its ``dt``."""
        n_all = len(tel)
        w = (np.asarray(EnergyRate(self.energy[0].config, source=tel.source).compute(tel).w_hat_mps, dtype=float)
             if w_hat_mps is None else np.asarray(w_hat_mps, dtype=float))  # fmt: skip
        if w.shape != (n_all,):
            raise ValueError(f"w_hat_mps has shape {w.shape}, telemetry has {n_all} samples")
        idx = np.flatnonzero(np.isfinite(w) & np.isfinite(tel.east_m) & np.isfinite(tel.north_m))
        if idx.size < 2:
            raise ValueError(f"{tel.source}: fewer than 2 samples with an energy rate and a position: nothing to track")
        t = np.asarray(tel.time_s, dtype=float)[idx]
        e, n, z = np.asarray(tel.east_m, float)[idx], np.asarray(tel.north_m, float)[idx], w[idx]
        dt = np.diff(t, prepend=t[0] - (t[1] - t[0]))
        gap = ~(dt > 0.0) | (dt > self.gap_reset_s)
        gap[0] = True
        nxt = np.concatenate([dt[1:], [self.nominal_dt_s]])
        dt = np.where(gap, np.where(nxt > 0.0, nxt, self.nominal_dt_s), dt)
        return idx, t, e, n, z, dt, gap

    def _recorded_wind(self, tel: Telemetry, idx: NDArray, wind_mps: ArrayLike | None) -> NDArray | None:
        """The wind ``[len(idx), 2]`` (ENU [m/s], NaN unknown) at the used samples: the caller's,
        else from the wind source (:meth:`run`); None with ``"none"`` (no drift)."""
        n_all = len(tel)
        if wind_mps is not None:
            return np.asarray(wind_mps, dtype=float).reshape(n_all, 2)[idx]
        if self.wind_source == "telemetry":
            if tel.wind_east_mps is None or tel.wind_north_mps is None:
                return np.full((idx.size, 2), np.nan)
            return np.column_stack([tel.wind_east_mps, tel.wind_north_mps])[idx].astype(float)
        if self.wind_source == "estimated":
            est = self._new_wind_estimator()
            full = np.full((n_all, 2), np.nan)
            for k in range(n_all):
                try:
                    r = est.update(tel[k])
                except ValueError:
                    continue
                if bool(getattr(r, "valid", True)):
                    full[k] = (r.east_mps, r.north_mps)
            return full[idx]
        if self.wind_source == "oracle":
            raise ConfigurationError("ThermalTracker.run: wind_source 'oracle' needs wind_mps (the true wind)")
        return None

    def _run_filter(self, e: NDArray, n: NDArray, z: NDArray, dt: NDArray, gap: NDArray,
                    drift: tuple[NDArray, NDArray] | None, progress, chunk: int) -> tuple[NDArray, NDArray, NDArray]:
        """The filter over the steps in its whole-array form, one call per ``chunk`` steps and
        restarted (with the energy-rate low-pass) at every gap: (states, covariances, soft resets)."""
        f = self.filter
        states, covs, resets = [], [], []
        cuts = sorted(set(range(0, e.size, chunk)) | set(np.flatnonzero(gap).tolist()))
        cuts.append(e.size)
        done = 0
        for a, b in zip(cuts[:-1], cuts[1:]):
            if gap[a]:
                self.energy[0].reset()
                f.reset(e[a], n[a])
            wind = {} if drift is None else {"wind_east_mps": drift[0][a:b], "wind_north_mps": drift[1][a:b]}
            h = f.run(e[a:b], n[a:b], z[a:b], dt[a:b], **wind)
            states.append(h.state.reshape(-1, 4))
            covs.append(h.covariance.reshape(-1, 4, 4))
            resets.append(h.soft_reset.reshape(-1))
            if progress is not None and (b == e.size or b % chunk == 0):
                progress(b - done)
                done = b
        if len(states) == 1:   # one piece (a whole flight in one call): no copy of its history
            return states[0], covs[0], resets[0].astype(bool)
        return np.concatenate(states), np.concatenate(covs), np.concatenate(resets).astype(bool)

