"""The one decoder of ArduPilot MAVLink telemetry messages, for the live link and ``.tlog`` replay.

:class:`MavlinkDecoder` turns one MAVLink message into a :class:`Reading`: a named
stream, the vehicle time it belongs to, and its values in SI units and the project's
frames. The live link (:class:`thermaltrack.link.messages.TelemetryAssembler`, one
sample per position fix) and the tlog reader (:mod:`.tlog`, whole series) both read
messages only through it, so a number means the same in the air and in a replay.

Messages and units (MAVLink common set, as ArduPilot fills them)
----------------------------------------------------------------
=====================  =========  ===================================================
message                stream     fields -> values
=====================  =========  ===================================================
GLOBAL_POSITION_INT    position   ``lat``, ``lon`` [deg * 1e7]; ``alt`` [mm, MSL];
                                  ``relative_alt`` [mm above home]; ``vx, vy, vz``
                                  [cm/s, NED ground velocity] -> (lat_deg, lon_deg,
                                  alt_m, relative_alt_m, vn, ve, vd)
GPS_RAW_INT            gps        fix_type >= 3 only: ``lat``, ``lon`` [deg * 1e7],
                                  ``alt`` [mm] -> (lat_deg, lon_deg, alt_m)
ATTITUDE               attitude   ``roll, pitch, yaw`` [rad] (3-2-1, body FRD -> NED);
                                  yaw given in [0, 2 pi), as a heading
VFR_HUD                air        ``airspeed`` [m/s] (ArduPilot's airspeed estimate),
                                  ``throttle`` [%] -> (airspeed_mps, throttle 0..1)
SCALED_IMU,            accel      ``xacc, yacc, zacc`` [milli-g, body FRD] ->
SCALED_IMU2, RAW_IMU              specific force [m/s^2] (level at rest about
                                  (0, 0, -9.81)); ArduPilot fills RAW_IMU in milli-g
                                  as well. Preferred in this order (:data:`PREFERENCE`)
WIND                   wind       ArduPilot's wind estimate: ``direction`` [deg, where
                                  the wind blows *from*], ``speed`` [m/s] -> (east,
                                  north) velocity of the air mass, ENU [m/s]
WIND_COV               wind       ``wind_x`` [m/s, north], ``wind_y`` [m/s, east]
                                  (NED, the air's velocity; NaN = unknown) -> (east,
                                  north); used only when no WIND is sent
=====================  =========  ===================================================

Time: ``time_boot_ms`` (or ``time_usec`` since boot) of the message; VFR_HUD and WIND
carry none and are given the latest vehicle time seen in a timed message
(:attr:`MavlinkDecoder.clock_s`, NaN before the first: such a reading is never fresh).

Bad messages never raise: an impossible value (NaN, a latitude beyond 90 degrees, no
GPS fix reported as 0, 0, a wind above :data:`~thermaltrack.constants.MAX_WIND_MPS`) is
dropped and counted in :attr:`MavlinkDecoder.rejected` under a reason.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from ..constants import MAX_WIND_MPS, STANDARD_GRAVITY_MPS2
from ..telemetry import PLAUSIBLE_RANGES

# the Telemetry's plausible ranges (one table), as the decoder checks them
_ALT_LO_M, _ALT_HI_M = PLAUSIBLE_RANGES["alt_m"]
_VEL_HI_MPS = PLAUSIBLE_RANGES["vel_ned_mps"][1]
_AIRSPEED_HI_MPS = PLAUSIBLE_RANGES["airspeed_mps"][1]
_ACCEL_HI_MPS2 = PLAUSIBLE_RANGES["accel_body_mps2"][1]
(_ROLL_LO, _ROLL_HI), (_PITCH_LO, _PITCH_HI), (_YAW_LO, _YAW_HI) = PLAUSIBLE_RANGES["euler_rad"]

__all__ = [
    "Reading",
    "MavlinkDecoder",
    "TELEMETRY_MESSAGES",
    "PREFERENCE",
    "MILLI_G_MPS2",
    "POSITION", "GPS", "ATTITUDE", "AIR", "ACCEL", "WIND",
    "wind_ne_from_mavlink",
    "preferred_message",
]

#: Standard gravity [m/s^2] per g: ArduPilot's milli-g accelerations times this / 1000.
MILLI_G_MPS2 = STANDARD_GRAVITY_MPS2 / 1000.0

POSITION = "position"
GPS = "gps"
ATTITUDE = "attitude"
AIR = "air"
ACCEL = "accel"
WIND = "wind"

#: Message names the decoder reads (the companion asks for these streams).
TELEMETRY_MESSAGES: tuple[str, ...] = (
    "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SCALED_IMU", "RAW_IMU", "WIND",
)

#: Streams fed by more than one message: the messages in order of preference. A consumer
#: uses the most preferred one present (:func:`preferred_message`), never a mix.
PREFERENCE: dict[str, tuple[str, ...]] = {
    ACCEL: ("SCALED_IMU", "SCALED_IMU2", "RAW_IMU"),
    WIND: ("WIND", "WIND_COV"),
}

# a time_usec above this is UNIX epoch time, not time since boot (MAVLink lets either be sent)
_BOOT_USEC_MAX = 1.0e15  # about 31 years


def _finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def wind_ne_from_mavlink(direction_deg: float, speed_mps: float) -> tuple[float, float]:
    """(east, north) wind velocity [m/s] from ArduPilot's WIND (direction the wind comes from).

    ArduPilot sends ``direction = degrees(atan2(-wind_e, -wind_n))`` of its NED wind
    vector: a wind *from* the north (0 deg) blows the air mass south, (0, -speed).
    """
    d = math.radians(direction_deg)
    return (-speed_mps * math.sin(d), -speed_mps * math.cos(d))


def preferred_message(stream: str, seen: Iterable[str]) -> str | None:
    """The most preferred message of ``stream`` among the message names ``seen`` (None if none)."""
    names = set(seen)
    for name in PREFERENCE.get(stream, ()):
        if name in names:
            return name
    return None


@dataclass(frozen=True)
class Reading:
    """One decoded message (the module table gives each stream's values and units)."""

    stream: str                      #: the stream it feeds (``POSITION``, ``GPS``, ``ATTITUDE``, ``AIR``, ``ACCEL``, ``WIND``)
    time_s: float                    #: vehicle time [s]
    values: tuple[float, ...]        #: the stream's values, in its units and order
    message: str                     #: the MAVLink message's name


class MavlinkDecoder:
    """Decodes MAVLink telemetry messages into :class:`Reading` (see the module docstring).

    Keeps only the vehicle clock (for the messages without a time) and the counts of
    rejected messages; which reading to use is the consumer's business.
    """

    def __init__(self) -> None:
        self.clock_s = math.nan  #: latest vehicle time seen in a timed message [s]
        self.rejected: Counter[str] = Counter()

    def reset_clock(self) -> None:
        """Forget the vehicle time (after a reboot: ``time_boot_ms`` restarts at zero)."""
        self.clock_s = math.nan

    def _stamp_s(self, t: Any) -> float | None:
        try:
            t = float(t)
        except (TypeError, ValueError):
            return None
        if not math.isfinite(t) or t < 0:
            return None
        self.clock_s = t if not math.isfinite(self.clock_s) else max(self.clock_s, t)
        return t

    def _stamp_usec(self, time_usec: Any) -> float | None:
        try:
            us = float(time_usec)
        except (TypeError, ValueError):
            return None
        if not (math.isfinite(us) and 0 <= us < _BOOT_USEC_MAX):
            return None  # epoch time or garbage: no vehicle time
        return self._stamp_s(us * 1e-6)

    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def decode(self, msg: Any) -> Reading | None:
        """One message -> a :class:`Reading`, or None (not telemetry, or rejected and counted)."""
        try:
            kind = msg.get_type()
        except AttributeError:
            self._reject("not a MAVLink message")
            return None
        handler = _HANDLERS.get(kind)
        if handler is None:
            return None
        try:
            return handler(self, msg, kind)
        except (AttributeError, TypeError, ValueError):
            self._reject(f"{kind} with missing or non-numeric fields")
            return None

    # -- one method per message ----------------------------------------------------------
    def _position(self, msg: Any, kind: str) -> Reading | None:
        t = self._stamp_s(msg.time_boot_ms * 1e-3)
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
                and _ALT_LO_M <= alt <= _ALT_HI_M and max(abs(v) for v in vel) <= _VEL_HI_MPS):
            self._reject("GLOBAL_POSITION_INT out of range")
            return None
        return Reading(POSITION, t, (lat, lon, alt, rel, *vel), kind)

    def _gps(self, msg: Any, kind: str) -> Reading | None:
        if msg.fix_type < 3:
            self._reject("GPS_RAW_INT without a 3D fix")
            return None
        t = self._stamp_usec(msg.time_usec)
        lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
        if t is None or not (_finite(lat, lon, alt) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0
                             and _ALT_LO_M <= alt <= _ALT_HI_M) or (lat == 0.0 and lon == 0.0):
            self._reject("GPS_RAW_INT out of range")
            return None
        return Reading(GPS, t, (lat, lon, alt), kind)

    def _attitude(self, msg: Any, kind: str) -> Reading | None:
        t = self._stamp_s(msg.time_boot_ms * 1e-3)
        roll, pitch, yaw = float(msg.roll), float(msg.pitch), float(msg.yaw)
        if (t is None or not _finite(roll, pitch, yaw) or not _ROLL_LO <= roll <= _ROLL_HI
                or not _PITCH_LO <= pitch <= _PITCH_HI or not _YAW_LO <= yaw <= _YAW_HI):
            self._reject("ATTITUDE out of range")
            return None
        return Reading(ATTITUDE, t, (roll, pitch, yaw % (2.0 * math.pi)), kind)

    def _air(self, msg: Any, kind: str) -> Reading | None:
        airspeed, throttle = float(msg.airspeed), float(msg.throttle)
        if not (_finite(airspeed) and 0.0 <= airspeed < _AIRSPEED_HI_MPS):
            self._reject("VFR_HUD airspeed out of range")
            return None
        thr = min(max(throttle / 100.0, 0.0), 1.0) if _finite(throttle) else math.nan
        return Reading(AIR, self.clock_s, (airspeed, thr), kind)

    def _accel(self, msg: Any, kind: str) -> Reading | None:
        t = self._stamp_usec(msg.time_usec) if kind == "RAW_IMU" else self._stamp_s(msg.time_boot_ms * 1e-3)
        t = self.clock_s if t is None else t
        acc = tuple(float(v) * MILLI_G_MPS2 for v in (msg.xacc, msg.yacc, msg.zacc))
        if not _finite(*acc) or max(abs(a) for a in acc) > _ACCEL_HI_MPS2:
            self._reject("IMU acceleration out of range")
            return None
        return Reading(ACCEL, t, acc, kind)

    def _wind(self, msg: Any, kind: str) -> Reading | None:
        direction, speed = float(msg.direction), float(msg.speed)
        if not (_finite(direction, speed) and speed >= 0):
            self._reject("WIND not finite")
            return None
        if speed > MAX_WIND_MPS:
            self._reject("WIND above the plausible speed")
            return None
        return Reading(WIND, self.clock_s, wind_ne_from_mavlink(direction, speed), kind)

    def _wind_cov(self, msg: Any, kind: str) -> Reading | None:
        t = self._stamp_usec(msg.time_usec)
        north, east = float(msg.wind_x), float(msg.wind_y)  # NED: x north, y east
        if not _finite(north, east):
            self._reject("WIND_COV unknown (NaN)")
            return None
        if math.hypot(east, north) > MAX_WIND_MPS:
            self._reject("WIND_COV above the plausible speed")
            return None
        return Reading(WIND, self.clock_s if t is None else t, (east, north), kind)


_HANDLERS = {
    "GLOBAL_POSITION_INT": MavlinkDecoder._position,
    "GPS_RAW_INT": MavlinkDecoder._gps,
    "ATTITUDE": MavlinkDecoder._attitude,
    "VFR_HUD": MavlinkDecoder._air,
    "SCALED_IMU": MavlinkDecoder._accel,
    "SCALED_IMU2": MavlinkDecoder._accel,
    "RAW_IMU": MavlinkDecoder._accel,
    "WIND": MavlinkDecoder._wind,
    "WIND_COV": MavlinkDecoder._wind_cov,
}
