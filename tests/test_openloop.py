"""Open-loop experiment (thesis section 4.1) with TABLE_4_1: who converges and who cannot.

Thresholds, and where they come from
------------------------------------
"Converged" (circling, small and large sinusoid) is judged on a Monte-Carlo of 100
noise seeds, by two physical yardsticks, never by what the code printed:

* the median final position error is below a tenth of the initial error (Table 4.2's
  own ratios are 14/357 = 0.04, 2/167 = 0.012 and 1.8/173 = 0.01: an order of
  magnitude at least);
* the 90th percentile is below R/5, a fifth of the true thermal radius (30 m; 15 m for
  the small sinusoid): inside the core, where the updraft is above 96 % of its peak,
  i.e. a controller orbiting there would be in the thermal. Asking the 90th percentile
  (not only the median) catches a filter that loses the thermal in a fraction of runs.

Measured with seeds 0-99 (and checked with 1000-1099 and 5000-5099): median / p90 of
12 / 15 m (large), 3 / 6 m (small), 6 / 7.5 m (circling), against 35.7 / 30, 16.7 / 15
and 17.3 / 30 m here.

The straight line at y = 450 m cannot see across track (Figure 4.3d): the measurement
is mirror-symmetric about the flight line and the filter starts on it, so the north
estimate never moves and P_yy grows by exactly the process noise, 2 m^2 per sample:
1000 + 600 x 2 = 2200 m^2 at the end. Along track it learns: P_xx ends below its
initial 1000 m^2 despite the 1200 m^2 of process noise added, its minimum is under half
of the initial value, and the along-track error falls below a tenth of its initial 400 m.
"""
import numpy as np
import pytest

from thermaltrack import presets
from thermaltrack.errors import ConfigurationError
from thermaltrack.sim.openloop import (
    NOISE_SIGMA_MPS,
    THESIS_TABLE_4_2,
    TRUE_STRENGTH_MPS,
    run_openloop,
)

N_SEEDS = 100


@pytest.fixture(scope="module")
def results():
    names = ("large_sinusoid", "small_sinusoid", "circling", "straight_line")
    return {n: run_openloop(n, preset=presets.TABLE_4_1, n_seeds=N_SEEDS, seed=0) for n in names}


@pytest.mark.parametrize("name", ["large_sinusoid", "small_sinusoid", "circling"])
def test_turning_paths_converge(results, name):
    r = results[name]
    err = r.final_position_error_m
    assert r.initial_position_error_m == pytest.approx(THESIS_TABLE_4_2[name]["initial_position_error_m"], abs=0.5)
    assert np.median(err) < 0.1 * r.initial_position_error_m
    assert np.percentile(err, 90) < r.truth.radius_m / 5.0


@pytest.mark.parametrize("name", ["large_sinusoid", "small_sinusoid", "circling"])
def test_turning_paths_shrink_the_position_covariance(results, name):
    # Information in both horizontal directions, unlike the straight line: both centre
    # variances fall below P0 at some point, and end below half of what they would be
    # with no information at all (P0 + T q, the straight line's cross-track value).
    r = results[name]
    uninformed = 1000.0 + r.n_samples * presets.TABLE_4_1.process_noise[2]
    for i in (2, 3):
        d = r.cov_diag[..., i]
        assert np.all(d.min(axis=0) < 1000.0)
        assert np.all(d[-1] < 0.5 * uninformed)


def test_straight_line_cannot_see_across_track(results):
    r = results["straight_line"]
    T = r.n_samples
    north = r.state[..., 3]
    assert np.allclose(north, 450.0, rtol=0, atol=1e-9)  # never moves off the flight line
    assert np.all(r.final_position_error_m >= 50.0 - 1e-9)  # hence at least the 50 m offset
    p_yy = r.cov_diag[..., 3]
    q_yy = presets.TABLE_4_1.process_noise[3]
    assert np.allclose(p_yy[-1], 1000.0 + T * q_yy, rtol=1e-9)
    assert np.all(p_yy[-1] > p_yy[T // 2]) and np.all(p_yy[-1] > p_yy.min(axis=0))
    assert np.allclose(np.diff(p_yy, axis=0), q_yy, rtol=1e-6)  # grows by the process noise only


def test_straight_line_converges_along_track(results):
    r = results["straight_line"]
    p_xx = r.cov_diag[..., 2]
    assert np.all(p_xx[-1] < 1000.0)
    assert np.all(p_xx.min(axis=0) < 0.5 * 1000.0)
    along = np.abs(r.state[-1, :, 2] - r.truth.east_m)
    assert np.median(along) < 0.1 * abs(r.path.east_m[0] - r.truth.east_m)


def test_one_seed_is_member_zero_and_batch_equals_single_runs():
    batch = run_openloop("small_sinusoid", n_seeds=4, seed=10)
    single = run_openloop("small_sinusoid", n_seeds=1, seed=12)
    assert list(batch.seeds) == [10, 11, 12, 13]
    np.testing.assert_allclose(single.state[:, 0], batch.state[:, 2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(single.w_meas_mps[:, 0], batch.w_meas_mps[:, 2], rtol=0, atol=0)
    s = batch.summary()
    assert s["seed"] == 10 and s["n_seeds"] == 4
    assert s["one_seed"]["final_position_error_m"] == pytest.approx(batch.final_position_error_m[0])
    assert s["median"]["final_strength_error_mps"] == pytest.approx(np.median(batch.final_strength_error_mps))
    assert s["p90_abs"]["final_radius_error_m"] == pytest.approx(np.percentile(np.abs(batch.final_radius_error_m), 90))


def test_truth_and_noise_are_the_thesis_s(results):
    r = results["large_sinusoid"]
    d2 = (r.path.east_m - 500.0) ** 2 + (r.path.north_m - 500.0) ** 2
    np.testing.assert_allclose(r.w_true_mps, TRUE_STRENGTH_MPS * np.exp(-d2 / 150.0**2), rtol=1e-12)
    noise = r.w_meas_mps - r.w_true_mps[:, None]
    # 60000 samples: the sample std is within 1 % of sigma with overwhelming probability
    assert np.std(noise) == pytest.approx(NOISE_SIGMA_MPS, rel=0.01)
    assert abs(np.mean(noise)) < 5 * NOISE_SIGMA_MPS / np.sqrt(noise.size)
    assert results["small_sinusoid"].truth.radius_m == 75.0
    assert np.all(r.n_soft_resets == 0)  # TABLE_4_1 has no reset distance


def test_filter_starts_at_the_first_sample(results):
    r = results["circling"]
    first = r.state[0, 0]
    # After one update the centre can only have moved by a few metres from the start.
    assert np.hypot(first[2] - r.path.east_m[0], first[3] - r.path.north_m[0]) < 10.0


def test_any_preset_and_the_gedeon_filter_run():
    r = run_openloop("circling", preset="FLIGHT_CODE", model="gedeon", n_seeds=3)
    assert r.preset.name == "FLIGHT_CODE" and r.model == "gedeon"
    assert r.summary()["config"]["filter_model"] == "gedeon"
    assert np.all(np.isfinite(r.state))


def test_bad_configuration_is_refused():
    with pytest.raises(ConfigurationError, match="n_seeds"):
        run_openloop("circling", n_seeds=0)
    with pytest.raises(ConfigurationError, match="preset"):
        run_openloop("circling", preset="TABLE_9_9")
    with pytest.raises(ConfigurationError, match="path"):
        run_openloop("loop-the-loop")
