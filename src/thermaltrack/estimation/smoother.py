"""The unscented Rauch-Tung-Striebel smoother over a thermal filter's history.

A recorded flight is known from start to end, so the estimate at a step can use the
samples after it too. Särkkä's unscented RTS smoother (S. Särkkä, "Unscented
Rauch-Tung-Striebel Smoother", IEEE Trans. Automatic Control 53(3), 845-849, 2008,
eq. 12-15) runs backwards over the filtered means ``m_k`` and covariances ``P_k``:

* sigma points ``X_k`` of ``(m_k, P_k)`` through the dynamics ``f`` of the step into
  ``k + 1``: ``m-_{k+1} = sum Wm f(X)``, ``P-_{k+1} = sum Wc (f(X) - m-)(f(X) - m-)^T + Q_{k+1}``,
  the cross-covariance ``C_{k+1} = sum Wc (X - m_k)(f(X) - m-)^T``;
* the gain ``G_k = C_{k+1} (P-_{k+1})^-1``;
* ``ms_k = m_k + G_k (ms_{k+1} - m-_{k+1})``,
  ``Ps_k = P_k + G_k (Ps_{k+1} - P-_{k+1}) G_k^T``, from ``ms_T = m_T``, ``Ps_T = P_T``.

The thermal filter's dynamics are the zero dynamics of eq. 3.30 plus the air mass's
drift (the estimator contract: ``centre += wind * dt`` in the predict), with the
process noise ``Rv`` of eq. 3.31/3.32 (the preset's, dt-scaled). That ``f`` is linear, so
the unscented transform is exact and the smoother equals the linear RTS smoother; it is
written in the unscented form so a non-linear ``f`` (a drift that depends on the state)
can be passed.

What does not link two steps: a soft reset (the filter restarted from the preset's
prior at the aircraft: the steps before carry no information into the new estimate, and
the smoother runs each piece between resets on its own), and a skipped sample (no
predict, no update: the state is carried over, ``G = I``).

The history's means are the *reported* states (W and R clamped when the preset clamps
the output only, Appendix A.1); the centre components are the filter's own. Smoothed
W and R inherit that approximation; the per-climb fit (:mod:`.thermal_fit`) estimates
them from the samples.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..presets import ThermalFilterPreset
from .sigma_points import MerweScaledSigmaPoints

__all__ = ["SmoothedHistory", "urts_smooth", "drift_dynamics", "chain_breaks"]


@dataclass(frozen=True)
class SmoothedHistory:
    """Smoothed means ``[T, 4]`` and covariances ``[T, 4, 4]`` (W, R, east, north)."""

    state: NDArray
    covariance: NDArray
    gain: NDArray  #: the smoother gains G_k ``[T, 4, 4]`` (zero at the last step of a piece)


def drift_dynamics(drift_east_m: ArrayLike, drift_north_m: ArrayLike) -> Callable[[NDArray, int], NDArray]:
    """The predict of the estimator contract: centre += the air mass's displacement of the step.

    ``drift_*_m[k]`` is ``wind * dt`` of the step *into* ``k`` [m]; returns ``f(X, k)``
    that moves sigma points ``X [K, S, 4]`` of steps ``k - 1`` to steps ``k`` (``k`` an
    integer array ``[K]``).
    """
    de = np.asarray(drift_east_m, float)
    dn = np.asarray(drift_north_m, float)

    def f(X: NDArray, k: NDArray) -> NDArray:
        Y = np.array(X, dtype=float, copy=True)
        Y[..., 2] += de[k][:, None]
        Y[..., 3] += dn[k][:, None]
        return Y

    return f


def chain_breaks(soft_reset: ArrayLike) -> NDArray:
    """``[T]`` bool: step ``k`` starts a new piece (the first step, and every soft reset)."""
    r = np.asarray(soft_reset, bool).copy()
    if r.size:
        r[0] = True
    return r


def _compiled_drift_pass(m, P, dt, preset, we, wn, brk, skip, ms, Ps, G) -> bool:
    """The backward pass for the drift's linear dynamics, compiled (the transform's exact
    moments, :func:`.offline_kernels.rts_backward`), into ``ms, Ps, G``; False without numba."""
    from .kernel_aot import offline_kernels

    ok = offline_kernels()  # built ahead of time when it is (no numba start), else the JIT's
    if not ok.NUMBA_AVAILABLE:
        return False
    q = np.asarray(preset.process_noise, float) * np.asarray(preset.noise_scale(dt), float)[:, None]
    drift = np.column_stack([we * dt, wn * dt])
    ok.rts_backward(m, P, np.ascontiguousarray(q), drift, np.ascontiguousarray(~brk[1:]), skip, ms, Ps, G)
    return True


def urts_smooth(state: ArrayLike, covariance: ArrayLike, dt_s: ArrayLike, preset: ThermalFilterPreset, *,
                soft_reset: ArrayLike | None = None, skipped: ArrayLike | None = None,
                wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0,
                dynamics: Callable[[NDArray, int], NDArray] | None = None,
                points: MerweScaledSigmaPoints | None = None, backend: str = "auto") -> SmoothedHistory:
    """Unscented RTS smoother (Särkkä 2008, eq. 12-15) over one filter's history.

    Parameters
    ----------
    state, covariance : the filtered means ``[T, 4]`` and covariances ``[T, 4, 4]``
        after each step (:class:`~thermaltrack.estimation.thermal_ukf.FilterHistory`)
    dt_s : ``[T]`` the step lengths the filter was run with [s]
    preset : the filter's preset (process noise and its dt scaling, eq. 3.31/3.32)
    soft_reset, skipped : ``[T]`` the history's flags (module docstring)
    wind_east_mps, wind_north_mps : the air mass's drift per step [m/s] (scalar or ``[T]``),
        the same wind the filter was stepped with (the estimator contract); 0 for a
        filter run in the frame that drifts with the air
    dynamics : ``f(X, k)`` instead of the drift (sigma points ``[K, S, 4]`` of steps
        ``k - 1`` to steps ``k``, ``k`` an index array ``[K]``)
    points : sigma points (default: scaled, alpha = 1, beta = 2, kappa = 0; the
        transform is exact for the linear drift whatever the choice)
    backend : ``"auto"``: for the drift dynamics (``dynamics`` and ``points`` not given)
        the compiled backward pass of :func:`.offline_kernels.rts_backward`, which uses the
        transform's exact result (``m- = m + d``, ``P- = sym(P) + Q``, ``C = sym(P)``;
        equal to the unscented form within rounding, tested) when numba is there;
        ``"numpy"``: the unscented form below, always
    """
    m = np.asarray(state, float)
    P = np.asarray(covariance, float)
    T = m.shape[0]
    if m.shape != (T, 4) or P.shape != (T, 4, 4):
        raise ValueError(f"expected state [T, 4] and covariance [T, 4, 4], got {m.shape} and {P.shape}")
    dt = np.broadcast_to(np.asarray(dt_s, float), (T,))
    brk = chain_breaks(np.zeros(T, bool) if soft_reset is None else soft_reset)
    skip = np.zeros(T, bool) if skipped is None else np.asarray(skipped, bool)
    we = np.broadcast_to(np.nan_to_num(np.asarray(wind_east_mps, float)), (T,))
    wn = np.broadcast_to(np.nan_to_num(np.asarray(wind_north_mps, float)), (T,))
    drift_given = dynamics is None
    if dynamics is None:
        dynamics = drift_dynamics(we * dt, wn * dt)
    pts = points or MerweScaledSigmaPoints(4, alpha=1.0, beta=2.0, kappa=0.0)
    Wm, Wc = pts.Wm, pts.Wc
    if backend not in ("auto", "numpy"):
        raise ValueError(f"backend must be auto or numpy, got {backend!r}")
    ms = m.copy()
    Ps = P.copy()
    G = np.zeros((T, 4, 4))
    if T < 2:
        return SmoothedHistory(ms, Ps, G)
    if backend == "auto" and drift_given and points is None and _compiled_drift_pass(m, P, dt, preset, we, wn, brk,
                                                                                        skip, ms, Ps, G):
        return SmoothedHistory(ms, Ps, G)
    Q = preset.process_noise_matrix(dt)                      # [T, 4, 4], eq. 3.31/3.32
    # the unscented quantities of every step at once (eq. 12-13); only the backward pass
    # itself (eq. 14-15) is a loop, of small matrix products
    X = pts.sigma_points(m[:-1], P[:-1])                     # [T-1, S, 4], steps 0..T-2
    Y = dynamics(X, np.arange(1, T))                         # to steps 1..T-1
    mp = np.einsum("s,ksi->ki", Wm, Y)                       # m-_{k+1}
    dY = Y - mp[:, None, :]
    dX = X - m[:-1, None, :]
    Pp = np.einsum("s,ksi,ksj->kij", Wc, dY, dY) + Q[1:]    # P-_{k+1}
    C = np.einsum("s,ksi,ksj->kij", Wc, dX, dY)              # C_{k+1}
    Gall = np.swapaxes(np.linalg.solve(np.swapaxes(Pp, -1, -2), np.swapaxes(C, -1, -2)), -1, -2)
    link = ~brk[1:]
    for k in range(T - 2, -1, -1):
        if not link[k]:
            continue                                          # a reset at k+1: the piece ends at k
        if skip[k + 1]:
            G[k] = np.eye(4)                                  # nothing happened at k+1
            ms[k], Ps[k] = ms[k + 1], Ps[k + 1]
            continue
        Gk = Gall[k]
        G[k] = Gk
        ms[k] = m[k] + Gk @ (ms[k + 1] - mp[k])
        Pk = P[k] + Gk @ (Ps[k + 1] - Pp[k]) @ Gk.T
        Ps[k] = 0.5 * (Pk + Pk.T)
    return SmoothedHistory(ms, Ps, G)
