"""The EKF comparator: a linear-Gaussian check of the update, convergence, rules, bad input."""
import numpy as np
import pytest

from thermaltrack import ThermalUKF, presets
from thermaltrack.estimation.ekf import ThermalEKF
from thermaltrack.models import wharington
from thermaltrack.sim.paths import circling, straight_line_path


def samples(path, seed=0):
    e, n = path.east_m, path.north_m
    z = wharington(e - 500.0, n - 500.0, 3.0, 150.0) + np.random.default_rng(seed).normal(0.0, 0.1, e.size)
    return e, n, z


def test_one_update_is_the_kalman_update_with_the_analytic_jacobian():
    """From a known prior, one step equals K = P H^T / (H P H^T + Rn) done by hand,
    with H from central finite differences of the model (an independent oracle)."""
    p = presets.TABLE_4_1
    f = ThermalEKF(p)
    x0 = np.array([2.5, 120.0, 480.0, 530.0])
    f.reset(0.0, 0.0)
    f._x[:] = x0
    e, n, z = 560.0, 470.0, 2.2
    f.update(e, n, z, 0.05)
    P = p.initial_covariance_matrix + p.process_noise_matrix(0.05)
    h = lambda s: wharington(e - s[2], n - s[3], s[0], s[1])  # noqa: E731
    H = np.array([(h(x0 + d) - h(x0 - d)) / (2 * d[i]) for i, d in enumerate(np.diag([1e-5, 1e-3, 1e-3, 1e-3]))])
    S = H @ P @ H + p.measurement_noise
    K = P @ H / S
    np.testing.assert_allclose(f.state, x0 + K * (z - h(x0)), rtol=1e-6)
    np.testing.assert_allclose(f.covariance, P - np.outer(K, K) * S, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_converges_on_the_circling_path(seed):
    e, n, z = samples(circling(), seed)
    f = ThermalEKF(presets.TABLE_4_1)
    f.reset(e[0], n[0])
    hist = f.run(e, n, z, 0.05)
    start = np.hypot(e[0] - 500.0, n[0] - 500.0)
    final = np.hypot(hist.state[-1, 2] - 500.0, hist.state[-1, 3] - 500.0)
    assert start > 150.0
    # the thesis's UKF ends within 1.8 m on its circling path (Table 4.2); an EKF on these
    # samples lands within a few metres. W and R are less well pinned: samples at nearly
    # one distance from the centre constrain W exp(-r^2/R^2), a ridge in (W, R); both the
    # UKF and the EKF end near W 3.7-3.9 m/s, R 134 m here, so 30 % / 20 % bounds
    assert final < 10.0
    assert abs(hist.state[-1, 0] - 3.0) < 0.9 and abs(hist.state[-1, 1] - 150.0) < 30.0
    assert np.all(np.linalg.eigvalsh(hist.covariance[-1]) > 0)


def test_agrees_with_the_ukf_once_converged():
    e, n, z = samples(circling(), 4)
    out = []
    for F in (ThermalEKF, ThermalUKF):
        f = F(presets.TABLE_4_1)
        f.reset(e[0], n[0])
        out.append(f.run(e, n, z, 0.05).state[-1])
    assert np.hypot(*(out[0][2:] - out[1][2:])) < 5.0


def test_batch_equals_single_filters_and_straight_line_does_not_claim_cross_track():
    e, n, z = samples(straight_line_path(), 0)
    zz = np.stack([z, z + 0.05], axis=1)
    fb = ThermalEKF(presets.TABLE_4_1, batch=2)
    fb.reset(e[0], n[0])
    hb = fb.run(e, n, zz, 0.05)
    for i in range(2):
        fs = ThermalEKF(presets.TABLE_4_1)
        fs.reset(e[0], n[0])
        np.testing.assert_allclose(hb.state[:, i], fs.run(e, n, zz[:, i], 0.05).state, rtol=1e-12, atol=1e-9)
    # cross-track (north) variance is not driven down on a straight line (section 4.1)
    assert hb.covariance[-1, 0, 3, 3] > hb.covariance[-1, 0, 2, 2]


def test_reset_clamps_nan_and_bad_dt():
    p = presets.TABLE_4_4_WHARINGTON
    f = ThermalEKF(p)
    f.reset(500.0, 500.0)
    info = f.step(500.0 + 301.0 + 3 * 100.0, 500.0, 0.1, 0.05)  # beyond max(3 R, 300)
    assert info.soft_reset and f.n_soft_resets[0] == 1
    for _ in range(200):
        f.update(f.state[2] + 10.0, f.state[3], -3.0, 0.05)
    assert p.strength_clamp_mps[0] <= f.state[0] <= p.strength_clamp_mps[1]
    before = f.state.copy()
    assert f.step(np.nan, 0.0, 1.0, 0.05).skipped
    np.testing.assert_array_equal(f.state, before)
    assert f.n_skipped[0] == 1
    with pytest.raises(ValueError, match="dt_s"):
        f.update(1.0, 1.0, 1.0, 0.0)
