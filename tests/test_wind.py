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


def _circling_wind_turn_by_turn(t, e, n, segments, min_coverage_deg=300.0):
    """The per-turn loop circling_wind was before it went whole-array (the reference): one
    lstsq circle per turn through fit_velocity_circle."""
    import math

    from thermaltrack.sensing.wind import chord_velocities

    tm, ve, vn, dt = chord_velocities(t, e, n)
    fits = []
    for seg in segments:
        legs = np.arange(seg.start, seg.end)
        if legs.size < 4:
            continue
        heading = np.unwrap(np.arctan2(ve[legs], vn[legs]))
        k0 = 0
        while k0 < legs.size - 3:
            full = np.flatnonzero(np.abs(heading[k0:] - heading[k0]) >= np.radians(360.0))
            if full.size == 0:
                break
            k1 = k0 + int(full[0])
            sel = legs[k0:k1 + 1]
            if np.degrees(abs(heading[k1] - heading[k0])) >= min_coverage_deg and sel.size >= 4:
                cx, cy, r, res = fit_velocity_circle(ve[sel], vn[sel])
                span = t[seg.start + k1 + 1] - t[seg.start + k0]
                omega = abs(heading[k1] - heading[k0]) / max(tm[sel[-1]] - tm[sel[0]], 1e-9)
                half = 0.5 * omega * float(np.median(dt[sel]))
                shrink = math.sin(half) / half if half > 1e-6 else 1.0
                v_air = r / shrink if shrink > 0.2 else np.nan
                if np.isfinite(v_air) and 3.0 <= v_air <= 90.0 and res <= 0.25 * v_air and span > 0:
                    fits.append((float(np.mean(tm[sel])), cx, cy, float(v_air), res))
            k0 = k1
    return sorted(fits)


@pytest.mark.parametrize("source", ["synthetic", "real"])
def test_whole_array_circle_fits_equal_the_turn_by_turn_fits(tmp_path, source):
    # the same turns and, to rounding, the same fits as one lstsq per turn (the whole-array
    # normal equations about each turn's mean point lose no digits that matter: 1e-9 m/s)
    from _flightdata import IGC_FLIGHTS

    from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

    if source == "synthetic":
        truth = generate_archive(tmp_path, ArchiveConfig(n_flights=6, seed=11))
        paths = [tmp_path / f.path for f in truth.flights]
    else:
        paths = [flight_file(name) for name in sorted(IGC_FLIGHTS)]
    n_fits = 0
    for p in paths:
        fl = read_igc(p)
        tel = fl.telemetry
        segs = detect_circling(tel.time_s, tel.east_m, tel.north_m, fl.climb_alt_m)
        ref = _circling_wind_turn_by_turn(tel.time_s, tel.east_m, tel.north_m, segs)
        _, fits = circling_wind(tel.time_s, tel.east_m, tel.north_m, segs)
        got = sorted((f.time_s, f.east_mps, f.north_mps, f.airspeed_mps, f.residual_mps) for f in fits)
        assert len(got) == len(ref), p.name
        if ref:
            np.testing.assert_allclose(np.array(got), np.array(ref), rtol=0, atol=1e-9, err_msg=p.name)
        n_fits += len(ref)
    assert n_fits > 20   # the comparison saw real turns


def test_median_of_neighbours_is_numpys_median_of_each_window():
    from thermaltrack.sensing.wind import _group_median, _median_of_neighbours

    rng = np.random.default_rng(4)
    for size in (3, 4, 9, 50):
        x = np.round(rng.normal(size=size), 1)          # ties included
        ref = [np.median(x[max(i - 1, 0):i + 2]) for i in range(size)]
        np.testing.assert_array_equal(_median_of_neighbours(x), ref)
    n = np.array([4, 7, 1, 10])
    g = np.repeat(np.arange(4), n)
    x = rng.normal(size=g.size)
    ref = [np.median(x[g == k]) for k in range(4)]
    np.testing.assert_array_equal(_group_median(x, g, n), ref)


def test_displacement_remembered_for_read_only_times_and_the_same_values():
    # the pipeline asks a flight's wind for its displacement at the flight's own (read-only)
    # times three times: the second answer is the first, and both equal a fresh computation
    from thermaltrack.sensing.wind import WindSeries

    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.5, 3.0, 500))
    ws = WindSeries(np.array([10.0, 200.0, 700.0]), np.array([3.0, -1.0, 2.5]), np.array([0.5, 4.0, -2.0]), "test")
    fresh = ws.displacement(t.copy())   # a writable array: not remembered
    assert "_displacement_memo" not in ws.__dict__
    t.setflags(write=False)
    first = ws.displacement(t)
    second = ws.displacement(t)
    assert second[0] is first[0] and not first[0].flags.writeable
    np.testing.assert_array_equal(first[0], fresh[0])
    np.testing.assert_array_equal(first[1], fresh[1])
    # the trapezoids by hand: the integral of a piecewise-linear wind
    we = np.interp(t, ws.time_s, ws.east_mps)
    assert first[0][-1] == pytest.approx(np.sum(0.5 * (we[1:] + we[:-1]) * np.diff(t)), rel=1e-12)
    # the series cannot change under the memo: its columns are read-only copies
    with pytest.raises(ValueError):
        ws.east_mps[0] = 9.0


def test_still_air_displacement_is_the_trapezoids_zeros():
    from thermaltrack.sensing.wind import WindSeries

    t = np.arange(0.0, 50.0, 2.0)
    de, dn = WindSeries.zero().displacement(t)
    assert np.all(de == 0) and not np.any(np.signbit(de)) and not np.any(np.signbit(dn))
    # a series that is not still takes the trapezoids (a negative zero is not +0.0)
    de2, _ = WindSeries(np.array([0.0]), np.array([-0.0]), np.array([0.0]), "x").displacement(t)
    assert np.all(de2 == 0)
