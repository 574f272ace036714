"""The map's per-flight back end in its fast forms equals the readable references, bit for bit:
the filter's record cutting (``tracking._cut_records_fast`` against ``_cut_records``), the
climb matches (slices against masks), a batch's ground sources in one conversion against one
conversion per flight, and the cells of a track (h3 mapped over floats against a call per point)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("h3")

from thermaltrack.flightlog import tracking  # noqa: E402
from thermaltrack.flightlog.pipeline import analyse_flight  # noqa: E402
from thermaltrack.maps.flights import FlightWorkConfig, process_bytes, process_many  # noqa: E402
from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive  # noqa: E402


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """Six synthetic flights (sailplanes, a hang glider, a paraglider; 1-4 s fixes) as bytes."""
    d = tmp_path_factory.mktemp("records")
    generate_archive(d, ArchiveConfig(n_flights=6, n_hotspots=6, area_radius_m=9000.0, min_spacing_m=5000.0, seed=3))
    return [(p.name, p.read_bytes()) for p in sorted(d.glob("*.igc"))]


def _run_of(name, data):
    """A flight's analysis, its filter run and its "near" spans, as track_flight makes them."""
    from thermaltrack.control.tracker import ThermalTracker
    from thermaltrack.flightlog.igc_fast import read_igc_fast

    fl = read_igc_fast(name, data=data)
    a = analyse_flight(fl, offline=False)
    r = a.result
    tel = fl.telemetry
    run = ThermalTracker(r.preset, "wharington", wind_source=r.wind_source).run(
        tel, w_hat_mps=a.w_hat_mps, wind_mps=tracking._step_wind(tel.time_s, r.index, r.wind))
    return fl, a, r, run


def test_fast_records_equal_the_reference(flights):
    """Every flight's records and in-thermal flags, on its own spans and on random spans (spans
    from step 0, one step long, the whole flight), field by field (repr: NaN equal NaN)."""
    rng = np.random.default_rng(7)
    n_records = 0
    for name, data in flights:
        fl, a, r, run = _run_of(name, data)
        assert np.array_equal(run.state, r.state) and np.array_equal(run.covariance, r.covariance)
        est = run.estimate
        near = est.distance_m(fl.telemetry.east_m[r.index], fl.telemetry.north_m[r.index]) <= np.maximum(
            2.0 * est.radius_m, 0.5 * r.preset.reset_min_distance_m)
        spans = tracking._near_spans(run.time_s, near, run.soft_reset, 20.0)
        ref, ref_in = tracking._cut_records(fl, r.index, run, spans, r.wind, (45.0, 0.3, 360.0))
        assert repr(ref) == repr(r.thermals) and np.array_equal(ref_in, r.in_thermal)   # track_flight runs the fast one
        n_records += len(ref)
        m = r.index.size
        for _ in range(20):
            cuts = np.unique(np.concatenate([[0], rng.integers(0, m, rng.integers(1, 12)), [m]]))
            pairs = [(int(lo), int(max(lo, hi - 1 - rng.integers(0, 3)))) for lo, hi in zip(cuts[:-1], cuts[1:])]
            first, last = (np.array(x, dtype=np.int64) for x in zip(*pairs))
            for rules in ((45.0, 0.3, 360.0), (10.0, -5.0, 0.0), (10.0, 0.0, 720.0)):
                want, want_in = tracking._cut_records(fl, r.index, run, pairs, r.wind, rules)
                got, got_in = tracking._cut_records_fast(fl, r.index, run, first, last, r.wind, rules)
                assert repr(got) == repr(want) and np.array_equal(got_in, want_in)
    assert n_records >= 6    # the flights have thermals: the comparison is not of empty lists


def _match_loop(climbs, result, min_overlap=0.5, max_distance_m=600.0):
    """match_climbs as it was (a mask over the whole run per climb and record): the reference."""
    out = []
    for c in climbs:
        covered, best = 0.0, np.inf
        for r in result.thermals:
            lo, hi = max(c.start_s, r.start_s), min(c.end_s, r.end_s)
            if hi <= lo:
                continue
            covered += hi - lo
            m = (result.time_s >= lo) & (result.time_s <= hi)
            ce, cn = result.estimate.east_m[m], result.estimate.north_m[m]
            if ce.size:
                best = min(best, float(np.hypot(np.mean(ce) - c.east_m, np.mean(cn) - c.north_m)))
        frac = covered / c.duration_s if c.duration_s > 0 else 0.0
        out.append((bool(frac >= min_overlap and best <= max_distance_m), float(frac), float(best)))
    return out


def test_climb_matches_equal_the_mask_loop(flights):
    n = 0
    for name, data in flights:
        fl, a, r, run = _run_of(name, data)
        climbs = [m.climb for m in a.matches]
        got = [(m.matched, m.overlap_fraction, m.distance_m) for m in tracking.match_climbs(climbs, r)]
        assert got == _match_loop(climbs, r)
        n += sum(g[0] for g in got)
    assert n >= 6


@pytest.mark.parametrize("trusted", [True, False])
def test_a_batch_equals_its_flights_one_by_one(flights, trusted):
    """process_many's ground sources in one conversion for the batch (a home per point) give
    the rows process_bytes gives a flight alone; a failure inside a batch stays a failure row."""
    cfg = FlightWorkConfig(trusted=trusted)
    batch = flights[:3] + [("broken.igc", b"not a flight")] + flights[3:] + [("gone.igc", "gone.igc: cannot read")]
    many = process_many(batch, cfg)
    assert [o.flight["status"] for o in many] == ["ok"] * 3 + ["failed"] + ["ok"] * 3 + ["failed"]
    n = 0
    for (name, data), got in zip(batch, many):
        one = process_bytes(name, data, cfg)
        assert repr(one.flight) == repr(got.flight) and repr(one.thermals) == repr(got.thermals)
        n += len(got.thermals)
    assert n >= 6


def test_track_cells_equal_a_call_per_point(flights):
    import h3.api.numpy_int as h3n

    from thermaltrack.flightlog.igc_fast import read_igc_fast
    from thermaltrack.maps.h3cells import points_to_cells

    for name, data in flights[:3]:
        tel = read_igc_fast(name, data=data).telemetry
        for res in (5, 8):
            want = [h3n.latlng_to_cell(float(a), float(b), res) for a, b in zip(tel.lat_deg[::7], tel.lon_deg[::7])]
            assert points_to_cells(tel.lat_deg[::7], tel.lon_deg[::7], res).tolist() == want
    assert list(itertools.chain(points_to_cells(np.zeros(0), np.zeros(0), 8))) == []


def test_a_worker_reads_a_file_by_reference(flights, tmp_path):
    """The engine's own workers read plain files themselves (flights.ByReference): the same rows
    as the bytes; a file changed or gone after the client hashed it is a failure row naming it."""
    from thermaltrack.maps.flights import ByReference
    from thermaltrack.maps.inputs import InputItem, flight_id

    (name, data), (_, other) = flights[0], flights[1]
    p = tmp_path / "a.igc"
    p.write_bytes(data)
    fid = flight_id(data)
    ref, got = process_many([(str(p), data), (str(p), ByReference(InputItem(str(p)), fid))])
    assert repr(ref.flight) == repr(got.flight) and repr(ref.thermals) == repr(got.thermals)
    p.write_bytes(other)
    changed, = process_many([(str(p), ByReference(InputItem(str(p)), fid))])
    assert changed.flight["status"] == "failed" and changed.flight["flight_id"] == fid
    assert "a.igc: the file changed while the run read it" in changed.flight["error"]
    p.unlink()
    gone, = process_many([(str(p), ByReference(InputItem(str(p)), fid))])
    assert gone.flight["status"] == "failed" and "a.igc" in gone.flight["error"] and "cannot read" in gone.flight["error"]


def test_bytes_with_the_clients_hash_give_the_same_rows(flights):
    """The engine's batches carry each log's bytes with the hash the client took
    (flights.Hashed): the rows are those of the bare bytes, which the worker hashes itself."""
    from thermaltrack.maps.flights import Hashed
    from thermaltrack.maps.inputs import flight_id

    (name, data), (name2, bad) = flights[0], (flights[1][0], b"this is not a flight log\n")
    ref, got, bad_ref, bad_got = process_many([(name, data), (name, Hashed(data, flight_id(data))), (name2, bad),
                                               (name2, Hashed(bad, flight_id(bad)))])
    assert repr(ref.flight) == repr(got.flight) and repr(ref.thermals) == repr(got.thermals)
    assert got.flight["flight_id"] == flight_id(data)
    assert bad_got.flight["status"] == "failed" and repr(bad_ref.flight) == repr(bad_got.flight)


def test_percentile_linear_equals_numpy():
    """The flight's ground level (the 1st percentile of its altitude) by numpy's own arithmetic
    in one call equals np.percentile bit for bit: short and long arrays, ties, NaN, the ends."""
    from thermaltrack.maps.flights import percentile_linear

    rng = np.random.default_rng(21)
    n_cases = 0
    for n in list(range(1, 40)) + [127, 128, 129, 1743, 4020]:
        for rep in range(12):
            x = rng.normal(600.0, 300.0, n)
            if rep % 3 == 0:
                x = np.round(x, -1)          # ties
            if rep % 4 == 1 and n > 1:
                x[rng.integers(0, n)] = np.nan
            for q in (0.0, 1.0, 2.5, 50.0, 90.0, 100.0):
                ref = float(np.percentile(x, q))
                got = percentile_linear(x, q)
                assert (got == ref and np.signbit(got) == np.signbit(ref)) or (ref != ref and got != got), (n, q)
                n_cases += 1
    assert n_cases == (39 + 5) * 12 * 6


def test_median_exact_equals_numpy():
    """The cells' medians by numpy's own arithmetic in one call equal np.median bit for bit
    (odd and even counts, ties, signed zeros, huge values)."""
    from thermaltrack.maps.hotspots import median_exact

    rng = np.random.default_rng(23)
    for n in list(range(1, 40)) + [128, 129, 1000]:
        for rep in range(10):
            x = rng.normal(0.0, 2.0, n)
            if rep % 3 == 0:
                x = np.round(x)
            if rep == 4:
                x[:] = -0.0
            if rep == 5:
                x[:] = 1.7976931348623157e308
            ref = float(np.median(x))
            got = median_exact(x)
            assert got == ref and np.signbit(got) == np.signbit(ref), (n, rep, got, ref)
