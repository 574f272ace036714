"""Tests of thermaltrack.telemetry: the Telemetry record, its validation and sampling."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from thermaltrack.errors import InputError
from thermaltrack.geo import HomePoint
from thermaltrack.telemetry import Telemetry, TelemetrySample

HOME = HomePoint(35.7270, -78.6960, 110.0)


def _tel(n: int = 21, **over) -> Telemetry:
    t = np.linspace(0.0, 2.0, n)
    cols = dict(
        time_s=t, east_m=15.0 * t, north_m=np.zeros(n), up_m=300.0 - 0.6 * t,
        vel_ned_mps=np.column_stack([np.zeros(n), np.full(n, 15.0), np.full(n, 0.6)]),
        airspeed_mps=np.full(n, 15.0), euler_rad=np.zeros((n, 3)),
        accel_body_mps2=np.tile([0.0, 0.0, -9.80665], (n, 1)),
    )
    cols.update(over)
    return Telemetry.from_enu(home=HOME, source="unit.log", **cols)


def test_from_enu_geodetic_round_trip():
    tel = _tel()
    back = Telemetry.from_geodetic(time_s=tel.time_s, lat_deg=tel.lat_deg, lon_deg=tel.lon_deg, alt_m=tel.alt_m,
                                   vel_ned_mps=tel.vel_ned_mps, home=HOME)
    np.testing.assert_allclose(back.east_m, tel.east_m, atol=1e-6)
    np.testing.assert_allclose(back.up_m, tel.up_m, atol=1e-6)
    assert tel.alt_m[0] == pytest.approx(HOME.alt_m + 300.0, abs=1e-6)


def test_velocity_estimated_from_track_when_absent():
    tel = _tel(vel_ned_mps=None)
    # straight line at constant speed: central differences are exact
    np.testing.assert_allclose(tel.vel_ned_mps, np.tile([0.0, 15.0, 0.6], (len(tel), 1)), atol=1e-9)


def test_home_defaults_to_first_finite_fix():
    tel = _tel()
    g = Telemetry.from_geodetic(time_s=tel.time_s, lat_deg=tel.lat_deg, lon_deg=tel.lon_deg, alt_m=tel.alt_m)
    assert g.home.lat_deg == pytest.approx(tel.lat_deg[0])
    assert g.east_m[0] == pytest.approx(0.0, abs=1e-9)


def test_len_slice_index_iterate():
    tel = _tel()
    assert len(tel) == 21
    part = tel[5:10]
    assert isinstance(part, Telemetry) and len(part) == 5
    assert part.time_s[0] == tel.time_s[5] and part.source == "unit.log" and part.home == HOME
    s = tel[7]
    assert isinstance(s, TelemetrySample)
    assert s.time_s == tel.time_s[7] and s.vel_ned_mps == (0.0, 15.0, 0.6) and s.throttle is None
    assert tel[-1].time_s == tel.time_s[-1]
    with pytest.raises(IndexError):
        tel[21]
    assert [x.time_s for x in tel] == list(tel.time_s)
    masked = tel[tel.time_s > 1.0]
    assert len(masked) == 10


def test_from_samples_round_trip():
    tel = _tel()
    back = Telemetry.from_samples(list(tel), home=tel.home, source=tel.source)
    for name in tel.columns:
        np.testing.assert_array_equal(getattr(back, name), getattr(tel, name))
    assert back.throttle is None


def test_from_samples_refuses_mixed_presence():
    tel = _tel()
    rows = list(tel)
    rows[3] = dataclasses.replace(rows[3], airspeed_mps=None)
    with pytest.raises(InputError, match="airspeed_mps.*some samples"):
        Telemetry.from_samples(rows, home=HOME, source="mix")


def test_sample_from_geodetic_computes_enu():
    tel = _tel()
    s = TelemetrySample.from_geodetic(time_s=1.0, lat_deg=tel.lat_deg[4], lon_deg=tel.lon_deg[4], alt_m=tel.alt_m[4],
                                      home=HOME, vel_ned_mps=(0, 15, 0.6), airspeed_mps=15.0)
    assert s.east_m == pytest.approx(tel.east_m[4], abs=1e-6)
    assert s.airspeed_mps == 15.0


def test_columns_are_read_only():
    tel = _tel()
    with pytest.raises(ValueError):
        tel.time_s[0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        tel.source = "x"  # type: ignore[misc]


def test_time_not_increasing_names_first_bad_index():
    t = np.linspace(0.0, 2.0, 21)
    t[12] = t[11]
    with pytest.raises(InputError) as exc:
        _tel(time_s=t)
    msg = str(exc.value)
    assert "unit.log" in msg and "sample 12" in msg and "t[11]" in msg and "1.1" in msg


def test_time_nan_refused_but_data_nan_allowed():
    t = np.linspace(0.0, 2.0, 21)
    t[3] = np.nan
    with pytest.raises(InputError, match="sample 3"):
        _tel(time_s=t)
    a = np.full(21, 15.0)
    a[4] = np.nan
    assert np.isnan(_tel(airspeed_mps=a).airspeed_mps[4])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("index", [0, 1, 10, 20])
def test_time_not_finite_anywhere_names_its_sample(bad, index):
    # the constructor's usual case is decided from the ends and the steps (finite ends, every
    # step positive); a non-finite time at either end or inside still names its own sample
    t = np.linspace(0.0, 2.0, 21)
    t[index] = bad
    with pytest.raises(InputError, match=rf"time must be finite.*sample {index}\b|sample {index}\b.*time must be finite"):
        _tel(time_s=t)


def test_checks_of_the_geodetic_constructor_are_not_carried_over():
    # from_geodetic checks lat/lon/alt once and the constructor skips those very arrays; a record
    # built afterwards from other arrays (or the same values in a new array) is checked again
    n = 20
    t = np.arange(n, dtype=float)
    lat, lon, alt = np.full(n, 47.0), np.linspace(8.0, 8.01, n), np.full(n, 900.0)
    tel = Telemetry.from_geodetic(time_s=t, lat_deg=lat, lon_deg=lon, alt_m=alt, source="unit.log")
    bad = np.array(tel.lat_deg)
    bad[7] = 91.0
    with pytest.raises(InputError, match=r"sample 7.*lat_deg = 91"):
        tel.replace(lat_deg=bad)
    with pytest.raises(InputError, match=r"sample 7.*lat_deg = 91"):
        Telemetry.from_geodetic(time_s=t, lat_deg=bad, lon_deg=lon, alt_m=alt, source="unit.log")
    with pytest.raises(InputError, match=r"sample 7.*lat_deg = 91"):
        Telemetry(time_s=t, lat_deg=bad, lon_deg=lon, alt_m=alt, east_m=tel.east_m, north_m=tel.north_m,
                  up_m=tel.up_m, vel_ned_mps=tel.vel_ned_mps, source="unit.log", home=tel.home)


@pytest.mark.parametrize(
    "column,value,index",
    [("airspeed_mps", 170.0, 6), ("airspeed_mps", -1.0, 2), ("throttle", 1.5, 9)],
)
def test_out_of_range_names_column_and_sample(column, value, index):
    col = np.full(21, 15.0 if column == "airspeed_mps" else 0.5)
    col[index] = value
    with pytest.raises(InputError) as exc:
        _tel(**{column: col})
    msg = str(exc.value)
    assert column in msg and f"sample {index}" in msg and "unit.log" in msg


def test_euler_in_degrees_caught():
    e = np.zeros((21, 3))
    e[5, 0] = 30.0  # degrees where radians are expected
    with pytest.raises(InputError, match=r"sample 5.*euler_rad\[:, 0\]"):
        _tel(euler_rad=e)


def test_infinity_and_shape_and_length_errors():
    a = np.full(21, 15.0)
    a[2] = np.inf
    with pytest.raises(InputError, match="infinite"):
        _tel(airspeed_mps=a)
    with pytest.raises(InputError, match=r"shape \[n, 3\]"):
        _tel(euler_rad=np.zeros(21))
    with pytest.raises(InputError, match="20 samples but time_s has 21"):
        _tel(airspeed_mps=np.full(20, 15.0))
    with pytest.raises(InputError, match="not numeric"):
        _tel(airspeed_mps=["a"] * 21)


def test_lat_out_of_range_in_geodetic_constructor():
    with pytest.raises(InputError, match="sample 1.*lat_deg"):
        Telemetry.from_geodetic(time_s=[0, 1], lat_deg=[10, 95], lon_deg=[0, 0], alt_m=[0, 0], source="f.igc")


def test_replace_revalidates():
    tel = _tel()
    with pytest.raises(InputError):
        tel.replace(airspeed_mps=np.full(21, 500.0))
    assert tel.replace(source="other").source == "other"


def test_conveniences():
    tel = _tel()
    np.testing.assert_allclose(tel.climb_rate_mps, -0.6)
    np.testing.assert_allclose(tel.bank_rad, 0.0)
    assert tel.duration_s == pytest.approx(2.0)
    assert "airspeed_mps" in tel.columns and "throttle" not in tel.columns
