"""Wind from circling drift: synthetic circles with a known wind, and the real K-record wind."""
from __future__ import annotations

import numpy as np
import pytest

from _flightdata import flight_file
from thermaltrack.flightlog.circling import detect_circling
from thermaltrack.flightlog.igc import read_igc
from thermaltrack.flightlog.wind import WindSeries, circling_wind, fit_velocity_circle, wind_from_log


def circling_track(dt_s, *, v_air=25.0, period_s=25.0, wind=(3.0, -4.0), n_turns=6, noise_m=0.0, seed=0):
    """Aircraft circling at constant airspeed in a uniform wind: ground positions every dt_s."""
    t = np.arange(0.0, n_turns * period_s, dt_s)
    om = 2 * np.pi / period_s
    r = v_air / om
    e = r * np.sin(om * t) + wind[0] * t
    n = r * np.cos(om * t) + wind[1] * t
    rng = np.random.default_rng(seed)
    return t, e + noise_m * rng.standard_normal(t.size), n + noise_m * rng.standard_normal(t.size), r


def test_circle_fit_exact_on_a_circle():
    a = np.linspace(0, 2 * np.pi, 13)[:-1]
    cx, cy, r, res = fit_velocity_circle(2.0 + 20 * np.cos(a), -1.0 + 20 * np.sin(a))
    assert (cx, cy, r) == pytest.approx((2.0, -1.0, 20.0), abs=1e-9) and res < 1e-9


@pytest.mark.parametrize("dt_s", [1.0, 4.0, 8.0])
def test_circling_wind_recovers_wind_and_airspeed(dt_s):
    t, e, n, _ = circling_track(dt_s, noise_m=1.0)
    segs = detect_circling(t, e, n, np.zeros_like(t))
    assert len(segs) == 1
    ws, fits = circling_wind(t, e, n, segs)
    assert len(fits) >= 3
    we, wn = ws.at(t)
    # 1 m position noise over dt gives ~1.4/dt m/s velocity noise; a fit of one turn averages it
    assert np.median(we) == pytest.approx(3.0, abs=0.4) and np.median(wn) == pytest.approx(-4.0, abs=0.4)
    # chord-shrink correction: at 8 s in a 25 s circle the raw chord speed is 16 % short
    assert np.median([f.airspeed_mps for f in fits]) == pytest.approx(25.0, rel=0.04)


def test_no_circling_means_calm_assumption_and_displacement():
    ws, fits = circling_wind(np.arange(10.0), np.arange(10.0) * 30, np.zeros(10), [])
    assert fits == [] and ws.is_calm_assumption
    w = WindSeries(np.array([0.0, 100.0]), np.array([2.0, 4.0]), np.array([0.0, 0.0]), "test")
    de, dn = w.displacement(np.array([0.0, 50.0, 100.0]))
    # integral of a wind rising linearly 2 -> 4 m/s: 125 m after 50 s, 300 m after 100 s
    assert de == pytest.approx([0.0, 125.0, 300.0]) and np.all(dn == 0)


@pytest.mark.flightdata
def test_circling_wind_agrees_with_the_loggers_k_record_wind():
    fl = read_igc(flight_file("xcsoar_0asljd01.igc"))
    tel = fl.telemetry
    segs = detect_circling(tel.time_s, tel.east_m, tel.north_m, fl.climb_alt_m)
    ws, _ = circling_wind(tel.time_s, tel.east_m, tel.north_m, segs)
    k = wind_from_log(fl.logged_wind)
    inflight = (k.time_s > segs[0].start_s) & (k.time_s < segs[-1].end_s)
    e, n = ws.at(k.time_s[inflight])
    # two independent estimates of the same day's wind: means within 1 m/s
    assert np.mean(e) == pytest.approx(np.mean(k.east_mps[inflight]), abs=1.0)
    assert np.mean(n) == pytest.approx(np.mean(k.north_mps[inflight]), abs=1.0)
