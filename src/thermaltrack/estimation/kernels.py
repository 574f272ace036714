"""Compiled fast paths of the thermal filter (numba), equal to :func:`thermal_step_reference`.

Three entry points, all implementing exactly the reference step (soft-reset test on the
reported state before the update, reset and then predict + update the same sample,
clamps in ``"state"`` or ``"output"`` mode, NaN samples skipped, process noise
``"per_step"``, ``"sqrt_dt"`` or ``"per_second"``, Wharington or Gedeon):

- :func:`stream_update` one filter, one sample, callable from Python with one numba
  dispatch (about a third of a microsecond of call overhead on the benchmark machine);
- :func:`run_filters` a whole flight ``[T]`` or many independent filters ``[T, M]``
  (parallel over filters), writing the per-step history into caller-given arrays;
- :func:`batch_update` one sample for each of ``M`` filters (the streaming batch).

Formulation. The same closed form in sigma-point differences as the generic UKF
(:mod:`thermaltrack.estimation.ukf`): with D_j = h(X_j) - h(X_0) (j = 1..2N) and equal
non-central weights w,

    z_hat = h(X_0) + delta,  delta = w sum_j D_j
    Pz    = w sum_j D_j^2 - 2 delta^2 + c delta^2 + Rn          (c = sum of Wc)
    Pxz   = w sum_j E_j D_j - 2 eps delta + c eps delta        (E_j = X_j - X_0, eps = w sum_j E_j)

written in the same order of operations as the reference so the two agree to rounding.
The 4x4 Cholesky factor is written out by hand; when a predicted covariance is not
numerically positive definite the factor falls back, for that filter, to the clipped
eigendecomposition of :func:`~thermaltrack.estimation.sigma_points.matrix_sqrt`, which
falls back per matrix too.

State layout. A filter is a row of ``WIDTH`` float64 (``new_state``): mean, covariance,
an initialised flag, counters, what the last update did, the reported (clamped) state,
and scratch space, so that one row is all a kernel touches. The preset becomes a
parameter vector (``pack_params``).

Compilation is lazy: this module is imported by :class:`ThermalUKF` on first use, not by
``import thermaltrack``, and the kernels compile on first call (``cache=True`` keeps
the machine code between sessions). Without numba the same functions run as plain
Python (correct, slow); :class:`ThermalUKF` then uses the numpy reference instead
(``NUMBA_UNAVAILABLE_REASON`` says why).
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..models.filter_models import FilterModel, gedeon_from_d2, wharington_from_d2
from ..presets import NOISE_SCALINGS, ThermalFilterPreset
from .sigma_points import MerweScaledSigmaPoints

try:
    import numba as _numba

    NUMBA_AVAILABLE = True
    NUMBA_UNAVAILABLE_REASON = ""
except ImportError as _exc:  # pragma: no cover - exercised only without the extra
    _numba = None
    NUMBA_AVAILABLE = False
    NUMBA_UNAVAILABLE_REASON = (
        f"numba is not installed ({_exc}); install the 'fast' extra (pip install thermaltrack[fast]) "
        "for the compiled kernels. Falling back to the numpy reference."
    )

__all__ = [
    "NUMBA_AVAILABLE",
    "NUMBA_UNAVAILABLE_REASON",
    "WIDTH",
    "supports_model",
    "pack_params",
    "new_state",
    "stream_update",
    "batch_update",
    "run_filters",
    "STATUS_UPDATED",
    "STATUS_RESET",
    "STATUS_SKIPPED",
    "STATUS_BAD_DT",
]

# -- layouts ------------------------------------------------------------------------------
# parameter vector
_Q = 0  # 0..3 process-noise variances [W, R, x, y]
_SCALING = 4  # index into presets.NOISE_SCALINGS: 0 per step, 1 x sqrt(dt), 2 x dt (per second)
_RN = 5  # measurement noise variance
_W0 = 6
_R0 = 7
_P0 = 8  # 8..11 initial covariance diagonal
_WLO, _WHI, _RLO, _RHI = 12, 13, 14, 15  # clamps (+-inf when none)
_CLAMP_STATE = 16  # 1.0: clamp the state itself, 0.0: only what is reported
_HAS_RESET = 17
_RESET_FACTOR = 18
_RESET_MIN = 19
_GAMMA = 20
_WI = 21  # non-central weight 1 / (2 (n + lambda)), equal for mean and covariance
_CSUM = 22  # sum of the covariance weights, as the reference sums them
_MODEL = 23  # 0 Wharington, 1 Gedeon
N_PARAMS = 24

# state row
X0 = 0  # 0..3 mean [W, R, x, y]
P0 = 4  # 4..19 covariance, row-major
INIT = 20  # 1.0 once the filter has been placed at the aircraft
N_UPDATES, N_SKIPPED, N_RESETS = 21, 22, 23
PRED, INNOV, INNOV_VAR, SOFT_RESET, SKIPPED = 24, 25, 26, 27, 28
REP = 29  # 29..32 reported (clamped) state
_PP = 33  # 33..48 scratch: predicted covariance
_L = 49  # 49..64 scratch: its factor
WIDTH = 72

STATUS_UPDATED = 0
STATUS_RESET = 1  # soft reset, then updated
STATUS_SKIPPED = 2  # NaN sample, nothing changed
STATUS_BAD_DT = -1  # dt not finite or <= 0, nothing changed

#: above this many filters a streaming batch update runs in parallel threads
PARALLEL_MIN_FILTERS = 2048


def _jit(*args, **kwargs):
    """``numba.njit(cache=True)`` when numba is there, else the plain Python function."""
    if _numba is None:  # pragma: no cover
        return lambda f: f
    kwargs.setdefault("cache", True)
    return _numba.njit(*args, **kwargs)


def _prange(n):  # pragma: no cover - replaced by numba.prange when compiled
    return range(n)


if _numba is not None:
    _prange = _numba.prange  # noqa: F811


def supports_model(model: FilterModel) -> bool:
    """Whether the kernels implement ``model`` (the two built-in filter models)."""
    return model.from_d2 is wharington_from_d2 or model.from_d2 is gedeon_from_d2


def pack_params(preset: ThermalFilterPreset, model: FilterModel, points: MerweScaledSigmaPoints) -> NDArray:
    """The preset, model and sigma-point weights as the kernels' parameter vector."""
    if not supports_model(model):
        raise ValueError(f"the compiled kernels implement the built-in models only, not {model.name!r}")
    p = np.zeros(N_PARAMS)
    p[_Q : _Q + 4] = preset.process_noise
    p[_SCALING] = float(NOISE_SCALINGS.index(preset.process_noise_scaling))
    p[_RN] = preset.measurement_noise
    p[_W0] = preset.initial_strength_mps
    p[_R0] = preset.initial_radius_m
    p[_P0 : _P0 + 4] = preset.initial_covariance
    p[_WLO], p[_WHI] = preset.strength_clamp_mps if preset.strength_clamp_mps is not None else (-np.inf, np.inf)
    p[_RLO], p[_RHI] = preset.radius_clamp_m if preset.radius_clamp_m is not None else (-np.inf, np.inf)
    p[_CLAMP_STATE] = 1.0 if preset.clamp_mode == "state" else 0.0
    if preset.reset_radius_factor is not None:
        p[_HAS_RESET] = 1.0
        p[_RESET_FACTOR] = preset.reset_radius_factor
        p[_RESET_MIN] = preset.reset_min_distance_m
    p[_GAMMA] = points.gamma
    if not np.all(points.Wm[1:] == points.Wm[1]) or not np.all(points.Wc[1:] == points.Wm[1]):
        raise ValueError("the kernels need equal non-central sigma-point weights")
    p[_WI] = points.Wm[1]
    p[_CSUM] = float(np.sum(points.Wc))
    p[_MODEL] = 0.0 if model.from_d2 is wharington_from_d2 else 1.0
    return p


def new_state(m: int, params: NDArray) -> NDArray:
    """``m`` uninitialised filter rows (mean NaN, covariance P0, counters zero)."""
    s = np.zeros((m, WIDTH))
    s[:, X0 : X0 + 4] = np.nan
    s[:, REP : REP + 4] = np.nan
    for i in range(4):
        s[:, P0 + 5 * i] = params[_P0 + i]
    s[:, PRED : PRED + 3] = np.nan
    return s


# -- the step -----------------------------------------------------------------------------
@_jit(inline="always")
def _h(model, W, R, x, y, e, n):
    """Measurement at the aircraft (e, n) for one sigma point, as the reference evaluates it."""
    dx = e - x
    dy = n - y
    d2 = dx * dx + dy * dy
    if model == 0.0:  # eq. 3.34
        return W * math.exp(-d2 / (R * R))
    u = d2 / (R * R)  # eq. 3.35
    return W * math.exp(-u) * (1.0 - u)


@_jit(inline="always")
def _clip(v, lo, hi):
    # np.clip semantics: NaN stays NaN
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@_jit(inline="always")
def _place(p, s, e, n):
    """Reset the filter to [W0, R0, e, n] with P0 (preset.initial_state / initial_covariance)."""
    s[X0] = p[_W0]
    s[X0 + 1] = p[_R0]
    s[X0 + 2] = e
    s[X0 + 3] = n
    for k in range(16):
        s[P0 + k] = 0.0
    for i in range(4):
        s[P0 + 5 * i] = p[_P0 + i]


@_jit
def _eigen_factor(s):
    """Clipped eigen factor V sqrt(max(lambda, 0)) of the scratch covariance into the scratch factor."""
    A = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            A[i, j] = s[_PP + 4 * i + j]
    lam, V = np.linalg.eigh(A)
    for i in range(4):
        for j in range(4):
            s[_L + 4 * i + j] = V[i, j] * math.sqrt(max(lam[j], 0.0))


@_jit(inline="always")
def _cholesky(s):
    """Lower Cholesky factor of the 4x4 scratch covariance; False if not positive definite."""
    for k in range(16):
        s[_L + k] = 0.0
    for j in range(4):
        d = s[_PP + 5 * j]
        for k in range(j):
            d -= s[_L + 4 * j + k] * s[_L + 4 * j + k]
        if not d > 0.0:  # also catches NaN, as LAPACK's potrf does
            return False
        ljj = math.sqrt(d)
        s[_L + 5 * j] = ljj
        for i in range(j + 1, 4):
            a = s[_PP + 4 * i + j]
            for k in range(j):
                a -= s[_L + 4 * i + k] * s[_L + 4 * j + k]
            s[_L + 4 * i + j] = a / ljj
    return True


@_jit(inline="always")
def _report(p, s):
    s[REP] = _clip(s[X0], p[_WLO], p[_WHI])
    s[REP + 1] = _clip(s[X0 + 1], p[_RLO], p[_RHI])
    s[REP + 2] = s[X0 + 2]
    s[REP + 3] = s[X0 + 3]


@_jit
def _step(p, s, e, n, z, dt):
    """One step of :func:`thermal_step_reference` on one filter row ``s``; returns a status.

    ``dt`` must already be valid (finite, > 0).
    """
    pos_ok = math.isfinite(e) and math.isfinite(n)
    if s[INIT] == 0.0 and pos_ok:  # ThermalUKF: a fresh filter starts at the aircraft
        _place(p, s, e, n)
        s[INIT] = 1.0
    if not (pos_ok and math.isfinite(z)):
        s[SKIPPED] = 1.0
        s[SOFT_RESET] = 0.0
        s[PRED] = np.nan
        s[INNOV] = np.nan
        s[INNOV_VAR] = np.nan
        s[N_SKIPPED] += 1.0
        _report(p, s)
        return 2

    # soft reset (section 4.3, Appendix A.1), tested on the reported state before the update
    status = 0
    if p[_HAS_RESET] != 0.0:
        r_rep = _clip(s[X0 + 1], p[_RLO], p[_RHI])
        limit = p[_RESET_FACTOR] * r_rep
        if limit < p[_RESET_MIN]:  # np.maximum; a NaN limit stays NaN and never resets
            limit = p[_RESET_MIN]
        if math.hypot(e - s[X0 + 2], n - s[X0 + 3]) > limit:
            _place(p, s, e, n)
            status = 1

    # predict: zero dynamics, P- = P + Rv (eq. 3.30-3.32), symmetrised
    sq = 1.0 if p[_SCALING] == 0.0 else (math.sqrt(dt) if p[_SCALING] == 1.0 else dt)
    for i in range(4):
        for j in range(4):
            if i == j:
                s[_PP + 5 * i] = s[P0 + 5 * i] + p[_Q + i] * sq
            else:
                s[_PP + 4 * i + j] = 0.5 * (s[P0 + 4 * i + j] + s[P0 + 4 * j + i])

    if not _cholesky(s):
        _eigen_factor(s)

    # sigma points about (x-, P-) and their measurements (eq. 3.20-3.22)
    model = p[_MODEL]
    g = p[_GAMMA]
    w = p[_WI]
    c = p[_CSUM]
    W = s[X0]
    R = s[X0 + 1]
    x = s[X0 + 2]
    y = s[X0 + 3]
    h0 = _h(model, W, R, x, y, e, n)
    sD = 0.0
    sDD = 0.0
    sE0 = 0.0
    sE1 = 0.0
    sE2 = 0.0
    sE3 = 0.0
    sED0 = 0.0
    sED1 = 0.0
    sED2 = 0.0
    sED3 = 0.0
    for col in range(4):
        o0 = g * s[_L + col]
        o1 = g * s[_L + 4 + col]
        o2 = g * s[_L + 8 + col]
        o3 = g * s[_L + 12 + col]
        for sign in range(2):
            if sign == 0:
                a0 = W + o0
                a1 = R + o1
                a2 = x + o2
                a3 = y + o3
            else:
                a0 = W - o0
                a1 = R - o1
                a2 = x - o2
                a3 = y - o3
            D = _h(model, a0, a1, a2, a3, e, n) - h0
            E0 = a0 - W
            E1 = a1 - R
            E2 = a2 - x
            E3 = a3 - y
            sD += w * D
            sDD += w * D * D
            sE0 += w * E0
            sE1 += w * E1
            sE2 += w * E2
            sE3 += w * E3
            sED0 += w * E0 * D
            sED1 += w * E1 * D
            sED2 += w * E2 * D
            sED3 += w * E3 * D

    # unscented transform in differences (eq. 3.23-3.25), then gain and update (3.26-3.28)
    delta = sD
    Pz = sDD - delta * delta - delta * delta + c * delta * delta + p[_RN]
    K0 = (sED0 - sE0 * delta - sE0 * delta + c * sE0 * delta) / Pz
    K1 = (sED1 - sE1 * delta - sE1 * delta + c * sE1 * delta) / Pz
    K2 = (sED2 - sE2 * delta - sE2 * delta + c * sE2 * delta) / Pz
    K3 = (sED3 - sE3 * delta - sE3 * delta + c * sE3 * delta) / Pz
    z_hat = h0 + delta
    nu = z - z_hat
    s[X0] = W + K0 * nu
    s[X0 + 1] = R + K1 * nu
    s[X0 + 2] = x + K2 * nu
    s[X0 + 3] = y + K3 * nu
    if p[_CLAMP_STATE] != 0.0:
        s[X0] = _clip(s[X0], p[_WLO], p[_WHI])
        s[X0 + 1] = _clip(s[X0 + 1], p[_RLO], p[_RHI])
    # P+ = P- - K Pz K^T, symmetrised; the products in the reference's order (K Pz) K^T
    KS0 = K0 * Pz
    KS1 = K1 * Pz
    KS2 = K2 * Pz
    KS3 = K3 * Pz
    for i in range(4):
        KSi = KS0 if i == 0 else (KS1 if i == 1 else (KS2 if i == 2 else KS3))
        Ki = K0 if i == 0 else (K1 if i == 1 else (K2 if i == 2 else K3))
        for j in range(i, 4):
            KSj = KS0 if j == 0 else (KS1 if j == 1 else (KS2 if j == 2 else KS3))
            Kj = K0 if j == 0 else (K1 if j == 1 else (K2 if j == 2 else K3))
            v = 0.5 * ((s[_PP + 4 * i + j] - KSi * Kj) + (s[_PP + 4 * j + i] - KSj * Ki))
            s[P0 + 4 * i + j] = v
            s[P0 + 4 * j + i] = v

    s[PRED] = z_hat
    s[INNOV] = nu
    s[INNOV_VAR] = Pz
    s[SOFT_RESET] = 1.0 if status == 1 else 0.0
    s[SKIPPED] = 0.0
    s[N_UPDATES] += 1.0
    s[N_RESETS] += 1.0 if status == 1 else 0.0
    _report(p, s)
    return status


# -- entry points -------------------------------------------------------------------------
@_jit
def stream_update(p, s, east_m, north_m, w_hat_mps, dt_s):
    """One sample for one filter row ``s`` (``new_state(1, p)[0]``); returns a ``STATUS_*``.

    Meant to be called straight from Python: scalars in, an int out, the results in the
    row (``s[REP:REP+4]`` the reported state, ``s[X0:X0+4]``, ``s[P0:P0+16]``). A bad
    ``dt_s`` returns ``STATUS_BAD_DT`` and changes nothing.
    """
    if not (dt_s > 0.0 and dt_s < np.inf):
        return -1
    return _step(p, s, east_m, north_m, w_hat_mps, dt_s)


@_jit
def _batch_update_serial(p, S, e, n, z, dt):
    for i in range(S.shape[0]):
        _step(p, S[i], e[i], n[i], z[i], dt[i])


@_jit(parallel=True)
def _batch_update_parallel(p, S, e, n, z, dt):
    for i in _prange(S.shape[0]):
        _step(p, S[i], e[i], n[i], z[i], dt[i])


def batch_update(p: NDArray, S: NDArray, east_m: NDArray, north_m: NDArray, w_hat_mps: NDArray, dt_s: NDArray) -> None:
    """One sample for each of ``M`` filter rows ``S [M, WIDTH]``; inputs are ``[M]`` float64.

    ``dt_s`` must be valid (see :func:`thermaltrack.estimation.thermal_ukf.validate_dt`).
    Results land in the rows. Large batches run in parallel threads.
    """
    fn = _batch_update_parallel if S.shape[0] >= PARALLEL_MIN_FILTERS else _batch_update_serial
    fn(p, S, east_m, north_m, w_hat_mps, dt_s)


@_jit(parallel=True)
def _run(p, S, e, n, z, dt, keep, out_state, out_cov, out_innov, out_reset, out_skip):
    T = e.shape[0]
    for i in _prange(S.shape[0]):
        s = S[i]
        for k in range(T):
            st = _step(p, s, e[k, i], n[k, i], z[k, i], dt[k, i])
            if keep >= 1:
                for j in range(4):
                    out_state[k, i, j] = s[REP + j]
                out_innov[k, i] = s[INNOV]
                out_reset[k, i] = st == 1
                out_skip[k, i] = st == 2
            if keep >= 2:
                for a in range(4):
                    for b in range(4):
                        out_cov[k, i, a, b] = s[P0 + 4 * a + b]


def run_filters(
    p: NDArray,
    S: NDArray,
    east_m: NDArray,
    north_m: NDArray,
    w_hat_mps: NDArray,
    dt_s: NDArray,
    keep: str = "all",
) -> dict[str, NDArray]:
    """Run ``M`` filter rows ``S [M, WIDTH]`` over ``T`` samples each, inputs ``[T, M]``.

    ``keep``: ``"all"`` returns the per-step reported state ``[T, M, 4]``, covariance
    ``[T, M, 4, 4]``, innovation, soft-reset and skip flags ``[T, M]``; ``"state"`` all but
    the covariance history; ``"none"`` nothing (the final state is in ``S``). Filters are
    independent and run in parallel threads. ``dt_s`` must be valid.
    """
    level = {"none": 0, "state": 1, "all": 2}[keep]
    T, M = east_m.shape
    shape = (T, M) if level >= 1 else (0, M)
    out = {
        "state": np.empty(shape + (4,)),
        "covariance": np.empty(((T, M) if level >= 2 else (0, M)) + (4, 4)),
        "innovation_mps": np.empty(shape),
        "soft_reset": np.empty(shape, dtype=np.bool_),
        "skipped": np.empty(shape, dtype=np.bool_),
    }
    _run(
        p, S, east_m, north_m, w_hat_mps, dt_s, level,
        out["state"], out["covariance"], out["innovation_mps"], out["soft_reset"], out["skipped"],
    )  # fmt: skip
    return out
