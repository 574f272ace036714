"""DataFlash .bin and MAVLink .tlog readers on the two real logs (and a tlog with GCS traffic added)."""
from __future__ import annotations

import numpy as np
import pytest

from _flightdata import BIN, TLOG, flight_file
from thermaltrack.flightlog.load import load_flight, sniff_kind
from thermaltrack.flightlog.mavlink import read_mavlink

pytestmark = [pytest.mark.flightdata, pytest.mark.filterwarnings("ignore::DeprecationWarning")]


@pytest.fixture(scope="module")
def tlog_flight():
    return read_mavlink(flight_file(TLOG))


def test_tlog_streams_units_and_duration(tlog_flight):
    fl = tlog_flight
    tel = fl.telemetry
    assert fl.kind == "tlog" and sniff_kind(flight_file(TLOG)) == "tlog"
    assert tel.duration_s == pytest.approx(207.0, abs=10.0)          # README: 207 s
    assert len(tel) == pytest.approx(207 * 4, rel=0.1)               # GLOBAL_POSITION_INT at about 4 Hz
    assert 25.0 < np.nanmax(tel.airspeed_mps) < 30.0                 # README: VFR_HUD airspeed 0-28 m/s
    # accelerometer in m/s^2 (milli-g converted): |f| near g while hovering / on the ground
    f = np.linalg.norm(tel.accel_body_mps2, axis=1)
    assert np.nanmedian(f) == pytest.approx(9.81, abs=0.5)
    assert np.nanmax(np.abs(tel.euler_rad[:, 0])) < np.radians(80)  # roll in radians, not degrees
    assert tel.throttle is not None and np.nanmax(tel.throttle) <= 1.0 and np.nanmax(tel.throttle) > 0.2
    # Canberra (SITL home): the position is where ArduPilot's simulator lives
    assert np.nanmedian(tel.lat_deg) == pytest.approx(-35.36, abs=0.05)
    assert fl.start_utc is not None and fl.start_utc.year == 2018
    assert fl.logged_wind is not None


def _packets(src_sys, src_comp, t_us):
    from pymavlink.dialects.v20 import ardupilotmega as mav

    m = mav.MAVLink(None, srcSystem=src_sys, srcComponent=src_comp)
    hb = m.heartbeat_encode(6, 8, 0, 0, 0)          # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
    pos = m.global_position_int_encode(1000, 100000000, 100000000, 5000000, 5000000, 0, 0, 0, 0)  # 10 N 10 E
    out = b""
    for k, msg in enumerate((hb, pos, pos)):
        out += int(t_us + k).to_bytes(8, "big") + msg.pack(m)
    return out


def _record_boundary(raw: bytes, near: int) -> int:
    """Offset of the first tlog record (8-byte time + MAVLink frame) at or after ``near``."""
    k = 0
    while k < near:
        magic, length = raw[k + 8], raw[k + 9]
        if magic == 0xFE:
            k += 8 + 6 + length + 2
        else:
            assert magic == 0xFD
            k += 8 + 10 + length + 2 + (13 if raw[k + 10] & 1 else 0)
    return k


def test_ground_station_traffic_is_ignored(tmp_path, tlog_flight):
    raw = flight_file(TLOG).read_bytes()
    t0 = int.from_bytes(raw[:8], "big")
    p = tmp_path / "with_gcs.tlog"
    half = _record_boundary(raw, len(raw) // 2)
    p.write_bytes(_packets(255, 190, t0) + raw[:half] + _packets(255, 190, int.from_bytes(raw[half:half + 8], "big")) + raw[half:])
    fl = read_mavlink(p)
    assert len(fl.telemetry) == len(tlog_flight.telemetry)
    assert np.nanmax(np.abs(fl.telemetry.lat_deg - (-35.36))) < 0.1     # nothing from 10 N 10 E
    assert any("ground station" in n for n in fl.notes)


def test_dataflash_fragment_without_airspeed():
    fl = load_flight(flight_file(BIN))
    tel = fl.telemetry
    assert fl.kind == "dataflash"
    assert tel.airspeed_mps is None and any("no airspeed" in n for n in fl.notes)
    assert tel.duration_s < 2.0                                          # README: about 1 s
    assert tel.euler_rad is not None and tel.accel_body_mps2 is not None
    # on the ground: specific force about (0, 0, -g)
    assert np.nanmedian(tel.accel_body_mps2[:, 2]) == pytest.approx(-9.8, abs=0.3)
    assert np.nanmax(np.hypot(tel.vel_ned_mps[:, 0], tel.vel_ned_mps[:, 1])) < 2.0
    # GPS week/ms -> UTC: ArduPlane 3.8.2 was current in late 2017
    assert fl.start_utc is not None and fl.start_utc.year == 2017
