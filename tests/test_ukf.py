"""The generic additive UKF (eq. 3.15-3.28) against a linear Kalman filter."""
import numpy as np
import pytest

from thermaltrack.estimation import MerweScaledSigmaPoints, UnscentedKalmanFilter, ukf_predict, ukf_update


def kalman_filter(x, P, F, Q, H, R, zs):
    out = []
    for z in zs:
        x = F @ x
        P = F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (z - H @ x)
        P = P - K @ S @ K.T
        out.append((x, P))
    return out


@pytest.mark.parametrize("alpha", [1e-3, 0.3, 1.0])
def test_ukf_equals_kalman_filter_on_linear_gaussian_problem(alpha):
    rng = np.random.default_rng(10)
    n, m, T = 4, 2, 60
    dt = 0.1
    F = np.eye(n) + dt * np.eye(n, k=2)  # constant velocity in 2D
    H = rng.normal(size=(m, n))
    Q = 0.01 * np.eye(n) + 0.001
    R = np.array([[0.2, 0.05], [0.05, 0.3]])
    x_true = np.array([1.0, -2.0, 0.5, 0.3])
    zs = []
    for _ in range(T):
        x_true = F @ x_true + rng.multivariate_normal(np.zeros(n), Q)
        zs.append(H @ x_true + rng.multivariate_normal(np.zeros(m), R))
    x0, P0 = np.zeros(n), 10.0 * np.eye(n)
    ref = kalman_filter(x0, P0, F, Q, H, R, zs)

    pts = MerweScaledSigmaPoints(n, alpha=alpha, beta=2.0, kappa=0.0)
    ukf = UnscentedKalmanFilter(x0, P0, Q, R, hx=lambda X: X @ H.T, fx=lambda X: X @ F.T, points=pts)
    for (xr, Pr), z in zip(ref, zs):
        ukf.predict()
        ukf.update(z)
        np.testing.assert_allclose(ukf.x, xr, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(ukf.P, Pr, rtol=1e-9, atol=1e-9)


def test_ukf_batched_equals_one_by_one():
    rng = np.random.default_rng(11)
    n = 3
    pts = MerweScaledSigmaPoints(n)
    x = rng.normal(size=(5, n))
    P = np.broadcast_to(np.eye(n), (5, n, n)).copy()
    Q = 0.1 * np.eye(n)
    R = np.array([[0.5]])
    hx = lambda X, c: np.sin(X[..., :1] * c[..., None, None]) + X[..., 1:2] ** 2  # noqa: E731
    c = rng.uniform(0.5, 2.0, size=5)
    z = rng.normal(size=(5, 1))
    xb, Pb = ukf_predict(x, P, Q, pts, lambda X: X * 1.01)
    ub = ukf_update(xb, Pb, z, R, pts, hx, c)
    for i in range(5):
        xi, Pi = ukf_predict(x[i], P[i], Q, pts, lambda X: X * 1.01)
        ui = ukf_update(xi, Pi, z[i], R, pts, hx, c[i])
        np.testing.assert_allclose(ub.x[i], ui.x, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(ub.P[i], ui.P, rtol=1e-13, atol=1e-13)


def test_identity_dynamics_predict_is_exact():
    pts = MerweScaledSigmaPoints(4)
    x = np.array([3.0, 100.0, 500.0, 500.0])
    P = np.diag([1.0, 100.0, 1000.0, 1000.0])
    Q = np.diag([0.0025, 0.25, 2.0, 2.0])
    xp, Pp = ukf_predict(x, P, Q, pts, None)
    np.testing.assert_array_equal(xp, x)
    np.testing.assert_array_equal(Pp, P + Q)
