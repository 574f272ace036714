"""The soaring controller: when to orbit, where, and at what radius (thesis section 4.4).

The thesis's controller is simple on purpose: when soaring is on, the autopilot orbits a
waypoint at the estimated thermal centre, always turning right, with radius R_hat
(Wharington) or R_hat / 2 (Gedeon), at least 50 m (Table 4.4). The filter runs all the
time; switching soaring on and off only closes or opens the loop. The thesis switched by
hand (a GUI button). Here the switch is one of

- :class:`ManualSwitch`: the caller sets it each step (a GUI, an RC switch, a simulated
  operator) -- the thesis's way, orbiting the estimate as soon as it is on;
- :class:`ScheduleSwitch`: on inside fixed time windows (also the thesis's way);
- :class:`AutoSoaring`: automatic, after ArduPilot's ``AP_Soaring`` (rule below, reasons in
  ``docs/closedloop.md``), with the parameters :class:`AutoSoaringParams`.

After ``AP_Soaring``: the estimator is pure maths, the controller owns modes, hysteresis
and timers, keeps low-pass copies of the reading named for their use (``trigger``,
``climb``), and every decision carries a reason (:class:`Reason`).

Automatic rule (:class:`AutoSoaring`), per aircraft, three phases:

CRUISE -> CENTRING (THERMAL_FOUND)
    when the *expected climb* ``w_trigger - s_th`` reaches ``trigger_climb_mps``, after at
    least ``min_cruise_s`` of cruise, below ``max_height_m``. ``w_trigger`` is the
    first-order low-pass of w_hat (time constant ``trigger_tau_s``), ``s_th`` the polar's
    sink at the thermalling airspeed and the bank of the centring orbit (the
    ``AP_Soaring`` trigger ``filtered_reading - expected_thermalling_sink > SOAR_VSPEED``).
    The filter is restarted at the aircraft's position, ``restart_ahead_m`` ahead along
    its ground track (``AP_Soaring::init_thermalling``): the estimate of the last thermal,
    or of a soft reset far behind, says nothing about this one.
CENTRING -> THERMALLING
    the aircraft orbits the fixed restart point at ``centring_radius_m`` (the first circle
    samples the lift all round it) until the filter is confident: the position standard
    deviation ``sqrt((P_xx + P_yy) / 2)`` below ``confident_sigma_m``, or the estimate has
    moved more than ``centring_radius_m`` from the restart point (the lift is clearly
    elsewhere), or after ``max_centring_s``.
THERMALLING
    orbit the estimated centre at the preset's radius (Table 4.4) capped at
    ``max_orbit_radius_m`` (:class:`OrbitParams`), so that the orbit stays in the lift.
leave (-> CRUISE), after at least ``min_thermal_s`` of soaring:
    THERMAL_WEAK when ``w_climb - s_th < exit_climb_mps`` has held for ``weak_for_s``
    (``w_climb``: low-pass of w_hat with ``climb_tau_s``, restarted from ``w_trigger`` on
    entry); ALT_LOST when the height is below the entry height (the thermal has not
    paid for the circling, ``AP_Soaring``'s "not climbing"); at any time ALT_TOO_HIGH at
    ``max_height_m``.

The area (:class:`AreaParams`, optional, every switch): a thermal drifts with the wind, and
an aircraft that follows it is carried with it. When the orbit, with the centre moved on by
the wind for ``lookahead_s``, would reach beyond the area's circle, soaring stops with
DRIFT_OUT_OF_AREA (the automatic rule goes back to CRUISE, and does not engage a thermal
whose drift would take it out); the route then brings the aircraft back.

Everything is batched: arrays ``[M]`` over independent aircraft.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config_meta import check_ranges, param
from ..constants import STANDARD_GRAVITY_MPS2
from ..errors import ConfigurationError
from ..estimation.contract import ThermalEstimate
from ..sensing.lowpass import lowpass_step
from ..sensing.polar import SBXC_POLAR, SinkPolar

__all__ = [
    "Reason",
    "AreaParams",
    "Phase",
    "OrbitParams",
    "ORBIT_BY_MODEL",
    "AutoSoaringParams",
    "SoaringDecision",
    "ManualSwitch",
    "ScheduleSwitch",
    "AutoSoaring",
    "SoaringController",
]



class Reason(IntEnum):
    """Why the controller decided what it did (one code per aircraft and step; numbers never change)."""

    MANUAL_OFF = 0  #: the manual switch is off: follow the route
    MANUAL_ON = 1  #: the manual switch is on: orbit the estimate
    SCHEDULE_OFF = 2  #: outside every schedule window
    SCHEDULE_ON = 3  #: inside a schedule window
    CRUISE = 4  #: automatic: no thermal found yet, follow the route
    THERMAL_FOUND = 5  #: automatic: the expected climb rose above the trigger; filter restarted here
    THERMALLING = 6  #: automatic: orbiting the estimate
    THERMAL_WEAK = 7  #: automatic: the expected climb stayed below the exit threshold
    ALT_TOO_HIGH = 8  #: automatic: height at or above the ceiling
    NO_ESTIMATE = 9  #: soaring wanted, but the filter has no finite estimate: follow the route
    CENTRING = 10  #: automatic: orbiting the restart point until the filter is confident
    ALT_LOST = 11  #: automatic: below the height at which the thermal was entered
    DRIFT_OUT_OF_AREA = 12  #: the thermal's drift would carry the orbit out of the area (fence): follow the route


_LEAVE_REASONS = [int(r) for r in (Reason.ALT_TOO_HIGH, Reason.THERMAL_WEAK, Reason.ALT_LOST, Reason.THERMAL_FOUND,
                                    Reason.CRUISE, Reason.CENTRING)]
_THERMALLING = int(Reason.THERMALLING)


class Phase(IntEnum):
    """What the aircraft is doing (:class:`AutoSoaring`; the switches use CRUISE and THERMALLING)."""

    CRUISE = 0
    CENTRING = 1
    THERMALLING = 2


@dataclass(frozen=True)
class OrbitParams:
    """How the orbit follows from the estimate: radius = clip(factor * R_hat, min, max) (Table 4.4).

    Controller policy, by filter model (:data:`ORBIT_BY_MODEL`, :meth:`for_model`): the factor
    is the model's, not the filter preset's: the Wharington model's R lies in lift, the Gedeon
    model's R is the radius of the zero-lift contour (section 4.4). ``max_orbit_radius_m`` is ``inf`` in Table 4.4 (the thesis) or a
    cap that keeps the orbit inside the lift (a deviation from the thesis, used by the
    automatic rule; ``docs/closedloop.md``).
    """

    orbit_radius_factor: float = param(1.0, "orbit radius = factor x R_hat (Table 4.4: 1 Wharington, 0.5 Gedeon)",
                                       lo=0.0, lo_open=True)
    min_orbit_radius_m: float = param(50.0, "lower bound on the orbit radius (Table 4.4: 50 m)", units="m", lo=0.0,
                                      lo_open=True)
    max_orbit_radius_m: float = param(math.inf, "upper bound on the orbit radius (inf: Table 4.4)", units="m",
                                      lo=0.0, lo_open=True, allow_inf=True)

    def __post_init__(self) -> None:
        check_ranges(self)  # each field's own range, from its metadata (docs/parameters.md)
        if not self.max_orbit_radius_m >= self.min_orbit_radius_m:
            raise ConfigurationError(f"OrbitParams: max_orbit_radius_m ({self.max_orbit_radius_m}) must be >= "
                                     f"min_orbit_radius_m ({self.min_orbit_radius_m})")

    @classmethod
    def for_model(cls, model: str, max_orbit_radius_m: float = math.inf) -> "OrbitParams":
        """Table 4.4's orbit rule for filter ``model`` (``"wharington"``, ``"gedeon"``), optionally
        capped (a cap below the minimum radius is raised to it)."""
        try:
            rule = ORBIT_BY_MODEL[model]
        except KeyError:
            raise ConfigurationError(f"OrbitParams: no orbit rule for filter model {model!r}; known: "
                                     f"{', '.join(ORBIT_BY_MODEL)}") from None
        return replace(rule, max_orbit_radius_m=max(float(max_orbit_radius_m), rule.min_orbit_radius_m))

    def radius_m(self, radius_hat_m: ArrayLike) -> NDArray:
        r = self.orbit_radius_factor * np.asarray(radius_hat_m, dtype=float)
        return np.clip(r, self.min_orbit_radius_m, self.max_orbit_radius_m)


#: Table 4.4's orbit radius by filter model: R_hat for the Wharington model, 0.5 R_hat for the
#: Gedeon model (its R marks the zero-lift contour, "not a suitable soaring orbit", section 4.4),
#: at least 50 m (Appendix A.1: ``max(ukf_state(2), 50)``).
ORBIT_BY_MODEL: dict[str, OrbitParams] = {
    "wharington": OrbitParams(orbit_radius_factor=1.0, min_orbit_radius_m=50.0),
    "gedeon": OrbitParams(orbit_radius_factor=0.5, min_orbit_radius_m=50.0),
}


@dataclass(frozen=True)
class AreaParams:
    """The area the orbit must stay in: a circle (a geofence), and how far ahead the drift is judged.

    centre_east_m, centre_north_m : centre of the area, local ENU [m]
    radius_m : its radius [m]; ``inf``: no area
    lookahead_s : the orbit centre is moved on by wind x this before the test [s]
    """

    centre_east_m: float = 0.0
    centre_north_m: float = 0.0
    radius_m: float = math.inf
    lookahead_s: float = 60.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.centre_east_m) and math.isfinite(self.centre_north_m)):
            raise ConfigurationError("AreaParams: the centre must be finite")
        if not self.radius_m > 0:
            raise ConfigurationError(f"AreaParams: radius_m must be > 0 (inf for no area), got {self.radius_m!r}")
        if not (math.isfinite(self.lookahead_s) and self.lookahead_s >= 0):
            raise ConfigurationError(f"AreaParams: lookahead_s must be >= 0, got {self.lookahead_s!r}")

    def drift_out(self, east_m: NDArray, north_m: NDArray, radius_m: NDArray, wind_east_mps: NDArray,
                  wind_north_mps: NDArray) -> NDArray:
        """Whether an orbit of ``radius_m`` about (east, north), drifting with the wind for
        ``lookahead_s``, would reach beyond the area ``[M]`` (False where anything is not finite)."""
        if not math.isfinite(self.radius_m):
            return np.zeros(np.shape(east_m), dtype=bool)
        we = np.where(np.isfinite(wind_east_mps), wind_east_mps, 0.0)
        wn = np.where(np.isfinite(wind_north_mps), wind_north_mps, 0.0)
        e = east_m + we * self.lookahead_s - self.centre_east_m
        n = north_m + wn * self.lookahead_s - self.centre_north_m
        with np.errstate(invalid="ignore"):
            return np.hypot(e, n) + radius_m > self.radius_m


@dataclass(frozen=True)
class AutoSoaringParams:
    """Parameters of the automatic rule (:class:`AutoSoaring`; rule in the module docstring).

    trigger_climb_mps : engage when ``w_trigger - s_th`` reaches this [m/s] (``SOAR_VSPEED``)
    exit_climb_mps : leave when ``w_climb - s_th`` stays below this [m/s]
    trigger_tau_s, climb_tau_s : time constants of the two low-pass copies of w_hat [s]
    weak_for_s : how long the climb must stay weak before leaving [s]
    min_thermal_s : soar at least this long before a weak or lost thermal is left [s] (``SOAR_MIN_THML_S``)
    min_cruise_s : after leaving, cruise at least this long (fly clear of it) [s] (``SOAR_MIN_CRSE_S``)
    max_height_m : ceiling above home [m] (``SOAR_ALT_MAX``; ``inf`` for none)
    thermalling_airspeed_mps : airspeed flown while orbiting [m/s], for ``s_th``
    centring_radius_m : radius of the centring orbit about the restart point [m]
    restart_ahead_m : the filter restarts this far ahead of the aircraft along its track [m]
    confident_sigma_m : centring ends when the position standard deviation falls below this [m]
    max_centring_s : ... or after this long [s]
    max_orbit_radius_m : cap on the thermalling orbit radius [m] (see :class:`OrbitParams`)
    """

    trigger_climb_mps: float = param(0.7, "engage when the expected climb (w_trigger - thermalling sink) reaches "
                                     "this (SOAR_VSPEED)", units="m/s", option="--auto-on")
    exit_climb_mps: float = param(0.2, "leave when the expected climb (w_climb - thermalling sink) stays below this",
                                  units="m/s", option="--auto-off")
    trigger_tau_s: float = param(3.0, "time constant of the low-pass copy w_trigger of w_hat", units="s", lo=0.0,
                                 lo_open=True)
    climb_tau_s: float = param(30.0, "time constant of the low-pass copy w_climb of w_hat", units="s", lo=0.0,
                               lo_open=True)
    weak_for_s: float = param(20.0, "how long the climb must stay weak before leaving", units="s", lo=0.0)
    min_thermal_s: float = param(60.0, "soar at least this long before a weak or lost thermal is left "
                                 "(SOAR_MIN_THML_S)", units="s", lo=0.0, option="--min-on")
    min_cruise_s: float = param(30.0, "after leaving, cruise at least this long (SOAR_MIN_CRSE_S)", units="s", lo=0.0,
                                option="--min-off")
    max_height_m: float = param(math.inf, "leave the thermal at this height above home (SOAR_ALT_MAX; inf: none)",
                                units="m", lo=0.0, lo_open=True, allow_inf=True, option="--max-height")
    thermalling_airspeed_mps: float = param(11.0, "the airspeed flown while orbiting, for the expected sink",
                                            units="m/s", lo=0.0, lo_open=True, option="--thermalling-speed")
    centring_radius_m: float = param(50.0, "radius of the centring orbit about the restart point", units="m", lo=0.0,
                                     lo_open=True)
    restart_ahead_m: float = param(0.0, "the filter restarts this far ahead of the aircraft along its track",
                                   units="m", lo=0.0)
    confident_sigma_m: float = param(10.0, "centring ends when the position standard deviation falls below this",
                                     units="m", lo=0.0, lo_open=True)
    max_centring_s: float = param(90.0, "... or after this long", units="s", lo=0.0)
    max_orbit_radius_m: float = param(60.0, "cap on the orbit radius, keeping the orbit in the lift (inf: Table 4.4)",
                                      units="m", lo=0.0, lo_open=True, allow_inf=True, option="--max-orbit-radius")

    def __post_init__(self) -> None:
        check_ranges(self)  # each field's own range, from its metadata (docs/parameters.md)
        if not self.trigger_climb_mps > self.exit_climb_mps:
            raise ConfigurationError(
                f"AutoSoaringParams: trigger_climb_mps ({self.trigger_climb_mps}) must exceed exit_climb_mps "
                f"({self.exit_climb_mps}): that is the hysteresis")

    def replace(self, **changes) -> "AutoSoaringParams":
        from dataclasses import replace

        return replace(self, **changes)

    def expected_sink_mps(self, polar: SinkPolar) -> float:
        """``s_th``: the polar's sink at the thermalling airspeed in the centring orbit's bank [m/s]."""
        v = self.thermalling_airspeed_mps
        bank = math.atan(v * v / (STANDARD_GRAVITY_MPS2 * self.centring_radius_m))
        return float(polar.sink_mps(v, bank))


@dataclass(frozen=True)
class SoaringDecision:
    """One step's decision for ``M`` aircraft, every field ``[M]`` (ENU frame).

    The orbit centre is the estimate's, or the restart point while centring; its velocity
    (``centre_*_mps``, the estimate's drift, zero while centring on the fixed restart point)
    lets an autopilot follow it between decisions.
    """

    soaring: NDArray                 #: bool: orbit (True) or follow the route
    reason: NDArray                  #: int, a :class:`Reason` code: why
    phase: NDArray                   #: int, a :class:`Phase` code of the automatic rule
    centre_east_m: NDArray           #: orbit centre east [m]
    centre_north_m: NDArray          #: orbit centre north [m]
    radius_m: NDArray                #: orbit radius [m]
    restart: NDArray                 #: bool: restart the filter at the restart point now
    restart_east_m: NDArray          #: where to restart it, east [m] (ahead of the aircraft on entry)
    restart_north_m: NDArray         #: where to restart it, north [m]
    centre_east_mps: NDArray | None = None   #: orbit centre's velocity east [m/s] (None: no drift given)
    centre_north_mps: NDArray | None = None  #: orbit centre's velocity north [m/s] (None: no drift given)


@dataclass(frozen=True)
class _Context:
    """What a switch may look at, per aircraft ``[M]``."""

    t_s: NDArray
    dt_s: NDArray
    w_hat_mps: NDArray
    height_m: NDArray
    east_m: NDArray
    north_m: NDArray
    course_rad: NDArray
    estimate: ThermalEstimate  #: the filter's estimate, fields ``[M]``
    covariance: NDArray
    #: the orbit would drift out of the area (:class:`AreaParams`) ``[M]``; None: no area
    drift_out: NDArray | None = None


class ManualSwitch:
    """Soaring on/off set from outside (the thesis's GUI button)."""

    def __init__(self, batch: int = 1):
        self.on = np.zeros(batch, dtype=bool)

    def set(self, on: ArrayLike) -> None:
        self.on = np.broadcast_to(np.asarray(on, dtype=bool), self.on.shape).copy()

    def __call__(self, ctx: _Context):
        return self.on.copy(), np.where(self.on, Reason.MANUAL_ON, Reason.MANUAL_OFF).astype(int)


@dataclass(frozen=True)
class ScheduleSwitch:
    """Soaring on inside the time windows ``((t_on, t_off), ...)`` [s] (sorted, disjoint)."""

    windows_s: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        w = np.asarray(self.windows_s, dtype=float).reshape(-1, 2) if len(self.windows_s) else np.zeros((0, 2))
        if not np.all(np.isfinite(w)) or np.any(w[:, 1] <= w[:, 0]) or np.any(w[1:, 0] < w[:-1, 1]):
            raise ConfigurationError(f"ScheduleSwitch: windows must be finite, each t_on < t_off, sorted and disjoint: {self.windows_s}")
        object.__setattr__(self, "windows_s", tuple(map(tuple, w.tolist())))

    def is_on(self, t_s: float) -> bool:
        return any(a <= t_s < b for a, b in self.windows_s)

    def __call__(self, ctx: _Context):
        on = np.array([self.is_on(float(t)) for t in ctx.t_s], dtype=bool)
        return on, np.where(on, Reason.SCHEDULE_ON, Reason.SCHEDULE_OFF).astype(int)


class AutoSoaring:
    """The automatic rule's state machine for ``batch`` aircraft (see the module docstring).

    Parameters
    ----------
    params : :class:`AutoSoaringParams`
    polar : the aircraft's sink polar (for the expected thermalling sink ``s_th``)
    batch : number of aircraft M
    """

    def __init__(self, params: AutoSoaringParams = AutoSoaringParams(), polar: SinkPolar = SBXC_POLAR, batch: int = 1):
        self.params = params
        self.expected_sink_mps = params.expected_sink_mps(polar)
        self.phase = np.full(batch, int(Phase.CRUISE))
        self.w_trigger = np.full(batch, np.nan)
        self.w_climb = np.full(batch, np.nan)
        self.time_in_cruise_s = np.full(batch, np.inf)  # cruising "for ever" at the start
        self.time_soaring_s = np.zeros(batch)
        self.time_in_phase_s = np.zeros(batch)
        self.weak_s = np.zeros(batch)
        self.entry_height_m = np.full(batch, np.nan)
        self.restart_east_m = np.full(batch, np.nan)
        self.restart_north_m = np.full(batch, np.nan)

    def step(self, ctx: _Context) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Advance one step; returns (phase, reason, restart mask, confident-this-step mask)."""
        p = self.params
        dt = ctx.dt_s
        w = ctx.w_hat_mps
        h = ctx.height_m
        self.w_trigger = lowpass_step(self.w_trigger, w, dt, p.trigger_tau_s)
        self.w_climb = lowpass_step(self.w_climb, w, dt, p.climb_tau_s)
        cruise = self.phase == Phase.CRUISE
        engaged = ~cruise
        self.time_in_cruise_s = np.where(cruise, self.time_in_cruise_s + dt, 0.0)
        self.time_soaring_s = np.where(engaged, self.time_soaring_s + dt, 0.0)
        self.time_in_phase_s = self.time_in_phase_s + dt
        s_th = self.expected_sink_mps

        too_high = h >= p.max_height_m
        out = np.zeros(too_high.shape, dtype=bool) if ctx.drift_out is None else np.asarray(ctx.drift_out, dtype=bool)
        enter = (cruise & (self.time_in_cruise_s >= p.min_cruise_s) & (self.w_trigger - s_th >= p.trigger_climb_mps)
                 & ~too_high & ~out & np.isfinite(ctx.east_m) & np.isfinite(ctx.north_m))
        weak_now = engaged & (self.w_climb - s_th < p.exit_climb_mps)
        self.weak_s = np.where(weak_now, self.weak_s + dt, 0.0)
        settled = engaged & (self.time_soaring_s >= p.min_thermal_s)
        weak = settled & weak_now & (self.weak_s >= p.weak_for_s)
        lost = settled & ~weak & (h < self.entry_height_m)
        high = engaged & too_high
        drift_out = engaged & out & ~high
        leave = weak | lost | high | drift_out

        # centring ends when the filter is confident, or the estimate has moved off, or on time
        est, P = ctx.estimate, ctx.covariance
        sigma = np.sqrt(np.maximum(0.5 * (P[:, 2, 2] + P[:, 3, 3]), 0.0))  # the centre's (x, y) variances
        moved = est.distance_m(self.restart_east_m, self.restart_north_m) > p.centring_radius_m
        centring = self.phase == Phase.CENTRING
        confident = centring & ~leave & ((sigma < p.confident_sigma_m) | moved | (self.time_in_phase_s >= p.max_centring_s))

        reason = np.select([high, drift_out, weak, lost, enter, cruise, centring & ~confident],
                           [_LEAVE_REASONS[0], int(Reason.DRIFT_OUT_OF_AREA), *_LEAVE_REASONS[1:]], _THERMALLING)

        # restart point: the aircraft, restart_ahead_m along its ground track
        re = ctx.east_m + p.restart_ahead_m * np.sin(ctx.course_rad)
        rn = ctx.north_m + p.restart_ahead_m * np.cos(ctx.course_rad)
        self.restart_east_m = np.where(enter, re, self.restart_east_m)
        self.restart_north_m = np.where(enter, rn, self.restart_north_m)
        self.entry_height_m = np.where(enter, h, self.entry_height_m)
        # on entry the climb copy restarts from the trigger copy: judge this thermal on its own
        self.w_climb = np.where(enter, self.w_trigger, self.w_climb)
        self.weak_s = np.where(enter, 0.0, self.weak_s)
        new = np.where(enter, int(Phase.CENTRING), np.where(leave, int(Phase.CRUISE),
                       np.where(confident, int(Phase.THERMALLING), self.phase)))
        self.time_in_phase_s = np.where(new != self.phase, 0.0, self.time_in_phase_s)
        self.time_in_cruise_s = np.where(leave, 0.0, self.time_in_cruise_s)
        self.phase = new
        return new.copy(), reason, enter, confident

    def force_cruise(self, mask: ArrayLike) -> None:
        """Send the aircraft in ``mask`` back to cruise now (a layer above the rule, the
        mission, refused or left the thermal); the cruise timer restarts, so the rule
        flies clear (``min_cruise_s``) before it may engage again."""
        sel = np.asarray(mask, dtype=bool).reshape(self.phase.shape)
        self.phase = np.where(sel, int(Phase.CRUISE), self.phase)
        self.time_in_cruise_s = np.where(sel, 0.0, self.time_in_cruise_s)
        self.time_in_phase_s = np.where(sel, 0.0, self.time_in_phase_s)
        self.time_soaring_s = np.where(sel, 0.0, self.time_soaring_s)
        self.weak_s = np.where(sel, 0.0, self.weak_s)


class SoaringController:
    """Where and at what radius to orbit, and whether to, for ``M`` aircraft.

    Parameters
    ----------
    switch : a :class:`ManualSwitch` or :class:`ScheduleSwitch` (the thesis's way: orbit the
        estimate whenever it is on), or an :class:`AutoSoaring` (the automatic rule)
    orbit : :class:`OrbitParams` (Table 4.4's rule of the filter model: ``OrbitParams.for_model(model)``)
    area : :class:`AreaParams`, the area the drifting orbit must stay in (default: none)
    """

    def __init__(self, switch, orbit: OrbitParams = OrbitParams(), area: AreaParams | None = None):
        self.switch = switch
        self.orbit = orbit
        self.area = area

    @property
    def automatic(self) -> bool:
        return isinstance(self.switch, AutoSoaring)

    def decide(
        self,
        t_s: ArrayLike,
        dt_s: ArrayLike,
        estimate: ThermalEstimate | ArrayLike,
        w_hat_mps: ArrayLike,
        height_m: ArrayLike,
        *,
        covariance: ArrayLike | None = None,
        east_m: ArrayLike | None = None,
        north_m: ArrayLike | None = None,
        course_rad: ArrayLike | None = None,
        wind_east_mps: ArrayLike | None = None,
        wind_north_mps: ArrayLike | None = None,
    ) -> SoaringDecision:
        """Decide for every aircraft.

        Parameters
        ----------
        t_s, dt_s : time and time since the last decision [s] (scalars or ``[M]``)
        estimate : the filter's :class:`~thermaltrack.estimation.contract.ThermalEstimate`
            (fields ``[M]``), or its state array ``[M, 4]`` = (W [m/s], R [m], east [m], north [m])
        w_hat_mps : energy rate ``[M]`` [m/s] (the sensor's output, before any controller filtering)
        height_m : height above home ``[M]`` [m]
        covariance : filter covariance ``[M, 4, 4]`` (the automatic rule's confidence test;
            default: the estimate's)
        east_m, north_m, course_rad : aircraft position [m] and ground course [rad, compass]
            ``[M]`` (where the automatic rule restarts the filter)
        wind_east_mps, wind_north_mps : the drift the estimate is moved by ``[M]`` [m/s]
            (the area test, :class:`AreaParams`; default none)
        """
        if isinstance(estimate, ThermalEstimate):
            m = np.size(estimate.east_m)
            flat = lambda a: np.asarray(a, dtype=float).reshape(m)  # noqa: E731
            if covariance is None:
                covariance = estimate.covariance
            est = ThermalEstimate(flat(estimate.strength_mps), flat(estimate.radius_m), flat(estimate.east_m),
                                  flat(estimate.north_m), np.asarray(estimate.covariance, dtype=float))  # fmt: skip
        else:
            est = ThermalEstimate.from_array(np.atleast_2d(np.asarray(estimate, dtype=float)))
            m = est.east_m.shape[0]

        def col(v, fill=np.nan):
            a = np.asarray(fill if v is None else v, dtype=float)
            return np.full(m, float(a)) if a.ndim == 0 else a.reshape(m).copy()

        P = (np.full((m, 4, 4), np.nan) if covariance is None
             else np.asarray(covariance, dtype=float).reshape(m, 4, 4))
        radius_hat, east, north = est.radius_m, est.east_m, est.north_m
        finite = np.isfinite(radius_hat) & np.isfinite(east) & np.isfinite(north)
        orbit_r = self.orbit.radius_m(np.where(finite, radius_hat, 0.0))
        out = None
        if self.area is not None:
            # the orbit about the estimate (about the aircraft where there is none yet), moved on by the drift
            pe, pn = np.where(finite, east, col(east_m)), np.where(finite, north, col(north_m))
            out = self.area.drift_out(pe, pn, orbit_r, col(wind_east_mps, 0.0), col(wind_north_mps, 0.0))
        ctx = _Context(col(t_s), col(dt_s), col(w_hat_mps), col(height_m), col(east_m), col(north_m),
                       col(course_rad, 0.0), est, P, out)
        if isinstance(self.switch, AutoSoaring):
            return self._decide_auto(ctx, orbit_r, finite, wind_east_mps, wind_north_mps)
        return self._decide_switch(ctx, orbit_r, finite, out, wind_east_mps, wind_north_mps)

    def _decide_auto(self, ctx: _Context, orbit_r: NDArray, finite: NDArray, wind_east_mps, wind_north_mps
                     ) -> SoaringDecision:
        """The automatic rule's decision: centring orbits about the restart point, then the estimate."""
        sw = self.switch
        est, m = ctx.estimate, orbit_r.shape[0]
        phase, reason, restart, _ = sw.step(ctx)
        centring = phase == Phase.CENTRING
        soaring = phase != Phase.CRUISE
        ce = np.where(centring, sw.restart_east_m, est.east_m)
        cn = np.where(centring, sw.restart_north_m, est.north_m)
        radius = np.where(centring, sw.params.centring_radius_m, orbit_r)
        no_est = soaring & ~centring & ~finite
        ve, vn = self._centre_velocity(wind_east_mps, wind_north_mps, m, centring)
        return SoaringDecision(soaring & ~no_est, np.where(no_est, Reason.NO_ESTIMATE, reason).astype(int),
                               phase, ce, cn, radius, restart, sw.restart_east_m.copy(), sw.restart_north_m.copy(),
                               ve, vn)

    def _decide_switch(self, ctx: _Context, orbit_r: NDArray, finite: NDArray, out: NDArray | None, wind_east_mps,
                       wind_north_mps) -> SoaringDecision:
        """An on/off switch's decision (the operator, a schedule): orbit the estimate while on."""
        est, m = ctx.estimate, orbit_r.shape[0]
        on, reason = self.switch(ctx)
        soaring = on & finite
        reason = np.where(on & ~finite, Reason.NO_ESTIMATE, reason).astype(int)
        if out is not None:
            reason = np.where(soaring & out, Reason.DRIFT_OUT_OF_AREA, reason).astype(int)
            soaring = soaring & ~out
        phase = np.where(soaring, int(Phase.THERMALLING), int(Phase.CRUISE))
        none = np.zeros(m, dtype=bool)
        ve, vn = self._centre_velocity(wind_east_mps, wind_north_mps, m, none)
        return SoaringDecision(soaring, reason, phase, est.east_m, est.north_m, orbit_r, none, np.full(m, np.nan),
                               np.full(m, np.nan), ve, vn)

    @staticmethod
    def _centre_velocity(wind_east_mps, wind_north_mps, m: int, fixed: NDArray):
        """The orbit centre's velocity: the drift (0 where not finite, and for a fixed centre); None without one."""
        if wind_east_mps is None or wind_north_mps is None:
            return None, None
        we = np.broadcast_to(np.asarray(wind_east_mps, dtype=float), (m,))
        wn = np.broadcast_to(np.asarray(wind_north_mps, dtype=float), (m,))
        ok = np.isfinite(we) & np.isfinite(wn) & ~fixed
        return np.where(ok, we, 0.0), np.where(ok, wn, 0.0)
