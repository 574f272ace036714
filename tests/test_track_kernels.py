"""``track_flight(run_backend="compiled")`` (the archive path's: the filter's steps in one compiled
pass, the filter straight in its compiled loop, the record spans in another pass;
flightlog/track_kernels.py) gives the reference's result bit for bit: every array of the
TrackResult (steps, state, covariance, resets, in-thermal flags, drift) and every record, on
synthetic flights, on every shared real flight, and on flights with the cases the reference
handles step by step (gaps and restarts, samples without an energy rate, samples outside the
physical bounds, calm air)."""
from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from _flightdata import FLIGHTDATA, IGC_FLIGHTS, TLOG, flight_file
from thermaltrack.errors import ConfigurationError
from thermaltrack.flightlog import track_kernels
from thermaltrack.flightlog.igc_fast import read_igc_fast
from thermaltrack.flightlog.load import load_flight
from thermaltrack.flightlog.pipeline import analyse_flight
from thermaltrack.flightlog.tracking import track_flight
from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

pytestmark = pytest.mark.skipif(not track_kernels.NUMBA_AVAILABLE, reason="numba not installed")


def _same(x, y, what: str = "") -> None:
    """Arrays, floats, records and sequences equal bit for bit (NaN equal to NaN, the sign of zero too)."""
    if isinstance(x, np.ndarray):
        assert isinstance(y, np.ndarray) and x.shape == y.shape and x.dtype == y.dtype, what
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), what
        if x.dtype.kind == "f":
            assert np.array_equal(np.signbit(x), np.signbit(y)), what
    elif isinstance(x, float):
        assert isinstance(y, float) and (x == y or (x != x and y != y)) and np.signbit(x) == np.signbit(y), (what, x, y)
    elif dataclasses.is_dataclass(x) and not isinstance(x, type):
        assert type(x) is type(y), what
        for f in dataclasses.fields(x):
            if f.name not in ("flight", "wind", "preset"):   # the inputs, the same objects
                _same(getattr(x, f.name), getattr(y, f.name), f"{what}.{f.name}")
    elif isinstance(x, (list, tuple)):
        assert isinstance(y, type(x)) and len(x) == len(y), (what, len(x), len(y))
        for i, (u, v) in enumerate(zip(x, y)):
            _same(u, v, f"{what}[{i}]")
    else:
        assert x == y, (what, x, y)


def _both(flight, w, **kw):
    """The reference's and the compiled run's results, compared; returns the reference's."""
    ref = track_flight(flight, w, **kw, run_backend="numpy")
    fast = track_flight(flight, w, **kw, run_backend="compiled")
    _same(ref, fast, flight.telemetry.source)
    return ref


def _inputs(flight):
    """What analyse_flight gives track_flight: the energy rate, the wind, the preset."""
    a = analyse_flight(flight, offline=False, front_backend="compiled")
    r = a.result
    return a.w_hat_mps, dict(wind=None if r.wind.is_calm_assumption else r.wind, preset=r.preset,
                             wind_source=r.wind_source)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """Eight synthetic flights (sailplanes, hang gliders, paragliders; 1-4 s fixes)."""
    d = tmp_path_factory.mktemp("track_kernels")
    generate_archive(d, ArchiveConfig(n_flights=8, n_hotspots=6, area_radius_m=9000.0, min_spacing_m=5000.0, seed=5))
    return [read_igc_fast(p.name, data=p.read_bytes()) for p in sorted(d.glob("*.igc"))]


def test_compiled_run_equals_the_reference_on_synthetic_flights(synthetic):
    n_records = 0
    for fl in synthetic:
        w, kw = _inputs(fl)
        n_records += len(_both(fl, w, **kw).thermals)
        _both(fl, w, **dict(kw, wind=None, wind_source=None))   # calm air: no drift
    assert n_records >= 8   # the flights have thermals to cut (4-8 hotspots a flight)


@pytest.mark.parametrize("name", sorted(IGC_FLIGHTS) + [TLOG])
def test_compiled_run_equals_the_reference_on_real_flights(name):
    p = flight_file(name)
    fl = read_igc_fast(str(p), data=p.read_bytes()) if name.endswith(".igc") else load_flight(p)
    w, kw = _inputs(fl)
    _both(fl, w, **kw)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")   # the reference's wind at dt 0
def test_compiled_run_equals_the_reference_on_gaps_skips_and_bad_samples(synthetic):
    """Restarts where time does not increase, NaN energy rates (left out), energy rates beyond
    MAX_W_HAT_MPS (gated to NaN inside the filter), with and without wind."""
    fl = synthetic[0]
    w, kw = _inputs(fl)
    tel = fl.telemetry
    n = len(tel)
    t = np.array(tel.time_s, float)
    for k in (n // 5, n // 2):   # the same time twice (dt 0: a gap), then one step back in time
        t[k] = t[k - 1]
    t[2 * n // 3] = t[2 * n // 3 - 1] - 0.5
    w2 = np.array(w, float)
    w2[n // 7: n // 7 + 40] = np.nan
    w2[[n // 3, n // 3 + 5, 3 * n // 4]] = [60.0, -75.0, 1e3]
    # Telemetry refuses such times; the filter's restart rule is for callers that bypass it (a
    # rebooted logger's concatenated log): the column set without re-validation
    tel2 = copy.copy(tel)
    object.__setattr__(tel2, "time_s", t)
    bad = dataclasses.replace(fl, telemetry=tel2)
    ref = _both(bad, w2, **kw)
    assert np.count_nonzero(np.diff(ref.time_s) <= 0) == 3   # the three restarts are in the run
    _both(bad, w2, **dict(kw, wind=None, wind_source=None))


def test_compiled_run_falls_back_where_it_cannot_run(synthetic):
    """A progress bar or the numpy filter takes the reference (the same result); a bad name is refused."""
    fl = synthetic[1]
    w, kw = _inputs(fl)
    ref = track_flight(fl, w, **kw)
    seen = []
    _same(ref, track_flight(fl, w, **kw, run_backend="compiled", progress=seen.append))
    assert sum(seen) == ref.index.size
    with pytest.raises(ConfigurationError, match="run_backend"):
        track_flight(fl, w, **kw, run_backend="fast")


def test_the_records_centres_converted_in_one_batch_are_those_flight_by_flight(synthetic):
    """Inside batched_geodesy() (map's worker batch) the filter's records leave their latitudes
    and longitudes (base, mid, top) to one conversion of the batch, a home per point: the same
    records bit for bit as a conversion a flight, on both run backends."""
    from thermaltrack.flightlog.deferred import _GEO_FIELDS, batched_geodesy

    runs = [(fl, *_inputs(fl)) for fl in synthetic]
    geo = [f for pair in _GEO_FIELDS for f in pair]
    for backend in ("numpy", "compiled"):
        ref = [track_flight(fl, w, **kw, run_backend=backend).thermals for fl, w, kw in runs]
        assert sum(map(len, ref)) >= 8
        assert all(set(geo) <= r.__dict__.keys() for rs in ref for r in rs)   # no batch: converted at once
        with batched_geodesy():
            got = [track_flight(fl, w, **kw, run_backend=backend).thermals for fl, w, kw in runs]
            assert all("_deferred" in r.__dict__ and "lat_deg" not in r.__dict__ for rs in got for r in rs)
        assert all("_deferred" not in r.__dict__ for rs in got for r in rs)   # converted at the close
        _same(ref, got, backend)
        assert got == ref


def test_compiled_circle_radius_equals_the_reference(synthetic):
    """The median circling radius (the preset's choice) from the compiled loop, bit for bit, on
    every flight's circling (with its wind and in still air) and on random segments (short ones,
    the whole flight), and the preset chosen from it."""
    from thermaltrack.flightlog.circling import detect_circling
    from thermaltrack.flightlog.tracking import circle_radius_m, recorded_flight_preset

    rng = np.random.default_rng(11)
    real = [FLIGHTDATA / n for n in sorted(IGC_FLIGHTS) if (FLIGHTDATA / n).exists()]   # those there are
    flights = list(synthetic) + [read_igc_fast(str(p), data=p.read_bytes()) for p in real]
    slow = 0
    for fl in flights:
        tel = fl.telemetry
        a = analyse_flight(fl, offline=False, front_backend="compiled")
        wind = None if a.wind.is_calm_assumption else a.wind
        segs = detect_circling(tel.time_s, tel.east_m, tel.north_m, fl.climb_alt_m)
        for w in (wind, None):
            ref = circle_radius_m(tel.time_s, tel.east_m, tel.north_m, segs, w)
            _same(ref, circle_radius_m(tel.time_s, tel.east_m, tel.north_m, segs, w, backend="compiled"), tel.source)
        p_ref = recorded_flight_preset(fl, segs, wind)
        assert recorded_flight_preset(fl, segs, wind, backend="compiled") == p_ref
        slow += p_ref[0].name != recorded_flight_preset(fl, [], wind)[0].name
        n = len(tel)
        for _ in range(10):
            starts = np.sort(rng.integers(0, n - 1, rng.integers(0, 9)))
            rand = [dataclasses.replace(segs[0], start=int(s), end=int(min(n - 1, s + rng.integers(0, 300))))
                    for s in starts] if segs else []
            _same(circle_radius_m(tel.time_s, tel.east_m, tel.north_m, rand, wind),
                  circle_radius_m(tel.time_s, tel.east_m, tel.north_m, rand, wind, backend="compiled"), tel.source)
    assert slow >= 1   # some flights circle tighter than 60 m (paragliders, hang gliders): both presets seen
    with pytest.raises(ConfigurationError, match="backend"):
        circle_radius_m(tel.time_s, tel.east_m, tel.north_m, segs, None, backend="fast")


def test_compiled_climb_matches_equal_the_reference(synthetic):
    """The climbs matched to records from the compiled loops, on every flight's own climbs and on
    random climbs (inside, across and outside the records), equal the reference's."""
    from thermaltrack.flightlog.tracking import match_climbs

    rng = np.random.default_rng(13)
    n_matched = 0
    for fl in synthetic:
        a = analyse_flight(fl, offline=False, front_backend="compiled")
        climbs = [c for c in a.circling if c.mean_climb_mps > 0.5]
        ref = match_climbs(climbs, a.result)
        _same(ref, match_climbs(climbs, a.result, backend="compiled"), fl.telemetry.source)
        n_matched += sum(m.matched for m in ref)
        t = a.result.time_s
        for _ in range(5 if a.circling else 0):
            s0 = rng.uniform(t[0] - 100.0, t[-1], 6)
            rand = [dataclasses.replace(a.circling[0], start_s=float(s), end_s=float(s + rng.uniform(0.0, 900.0)),
                                        east_m=float(rng.normal(0, 3000)), north_m=float(rng.normal(0, 3000)))
                    for s in s0]
            _same(match_climbs(rand, a.result), match_climbs(rand, a.result, backend="compiled"), fl.telemetry.source)
    assert n_matched >= 8
