"""The compiled front of the per-flight chain (flightlog/front_kernels.py and front_passes.py, the reader's scan and
acceptance in igc_fast_kernel.py) gives the numpy reference's results bit for bit: circling
segments, full turns and circling wind, netto (unwrap, the flying test's running median, the
low-pass), on the synthetic archive and on every shared real flight, and the whole analysis."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _flightdata import BIN, IGC_FLIGHTS, TLOG, flight_file
from thermaltrack.errors import ConfigurationError
from thermaltrack.flightlog import front_kernels as fk
from thermaltrack.flightlog import front_passes as fp
from thermaltrack.flightlog.circling import bearing_rate_deg_s, detect_circling
from thermaltrack.flightlog.igc_energy import _median_above, guess_polar, netto_from_flight
from thermaltrack.flightlog.igc_fast import read_igc_fast
from thermaltrack.flightlog.load import load_flight
from thermaltrack.flightlog.pipeline import analyse_flight
from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive
from thermaltrack.sensing.lowpass import lowpass_series
from thermaltrack.sensing.wind import _full_turns, _full_turns_compiled, chord_velocities, circling_wind

pytestmark = pytest.mark.skipif(not fk.NUMBA_AVAILABLE, reason="numba not installed")


def _same_arrays(a: np.ndarray, b: np.ndarray, what: str) -> None:
    """Equal bits (NaN where NaN), not within a tolerance."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, what
    assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), what
    if a.dtype.kind == "f":   # the sign of zero too
        assert np.array_equal(np.signbit(a), np.signbit(b)), what


def _deep_same(x, y, what: str = "") -> None:
    """Dataclasses, sequences, arrays and floats equal bit for bit (NaN equal to NaN: a record's
    own == takes two NaN as different)."""
    if dataclasses.is_dataclass(x):
        assert type(x) is type(y), what
        for f in dataclasses.fields(x):
            _deep_same(getattr(x, f.name), getattr(y, f.name), f"{what}.{f.name}")
    elif isinstance(x, (list, tuple)):
        assert isinstance(y, (list, tuple)) and len(x) == len(y), what
        for i, (u, v) in enumerate(zip(x, y)):
            _deep_same(u, v, f"{what}[{i}]")
    elif isinstance(x, (np.ndarray, float)):
        _same_arrays(np.asarray(x), np.asarray(y), what)
    else:
        assert x == y, what


def _front_same(flight) -> int:
    """Both backends of circling, turns, circling wind and netto on one flight; the segments' count."""
    tel = flight.telemetry
    t, e, n = tel.time_s, tel.east_m, tel.north_m
    ref = detect_circling(t, e, n, flight.climb_alt_m)
    course = np.arctan2(np.diff(e), np.diff(n))
    _same_arrays(fk.bearing_rate(t, e, n, course, 5.0, 2.0), bearing_rate_deg_s(t, e, n), "bearing rate")
    assert detect_circling(t, e, n, flight.climb_alt_m, backend="compiled") == ref
    _, ve, vn, _ = chord_velocities(t, e, n)
    turns = _full_turns(ve, vn, ref, 300.0)
    first, last, swept = _full_turns_compiled(fk, ve, vn, ref, 300.0)
    assert [(a, b, s) for a, b, s in turns] == list(zip(first.tolist(), last.tolist(), swept.tolist()))
    ws, fits = circling_wind(t, e, n, ref)
    ws_c, fits_c = circling_wind(t, e, n, ref, backend="compiled")
    assert fits_c == fits and ws_c.origin == ws.origin
    ws_n, no_fits = circling_wind(t, e, n, ref, backend="compiled", fits=False)   # analyse_flight's call
    assert no_fits == [] and ws_n.origin == ws.origin
    for name in ("time_s", "east_mps", "north_mps"):
        _same_arrays(getattr(ws_c, name), getattr(ws, name), name)
        _same_arrays(getattr(ws_n, name), getattr(ws, name), name)
    polar, why = guess_polar(flight)
    assert guess_polar(flight, backend="compiled") == (polar, why)
    s = np.hypot(ve, vn)
    _same_arrays(fp.speeds_above(t, e, n, 3.0), s[s > 3.0], "chord speeds above 3 m/s")
    a = netto_from_flight(flight, ws, polar)
    b = netto_from_flight(flight, ws, polar, backend="compiled")
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            _same_arrays(y, x, f.name)
        else:
            assert y == x, f.name
    return len(ref)


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    d = tmp_path_factory.mktemp("front_archive")
    generate_archive(d, ArchiveConfig(n_flights=12, n_hotspots=20, seed=5, hotspots_per_flight=(3, 6)))
    return sorted(d.rglob("*.igc"))


def test_synthetic_archive_same_bits(archive):
    segments = sum(_front_same(read_igc_fast(p, decoder="compiled")) for p in archive)
    assert segments >= 2 * len(archive)   # the archive circles: the comparison is not of empty lists


@pytest.mark.flightdata
@pytest.mark.parametrize("name", sorted(IGC_FLIGHTS) + [TLOG, BIN])
def test_real_flights_same_bits(name):
    _front_same(load_flight(flight_file(name)))


def test_whole_analysis_same_thermals(archive):
    """analyse_flight's front_backend changes no thermal: the filter's records and the trusted ones."""
    n_thermals = 0
    for p in archive[:4]:
        fl = read_igc_fast(p, decoder="compiled")
        a, b = analyse_flight(fl), analyse_flight(fl, front_backend="compiled")
        assert b.circling == a.circling and b.wind.origin == a.wind.origin
        _same_arrays(b.w_hat_mps, a.w_hat_mps, "w_hat")
        _deep_same(b.result.thermals, a.result.thermals, "records")
        _deep_same(b.thermals, a.thermals, "trusted")
        n_thermals += len(a.thermals)
    assert n_thermals >= 4   # thermals to compare


def test_pairwise_sum_is_numpys():
    """np.mean's summation, for the lengths where its blocks and halves change (1..600)."""
    x = np.random.default_rng(0).normal(size=700) * 1e3
    for m in range(1, 600):
        for lo in (0, 5):
            assert fk._pairwise_sum(x, lo, m) / m == np.mean(x[lo:lo + m]), m


def test_unwrap_is_numpys_at_the_boundary():
    """Steps of exactly +-pi (numpy's boundary rule), multiples of 2 pi, and random walks."""
    rng = np.random.default_rng(1)
    cases = [np.array([0.0, np.pi, 0.0, -np.pi, 0.0, 2 * np.pi, -2 * np.pi]), np.array([]), np.array([1.0]),
             np.cumsum(rng.normal(scale=2.5, size=500)), np.arctan2(rng.normal(size=300), rng.normal(size=300))]
    for p in cases:
        _same_arrays(fk.unwrap(p), np.unwrap(p), str(p[:3]))


def test_median_above_with_ties_gaps_and_nans():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.choice([1.0, 2.0, 4.0, 30.0], size=800))
    x = np.round(rng.normal(6.0, 2.0, size=800))   # whole numbers: many windows tie at the threshold
    x[rng.integers(0, 800, 10)] = np.nan
    for thr in (5.0, 6.0, 6.5):
        _same_arrays(fk.median_above(x, t, 30.0, thr), _median_above(x, t, 30.0, thr), str(thr))


def test_lowpass_blocks_are_lowpass_series():
    """Long enough for several 200-tau blocks, with gaps longer than a block and NaN samples."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.choice([1.0, 2.0, 700.0], p=[0.6, 0.39, 0.01], size=3000))
    x = rng.normal(size=3000)
    x[rng.integers(0, 3000, 50)] = np.nan
    from thermaltrack.flightlog.igc_energy import _lowpass_compiled

    for tau in (0.5, 3.0):
        _same_arrays(_lowpass_compiled(fk, t, x, tau), lowpass_series(t, x, tau), str(tau))
    _same_arrays(_lowpass_compiled(fk, t, np.full(3000, np.nan), 3.0), lowpass_series(t, np.full(3000, np.nan), 3.0),
                 "all NaN")


def test_unknown_backend_is_a_clear_error(archive):
    fl = read_igc_fast(archive[0])
    tel = fl.telemetry
    with pytest.raises(ConfigurationError, match="backend must be numpy or compiled"):
        detect_circling(tel.time_s, tel.east_m, tel.north_m, fl.climb_alt_m, backend="fast")
    with pytest.raises(ConfigurationError, match="front_backend must be numpy or compiled"):
        analyse_flight(fl, front_backend="numba")


_KERNELS_RUN = r'''
import sys
import numpy as np
from thermaltrack.flightlog import front_kernels as fk
x = np.arange(1000.0)
ro = x.copy()
ro.setflags(write=False)    # Telemetry's columns are read-only: another numba signature
c = np.ones(1000, bool)
kinds = ((x, x), (ro, x), (x, ro), (ro, ro))
for a, b in kinds[:int(sys.argv[1])]:
    assert fk._pairwise_sum(a, 0, 1000) == 499500.0 and fk._pairwise_sum(b, 3, 300) == np.sum(x[3:303])
    assert fk.circling_runs(a, b, b, a, a + 10.0, c, 5.0)[0].tolist() == [0]
print("ok")
'''


def test_the_kernels_run_from_numbas_cache_for_every_array_kind(tmp_path):
    """In fresh processes: one signature compiled, then writable and read-only arrays in every
    combination beside it loaded from numba's cache, then all from the cache. A recursive
    kernel broke here once (an LLVM 'Symbol not found' abort of the whole process)."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    for kinds in ("1", "4", "4"):   # some signatures compiled, then the others beside them from the cache
        r = subprocess.run([sys.executable, "-c", _KERNELS_RUN, kinds], capture_output=True, text=True, env=env,
                           timeout=600)
        assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-500:]


def test_velocity_from_track_is_numpys_gradient():
    """Even and uneven spacing (numpy's two forms), 2 and 3 samples (its edge rules), NaN positions."""
    from thermaltrack.telemetry import _velocity_from_track

    rng = np.random.default_rng(4)
    for size, uneven in ((2, False), (3, False), (3, True), (500, False), (500, True)):
        t = np.arange(size, dtype=float) * 4.0 + 100.0
        if uneven:
            t = np.cumsum(rng.choice([1.0, 2.0, 7.5], size=size))
        e, n, u = (np.cumsum(rng.normal(scale=30.0, size=size)) for _ in range(3))
        e[size // 2] = np.nan
        _same_arrays(fp.velocity_from_track(t, e, n, u), _velocity_from_track(t, e, n, u, "x"), f"{size} {uneven}")


def test_interp_is_numpys_at_the_nodes_and_ends():
    x = np.array([-5.0, 0.0, 0.5, 1.0, 2.0, 2.0, 3.5, 9.0, 10.0, 11.0])
    for xp, yp in ((np.array([0.0, 1.0, 3.0, 10.0]), np.array([1.0, -2.0, np.inf, 4.0])),
                   (np.array([2.0]), np.array([7.0])),
                   (np.array([0.0, 10.0]), np.array([1e308, -1e308]))):
        out = np.empty(x.size)
        with np.errstate(invalid="ignore", over="ignore"):
            fp._interp_sorted(x, xp, yp, out)
            _same_arrays(out, np.interp(x, xp, yp), str(xp))


def test_netto_with_logged_airspeed_gaps_and_engine(archive):
    """The compiled netto against numpy's with a TAS column good at most fixes (the logged-airspeed
    branch), uneven fix spacing (a dropped stretch: np.gradient's uneven form) and an engine run."""
    fl = read_igc_fast(archive[1], decoder="compiled")
    tel = fl.telemetry
    rng = np.random.default_rng(6)
    keep = np.ones(len(tel), bool)
    keep[200:230] = False
    keep[rng.integers(0, len(tel), 40)] = False
    sub = tel[keep]
    tas = np.hypot(sub.vel_ned_mps[:, 0], sub.vel_ned_mps[:, 1]) + rng.normal(scale=1.0, size=len(sub))
    tas[rng.integers(0, len(sub), 100)] = np.nan
    engine = np.zeros(len(sub), bool)
    engine[50:60] = True
    flights = [dataclasses.replace(fl, telemetry=sub.replace(airspeed_mps=np.clip(tas, 0, None)), engine_on=engine,
                                   pressure_alt_m=None),
               dataclasses.replace(fl, telemetry=sub, engine_on=None, pressure_alt_m=None)]
    for flight in flights:
        t, e, n = flight.telemetry.time_s, flight.telemetry.east_m, flight.telemetry.north_m
        circ = detect_circling(t, e, n, flight.climb_alt_m)
        ws, _ = circling_wind(t, e, n, circ)
        polar, _ = guess_polar(flight)
        a = netto_from_flight(flight, ws, polar)
        b = netto_from_flight(flight, ws, polar, backend="compiled")
        assert a.airspeed_source == b.airspeed_source
        for f in dataclasses.fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if isinstance(x, np.ndarray):
                _same_arrays(y, x, f.name)
            else:
                assert y == x, f.name
    assert netto_from_flight(flights[0], ws, polar, backend="compiled").airspeed_source.startswith("logged")


def test_track_cells_compiled_are_the_references(archive):
    """The compiled thinning takes the same fixes, so the same cells: the synthetic flights, a track
    with NaN fixes, one that stands still, one fix, none, and the shared real flights' tracks."""
    from thermaltrack.maps.h3cells import track_cells

    tracks = []
    for p in archive[:6]:
        tel = read_igc_fast(p, decoder="compiled").telemetry
        tracks.append((tel.lat_deg, tel.lon_deg))
    lat, lon = (np.array(c) for c in tracks[0])
    lat[::7] = np.nan
    lon[3::11] = np.nan
    tracks += [(lat, lon), (np.full(50, 46.5), np.full(50, 7.25)), (np.array([46.5]), np.array([7.0])),
               (np.zeros(0), np.zeros(0)), (np.full(5, np.nan), np.full(5, 8.0))]
    for res in (7, 8, 9):
        for i, (la, lo) in enumerate(tracks):
            assert track_cells(la, lo, res, backend="compiled") == track_cells(la, lo, res), (res, i)
    assert len(track_cells(*tracks[0], 8, backend="compiled")) >= 10   # a real track's cells, not an empty list


@pytest.mark.flightdata
@pytest.mark.parametrize("name", sorted(IGC_FLIGHTS))
def test_real_track_cells_compiled_are_the_references(name):
    from thermaltrack.maps.h3cells import track_cells

    tel = load_flight(flight_file(name)).telemetry
    assert track_cells(tel.lat_deg, tel.lon_deg, 8, backend="compiled") == track_cells(tel.lat_deg, tel.lon_deg, 8)
