"""The soaring controller: when to orbit, where, and at what radius (thesis section 4.4).

The thesis's controller is simple on purpose: when soaring is on, the autopilot orbits a
waypoint at the estimated thermal centre, always turning right, with radius R_hat
(Wharington) or R_hat / 2 (Gedeon), at least 50 m (Table 4.4). The filter runs all the
time; switching soaring on and off only closes or opens the loop. The thesis switched by
hand (a GUI button); here the switch is a separate object, one of

- :class:`ManualSwitch`: the caller sets it each step (a GUI, or a simulated operator);
- :class:`ScheduleSwitch`: on inside fixed time windows;
- :class:`EnergyRateSwitch`: automatic, on a low-passed energy rate with hysteresis and
  minimum dwell times (rule below), in the manner of ArduPilot's ``AP_Soaring``.

After ArduPilot's ``AP_Soaring``: the estimator is pure maths, the controller owns modes,
hysteresis and timers, keeps low-pass copies of the reading named for their use
(``trigger``, ``climb``), and every decision carries a reason (:class:`Reason`).

Automatic rule (:class:`EnergyRateSwitch`): w_trigger = low-pass of w_hat with time
constant ``trigger_tau_s``; w_climb = low-pass with ``climb_tau_s`` (both first-order,
exact discretisation ``a = 1 - exp(-dt / tau)``), reset to the trigger value when soaring
starts. Soaring turns **on** when w_trigger >= ``on_threshold_mps`` and the aircraft has
been off for at least ``min_off_s`` (THERMAL_FOUND); it turns **off** when, after at least
``min_on_s`` of soaring, w_climb < ``off_threshold_mps`` (THERMAL_WEAK), or when the height
reaches ``max_height_m`` (ALT_TOO_HIGH). ``on_threshold_mps > off_threshold_mps`` is the
hysteresis. The thresholds are on the *air-mass* energy rate w_hat (what the thermal
gives), so a sensible ``off_threshold_mps`` is about the aircraft's sink in the turn.

Everything is batched: arrays ``[M]`` over independent aircraft.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError

__all__ = [
    "Reason",
    "OrbitParams",
    "SoaringDecision",
    "ManualSwitch",
    "ScheduleSwitch",
    "EnergyRateSwitch",
    "SoaringController",
]


class Reason(IntEnum):
    """Why the controller decided what it did (one code per aircraft and step)."""

    MANUAL_OFF = 0  #: the manual switch is off: follow the route
    MANUAL_ON = 1  #: the manual switch is on: orbit the estimate
    SCHEDULE_OFF = 2  #: outside every schedule window
    SCHEDULE_ON = 3  #: inside a schedule window
    CRUISE = 4  #: automatic: no thermal found yet, follow the route
    THERMAL_FOUND = 5  #: automatic: the trigger energy rate rose above the on-threshold
    THERMALLING = 6  #: automatic: still in the thermal
    THERMAL_WEAK = 7  #: automatic: the climb energy rate fell below the off-threshold
    ALT_TOO_HIGH = 8  #: automatic: height at or above the ceiling
    NO_ESTIMATE = 9  #: soaring wanted, but the filter has no finite estimate: follow the route


@dataclass(frozen=True)
class OrbitParams:
    """How the orbit follows from the estimate (Table 4.4).

    orbit_radius_factor : orbit radius = factor * R_hat (1 Wharington, 0.5 Gedeon) [-]
    min_orbit_radius_m : lower bound on the orbit radius [m] (50 m in Table 4.4)
    """

    orbit_radius_factor: float = 1.0
    min_orbit_radius_m: float = 50.0

    def __post_init__(self) -> None:
        if not (self.orbit_radius_factor > 0 and self.min_orbit_radius_m > 0):
            raise ConfigurationError("OrbitParams: orbit_radius_factor and min_orbit_radius_m must be > 0")

    @classmethod
    def from_preset(cls, preset) -> "OrbitParams":
        """The orbit rule carried by a :class:`~thermaltrack.presets.ThermalFilterPreset`."""
        return cls(float(preset.orbit_radius_factor), max(float(preset.min_orbit_radius_m), 1e-9))

    def radius_m(self, radius_hat_m: ArrayLike) -> NDArray:
        return np.maximum(self.orbit_radius_factor * np.asarray(radius_hat_m, dtype=float), self.min_orbit_radius_m)


@dataclass(frozen=True)
class SoaringDecision:
    """One step's decision for ``M`` aircraft.

    soaring : bool ``[M]``, orbit (True) or follow the route
    reason : int ``[M]``, a :class:`Reason` code
    centre_east_m, centre_north_m : orbit centre = estimated thermal centre [m]
    radius_m : orbit radius [m]
    """

    soaring: NDArray
    reason: NDArray
    centre_east_m: NDArray
    centre_north_m: NDArray
    radius_m: NDArray


class ManualSwitch:
    """Soaring on/off set from outside (the thesis's GUI button)."""

    def __init__(self, batch: int = 1):
        self.on = np.zeros(batch, dtype=bool)

    def set(self, on: ArrayLike) -> None:
        self.on = np.broadcast_to(np.asarray(on, dtype=bool), self.on.shape).copy()

    def __call__(self, t_s: float, dt_s: float, w_hat_mps: NDArray, height_m: NDArray):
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

    def __call__(self, t_s: float, dt_s: float, w_hat_mps: NDArray, height_m: NDArray):
        on = np.full(np.shape(w_hat_mps), self.is_on(t_s))
        return on, np.where(on, Reason.SCHEDULE_ON, Reason.SCHEDULE_OFF).astype(int)


class EnergyRateSwitch:
    """Automatic soaring switch on the low-passed energy rate (rule in the module docstring).

    Parameters
    ----------
    on_threshold_mps : w_trigger at or above which a thermal is entered [m/s]
    off_threshold_mps : w_climb below which it is left [m/s]; < on_threshold_mps
    trigger_tau_s, climb_tau_s : time constants of the two low-pass copies [s]
    min_on_s : soaring lasts at least this long (lets the filter converge) [s]
    min_off_s : after leaving, stay off at least this long (fly clear of the thermal) [s]
    max_height_m : ceiling [m] (``inf`` for none)
    batch : number of aircraft M
    """

    def __init__(
        self,
        on_threshold_mps: float = 1.5,
        off_threshold_mps: float = 1.0,
        trigger_tau_s: float = 3.0,
        climb_tau_s: float = 30.0,
        min_on_s: float = 90.0,
        min_off_s: float = 45.0,
        max_height_m: float = np.inf,
        batch: int = 1,
    ):
        if not on_threshold_mps > off_threshold_mps:
            raise ConfigurationError(
                f"EnergyRateSwitch: on_threshold ({on_threshold_mps}) must exceed off_threshold ({off_threshold_mps}): that is the hysteresis"
            )
        if not (trigger_tau_s > 0 and climb_tau_s > 0 and min_on_s >= 0 and min_off_s >= 0):
            raise ConfigurationError("EnergyRateSwitch: time constants must be > 0 and dwell times >= 0")
        self.on_threshold_mps = float(on_threshold_mps)
        self.off_threshold_mps = float(off_threshold_mps)
        self.trigger_tau_s = float(trigger_tau_s)
        self.climb_tau_s = float(climb_tau_s)
        self.min_on_s = float(min_on_s)
        self.min_off_s = float(min_off_s)
        self.max_height_m = float(max_height_m)
        self.on = np.zeros(batch, dtype=bool)
        self.w_trigger = np.full(batch, np.nan)
        self.w_climb = np.full(batch, np.nan)
        self.time_in_mode_s = np.full(batch, np.inf)  # off "for ever" at the start

    def __call__(self, t_s: float, dt_s: float, w_hat_mps: NDArray, height_m: NDArray):
        w = np.asarray(w_hat_mps, dtype=float)
        ok = np.isfinite(w)
        a_t = 1.0 - np.exp(-dt_s / self.trigger_tau_s)
        a_c = 1.0 - np.exp(-dt_s / self.climb_tau_s)
        first = ~np.isfinite(self.w_trigger) & ok
        self.w_trigger = np.where(first, w, self.w_trigger)
        self.w_climb = np.where(first, w, self.w_climb)
        self.w_trigger = np.where(ok, self.w_trigger + a_t * (w - self.w_trigger), self.w_trigger)
        self.w_climb = np.where(ok, self.w_climb + a_c * (w - self.w_climb), self.w_climb)
        self.time_in_mode_s = self.time_in_mode_s + dt_s

        h = np.asarray(height_m, dtype=float)
        too_high = h >= self.max_height_m
        enter = ~self.on & (self.time_in_mode_s >= self.min_off_s) & (self.w_trigger >= self.on_threshold_mps) & ~too_high
        weak = self.on & (self.time_in_mode_s >= self.min_on_s) & (self.w_climb < self.off_threshold_mps)
        leave = (self.on & too_high) | weak
        reason = np.where(self.on, Reason.THERMALLING, Reason.CRUISE).astype(int)
        reason = np.where(enter, Reason.THERMAL_FOUND, reason)
        reason = np.where(weak, Reason.THERMAL_WEAK, reason)
        reason = np.where(self.on & too_high, Reason.ALT_TOO_HIGH, reason)
        # on entry the climb copy restarts from the trigger copy: judge this thermal on its own
        self.w_climb = np.where(enter, self.w_trigger, self.w_climb)
        changed = enter | leave
        self.on = np.where(enter, True, np.where(leave, False, self.on))
        self.time_in_mode_s = np.where(changed, 0.0, self.time_in_mode_s)
        return self.on.copy(), reason


class SoaringController:
    """Orbit the estimated thermal centre when the switch says so.

    Parameters
    ----------
    switch : a :class:`ManualSwitch`, :class:`ScheduleSwitch` or :class:`EnergyRateSwitch`
        (anything callable as ``switch(t_s, dt_s, w_hat_mps, height_m) -> (on, reason)``)
    orbit : :class:`OrbitParams` (take them from the filter preset with ``OrbitParams.from_preset``)
    """

    def __init__(self, switch, orbit: OrbitParams = OrbitParams()):
        self.switch = switch
        self.orbit = orbit

    def decide(
        self,
        t_s: float,
        dt_s: float,
        estimate: ArrayLike,
        w_hat_mps: ArrayLike,
        height_m: ArrayLike,
    ) -> SoaringDecision:
        """Decide for every aircraft.

        Parameters
        ----------
        t_s, dt_s : time and time since the last decision [s]
        estimate : filter state ``[M, 4]`` = (W [m/s], R [m], east [m], north [m])
        w_hat_mps : energy rate ``[M]`` [m/s] (the sensor's output, before any controller filtering)
        height_m : height above ground ``[M]`` [m]
        """
        x = np.atleast_2d(np.asarray(estimate, dtype=float))
        w = np.atleast_1d(np.asarray(w_hat_mps, dtype=float))
        h = np.atleast_1d(np.asarray(height_m, dtype=float))
        on, reason = self.switch(t_s, dt_s, w, h)
        radius_hat, east, north = x[:, 1], x[:, 2], x[:, 3]
        finite = np.isfinite(radius_hat) & np.isfinite(east) & np.isfinite(north)
        no_est = on & ~finite
        soaring = on & finite
        reason = np.where(no_est, Reason.NO_ESTIMATE, reason).astype(int)
        return SoaringDecision(soaring, reason, east, north, self.orbit.radius_m(np.where(finite, radius_hat, 0.0)))
