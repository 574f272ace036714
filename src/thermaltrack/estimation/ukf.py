"""A generic additive-noise Unscented Kalman Filter over batches (thesis eq. 3.15-3.28).

Free functions, no hidden state: ``ukf_predict`` and ``ukf_update`` take the mean and
covariance and return new ones, and :class:`UnscentedKalmanFilter` is a thin holder of
``x`` and ``P`` for streaming use. Leading dimensions of ``x [..., n]`` and
``P [..., n, n]`` are independent filters.

Numerics. With alpha = 0.001 the textbook weights are about -1e6 (centre) and +1.25e5
(others), and the weighted sums cancel, losing about six digits. Since the mean weights
sum to one, every sum here is written in differences from the central sigma point,
D_j = Y_j - Y_0, and the large central weights drop out exactly:

    mean = Y_0 + sum_{j>=1} Wm_j D_j
    cov  = sum_{j>=1} Wc_j D_j D_j^T - delta g^T - g delta^T + (sum_j Wc_j) delta delta^T

with delta = mean - Y_0 and g = sum_{j>=1} Wc_j D_j. For the scaled points (equal
non-central weights w) this is w sum D D^T + (beta - alpha^2) delta delta^T; for a scalar
measurement it is the closed form of ARCHITECTURE.md. Algebraically it is the
textbook transform (eq. 3.11-3.13); numerically it keeps full precision.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .sigma_points import MerweScaledSigmaPoints, SigmaPointScheme

__all__ = [
    "unscented_transform",
    "cross_covariance",
    "ukf_predict",
    "ukf_update",
    "UKFUpdate",
    "UnscentedKalmanFilter",
]


def _outer_sum(W: NDArray, A: NDArray, B: NDArray) -> NDArray:
    """sum_j W_j A_j B_j^T over the sigma axis (-2): ``[..., S, a]``, ``[..., S, b]`` -> ``[..., a, b]``."""
    return np.einsum("j,...ja,...jb->...ab", W, A, B)


def unscented_transform(
    Y: NDArray, Wm: NDArray, Wc: NDArray, noise_cov: ArrayLike | None = None
) -> tuple[NDArray, NDArray]:
    """Mean and covariance of transformed sigma points ``Y [..., S, m]`` (eq. 3.11-3.12).

    Computed in differences from the first (central) point, see the module docstring.
    ``noise_cov`` (``[..., m, m]``) is added to the covariance (additive noise, eq. 3.19).
    """
    Y = np.asarray(Y, dtype=float)
    D = Y[..., 1:, :] - Y[..., :1, :]
    wm, wc = Wm[1:], Wc[1:]
    delta = np.einsum("j,...jm->...m", wm, D)
    g = np.einsum("j,...jm->...m", wc, D)
    c = float(np.sum(Wc))
    cov = (
        _outer_sum(wc, D, D)
        - delta[..., :, None] * g[..., None, :]
        - g[..., :, None] * delta[..., None, :]
        + c * delta[..., :, None] * delta[..., None, :]
    )
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    if noise_cov is not None:
        cov = cov + noise_cov
    return Y[..., 0, :] + delta, cov


def cross_covariance(X: NDArray, Z: NDArray, Wm: NDArray, Wc: NDArray) -> NDArray:
    """Cross-covariance sum_j Wc_j (X_j - x_mean)(Z_j - z_mean)^T (eq. 3.25), in differences."""
    E = X[..., 1:, :] - X[..., :1, :]
    D = Z[..., 1:, :] - Z[..., :1, :]
    wm, wc = Wm[1:], Wc[1:]
    eps = np.einsum("j,...jn->...n", wm, E)
    delta = np.einsum("j,...jm->...m", wm, D)
    gx = np.einsum("j,...jn->...n", wc, E)
    gz = np.einsum("j,...jm->...m", wc, D)
    c = float(np.sum(Wc))
    return (
        _outer_sum(wc, E, D)
        - eps[..., :, None] * gz[..., None, :]
        - gx[..., :, None] * delta[..., None, :]
        + c * eps[..., :, None] * delta[..., None, :]
    )


def ukf_predict(
    x: NDArray,
    P: NDArray,
    Q: ArrayLike,
    points: SigmaPointScheme,
    fx: Callable[..., NDArray] | None = None,
    *fx_args: Any,
) -> tuple[NDArray, NDArray]:
    """Prediction step (eq. 3.15-3.19): x- = E[f(x)], P- = Cov[f(x)] + Q.

    ``fx(sigmas [..., S, n], *fx_args) -> [..., S, n]``. With ``fx=None`` the dynamics are
    the identity (the thermal filter's zero dynamics, eq. 3.30-3.31): x- = x, P- = P + Q,
    exactly and without sigma points.
    """
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    if fx is None:
        P = P + Q
        return x.copy(), 0.5 * (P + np.swapaxes(P, -1, -2))
    Y = fx(points.sigma_points(x, P), *fx_args)
    return unscented_transform(Y, points.Wm, points.Wc, Q)


@dataclass(frozen=True)
class UKFUpdate:
    """Result of a measurement update (eq. 3.20-3.28)."""

    x: NDArray  #: posterior mean ``[..., n]``
    P: NDArray  #: posterior covariance ``[..., n, n]``
    z_pred: NDArray  #: predicted measurement ``[..., m]``
    S: NDArray  #: innovation covariance ``[..., m, m]``
    K: NDArray  #: gain ``[..., n, m]``
    innovation: NDArray  #: z - z_pred ``[..., m]``


def ukf_update(
    x: NDArray,
    P: NDArray,
    z: ArrayLike,
    R: ArrayLike,
    points: SigmaPointScheme,
    hx: Callable[..., NDArray],
    *hx_args: Any,
) -> UKFUpdate:
    """Measurement update (eq. 3.20-3.28) with sigma points redrawn about (x-, P-).

    ``hx(sigmas [..., S, n], *hx_args) -> [..., S, m]``; per-step context such as the
    aircraft's position goes in ``hx_args`` and must broadcast against the sigma axis.
    Redrawing the points after the prediction is what the thesis (eq. 3.20) and its code
    do, so the process noise shapes the measurement sigma points.
    """
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    z = np.asarray(z, dtype=float)
    X = points.sigma_points(x, P)
    Z = hx(X, *hx_args)
    z_pred, S = unscented_transform(Z, points.Wm, points.Wc, R)
    Pxz = cross_covariance(X, Z, points.Wm, points.Wc)
    m = S.shape[-1]
    if m == 1:
        K = Pxz / S[..., 0:1, 0:1].reshape(S.shape[:-2] + (1, 1))
    else:
        # K = Pxz S^-1, solved rather than inverted: S K^T = Pxz^T
        K = np.swapaxes(np.linalg.solve(S, np.swapaxes(Pxz, -1, -2)), -1, -2)
    innovation = z - z_pred
    x_new = x + np.einsum("...nm,...m->...n", K, innovation)
    P_new = P - K @ S @ np.swapaxes(K, -1, -2)
    P_new = 0.5 * (P_new + np.swapaxes(P_new, -1, -2))
    return UKFUpdate(x_new, P_new, z_pred, S, K, innovation)


class UnscentedKalmanFilter:
    """A streaming holder of ``x`` and ``P`` around :func:`ukf_predict` / :func:`ukf_update`.

    Parameters
    ----------
    x0 : initial mean ``[..., n]`` (leading dimensions are independent filters)
    P0 : initial covariance ``[..., n, n]``
    Q : additive process noise covariance ``[..., n, n]``
    R : additive measurement noise covariance ``[..., m, m]``
    hx : measurement function ``hx(sigmas [..., S, n], *args) -> [..., S, m]``
    fx : process function ``fx(sigmas, *args)``, or ``None`` for identity dynamics
    points : a :class:`SigmaPointScheme`; default scaled points with the thesis's
        alpha = 0.001, beta = 2, kappa = 0
    """

    def __init__(
        self,
        x0: ArrayLike,
        P0: ArrayLike,
        Q: ArrayLike,
        R: ArrayLike,
        hx: Callable[..., NDArray],
        fx: Callable[..., NDArray] | None = None,
        points: SigmaPointScheme | None = None,
    ) -> None:
        self.x = np.array(x0, dtype=float)
        self.P = np.array(P0, dtype=float)
        self.Q = np.asarray(Q, dtype=float)
        self.R = np.asarray(R, dtype=float)
        self.hx = hx
        self.fx = fx
        self.points = points if points is not None else MerweScaledSigmaPoints(self.x.shape[-1])

    def predict(self, *fx_args: Any) -> None:
        self.x, self.P = ukf_predict(self.x, self.P, self.Q, self.points, self.fx, *fx_args)

    def update(self, z: ArrayLike, *hx_args: Any) -> UKFUpdate:
        result = ukf_update(self.x, self.P, z, self.R, self.points, self.hx, *hx_args)
        self.x, self.P = result.x, result.P
        return result
