"""The compiled offline kernels equal their numpy references on real climbs of synthetic flights.

:mod:`thermaltrack.estimation.offline_kernels` holds the numba twins of the per-climb fit's
iteration (``thermal_fit._iterate_numpy``) and of the smoother's backward pass for the drift
dynamics (``urts_smooth``'s unscented form). They make the same decisions in the same order,
so they must give the same numbers to rounding. The inputs are the fits and smoother pieces
``thermaltrack map`` runs on a synthetic archive (recorded from the pipeline), plus the
Gedeon model and a history with wind, skipped steps and soft resets.

Tolerances: the fit's state within 1e-6 of its own posterior standard deviation, its flags
equal (what is reported must not change with the backend); the smoother's means within 1e-8
of the smoothed sd and its covariances within 1e-8 relative. Measured on 50 synthetic
flights: 2e-12 for both (rounding of the 4 x 4 solves and of the sums' order).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thermaltrack.estimation import offline_kernels
from thermaltrack.estimation import smoother as smoother_mod
from thermaltrack.estimation import thermal_fit as fit_mod
from thermaltrack.flightlog import offline as offline_mod
from thermaltrack.presets import FLIGHT_CODE

pytestmark = pytest.mark.skipif(not offline_kernels.NUMBA_AVAILABLE, reason="numba (the 'fast' extra) is not installed")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The fit and smoother calls of the trusted-thermal stage over 8 synthetic flights."""
    from thermaltrack.maps.flights import FlightWorkConfig, process_bytes
    from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

    d = tmp_path_factory.mktemp("archive")
    generate_archive(d, ArchiveConfig(n_flights=8, n_hotspots=6, seed=3, hotspots_per_flight=(3, 5)))
    fits, pieces = [], []
    mp = pytest.MonkeyPatch()
    orig_fit, orig_smooth = offline_mod.fit_thermal, offline_mod._PieceSmoother.smooth_all

    def fit(*a, **k):
        fits.append((a, {name: v for name, v in k.items() if name != "backend"}))   # the stage's own: auto
        return orig_fit(*a, **k)

    def smooth(self, spans):
        # the pieces the stage smooths, as urts_smooth's arguments (the stage passes them
        # to the compiled pass directly: tests/test_offline_passes.py)
        for p in sorted({p for j0, j1 in spans for p in self.pieces(j0, j1)} - self.done):
            a, b = self.starts[p], self.starts[p + 1]
            pieces.append(((self.x_air[a:b], self.result.covariance[a:b], self.dt[a:b], self.result.preset),
                           dict(soft_reset=np.zeros(b - a, bool))))
        return orig_smooth(self, spans)

    mp.setattr(offline_mod, "fit_thermal", fit)
    mp.setattr(offline_mod._PieceSmoother, "smooth_all", smooth)
    # the stage's per-climb form (a _PieceSmoother, one fit_thermal a climb), whose calls are
    # the ones to record; its one-call-a-flight form gives the same bits
    # (tests/test_offline_passes.py::test_the_flights_fits_in_one_call_are_one_call_a_climb_bit_for_bit)
    mp.setattr(offline_mod, "_compiled_kernels", lambda backend: None)
    try:
        for p in sorted(Path(d).glob("*.igc")):
            assert process_bytes(p.name, p.read_bytes(), FlightWorkConfig()).flight["status"] == "ok"
    finally:
        mp.undo()
    assert len(fits) >= 10 and len(pieces) >= 10
    return fits, pieces


def _assert_same_fit(a, b):
    sd = np.sqrt(np.diag(a.covariance))
    assert np.all(np.abs(a.state - b.state) <= 1e-6 * sd), (a.state, b.state)
    rel = np.abs(a.covariance - b.covariance) / np.sqrt(np.outer(np.diag(a.covariance), np.diag(a.covariance)))
    assert rel.max() <= 1e-8
    assert b.sigma_mps == pytest.approx(a.sigma_mps, rel=1e-9)
    assert b.n_effective == pytest.approx(a.n_effective, rel=1e-9)
    for flag in ("converged", "strength_at_bound", "radius_at_bound", "strength_determined", "radius_determined"):
        assert getattr(a, flag) == getattr(b, flag), flag


@pytest.mark.parametrize("model", ["wharington", "gedeon"])
def test_compiled_fit_equals_the_numpy_iteration_on_the_archive_climbs(recorded, model):
    fits, _ = recorded
    for a, k in fits:
        k = dict(k, model=model)
        _assert_same_fit(fit_mod.fit_thermal(*a, **k, backend="numpy"), fit_mod.fit_thermal(*a, **k, backend="compiled"))


def test_auto_fit_is_the_compiled_one_and_an_unknown_model_falls_back(recorded):
    fits, _ = recorded
    a, k = fits[0]
    auto = fit_mod.fit_thermal(*a, **k)
    comp = fit_mod.fit_thermal(*a, **k, backend="compiled")
    assert np.array_equal(auto.state, comp.state)
    from thermaltrack.models.filter_models import FILTER_MODELS, FilterModel

    w = FILTER_MODELS["wharington"]
    own = FilterModel("mine", w.from_d2, w.jacobian_fn, "a copy under another name")
    _assert_same_fit(fit_mod.fit_thermal(*a, **dict(k, model="wharington"), backend="numpy"),
                     fit_mod.fit_thermal(*a, **dict(k, model=own)))
    with pytest.raises(ValueError, match="no compiled fit"):
        fit_mod.fit_thermal(*a, **dict(k, model=own), backend="compiled")


def _assert_same_smooth(a, b):
    sd = np.sqrt(np.einsum("kii->ki", a.covariance))
    assert np.nanmax(np.abs(a.state - b.state) / sd) <= 1e-8
    scale = np.sqrt(np.einsum("ki,kj->kij", sd**2, sd**2))
    assert np.nanmax(np.abs(a.covariance - b.covariance) / scale) <= 1e-8
    assert np.allclose(a.gain, b.gain, rtol=1e-7, atol=1e-9)


def test_compiled_smoother_equals_the_unscented_form_on_the_archive_pieces(recorded):
    _, pieces = recorded
    for a, k in pieces:
        _assert_same_smooth(smoother_mod.urts_smooth(*a, **k, backend="numpy"), smoother_mod.urts_smooth(*a, **k))


def test_compiled_smoother_with_wind_skips_and_resets():
    rng = np.random.default_rng(7)
    T = 300
    m = np.column_stack([rng.uniform(0.5, 3, T), rng.uniform(50, 200, T), rng.normal(0, 100, T), rng.normal(0, 100, T)])
    L = rng.normal(0, 1, (T, 4, 4)) * np.array([0.3, 20.0, 30.0, 30.0])[:, None]
    P = L @ np.swapaxes(L, -1, -2) + np.diag([0.01, 1.0, 1.0, 1.0])
    P[:, 0, 1] += 1e-9       # not exactly symmetric, as a filter's covariance after rounding
    dt = rng.uniform(0.5, 4.0, T)
    skipped = rng.random(T) < 0.1
    reset = rng.random(T) < 0.02
    we, wn = rng.normal(3, 1, T), rng.normal(-2, 1, T)
    kw = dict(soft_reset=reset, skipped=skipped, wind_east_mps=we, wind_north_mps=wn)
    ref = smoother_mod.urts_smooth(m, P, dt, FLIGHT_CODE, backend="numpy", **kw)
    fast = smoother_mod.urts_smooth(m, P, dt, FLIGHT_CODE, **kw)
    _assert_same_smooth(ref, fast)
    # the step before a reset is its piece's last: unchanged by the smoother
    k = np.flatnonzero(reset[1:])[0]
    assert np.array_equal(fast.state[k], m[k])
