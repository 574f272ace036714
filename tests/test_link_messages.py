"""ArduPilot MAVLink telemetry -> TelemetrySample: units, frames, staleness, bad packets.

Messages go through real MAVLink v2 bytes (pack, then parse) so the field scaling is the
wire's, not a Python object's.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pymavlink")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from thermaltrack.geo import HomePoint, enu_to_geodetic, geodetic_to_enu  # noqa: E402
from thermaltrack.link.messages import (  # noqa: E402
    MILLI_G_MPS2, TelemetryAssembler, home_from_message, wind_ne_from_mavlink,
)

HOME = HomePoint(35.7275, -78.6960, 120.0)


class _Wire:
    """Encode with one MAVLink instance, decode with another (sysid 1)."""

    def __init__(self, sysid: int = 1):
        self.buf = bytearray()
        self.enc = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=1)
        self.dec = mavlink.MAVLink(None)
        self.dec.robust_parsing = True

    def write(self, b):
        self.buf += b

    def roundtrip(self, msg):
        self.buf.clear()
        self.enc.send(msg)
        out = self.dec.parse_buffer(bytes(self.buf))
        assert out and len(out) == 1
        return out[0]


def _gpi(t_ms, e, n, u, vel=(10.0, -3.0, 0.5)):
    lat, lon, alt = enu_to_geodetic(e, n, u, HOME)
    return mavlink.MAVLink_global_position_int_message(
        t_ms, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), int(round(float(alt) * 1000)),
        int(round(u * 1000)), *(int(round(v * 100)) for v in vel), 0)


def test_units_and_frames_through_the_wire():
    w = _Wire()
    a = TelemetryAssembler(HOME)
    assert a.feed(w.roundtrip(mavlink.MAVLink_attitude_message(1000, 0.3, -0.05, -2.0, 0, 0, 0))) is None
    assert a.feed(w.roundtrip(mavlink.MAVLink_vfr_hud_message(15.4, 14.0, 90, 25, 600.0, -0.6))) is None
    # level flight at rest would read (0, 0, -1000) mG; here a turn pulling 1.15 g
    assert a.feed(w.roundtrip(mavlink.MAVLink_scaled_imu_message(1020, 12, -3, -1150, 0, 0, 0, 0, 0, 0, 0))) is None
    s = a.feed(w.roundtrip(_gpi(1050, 300.0, -200.0, 480.0)))
    assert s is not None
    assert s.time_s == pytest.approx(1.05)
    # lat/lon quantised at 1e-7 deg (1.1 cm), altitude at 1 mm
    assert s.east_m == pytest.approx(300.0, abs=0.02) and s.north_m == pytest.approx(-200.0, abs=0.02)
    assert s.up_m == pytest.approx(480.0, abs=0.01)
    assert a.relative_alt_m == pytest.approx(480.0, abs=1e-3)
    assert s.vel_ned_mps == pytest.approx((10.0, -3.0, 0.5))
    assert s.airspeed_mps == pytest.approx(15.4, rel=1e-6) and s.throttle == pytest.approx(0.25)
    roll, pitch, yaw = s.euler_rad
    assert (roll, pitch) == pytest.approx((0.3, -0.05), abs=1e-6)
    assert yaw == pytest.approx(2 * math.pi - 2.0, abs=1e-6)  # [-pi, pi) -> [0, 2 pi)
    assert s.accel_body_mps2 == pytest.approx((12 * MILLI_G_MPS2, -3 * MILLI_G_MPS2, -1150 * MILLI_G_MPS2))
    assert s.accel_body_mps2[2] == pytest.approx(-1.15 * 9.80665)
    assert s.thrust_n is None
    assert a.rejected.total() == 0


def test_stale_values_are_nan_not_old_numbers():
    a = TelemetryAssembler(HOME, max_age_s=0.5)
    a.feed(mavlink.MAVLink_attitude_message(1000, 0.1, 0.0, 0.0, 0, 0, 0))
    a.feed(mavlink.MAVLink_scaled_imu_message(1000, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0))
    s = a.feed(_gpi(1400, 0.0, 0.0, 300.0))
    assert s.euler_rad[0] == pytest.approx(0.1)
    s = a.feed(_gpi(1600, 1.0, 0.0, 300.0))  # attitude now 0.6 s old
    assert all(math.isnan(v) for v in s.euler_rad) and all(math.isnan(v) for v in s.accel_body_mps2)
    assert math.isnan(s.airspeed_mps)  # never had a VFR_HUD


def test_raw_imu_only_without_scaled_imu():
    a = TelemetryAssembler(HOME)
    a.feed(mavlink.MAVLink_raw_imu_message(1_000_000, 0, 0, -990, 0, 0, 0, 0, 0, 0, 0, 0))
    s = a.feed(_gpi(1010, 0.0, 0.0, 300.0))
    assert s.accel_body_mps2[2] == pytest.approx(-990 * MILLI_G_MPS2)
    a.feed(mavlink.MAVLink_scaled_imu_message(1020, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0))
    a.feed(mavlink.MAVLink_raw_imu_message(1_030_000, 0, 0, -500, 0, 0, 0, 0, 0, 0, 0, 0))
    s = a.feed(_gpi(1040, 0.0, 0.0, 300.0))
    assert s.accel_body_mps2[2] == pytest.approx(-1000 * MILLI_G_MPS2)


def test_bad_values_dropped_and_counted_without_raising():
    a = TelemetryAssembler(HOME)
    assert a.feed(mavlink.MAVLink_global_position_int_message(1000, 0, 0, 0, 0, 0, 0, 0, 0)) is None
    assert a.rejected["no GPS fix (lat = lon = 0)"] == 1
    assert a.feed(mavlink.MAVLink_global_position_int_message(1000, 950000000, 10, 0, 0, 0, 0, 0, 0)) is None
    assert a.rejected["GLOBAL_POSITION_INT out of range"] == 1
    a.feed(mavlink.MAVLink_attitude_message(1000, float("nan"), 0.0, 0.0, 0, 0, 0))
    a.feed(mavlink.MAVLink_attitude_message(1000, 4.0, 0.0, 0.0, 0, 0, 0))
    assert a.rejected["ATTITUDE out of range"] == 2
    a.feed(mavlink.MAVLink_vfr_hud_message(float("inf"), 0, 0, 0, 0, 0))
    assert a.rejected["VFR_HUD airspeed out of range"] == 1
    assert a.feed(_gpi(2000, 0.0, 0.0, 300.0)) is not None
    assert a.feed(_gpi(1900, 0.0, 0.0, 300.0)) is None  # out of order
    assert a.rejected["time not increasing"] == 1
    assert a.feed(object()) is None
    assert a.rejected["not a MAVLink message"] == 1


def test_vehicle_reboot_restarts_the_clock():
    a = TelemetryAssembler(HOME, reboot_jump_s=5.0)
    assert a.feed(_gpi(600_000, 0.0, 0.0, 300.0)) is not None
    s = a.feed(_gpi(2_000, 0.0, 0.0, 300.0))  # time_boot_ms restarted
    assert s is not None and s.time_s == pytest.approx(2.0)
    assert a.feed(_gpi(2_100, 0.0, 0.0, 300.0)).time_s == pytest.approx(2.1)


def test_wind_direction_is_where_it_blows_from():
    assert wind_ne_from_mavlink(0.0, 5.0) == pytest.approx((0.0, -5.0))   # from north -> blows south
    assert wind_ne_from_mavlink(270.0, 4.0) == pytest.approx((4.0, 0.0), abs=1e-12)  # from west -> east
    a = TelemetryAssembler(HOME)
    a.feed(mavlink.MAVLink_wind_message(90.0, 3.0, 0.0))
    assert a.wind_ne_mps == pytest.approx((-3.0, 0.0), abs=1e-12)


def test_home_position():
    msg = mavlink.MAVLink_home_position_message(357275000, -786960000, 120000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0)
    h = home_from_message(msg)
    assert h == pytest.approx(HOME)
    assert home_from_message(mavlink.MAVLink_home_position_message(0, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0)) is None


def test_fix_position_matches_geodesy():
    # the ENU of the sample is pymap3d's, about home: a point 1 km north-east
    a = TelemetryAssembler(HOME)
    s = a.feed(_gpi(1000, 707.1, 707.1, 500.0))
    e, n, u = geodetic_to_enu(s.lat_deg, s.lon_deg, s.alt_m, HOME)
    assert (s.east_m, s.north_m, s.up_m) == pytest.approx((float(e), float(n), float(u)))
    assert np.hypot(s.east_m, s.north_m) == pytest.approx(1000.0, abs=0.1)
