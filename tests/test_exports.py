"""Exports: CSV (ISO 8601 times), GeoJSON, KML (parses as KML 2.2), CUP (read back by aerofiles)."""
from __future__ import annotations

import csv
import datetime as dt
import io
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from thermaltrack.flightlog.superlog import read_superlog
from thermaltrack.flightlog.tracking import ThermalRecord
from thermaltrack.report.exports import (
    CSV_COLUMNS,
    CUP_STYLE_THERMAL,
    thermals_csv,
    thermals_cup,
    thermals_geojson,
    thermals_kml,
    write_exports,
)

T0 = dt.datetime(2011, 9, 2, 10, 20, 35, tzinfo=dt.timezone.utc)


def rec(k=1, lat=-35.98226731, lon=146.352903, base=280.0, top=599.0):
    return ThermalRecord(
        index=k, start_s=100.0, end_s=400.0, start_utc=T0, end_utc=T0 + dt.timedelta(seconds=300),
        lat_deg=lat, lon_deg=lon, base_lat_deg=lat - 0.001, base_lon_deg=lon - 0.002, top_lat_deg=lat + 0.001,
        top_lon_deg=lon + 0.002, east_m=10.0, north_m=20.0, strength_mps=3.2, radius_m=180.0, strength_sd_mps=0.4,
        radius_sd_m=12.0, centre_cov_m2=(400.0, 900.0, 100.0), mean_climb_mps=1.7, height_gain_m=top - base,
        base_m=base, top_m=top, mean_w_hat_mps=2.4, drift_east_mps=-1.2, drift_north_mps=-1.5, n_samples=75)


def test_csv_has_the_required_columns_and_iso_times():
    rows = list(csv.DictReader(io.StringIO(thermals_csv([rec(1), rec(2)]))))
    assert len(rows) == 2
    for col in ("start_utc", "end_utc", "lat", "lon", "strength_mps", "radius_m", "mean_climb_mps", "height_gain_m"):
        assert col in rows[0]
    assert tuple(rows[0]) == CSV_COLUMNS
    start = dt.datetime.fromisoformat(rows[0]["start_utc"].replace("Z", "+00:00"))
    assert start == T0
    assert float(rows[0]["height_gain_m"]) == pytest.approx(319.0)


def test_geojson_is_lon_lat_and_json_clean():
    gj = json.loads(thermals_geojson([rec()]))
    assert gj["type"] == "FeatureCollection"
    pt = [f for f in gj["features"] if f["geometry"]["type"] == "Point"][0]
    assert pt["geometry"]["coordinates"] == pytest.approx([146.352903, -35.9822673])
    assert pt["properties"]["strength_mps"] == 3.2


def test_kml_parses_with_placemarks_at_absolute_altitude():
    text = thermals_kml([rec(1), rec(2)], track=(np.array([-35.9, -35.91]), np.array([146.3, 146.31]), np.array([300.0, 310.0])))
    root = ET.fromstring(text.encode())
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    marks = root.findall(".//k:Placemark", ns)
    assert len(marks) == 5                         # 2 thermals + 2 drift lines + the track
    coords = marks[0].find(".//k:Point/k:coordinates", ns).text.split(",")
    assert [float(c) for c in coords] == pytest.approx([146.352903, -35.9822673, 599.0])
    assert marks[0].find(".//k:altitudeMode", ns).text == "absolute"


def test_cup_reads_back_with_aerofiles():
    from aerofiles.seeyou import Reader

    data = thermals_cup([rec(1), rec(2, lat=53.768571, lon=-2.417222, base=957.0)])
    assert data.splitlines()[0].decode() == "name,code,country,lat,lon,elev,style,rwdir,rwlen,freq,desc"
    line = data.splitlines()[1].decode()
    assert ",3558.936S,14621.174E,280.0m,18," in line        # DDMM.mmm, DDDMM.mmm, elevation with unit
    wps = Reader().read(io.StringIO(data.decode()))["waypoints"]
    assert len(wps) == 2
    assert wps[0]["latitude"] == pytest.approx(-35.98226731, abs=1e-5)   # 0.001 min = 1.9 m
    assert wps[1]["longitude"] == pytest.approx(-2.417222, abs=1e-5)
    assert wps[1]["elevation"]["value"] == pytest.approx(957.0)
    # style 18 ("marker", CUP's newer styles 18-21); aerofiles' reader knows 1-17 and reads
    # it as 0 ("unknown"), which readers still display as a plain waypoint
    assert line.split(",")[6] == str(CUP_STYLE_THERMAL) and wps[0]["style"] in (0, CUP_STYLE_THERMAL)


def test_write_exports_from_a_tracked_flight(tmp_path):
    from test_tracking import WIND, synthetic_flight
    from thermaltrack.flightlog.tracking import track_flight
    from thermaltrack.flightlog.wind import WindSeries

    fl, w_hat, _ = synthetic_flight()
    res = track_flight(fl, w_hat, wind=WindSeries(np.array([0.0]), np.array([WIND[0]]), np.array([WIND[1]]), "k"))
    paths = write_exports(res, tmp_path / "out")
    assert {p.name for p in paths.values()} == {"thermals.csv", "thermals.geojson", "thermals.kml", "thermals.cup",
                                               "thermals.json", "superlog.csv"}
    assert not list((tmp_path / "out").glob(".*tmp"))
    log = read_superlog(paths["superlog"])
    assert len(log) == len(res.time_s)
    assert np.allclose(log.w_hat_mps, res.w_hat_mps)
    assert np.allclose(log.strength_mps, res.state[:, 0]) and np.allclose(log.cov_east_m2, res.covariance[:, 2, 2])
    assert set(np.unique(log.soaring_latch)) == {0.0, 1.0}


def test_figure_geometry_helpers():
    from thermaltrack.report.track_figures import course_distance_m, ellipse_points

    # a circle of 120 m radius drifting 2 m/s east for 300 s: the course is the drift, 600 m
    t = np.arange(0.0, 300.0, 1.0)
    om = 2 * np.pi / 25.0
    e = 120 * np.sin(om * t) + 2.0 * t
    n = 120 * np.cos(om * t)
    d = course_distance_m(t, e, n)
    path = np.sum(np.hypot(np.diff(e), np.diff(n)))
    assert path > 8000 and d[-1] == pytest.approx(600.0 - 120.0, abs=200.0)   # the 2 x 60 s window trims the ends
    assert course_distance_m(t, 30.0 * t, 0 * t)[-1] == pytest.approx(30.0 * 299, rel=0.2)  # ends of the window trimmed
    # 2-sigma ellipse of diag(400, 900) m^2: semi-axes 40 m east, 60 m north
    de, dn = ellipse_points((400.0, 900.0, 0.0))
    assert np.max(np.abs(de)) == pytest.approx(40.0, rel=1e-3) and np.max(np.abs(dn)) == pytest.approx(60.0, rel=1e-3)


def test_a_number_at_a_clamp_is_never_written_as_measured():
    """A filter record whose R sits at RECORDED_FLIGHT's 300 m ceiling: empty in the CSV,
    null in GeoJSON, "at bound" in KML and CUP; W (not at its clamp) is written."""
    import dataclasses

    from thermaltrack.flightlog.tracking import RECORDED_FLIGHT
    from thermaltrack.report.exports import thermals_json

    th = dataclasses.replace(rec(), radius_m=RECORDED_FLIGHT.radius_clamp_m[1])
    row = next(csv.DictReader(io.StringIO(thermals_csv([th], RECORDED_FLIGHT))))
    assert row["radius_m"] == "" and row["radius_sd_m"] == "" and row["radius_status"] == "at bound"
    assert float(row["strength_mps"]) == 3.2 and row["strength_status"] == "measured"
    props = json.loads(thermals_geojson([th], preset=RECORDED_FLIGHT))["features"][0]["properties"]
    assert props["radius_m"] is None and props["radius_status"] == "at bound"
    assert "R at bound" in thermals_kml([th], preset=RECORDED_FLIGHT)
    assert b"R at bound" in thermals_cup([th], RECORDED_FLIGHT)
    js = thermals_json([th], preset=RECORDED_FLIGHT)
    assert js["thermals"][0]["radius_m"] is None
    # the 95 % ellipse of (400, 900, 100) m^2: largest eigenvalue 650 + hypot(250, 100) = 919.3,
    # sqrt(5.991 * 919.3) = 74.2 m
    assert float(row["ellipse_major_m"]) == pytest.approx(74.2, abs=0.06) and row["ellipse_probability"] == "0.95"


def test_outputs_get_the_usual_file_mode(tmp_path):
    # every writer goes through fileio: a new file gets 0666 less the umask (as open() gives),
    # not mkstemp's private 0600; the superlog too (it used to be 0600)
    import os

    from thermaltrack.fileio import new_file_mode, write_atomic
    from thermaltrack.flightlog.superlog import SUPERLOG_COLUMNS, write_superlog

    old = os.umask(0o022)
    try:
        a = write_atomic(tmp_path / "a.txt", "x")
        s = write_superlog(tmp_path / "superlog.csv", [[float(k)] * len(SUPERLOG_COLUMNS) for k in range(3)])
        assert new_file_mode() == 0o644
        assert (a.stat().st_mode & 0o777) == 0o644 and (s.stat().st_mode & 0o777) == 0o644
        os.chmod(a, 0o600)  # a file that exists keeps its own mode
        write_atomic(a, "y")
        assert (a.stat().st_mode & 0o777) == 0o600 and a.read_text() == "y"
    finally:
        os.umask(old)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_the_tracks_coordinates_are_the_per_fix_format():
    # the KML track's text in one "%" (report/exports.py, _per_fix): what an f-string per
    # fix with the same format specs gives, rounding ties and signs included
    from thermaltrack.report.exports import _per_fix

    rng = np.random.default_rng(3)
    lat = np.concatenate([rng.uniform(-90, 90, 500), [0.0000005, -0.0000005, -0.0, 45.1234565]])
    lon = np.concatenate([rng.uniform(-180, 180, 500), [179.9999995, -179.9999995, 0.0, 7.0]])
    alt = np.concatenate([rng.uniform(-400, 9000, 500), [0.05, 0.15, -0.05, 1e5]])
    want = "".join(f"<gx:coord>{lo:.6f} {la:.6f} {al:.1f}</gx:coord>" for la, lo, al in zip(lat, lon, alt))
    assert _per_fix("<gx:coord>%.6f %.6f %.1f</gx:coord>", lon, lat, alt) == want
    assert _per_fix("%.6f,%.6f,%.1f ", lon, lat, alt)[:-1] == " ".join(
        f"{lo:.6f},{la:.6f},{al:.1f}" for la, lo, al in zip(lat, lon, alt))
    assert _per_fix("%.6f ", lon[:0]) == ""
