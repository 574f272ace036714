"""The thermals ``thermaltrack track`` reports, checked on truth (issue 18).

Synthetic IGC flights (tests/_synthetic_igc.py) for every glider class: the simulator
flies two thermals drifting with the wind, the pilot centring them; the file is read
back and analysed. Then, on the real flights: centres inside the circled area on every
flight (the issue's 95 %), no thermal below the climb threshold, every circling climb
> 0.5 m/s still found.

Tolerances: the issue's targets (median centre error <= 15 m for sailplanes and hang
gliders, <= 10 m for paragliders); the ellipse is the 95 % one, and over the 20
synthetic thermals at least 80 % must lie inside theirs (a binomial 20 at 0.95 falls
below 16 with probability 1.6 %).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from _flightdata import IGC_FLIGHTS, flight_file
from _synthetic_igc import GLIDER_CLASSES, HOME, two_thermal_flight, write_igc
from thermaltrack.estimation.thermal_fit import chi2_2dof
from thermaltrack.flightlog.circling import detect_circling
from thermaltrack.flightlog.load import load_flight
from thermaltrack.flightlog.pipeline import analyse_flight
from thermaltrack.geo import enu_to_geodetic, geodetic_to_enu
from thermaltrack.sensing.polar_presets import get_polar

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _truth_flight(ac, offset_fraction: float = 0.0):
    """Two thermals; the pilot circles ``offset_fraction`` circle radii off each core (east
    of the first, south of the second)."""
    off = offset_fraction * ac.orbit_radius_m
    return two_thermal_flight(ac, (off, 0.0), (0.0, -off))


def _analysed(tmp, offset_fraction: float) -> dict:
    """Per class and fix interval: (truth, analysis, shift of the file's ENU origin in HOME's frame)."""
    out = {}
    for name, ac in GLIDER_CLASSES.items():
        truth = _truth_flight(ac, offset_fraction)
        for fix_s in (1, 4):
            fl = load_flight(write_igc(tmp / f"{name}_{fix_s}.igc", truth, fix_s=fix_s, seed=fix_s))
            lat, lon, _ = enu_to_geodetic(0.0, 0.0, 0.0, fl.telemetry.home)
            sx, sy, _ = geodetic_to_enu(lat, lon, 0.0, HOME)
            out[name, fix_s] = (truth, analyse_flight(fl), (float(sx), float(sy)))
    return out


@pytest.fixture(scope="module")
def synthetic_results(tmp_path_factory):
    """Per class and fix interval: (truth, analysis, shift of the file's ENU origin in HOME's frame)."""
    return _analysed(tmp_path_factory.mktemp("trust"), 0.0)


@pytest.fixture(scope="module")
def offset_results(tmp_path_factory):
    """The same flights with the pilot circling half a circle radius off each core."""
    return _analysed(tmp_path_factory.mktemp("trust_offset"), 0.5)


def _per_thermal(truth, a, shift):
    """For each orbit: (the thermal, the true centre at its mid time in the file's frame)."""
    rows = []
    for k, s0, s1 in truth.windows():
        th = max(a.offline.thermals, key=lambda r: min(r.end_s, s1) - max(r.start_s, s0))
        assert min(th.end_s, s1) - max(th.start_s, s0) >= 0.8 * (s1 - s0), (k, th.start_s, th.end_s, s0, s1)
        tm = 0.5 * (th.start_s + th.end_s)
        ce, cn = truth.centre_ground(k, tm)
        rows.append((th, (ce - shift[0], cn - shift[1]), s0, s1))
    return rows


@pytest.mark.parametrize("name", sorted(GLIDER_CLASSES))
def test_every_class_centre_error_within_the_target(synthetic_results, name):
    errs = []
    for fix_s in (1, 4):
        truth, a, shift = synthetic_results[name, fix_s]
        assert a.polar is get_polar(name)                              # the header's glider type picks it
        assert len(a.offline.segments) == 1
        assert len(a.offline.thermals) == len(truth.thermals)          # nothing invented
        for th, (ce, cn), _, _ in _per_thermal(truth, a, shift):
            errs.append(math.hypot(th.east_m - ce, th.north_m - cn))
            assert th.mean_climb_mps >= a.offline.climb_config.min_mean_climb_mps
    target = 10.0 if name.startswith("paraglider") else 15.0
    assert np.median(errs) <= target, errs


def test_ellipses_cover_the_truth_at_their_probability(synthetic_results):
    inside = []
    for (name, fix_s), (truth, a, shift) in synthetic_results.items():
        for th, (ce, cn), _, _ in _per_thermal(truth, a, shift):
            ve, vn, c = th.centre_cov_m2
            d = np.array([th.east_m - ce, th.north_m - cn])
            inside.append(float(d @ np.linalg.solve(np.array([[ve, c], [c, vn]]), d)) <= chi2_2dof(0.95))
    assert len(inside) == 20 and np.mean(inside) >= 0.8, inside


def test_ellipses_cover_the_truth_when_the_pilot_circles_off_the_core(offset_results):
    """Half a circle radius off the core (40 m for the 18 m sailplane, 15 m for the EN C
    paraglider), the circles' prior pulls the centre toward the circles; the ellipse still
    holds the truth at its probability (the same binomial rule as above: 16 of 20). It held
    it in 9 of 20 while the fit took the low-passed netto, whose lag turned the centre
    about the circles (docs/flights.md, "The low-pass's lag"); and the centre is closer to
    the truth than the circles' centroid is (the prior alone)."""
    inside, err, off = [], [], []
    for (name, fix_s), (truth, a, shift) in offset_results.items():
        for th, (ce, cn), _, _ in _per_thermal(truth, a, shift):
            ve, vn, c = th.centre_cov_m2
            d = np.array([th.east_m - ce, th.north_m - cn])
            inside.append(float(d @ np.linalg.solve(np.array([[ve, c], [c, vn]]), d)) <= chi2_2dof(0.95))
            err.append(math.hypot(*d))
            off.append(math.hypot(th.circle_east_m - ce, th.circle_north_m - cn))
    assert len(inside) == 20 and np.sum(inside) >= 16, inside
    assert np.median(err) < 0.6 * np.median(off), (err, off)


def test_smoothed_centre_at_least_as_close_as_the_filtered(synthetic_results):
    """Step by step over each orbit, the smoothed filter is at least as close to the truth
    as the forward filter (median over the orbit), and clearly closer over all of them."""
    med_f, med_s = [], []
    for (name, fix_s), (truth, a, shift) in synthetic_results.items():
        res = a.result
        for k, s0, s1 in truth.windows():
            # the steps of the orbit the smoother ran over (the pieces that hold a thermal)
            m = (res.time_s >= s0) & (res.time_s <= s1) & np.isfinite(a.offline.smoothed_state[:, 2])
            ce, cn = truth.centre_ground(k, res.time_s[m])
            ce, cn = ce - shift[0], cn - shift[1]
            ef = np.hypot(res.state[m, 2] - ce, res.state[m, 3] - cn)
            es = np.hypot(a.offline.smoothed_state[m, 2] - ce, a.offline.smoothed_state[m, 3] - cn)
            med_f.append(np.median(ef))
            med_s.append(np.median(es))
    med_f, med_s = np.array(med_f), np.array(med_s)
    assert np.all(med_s <= med_f + 1.0), np.column_stack([med_f, med_s])      # 1 m: the logger's resolution
    assert np.median(med_s) < 0.8 * np.median(med_f)


@pytest.mark.flightdata
def test_real_flights_centres_inside_the_circles_and_every_climb_kept():
    inside_all = []
    for name in sorted(IGC_FLIGHTS):
        a = analyse_flight(load_flight(flight_file(name)))
        off = a.offline
        thr = off.climb_config.min_mean_climb_mps
        assert all(th.mean_climb_mps >= thr for th in off.thermals)
        # 1 um: the float rounding of a centre bounded to the circles' edge, moved by the drift
        inside = [math.hypot(th.east_m - th.circle_east_m, th.north_m - th.circle_north_m) <= th.circle_radius_m + 1e-6
                  for th in off.thermals]
        # the criterion, per flight: >= 95 % (measured 3/3, 8/8, 31/31, 20/20; napret's first
        # thermal is "bounded by the circles", docs/flights.md; before the bound 7/8)
        assert np.mean(inside) >= 0.95, (name, inside)
        # a centre outside the circles is one the data place there, flagged so
        assert all(ok or th.centre_status == "outside the circles" for ok, th in zip(inside, off.thermals))
        inside_all += inside
        tel = a.flight.telemetry
        climbs = [c for c in detect_circling(tel.time_s, tel.east_m, tel.north_m, a.flight.climb_alt_m)
                  if c.mean_climb_mps > 0.5]
        for c in climbs:
            cover = sum(max(0.0, min(th.end_s, c.end_s) - max(th.start_s, c.start_s)) for th in off.thermals)
            near = [math.hypot(th.east_m - c.east_m, th.north_m - c.north_m) for th in off.thermals
                    if min(th.end_s, c.end_s) > max(th.start_s, c.start_s)]
            assert cover >= 0.5 * c.duration_s and min(near) <= 600.0, (name, c.start_s, cover, near)
        # and the unmeasured numbers are flagged: nothing sits on a bound as if measured
        for th in off.thermals:
            assert th.strength_status != "measured" or 0.2 < th.strength_mps < 12.0
            assert th.radius_status != "measured" or 10.0 < th.radius_m < 1000.0
    assert np.mean(inside_all) >= 0.95


@pytest.mark.flightdata
def test_a_centre_bounded_by_the_circles_says_so_in_every_export(tmp_path):
    """napret's first thermal: the fit without the bound stops 1.27 circle radii out, where the
    data cannot tell it from the loops' edge (docs/flights.md, "Bounded by the circles"); the
    centre written is on the edge and every export says it is bounded."""
    import csv
    import json

    from thermaltrack.report.exports import write_exports

    a = analyse_flight(load_flight(flight_file("igc_lib_napret.igc")))
    th = a.offline.thermals[0]
    assert th.centre_status == "bounded by the circles" and 0.0 <= th.fit.bound_cost <= 3.84
    d = math.hypot(th.east_m - th.circle_east_m, th.north_m - th.circle_north_m)
    assert d == pytest.approx(th.circle_radius_m, abs=1e-6)
    ub = th.fit.unbounded_centre_m - th.fit.state[2:]
    assert np.hypot(*ub) > 1.0                                  # the bound moved it
    assert float(ub @ np.linalg.solve(np.asarray(th.fit.centre_cov_m2), ub)) <= chi2_2dof(0.95)  # the ellipse still holds it
    paths = write_exports(a.result, tmp_path, offline=a.offline)
    rows = list(csv.DictReader(paths["csv"].open()))
    assert rows[0]["centre_status"] == "bounded by the circles"
    assert {r["centre_status"] for r in rows[1:]} == {"fitted"}
    feats = [f for f in json.loads(paths["geojson"].read_text())["features"] if f["properties"].get("kind") == "thermal"]
    assert feats[0]["properties"]["centre_status"] == "bounded by the circles"
    assert "centre (bounded by the circles) within" in paths["kml"].read_text()
    assert "centre (bounded by the circles) within" in paths["cup"].read_bytes().decode("utf-8", "replace")
    assert json.loads(paths["json"].read_text())["thermals"][0]["centre_status"] == "bounded by the circles"
