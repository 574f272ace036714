"""ArduPilot MAVLink telemetry -> :class:`~thermaltrack.telemetry.TelemetrySample`.

The live link gets the aircraft state in pieces, each its own message at its own rate.
:class:`TelemetryAssembler` keeps the latest of each and emits one sample for every
``GLOBAL_POSITION_INT`` (the position fix is the clock of the filter, as the GPS read was
in the thesis's loop, Appendix A.1).

Messages and units (MAVLink common set, as ArduPilot fills them)
----------------------------------------------------------------
=====================  ============================================================
message                used fields -> sample fields
=====================  ============================================================
GLOBAL_POSITION_INT    ``time_boot_ms`` [ms] -> ``time_s``; ``lat``, ``lon``
                       [deg * 1e7]; ``alt`` [mm, MSL] -> ``alt_m``; ``relative_alt``
                       [mm above home] (kept as :attr:`relative_alt_m`); ``vx, vy,
                       vz`` [cm/s, NED ground velocity] -> ``vel_ned_mps``
ATTITUDE               ``roll, pitch, yaw`` [rad] -> ``euler_rad`` (3-2-1, body FRD
                       -> NED)
VFR_HUD                ``airspeed`` [m/s] -> ``airspeed_mps`` (ArduPilot reports its
                       airspeed estimate; at a small UAV's heights the difference to
                       true airspeed is a few per cent, see docs/live.md);
                       ``throttle`` [%] -> ``throttle`` (0..1)
SCALED_IMU             ``xacc, yacc, zacc`` [milli-g, body FRD] -> ``accel_body_mps2``
                       (specific force: level at rest about (0, 0, -9.81) m/s^2)
RAW_IMU                the same fields, used only when no SCALED_IMU has been seen;
                       ArduPilot fills RAW_IMU's accelerations in milli-g as well
WIND                   ``direction`` [deg, where the wind blows *from*], ``speed``
                       [m/s] -> :attr:`TelemetryAssembler.wind_ne_mps` (east, north
                       components of the air mass's motion; not a sample column)
=====================  ============================================================

A value older than ``max_age_s`` (vehicle time) at the position fix is not used: the
sample carries NaN there (a dropout, which the energy-rate sensor skips) rather than a
stale number. Thrust is not in ArduPilot's telemetry: ``thrust_n`` stays ``None`` (a
glider; see docs/live.md for powered aircraft).

Bad packets never raise: a message with an impossible value (NaN, a latitude beyond 90
degrees, no GPS fix reported as 0, 0) or time running backwards is dropped and counted
in :attr:`TelemetryAssembler.rejected` under a reason, so a live loop keeps running.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

from ..geo import HomePoint, geodetic_to_enu
from ..telemetry import TelemetrySample

__all__ = [
    "TELEMETRY_MESSAGES",
    "MILLI_G_MPS2",
    "TelemetryAssembler",
    "wind_ne_from_mavlink",
    "home_from_message",
]

#: Standard gravity [m/s^2] per g: ArduPilot's milli-g accelerations times this / 1000.
MILLI_G_MPS2 = 9.80665 / 1000.0

#: Message names the assembler reads (the companion asks for these streams).
TELEMETRY_MESSAGES: tuple[str, ...] = (
    "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SCALED_IMU", "RAW_IMU", "WIND",
)

_NAN3 = (math.nan, math.nan, math.nan)


def _finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def wind_ne_from_mavlink(direction_deg: float, speed_mps: float) -> tuple[float, float]:
    """(east, north) wind velocity [m/s] from ArduPilot's WIND (direction the wind comes from).

    A wind *from* the north (0 deg) blows the air mass south: (0, -speed).
    """
    d = math.radians(direction_deg)
    return (-speed_mps * math.sin(d), -speed_mps * math.cos(d))


def home_from_message(msg: Any) -> HomePoint | None:
    """:class:`HomePoint` from HOME_POSITION (lat/lon [deg*1e7], altitude [mm, MSL]), or None if invalid."""
    try:
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
    except (AttributeError, TypeError):
        return None
    if not (_finite(lat, lon, alt) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or (lat == 0.0 and lon == 0.0):
        return None
    return HomePoint(lat, lon, alt)


@dataclass
class _Latest:
    """A remembered value and the vehicle time [s] it belongs to."""

    value: Any
    time_s: float


class TelemetryAssembler:
    """Collects ArduPilot telemetry messages and emits one sample per position fix.

    Parameters
    ----------
    home : HomePoint
        Origin of the local ENU frame (the vehicle's home, or the first fix).
    max_age_s : float
        Attitude, airspeed and accelerometer values older than this at a position fix
        (vehicle time) are given as NaN [s].
    reboot_jump_s : a position fix this much older than the previous one means the
        vehicle rebooted (``time_boot_ms`` restarted): its clock is started afresh [s];
        smaller steps back are dropped as out of order.

    Notes
    -----
    ``VFR_HUD`` and ``WIND`` carry no timestamp: they are stamped with the time of the
    latest timed message (``time_boot_ms`` of ATTITUDE, SCALED_IMU, GLOBAL_POSITION_INT).
    """

    def __init__(self, home: HomePoint, *, max_age_s: float = 1.0, reboot_jump_s: float = 5.0) -> None:
        self.home = home
        self.max_age_s = float(max_age_s)
        self.reboot_jump_s = float(reboot_jump_s)
        self.rejected: Counter[str] = Counter()
        self.n_samples = 0
        self.relative_alt_m = math.nan  #: height above home of the latest fix [m]
        self.wind_ne_mps: tuple[float, float] | None = None  #: latest WIND (east, north) [m/s]
        self._clock_s = math.nan  # latest vehicle time seen in any timed message
        self._last_fix_s = math.nan
        self._attitude: _Latest | None = None
        self._hud: _Latest | None = None
        self._imu: _Latest | None = None
        self._have_scaled_imu = False

    # -- helpers -------------------------------------------------------------------------
    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def _stamp(self, time_boot_ms: Any) -> float | None:
        try:
            t = float(time_boot_ms) * 1e-3
        except (TypeError, ValueError):
            return None
        if not math.isfinite(t) or t < 0:
            return None
        self._clock_s = t if not math.isfinite(self._clock_s) else max(self._clock_s, t)
        return t

    def _fresh(self, item: _Latest | None, t: float) -> Any:
        if item is None or not (t - item.time_s <= self.max_age_s):
            return None
        return item.value

    def reset_clock(self) -> None:
        """Forget the vehicle time (after a vehicle reboot: time_boot_ms restarts at zero)."""
        self._clock_s = math.nan
        self._last_fix_s = math.nan
        self._attitude = self._hud = self._imu = None

    # -- the one entry point -------------------------------------------------------------
    def feed(self, msg: Any) -> TelemetrySample | None:
        """Take one message; return a sample when it completes one (a position fix), else None."""
        try:
            kind = msg.get_type()
        except AttributeError:
            self._reject("not a MAVLink message")
            return None
        try:
            if kind == "GLOBAL_POSITION_INT":
                return self._position(msg)
            if kind == "ATTITUDE":
                self._on_attitude(msg)
            elif kind == "VFR_HUD":
                self._on_hud(msg)
            elif kind == "SCALED_IMU":
                self._have_scaled_imu = True
                self._on_imu(msg, stamp=msg.time_boot_ms)
            elif kind == "RAW_IMU" and not self._have_scaled_imu:
                # RAW_IMU's time is in microseconds
                self._on_imu(msg, stamp=None if msg.time_usec is None else msg.time_usec / 1000.0)
            elif kind == "WIND":
                if _finite(msg.direction, msg.speed) and msg.speed >= 0:
                    self.wind_ne_mps = wind_ne_from_mavlink(msg.direction, msg.speed)
                else:
                    self._reject("WIND not finite")
        except (AttributeError, TypeError, ValueError):
            self._reject(f"{kind} with missing or non-numeric fields")
        return None

    def _on_attitude(self, msg: Any) -> None:
        t = self._stamp(msg.time_boot_ms)
        roll, pitch, yaw = float(msg.roll), float(msg.pitch), float(msg.yaw)
        if t is None or not _finite(roll, pitch, yaw) or abs(roll) > math.pi + 1e-6 or abs(pitch) > math.pi / 2 + 1e-6:
            self._reject("ATTITUDE out of range")
            return
        self._attitude = _Latest((roll, pitch, yaw % (2.0 * math.pi)), t)

    def _on_hud(self, msg: Any) -> None:
        airspeed, throttle = float(msg.airspeed), float(msg.throttle)
        if not (_finite(airspeed) and 0.0 <= airspeed < 150.0):
            self._reject("VFR_HUD airspeed out of range")
            return
        thr = min(max(throttle / 100.0, 0.0), 1.0) if _finite(throttle) else math.nan
        self._hud = _Latest((airspeed, thr), self._clock_s)

    def _on_imu(self, msg: Any, stamp: Any) -> None:
        t = self._stamp(stamp) if stamp is not None else None
        t = self._clock_s if t is None else t
        acc = tuple(float(v) * MILLI_G_MPS2 for v in (msg.xacc, msg.yacc, msg.zacc))
        if not _finite(*acc) or max(abs(a) for a in acc) > 50.0 * 9.80665:
            self._reject("IMU acceleration out of range")
            return
        self._imu = _Latest(acc, t)

    def _position(self, msg: Any) -> TelemetrySample | None:
        t = self._stamp(msg.time_boot_ms)
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        alt, rel = msg.alt * 1e-3, msg.relative_alt * 1e-3
        vel = (msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2)
        if t is None:
            self._reject("GLOBAL_POSITION_INT without a valid time")
            return None
        if lat == 0.0 and lon == 0.0:
            self._reject("no GPS fix (lat = lon = 0)")
            return None
        if not (_finite(lat, lon, alt, rel, *vel) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0
                and -1000.0 <= alt <= 50000.0 and max(abs(v) for v in vel) <= 300.0):
            self._reject("GLOBAL_POSITION_INT out of range")
            return None
        if math.isfinite(self._last_fix_s) and t <= self._last_fix_s:
            if self._last_fix_s - t < self.reboot_jump_s:
                self._reject("time not increasing")
                return None
            # time_boot_ms restarted far behind: the vehicle rebooted; start its clock afresh
            self.rejected["vehicle clock restarted (accepted)"] += 1
            self.reset_clock()
            self._stamp(msg.time_boot_ms)
        self._last_fix_s = t
        att = self._fresh(self._attitude, t)
        hud = self._fresh(self._hud, t)
        imu = self._fresh(self._imu, t)
        e, n, u = geodetic_to_enu(lat, lon, alt, self.home)
        self.relative_alt_m = rel
        self.n_samples += 1
        return TelemetrySample(
            time_s=t, lat_deg=lat, lon_deg=lon, alt_m=alt,
            east_m=float(e), north_m=float(n), up_m=float(u),
            vel_ned_mps=vel,
            airspeed_mps=math.nan if hud is None else hud[0],
            euler_rad=_NAN3 if att is None else att,
            accel_body_mps2=_NAN3 if imu is None else imu,
            throttle=math.nan if hud is None else hud[1],
        )
