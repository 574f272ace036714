"""The compiled passes of the trusted-thermal stage give the numpy references' results.

:mod:`thermaltrack.estimation.offline_kernels` runs ``find_climbs``' loops over runs, turns
and pieces (``climb_pieces``), ``on_ground``'s running median and ground-fix pass
and the whole of ``on_ground`` and ``flight_segments`` (``ground_pass`` with its running median
``centred_median``, ``segment_rows``), and the piece smoother's means straight from
:class:`thermaltrack.flightlog.offline._PieceSmoother` (``rts_pieces_means``) with numpy's own arithmetic (its
pairwise sums, its medians), so their results are the references' **bit for bit**: asserted
with ``==`` on every field, on the synthetic archive's flights and on every real flight of
``../shared/flightdata``. The whole stage (``offline_thermals(backend="auto")`` against
``backend="numpy"``, where the fits' compiled iteration differs from numpy's in the last
bits: LAPACK's solves and numpy's SIMD ``exp`` against the kernel's) must give the same
thermals: the same climbs and segments exactly, the same flags and statuses, and the fitted
state within 1e-6 of its own posterior sd (the tolerance of tests/test_offline_kernels.py).
"""
from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from thermaltrack.estimation import offline_kernels, offline_passes
from thermaltrack.flightlog import climbs as climbs_mod
from thermaltrack.flightlog import deferred
from thermaltrack.flightlog import offline as offline_mod
from thermaltrack.flightlog import pipeline
from thermaltrack.flightlog import segments as segments_mod

pytestmark = pytest.mark.skipif(not offline_kernels.NUMBA_AVAILABLE, reason="numba (the 'fast' extra) is not installed")

REAL = ["xcsoar_0asljd01.igc", "igc_lib_olsztyn.igc", "igc_lib_napret.igc", "aerofiles_skytraxx21-2023-04-15.igc",
        "uavlogviewer_vtol.tlog"]


def _capture(run) -> list[tuple]:
    """The (flight, result, kwargs) of every offline_thermals call that ``run()`` makes."""
    calls = []
    orig = pipeline.offline_thermals

    def grab(flight, result, **kw):
        calls.append((flight, result, kw))
        return orig(flight, result, **kw)

    mp = pytest.MonkeyPatch()
    mp.setattr(pipeline, "offline_thermals", grab)
    try:
        run()
    finally:
        mp.undo()
    return calls


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """The trusted-thermal stage's inputs on 12 synthetic flights (gliders and paragliders)."""
    from thermaltrack.maps.flights import FlightWorkConfig, process_bytes
    from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

    d = tmp_path_factory.mktemp("archive")
    generate_archive(d, ArchiveConfig(n_flights=12, n_hotspots=8, seed=5, hotspots_per_flight=(3, 6)))

    def run():
        for p in sorted(Path(d).glob("*.igc")):
            assert process_bytes(p.name, p.read_bytes(), FlightWorkConfig()).flight["status"] == "ok"

    calls = _capture(run)
    assert len(calls) == 12
    return calls


@pytest.fixture(scope="module")
def real():
    from _flightdata import flight_file

    from thermaltrack.flightlog.load import load_flight

    paths = [flight_file(name) for name in REAL]
    calls = _capture(lambda: [pipeline.analyse_flight(load_flight(p)) for p in paths])
    assert len(calls) == len(REAL)
    return calls


def _climb_inputs(flight, result):
    tel = flight.telemetry
    de, dn = result.wind.displacement(tel.time_s)
    return (tel.time_s, tel.east_m - de, tel.north_m - dn, np.asarray(flight.climb_alt_m, float)), \
        dict(east_m=tel.east_m, north_m=tel.north_m)


@pytest.mark.parametrize("which", ["synthetic", "real"])
def test_compiled_climbs_and_segments_are_the_references_bit_for_bit(which, request):
    calls = request.getfixturevalue(which)
    n_climbs = 0
    for flight, result, _ in calls:
        a, k = _climb_inputs(flight, result)
        ref = climbs_mod.find_climbs(*a, **k, backend="numpy")
        got = climbs_mod.find_climbs(*a, **k, backend="compiled")
        assert got == ref   # every field of every climb, floats with ==
        n_climbs += len(ref)
        tel = flight.telemetry
        alt = np.asarray(tel.alt_m, float)
        g_ref = segments_mod.on_ground(tel.time_s, tel.east_m, tel.north_m, alt, backend="numpy")
        g_got = segments_mod.on_ground(tel.time_s, tel.east_m, tel.north_m, alt, backend="compiled")
        assert np.array_equal(g_ref, g_got)
        assert segments_mod.flight_segments(tel.time_s, tel.east_m, tel.north_m, alt, backend="compiled") == \
            segments_mod.flight_segments(tel.time_s, tel.east_m, tel.north_m, alt, backend="numpy")
    assert n_climbs >= 20   # the comparison saw climbs (the splits: the circles test below)


def _same_fit(a, b):
    sd = np.sqrt(np.diag(a.covariance))
    assert np.all(np.abs(a.state - b.state) <= 1e-6 * sd), (a.state, b.state)
    for flag in ("converged", "strength_at_bound", "radius_at_bound", "strength_determined", "radius_determined",
                 "centre_status", "n_samples"):
        assert getattr(a, flag) == getattr(b, flag), flag


@pytest.mark.parametrize("which", ["synthetic", "real"])
def test_the_stage_on_the_compiled_passes_gives_the_same_thermals(which, request):
    calls = request.getfixturevalue(which)
    n = 0
    for flight, result, kw in calls:
        ref = offline_mod.offline_thermals(flight, result, **kw, backend="numpy")
        got = offline_mod.offline_thermals(flight, result, **kw)
        assert got.climbs == ref.climbs and got.segments == ref.segments and got.notes == ref.notes
        assert len(got.thermals) == len(ref.thermals)
        for a, b in zip(ref.thermals, got.thermals):
            _same_fit(a.fit, b.fit)
            assert (a.start_s, a.end_s, a.flight, a.strength_status, a.radius_status, a.centre_status) == \
                (b.start_s, b.end_s, b.flight, b.strength_status, b.radius_status, b.centre_status)
            n += 1
        sd = np.sqrt(np.einsum("kii->ki", result.covariance))     # the filtered sd (above the smoothed)
        ok = np.isfinite(ref.smoothed_state)
        assert np.array_equal(ok, np.isfinite(got.smoothed_state))
        assert np.all(np.abs(ref.smoothed_state - got.smoothed_state)[ok] <= 1e-8 * sd[ok])
    assert n >= 20


@pytest.mark.parametrize("which", ["synthetic", "real"])
def test_the_flights_fits_in_one_call_are_one_call_a_climb_bit_for_bit(which, request):
    # _fit_climbs_compiled (rts_pieces_frame from the filter's own history, fit_thermals with
    # every climb in one fit_climbs call) against _PieceSmoother's compiled pieces and one
    # fit_thermal a climb: the same fits, states and smoothed history, == on every number
    calls = request.getfixturevalue(which)
    ok = offline_mod._compiled_kernels("auto")
    assert ok is not None
    n = 0
    for flight, result, kw in calls:
        tel = flight.telemetry
        de, dn = result.wind.displacement(tel.time_s)
        ea, na = tel.east_m - de, tel.north_m - dn
        alt = np.asarray(tel.alt_m, float)
        a, k = _climb_inputs(flight, result)
        climbs = climbs_mod.find_climbs(*a, **k)
        w_all = np.full(tel.time_s.size, np.nan)
        w_all[result.index] = np.asarray(kw["w_fit_mps"], float)[result.index]
        idx = result.index
        sm = offline_mod._PieceSmoother(result, de[idx], dn[idx])
        assert sm.ok is not None
        ref, ref_notes = offline_mod._fit_climbs(climbs, result, sm, ea, na, alt, w_all, offline_mod.ThermalFitConfig(),
                                                 "auto")
        got, got_notes, later = offline_mod._fit_climbs_compiled(ok, climbs, result, de[idx], dn[idx], ea, na, alt,
                                                                 w_all, offline_mod.ThermalFitConfig())
        ground = later()["smoothed_state"]   # the whole smoothed pieces, computed when read
        assert got_notes == ref_notes and len(got) == len(ref)
        sm_ground = sm.smoothed.copy()
        sm_ground[:, 2] += de[idx]
        sm_ground[:, 3] += dn[idx]
        assert np.array_equal(ground, sm_ground, equal_nan=True)
        for (c0, f0, *r0), (c1, f1, *r1) in zip(ref, got):
            assert c0 == c1
            for name in (f.name for f in dataclasses.fields(f0)):
                assert np.array_equal(getattr(f0, name), getattr(f1, name)), name
            for x0, x1 in zip(r0, r1):
                assert np.array_equal(x0, x1, equal_nan=True)
            n += 1
    assert n >= 5


def test_the_deferred_smoothed_history_is_there_when_read_pickled_or_copied(synthetic):
    import copy
    import pickle

    flight, result, kw = synthetic[0]
    ref = offline_mod.offline_thermals(flight, result, **kw, backend="numpy").smoothed_state
    for read in (lambda o: o.smoothed_state, lambda o: pickle.loads(pickle.dumps(o)).smoothed_state,
                 lambda o: copy.deepcopy(o).smoothed_state):
        off = offline_mod.offline_thermals(flight, result, **kw)
        assert "smoothed_state" not in off.__dict__     # not computed until read
        got = read(off)
        assert np.isfinite(got).any()
        assert np.array_equal(np.isfinite(got), np.isfinite(ref))
        assert np.allclose(got, ref, rtol=0, atol=1e-6, equal_nan=True)   # numpy's pieces: urts_smooth's rounding
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        off.nothing


def test_the_centres_of_many_flights_converted_together_are_those_flight_by_flight(synthetic, real):
    # offline_thermals inside batched_geodesy() leaves its thermals' latitudes and longitudes
    # for one conversion of the whole batch (a home per point): the same bits as one
    # conversion a flight, whether read inside the batch or after it
    names = [f for pair in deferred._GEO_FIELDS for f in pair]
    calls = synthetic + real
    ref = [[tuple(getattr(th, f) for f in names) for th in offline_mod.offline_thermals(fl, res, **kw).thermals]
           for fl, res, kw in calls]
    assert sum(map(len, ref)) >= 20
    with offline_mod.batched_geodesy():
        first = [offline_mod.offline_thermals(fl, res, **kw).thermals for fl, res, kw in calls]
        assert all("_deferred" in th.__dict__ and "lat_deg" not in th.__dict__ for ths in first for th in ths)
        assert [[tuple(getattr(th, f) for f in names) for th in ths] for ths in first] == ref   # read inside
    with offline_mod.batched_geodesy():
        later = [offline_mod.offline_thermals(fl, res, **kw).thermals for fl, res, kw in calls]
    assert all(set(names) <= th.__dict__.keys() for ths in later for th in ths)                 # converted at the close
    assert [[tuple(getattr(th, f) for f in names) for th in ths] for ths in later] == ref


def test_the_flights_in_the_file_are_found_when_first_read(synthetic, real):
    # the compiled path leaves the flight segments (OfflineResult.segments, each thermal's
    # `flight`) until one is read (map reads neither): then the reference's, whichever is read first
    n_flight = 0
    for fl, res, kw in synthetic + real:
        ref = offline_mod.offline_thermals(fl, res, **kw, backend="numpy")
        for first in ("segments", "flight"):
            off = offline_mod.offline_thermals(fl, res, **kw)
            assert "segments" not in off.__dict__ and not any("flight" in th.__dict__ for th in off.thermals)
            if first == "flight":
                assert [th.flight for th in off.thermals] == [th.flight for th in ref.thermals]
            assert off.segments == ref.segments
            assert [th.flight for th in off.thermals] == [th.flight for th in ref.thermals]
            assert all("flight" in th.__dict__ for th in off.thermals)
        n_flight += sum(th.flight > 0 for th in ref.thermals)
    assert n_flight >= 10   # thermals inside a flight segment: their numbers are read, not all 0


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-500, 3000, allow_nan=False) | st.just(np.nan),
                          st.floats(-5, 8, allow_nan=False) | st.sampled_from([np.nan, np.inf, -0.0])),
                min_size=1, max_size=400), st.integers(0, 2**32 - 1))
def test_the_thermals_base_top_and_mean_rate_in_one_call_are_numpys(pairs, seed):
    alt, w = (np.array(c, float) for c in zip(*pairs))
    rng = np.random.default_rng(seed)
    cuts = np.sort(rng.integers(0, alt.size, size=(4, 2)), axis=1)
    got = offline_kernels.thermal_stats(alt, w, cuts.astype(np.int64), np.empty((4, 3)))
    for (a, b), row in zip(cuts.tolist(), got.tolist()):
        ref = offline_mod._thermal_stats(alt[a:b + 1], w[a:b + 1])
        assert np.array_equal(np.array(row), np.array(ref), equal_nan=True), (row, ref)


def test_a_record_built_in_bulk_is_the_constructors():
    from thermaltrack.estimation.thermal_fit import ThermalFit, _made

    fields = {f.name: float(i) for i, f in enumerate(dataclasses.fields(ThermalFit))}
    fields["centre_status"] = "fitted"
    a, b = ThermalFit(**fields), _made(ThermalFit, **fields)
    assert type(a) is type(b) and a == b and repr(a) == repr(b)
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.sigma_mps = 1.0


def test_the_direct_piece_pass_is_urts_smooths_bit_for_bit(synthetic):
    # the pieces straight to rts_pieces_means (the flight's q and drift computed once)
    # against urts_smooth per piece, whose own compiled pass is tested against its unscented
    # form (tests/test_offline_kernels.py): the same means
    for flight, result, _ in synthetic:
        de, dn = result.wind.displacement(result.time_s)
        direct = offline_mod._PieceSmoother(result, de, dn)
        via = offline_mod._PieceSmoother(result, de, dn)
        via.ok = None   # urts_smooth(backend="auto") per piece
        assert direct.ok is not None
        for s in (direct, via):
            s.smooth(0, result.time_s.size - 1)
        assert np.array_equal(direct.smoothed, via.smoothed, equal_nan=True)


def _median_ref(x, half):
    padded = np.pad(x, half, mode="edge")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.median(np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1), axis=-1)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.floats(-50, 50, allow_nan=False) | st.sampled_from([0.0, 2.5, 2.5, np.nan]), min_size=1,
                max_size=80), st.integers(1, 12))
def test_running_median_is_numpys_sliding_median(xs, half):
    x = np.array(xs)
    if x.size < 2 * half + 1:
        half = max((x.size - 1) // 2, 1)
        if x.size < 2 * half + 1:
            return
    ref = _median_ref(x, half)
    got = offline_kernels.centred_median(x, half, np.empty(x.size))
    assert np.array_equal(ref, got, equal_nan=True)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.floats(0, 6, allow_nan=False) | st.sampled_from([0.0, 2.5, 3.0, 3.0, np.nan]), min_size=3,
                max_size=80), st.integers(1, 12), st.sampled_from([3.0, 2.5, 0.0, 6.5]))
def test_ground_speed_below_the_limit_is_the_running_median_below_it(xs, half, limit):
    # ground_pass counts the window's values below the limit instead of taking its median
    x = np.array(xs)
    if x.size < 2 * half + 1:
        half = max((x.size - 1) // 2, 1)
    ref = offline_kernels.centred_median(x, half, np.empty(x.size)) < limit
    assert np.array_equal(offline_passes._median_below(x, half, limit), ref)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(0, 3000), st.integers(0, 2**32 - 1))
def test_pairwise_sum_is_numpys_bit_for_bit(n, seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=n) * 10.0 ** rng.uniform(-3, 6, n)
    assert offline_kernels._sum(a, 0, n) == a.sum()


def _flight(t, e, n, h):
    return t.astype(float), e.astype(float), n.astype(float), h.astype(float)


def test_ground_relaunch_and_edges_agree():
    # on the ground 120 s, a 20-minute flight, 90 s on the ground, a second flight, the logger
    # stopped in the air; one short stop (30 s, not a landing) and a NaN altitude on the way
    rng = np.random.default_rng(11)
    parts = []
    t0 = 0.0

    def leg(T, speed, climb, h0):
        nonlocal t0
        t = t0 + np.arange(T, dtype=float)
        t0 = t[-1] + 1.0
        return t, speed * np.arange(T) + rng.normal(0, 0.5, T), rng.normal(0, 0.5, T), h0 + climb * np.arange(T)

    parts = [leg(120, 0.0, 0.0, 200.0), leg(600, 25.0, 1.5, 200.0), leg(600, 25.0, -1.5, 1100.0),
             leg(30, 0.5, 0.0, 200.0), leg(60, 20.0, -0.1, 200.0), leg(90, 0.0, 0.0, 194.0), leg(400, 20.0, 2.0, 194.0)]
    t, e, n, h = (np.concatenate([p[i] for p in parts]) for i in range(4))
    h[700] = np.nan
    for cfg in (segments_mod.SegmentConfig(), segments_mod.SegmentConfig(window_s=7.0, min_ground_s=20.0)):
        a = segments_mod.flight_segments(t, e, n, h, config=cfg, backend="numpy")
        b = segments_mod.flight_segments(t, e, n, h, config=cfg, backend="compiled")
        assert a == b and len(a) >= 2
    # shorter than the window: the median of the whole
    for m in (3, 5, 9):
        args = _flight(np.arange(m), np.arange(m) * 0.5, np.zeros(m), np.full(m, 100.0))
        assert np.array_equal(segments_mod.on_ground(*args, backend="numpy"), segments_mod.on_ground(*args, backend="compiled"))


def test_climbs_kernel_on_synthetic_circles_with_sink_and_a_second_core():
    # circles of 80 m at 30 s a turn: 4 turns in sink, 6 in lift round one core, 5 round a
    # core 600 m away, with a 10 s glide between: every splitting rule of find_climbs fires
    rng = np.random.default_rng(3)
    t, e, n, h = [], [], [], []
    k, z = 0.0, 1000.0
    for cx, turns, rate in ((0.0, 4, -0.8), (0.0, 6, 2.0), (600.0, 5, 1.5)):
        T = int(30 * turns)
        phase = 2 * np.pi * np.arange(T) / 30.0
        t.append(k + np.arange(T))
        e.append(cx + 80 * np.sin(phase) + rng.normal(0, 1, T))
        n.append(80 * np.cos(phase) + rng.normal(0, 1, T))
        h.append(z + rate * np.arange(T))
        k += T
        z = h[-1][-1]
    t, e, n, h = (np.concatenate(x) for x in (t, e, n, h))
    ref = climbs_mod.find_climbs(t, e, n, h, backend="numpy")
    got = climbs_mod.find_climbs(t, e, n, h, backend="compiled")
    assert got == ref
    kinds = [c.kind for c in ref]
    assert kinds.count(climbs_mod.THERMAL) >= 2 and climbs_mod.NO_LIFT in kinds, kinds
    assert any(d.start == c.end for c, d in zip(ref, ref[1:]))   # a run cut (by lift or by core)


def test_a_bad_backend_is_refused():
    with pytest.raises(ValueError, match="backend"):
        climbs_mod.find_climbs(np.arange(10.0), np.zeros(10), np.zeros(10), np.zeros(10), backend="fast")
    with pytest.raises(ValueError, match="backend"):
        segments_mod.on_ground(np.arange(10.0), np.zeros(10), np.zeros(10), np.zeros(10), backend="fast")


def test_the_climbs_are_still_dataclass_records():
    # the compiled pass builds the same Climb records (Python ints and floats, not numpy scalars)
    t = np.arange(200.0)
    ph = 2 * np.pi * t / 25.0
    e, n, h = 60 * np.sin(ph), 60 * np.cos(ph), 500 + 1.2 * t
    for c in climbs_mod.find_climbs(t, e, n, h, backend="compiled"):
        for f in dataclasses.fields(c):
            v = getattr(c, f.name)
            assert type(v) in (int, float, str), (f.name, type(v))


def _runs_reference(t, e, n, config):
    """find_climbs' reference steps before its loop: bearing rate, runs, joined runs, heading."""
    from thermaltrack.flightlog.circling import bearing_rate_deg_s

    rate = bearing_rate_deg_s(t, e, n, min_bearing_dt_s=config.min_bearing_dt_s)
    with np.errstate(invalid="ignore"):
        circ = np.abs(rate) > config.min_turn_rate_deg_s
    joined: list[list[int]] = []
    for a, b in climbs_mod._runs(circ):
        a = max(a - 1, 0)
        if joined and t[a] - t[joined[-1][1]] <= config.max_straight_s:
            joined[-1][1] = b
        else:
            joined.append([a, b])
    return joined, np.unwrap(np.arctan2(np.diff(e), np.diff(n)))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1.0, 2.0, 4.0]))
def test_the_runs_pass_is_the_bearing_rate_and_unwrap_bit_for_bit(seed, dt):
    # a track that turns both ways, stops (legs below the bearing's 2 m/s), crosses north
    # (headings through +-pi) and has legs of exactly +-pi turns
    rng = np.random.default_rng(seed)
    T = 400
    t = np.cumsum(rng.choice([dt, dt, dt, 2 * dt], T))
    turn = np.repeat(rng.normal(0, 0.3, T // 40), 40)
    course = np.cumsum(turn) + rng.normal(0, 0.05, T)
    speed = np.where(rng.random(T) < 0.05, 0.5, 15.0) * dt
    e, n = np.cumsum(speed * np.sin(course)), np.cumsum(speed * np.cos(course))
    e[50:53] = e[50]                              # standing still
    n[120], e[120] = n[119] - 5.0, e[119]         # a leg due south: arctan2 = pi
    cfg = climbs_mod.ClimbConfig()
    joined, hd_ref = _runs_reference(t, e, n, cfg)
    hd = np.empty(T - 1)
    runs = np.empty((T // 2 + 1, 2), np.int64)
    ca = np.arctan2(np.diff(e), np.diff(n))
    k = offline_kernels.climb_runs(t, e, n, ca, ca, cfg.min_bearing_dt_s, climbs_mod._MIN_BEARING_SPEED_MPS,
                                   cfg.min_turn_rate_deg_s, cfg.max_straight_s, hd, runs)
    assert runs[:k].tolist() == joined
    assert np.array_equal(hd, hd_ref)
