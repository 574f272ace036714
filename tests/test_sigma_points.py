"""Scaled sigma points, weights (eq. 3.8-3.14) and the unscented transform."""
import numpy as np
import pytest

from thermaltrack.estimation import MerweScaledSigmaPoints, matrix_sqrt, unscented_transform


def random_spd(rng, n, batch=()):
    A = rng.normal(size=batch + (n, n))
    return A @ np.swapaxes(A, -1, -2) + n * np.eye(n)


@pytest.mark.parametrize("alpha,beta,kappa", [(1e-3, 2.0, 0.0), (0.5, 2.0, 1.0), (1.0, 0.0, 3.0)])
def test_weights_sum_to_one(alpha, beta, kappa):
    pts = MerweScaledSigmaPoints(4, alpha, beta, kappa)
    assert pts.Wm.sum() == pytest.approx(1.0, abs=1e-9)
    assert pts.Wc.sum() == pytest.approx(1.0 + 1.0 - alpha**2 + beta, abs=1e-9)
    lam = alpha**2 * (4 + kappa) - 4
    assert pts.lambda_ == pytest.approx(lam)
    assert pts.gamma == pytest.approx(np.sqrt(4 + lam))
    np.testing.assert_allclose(pts.Wm[1:], 1.0 / (2 * (4 + lam)))


def test_weights_and_points_match_filterpy():
    filterpy = pytest.importorskip("filterpy.kalman")
    rng = np.random.default_rng(0)
    P = random_spd(rng, 4)
    x = rng.normal(size=4)
    ours = MerweScaledSigmaPoints(4, 1e-3, 2.0, 0.0)
    theirs = filterpy.MerweScaledSigmaPoints(4, alpha=1e-3, beta=2.0, kappa=0.0)
    np.testing.assert_allclose(ours.Wm, theirs.Wm, rtol=1e-12)
    np.testing.assert_allclose(ours.Wc, theirs.Wc, rtol=1e-12)
    np.testing.assert_allclose(ours.sigma_points(x, P), theirs.sigma_points(x, P), rtol=1e-12, atol=1e-12)


def test_unscented_transform_of_linear_function_is_exact():
    rng = np.random.default_rng(2)
    pts = MerweScaledSigmaPoints(4, 1e-3, 2.0, 0.0)
    batch = (3, 2)
    x = rng.normal(size=batch + (4,)) * 100
    P = random_spd(rng, 4, batch)
    A = rng.normal(size=(3, 4))
    b = rng.normal(size=3)
    Y = pts.sigma_points(x, P) @ A.T + b
    mean, cov = unscented_transform(Y, pts.Wm, pts.Wc)
    np.testing.assert_allclose(mean, x @ A.T + b, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(cov, A @ P @ A.T, rtol=1e-9, atol=1e-9)


def test_sigma_points_recover_mean_and_covariance():
    rng = np.random.default_rng(3)
    pts = MerweScaledSigmaPoints(4, 1e-3, 2.0, 0.0)
    x = np.array([3.0, 100.0, 520.0, 480.0])
    P = np.diag([1.0, 100.0, 1000.0, 1000.0]) + 0.1
    mean, cov = unscented_transform(pts.sigma_points(x, P), pts.Wm, pts.Wc)
    np.testing.assert_allclose(mean, x, rtol=1e-13)
    # forming x + gamma S_i rounds each offset (~0.06 m here) at the scale of x (~500 m),
    # eps * 500 / 0.06 ~ 1e-12 relative: the covariance comes back to ~1e-12 of its scale
    np.testing.assert_allclose(cov, P, rtol=0, atol=1e-11 * np.abs(P).max())


def test_matrix_sqrt_factors_and_fallback():
    rng = np.random.default_rng(4)
    P = random_spd(rng, 4, (5,))
    for method in ("cholesky", "symmetric"):
        S = matrix_sqrt(P, method)
        np.testing.assert_allclose(S @ np.swapaxes(S, -1, -2), P, rtol=1e-12, atol=1e-12)
    # symmetric root is symmetric (MATLAB sqrtm, the thesis's code)
    S = matrix_sqrt(P, "symmetric")
    np.testing.assert_allclose(S, np.swapaxes(S, -1, -2), atol=1e-12)
    # an indefinite member of the batch: no LinAlgError, factor of the clipped matrix
    bad = P.copy()
    bad[2] = np.diag([1.0, -1e-9, 2.0, 3.0])
    S = matrix_sqrt(bad)
    assert np.all(np.isfinite(S))
    np.testing.assert_allclose((S @ np.swapaxes(S, -1, -2))[2], np.diag([1.0, 0.0, 2.0, 3.0]), atol=1e-12)
    np.testing.assert_allclose((S @ np.swapaxes(S, -1, -2))[0], P[0], rtol=1e-12)


def test_matrix_sqrt_falls_back_per_matrix():
    """One indefinite member of a batch gets the eigen factor; the others keep Cholesky exactly."""
    rng = np.random.default_rng(5)
    P = random_spd(rng, 4, (3, 7))
    bad = np.diag([1.0, -0.5, 2.0, 3.0])  # eigenvalue -0.5: LAPACK's Cholesky fails on it
    P[1, 4] = bad
    S = matrix_sqrt(P)
    sym = 0.5 * (P + np.swapaxes(P, -1, -2))
    for i in range(3):
        for j in range(7):
            if (i, j) == (1, 4):
                continue
            np.testing.assert_array_equal(S[i, j], np.linalg.cholesky(sym[i, j]))  # bit for bit
    # the failing member: the factor of the matrix with its negative eigenvalue clipped
    np.testing.assert_allclose(S[1, 4] @ S[1, 4].T, np.diag([1.0, 0.0, 2.0, 3.0]), atol=1e-15)
    # several failures, including the first and last member
    P[0, 0] = bad
    P[2, 6] = np.diag([np.nan, 1.0, 1.0, 1.0])
    S = matrix_sqrt(P)
    np.testing.assert_array_equal(S[0, 1], np.linalg.cholesky(sym[0, 1]))
    np.testing.assert_allclose(S[0, 0] @ S[0, 0].T, np.diag([1.0, 0.0, 2.0, 3.0]), atol=1e-15)
    assert np.all(np.isfinite(S[:2]))


def test_bad_configuration_refused():
    from thermaltrack.errors import ConfigurationError

    with pytest.raises(ConfigurationError):
        MerweScaledSigmaPoints(4, alpha=0.0)
    with pytest.raises(ConfigurationError):
        MerweScaledSigmaPoints(0)
    with pytest.raises(ValueError, match="expected x"):
        MerweScaledSigmaPoints(4).sigma_points(np.zeros(3), np.eye(3))
