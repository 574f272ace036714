"""Autopilot: closed route following, right-hand orbit (still air and wind), validation."""
import numpy as np
import pytest

from thermaltrack.errors import ConfigurationError
from thermaltrack.sim.autopilot import Autopilot, AutopilotParams, Route, wrap_pi
from thermaltrack.sim.glider import GliderState, PointMassGlider

# Table 4.3 waypoints (east, north) [m]
WAYPOINTS = ((-95.6021, 593.5803), (358.1381, 315.8381), (387.5058, -108.6231), (-451.4804, 128.1535))


def quad_sink(V, phi):
    return (0.0026 * V**2 - 0.06 * V + 1.0) / np.cos(phi) ** 1.5


def simulate(T, dt=0.05, wind=(0.0, 0.0), orbit=None, start_east=WAYPOINTS[3][0], start_north=WAYPOINTS[3][1], heading=0.5,
             ccw=False):
    route = Route(WAYPOINTS)
    ap = Autopilot(route)
    g = PointMassGlider(quad_sink)
    s = g.trimmed(GliderState.initial(start_east, start_north, 800.0, heading, ap.params.airspeed_mps))
    target = np.array([0])
    vn = ap.params.airspeed_mps * np.cos(s.heading_rad) + wind[1]
    ve = ap.params.airspeed_mps * np.sin(s.heading_rad) + wind[0]
    rows = []
    for k in range(int(round(T / dt))):
        kw = {}
        if orbit is not None:
            kw = dict(orbit=np.array([True]), orbit_east_m=np.array([orbit[0]]), orbit_north_m=np.array([orbit[1]]),
                      orbit_radius_m=np.array([orbit[2]]), orbit_ccw=np.array([ccw]))
        c = ap.command(s.east_m, s.north_m, (vn, ve), target, **kw)
        target = c.target
        s, kin = g.step(s, c.bank_rad, c.airspeed_mps, 0.0, wind, dt)
        vn, ve = kin.vel_ned_mps[:, 0], kin.vel_ned_mps[:, 1]
        rows.append((k * dt, s.east_m[0], s.north_m[0], s.height_m[0], s.bank_rad[0], target[0], s.heading_rad[0]))
    return np.array(rows)


def cross_track(e, n):
    """Distance from each point to the nearest leg of the closed route [m]."""
    wp = np.array(WAYPOINTS)
    b = np.roll(wp, -1, axis=0)
    d = np.full(e.shape, np.inf)
    for a, bb in zip(wp, b):
        q = bb - a
        t = np.clip(((e - a[0]) * q[0] + (n - a[1]) * q[1]) / (q @ q), 0, 1)
        d = np.minimum(d, np.hypot(e - a[0] - t * q[0], n - a[1] - t * q[1]))
    return d


def test_flies_the_closed_route_in_order():
    route = Route(WAYPOINTS)
    lap_s = route.length_m() / AutopilotParams().airspeed_mps
    tr = simulate(2.2 * lap_s)
    targets = tr[:, 5].astype(int)
    switches = targets[np.flatnonzero(np.diff(targets)) + 1]
    # W0 -> W1 -> W2 -> W3 -> W0 -> ... twice round
    assert list(switches[:8]) == [1, 2, 3, 0, 1, 2, 3, 0]
    # on the legs it flies the line; at a corner it overshoots by about two turn radii
    # (V^2 / (g tan 45 deg) = 24 m) because it turns only once past the bisector
    d = cross_track(tr[:, 1], tr[:, 2])
    assert np.median(d[tr[:, 0] > 60]) < 1.0
    assert np.max(d[tr[:, 0] > 60]) < 60.0
    # it passes every waypoint within a turn's reach
    for w in WAYPOINTS:
        assert np.min(np.hypot(tr[:, 1] - w[0], tr[:, 2] - w[1])) < 40.0


def test_orbit_turns_right_at_radius():
    centre = (100.0, 200.0, 60.0)
    tr = simulate(240.0, orbit=centre, start_east=0.0, start_north=0.0)
    late = tr[:, 0] > 120
    r = np.hypot(tr[late, 1] - centre[0], tr[late, 2] - centre[1])
    assert np.abs(r - centre[2]).max() < 1.0
    assert np.all(tr[late, 4] > 0)  # right bank all the way round
    bearing = np.unwrap(np.arctan2(tr[late, 1] - centre[0], tr[late, 2] - centre[1]))
    assert np.all(np.diff(bearing) > 0)  # clockwise seen from above


def test_orbit_counter_clockwise_is_the_mirror_image():
    # mirror east -> -east: a counter-clockwise orbit of the mirrored start is the clockwise one, mirrored
    centre = (100.0, 200.0, 60.0)
    cw = simulate(240.0, orbit=centre, start_east=0.0, start_north=0.0, heading=0.5)
    ccw = simulate(240.0, orbit=(-100.0, 200.0, 60.0), start_east=0.0, start_north=0.0, heading=-0.5, ccw=True)
    np.testing.assert_allclose(ccw[:, 1], -cw[:, 1], atol=1e-6)
    np.testing.assert_allclose(ccw[:, 2], cw[:, 2], atol=1e-6)
    np.testing.assert_allclose(ccw[:, 4], -cw[:, 4], atol=1e-9)  # left bank
    late = ccw[:, 0] > 120
    bearing = np.unwrap(np.arctan2(ccw[late, 1] + 100.0, ccw[late, 2] - 200.0))
    assert np.all(np.diff(bearing) < 0)  # counter-clockwise seen from above
    r = np.hypot(ccw[late, 1] + 100.0, ccw[late, 2] - 200.0)
    assert np.abs(r - 60.0).max() < 1.0


def test_orbit_in_wind_holds_radius():
    centre = (0.0, 0.0, 80.0)
    tr = simulate(300.0, wind=(3.0, -2.0), orbit=centre, start_east=50.0, start_north=0.0)
    late = tr[:, 0] > 150
    r = np.hypot(tr[late, 1] - centre[0], tr[late, 2] - centre[1])
    assert np.abs(r - centre[2]).max() < 12.0  # the ground course loop absorbs a 3.6 m/s wind


def test_wrap_pi():
    np.testing.assert_allclose(wrap_pi([0.0, np.pi + 0.1, -np.pi - 0.1, 4 * np.pi]), [0.0, -np.pi + 0.1, np.pi - 0.1, 0.0])


def test_bad_routes():
    with pytest.raises(ConfigurationError, match="at least two"):
        Route(((0.0, 0.0),))
    with pytest.raises(ConfigurationError, match="at least two"):
        Route(())
    with pytest.raises(ConfigurationError, match="same place"):
        Route(((0.0, 0.0), (0.0, 0.0), (10.0, 0.0)))
    with pytest.raises(ConfigurationError):
        Route(((0.0, np.nan), (1.0, 2.0)))
    with pytest.raises(ConfigurationError):
        AutopilotParams(course_inf_rad=2.0)


def test_two_waypoint_route_goes_back_and_forth():
    r = Route(((0.0, 0.0), (500.0, 0.0)))
    ap = Autopilot(r)
    g = PointMassGlider(quad_sink)
    s = g.trimmed(GliderState.initial(0.0, 0.0, 500.0, np.pi / 2, 15.0))
    target = np.array([1])
    vn, ve = np.array([0.0]), np.array([15.0])
    seen = []
    for _ in range(int(150 / 0.05)):
        c = ap.command(s.east_m, s.north_m, (vn, ve), target)
        target = c.target
        seen.append(int(target[0]))
        s, kin = g.step(s, c.bank_rad, c.airspeed_mps, 0.0, (0.0, 0.0), 0.05)
        vn, ve = kin.vel_ned_mps[:, 0], kin.vel_ned_mps[:, 1]
    assert 0 in seen and seen.count(1) > 0 and np.count_nonzero(np.diff(seen)) >= 2
