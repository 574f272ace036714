"""Tests of thermaltrack.geo: lat/lon/alt <-> local ENU through pymap3d."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thermaltrack.errors import InputError
from thermaltrack.geo import HomePoint, as_home, enu_to_geodetic, geodetic_to_enu

# NCSU's flying field area (the thesis's flights were in North Carolina).
HOME = HomePoint(35.7270, -78.6960, 110.0)


def test_home_is_origin():
    e, n, u = geodetic_to_enu(HOME.lat_deg, HOME.lon_deg, HOME.alt_m, HOME)
    assert abs(float(e)) < 1e-9 and abs(float(n)) < 1e-9 and abs(float(u)) < 1e-9


def test_round_trip_sub_millimetre():
    rng = np.random.default_rng(1)
    east = rng.uniform(-20e3, 20e3, 200)
    north = rng.uniform(-20e3, 20e3, 200)
    up = rng.uniform(-100, 3000, 200)
    lat, lon, alt = enu_to_geodetic(east, north, up, HOME)
    e2, n2, u2 = geodetic_to_enu(lat, lon, alt, HOME)
    assert np.max(np.abs(e2 - east)) < 1e-3
    assert np.max(np.abs(n2 - north)) < 1e-3
    assert np.max(np.abs(u2 - up)) < 1e-3


def test_small_offsets_match_spherical_approximation():
    # 0.001 deg of latitude is about 111 m; of longitude, 111 m cos(lat). The WGS-84
    # meridian radius at 35.7 deg differs from the mean sphere by under 0.5 %.
    e, n, _ = geodetic_to_enu(HOME.lat_deg + 0.001, HOME.lon_deg + 0.001, HOME.alt_m, HOME)
    r = 6371008.8
    n_sphere = math.radians(0.001) * r
    e_sphere = math.radians(0.001) * r * math.cos(math.radians(HOME.lat_deg))
    assert float(n) == pytest.approx(n_sphere, rel=5e-3)
    assert float(e) == pytest.approx(e_sphere, rel=5e-3)


def test_curvature_drop_of_tangent_plane():
    # A point at the home altitude 10 km north lies below the tangent plane by
    # about d^2 / (2 R) = 7.85 m.
    lat, lon, alt = enu_to_geodetic(0.0, 10e3, 0.0, HOME)
    _, _, u = geodetic_to_enu(lat, lon, HOME.alt_m, HOME)
    assert float(u) == pytest.approx(-(10e3**2) / (2 * 6371e3), rel=0.01)


def test_nan_passes_through():
    e, n, u = geodetic_to_enu(np.array([HOME.lat_deg, np.nan]), np.array([HOME.lon_deg, HOME.lon_deg]),
                              np.array([HOME.alt_m, HOME.alt_m]), HOME)
    assert np.isnan(e[1]) and np.isfinite(e[0])


@pytest.mark.parametrize("bad", [(91.0, 0.0, 0.0), (0.0, 400.0), (np.nan, 0.0), (1.0,), "abc"])
def test_bad_home_refused(bad):
    with pytest.raises(InputError):
        as_home(bad)


def test_two_value_home_defaults_altitude():
    assert as_home((10.0, 20.0)) == HomePoint(10.0, 20.0, 0.0)


def test_a_home_per_point_is_each_points_own_conversion():
    # geo's conversions with an origin per point (maps' batches of flights) give, bit for bit,
    # what each point's conversion about its own home gives, both ways
    homes = np.array([[47.0, 11.0, 600.0], [-33.9, 18.4, 20.0], [64.1, -21.9, 50.0]])
    lat, lon, alt = homes[:, 0] + 0.01, homes[:, 1] - 0.02, np.array([1500.0, 900.0, 0.0])
    e, n, u = geodetic_to_enu(lat, lon, alt, homes)
    la, lo, al = enu_to_geodetic(e, n, u, homes)
    for k, home in enumerate(homes):
        ek, nk, uk = geodetic_to_enu(lat[k:k + 1], lon[k:k + 1], alt[k:k + 1], tuple(home))
        assert (e[k], n[k], u[k]) == (ek[0], nk[0], uk[0])
        lk, ok, ak = enu_to_geodetic(ek, nk, uk, tuple(home))
        assert (la[k], lo[k], al[k]) == (lk[0], ok[0], ak[0])
    assert np.allclose(la, lat, atol=1e-9) and np.allclose(lo, lon, atol=1e-9) and np.allclose(al, alt, atol=1e-6)
