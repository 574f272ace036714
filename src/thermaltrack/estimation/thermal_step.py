"""The thermal filter's step as rules, shared by every estimator and backend.

The numpy reference step of the thermal UKF (:func:`thermal_step_reference`: drift, soft
reset, predict, update, clamps; thesis section 3.5, eq. 3.29-3.35, Appendix A.1) and the
rules around it that the UKF, the EKF (:mod:`.ekf`) and the batch fit (:mod:`.batch_fit`)
share: the input bounds (:func:`gate_inputs`), the soft reset before an update
(:func:`prepare_step`), the clamps, innovation gate and guard after it
(:func:`finish_step`, :func:`update_decision`; docs/reliability.md), and the argument
handling of a whole ``run``. The compiled kernels (:mod:`.kernels`) implement the same
rules and must agree with :func:`thermal_step_reference` (tested).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..constants import MAX_DT_S, MAX_POSITION_M, MAX_W_HAT_MPS, MIN_PIVOT_RATIO, MIN_VARIANCE_RATIO
from ..errors import ConfigurationError
from ..models.filter_models import FilterModel, get_filter_model
from ..presets import ThermalFilterPreset, get_preset
from .contract import (
    REASON_GATED,
    REASON_NOT_FINITE,
    REASON_NOT_PD,
    REASON_POSITION,
    REASON_W_HAT,
    REASONS,
    FilterHistory,
    ThermalEstimate,
    UpdateInfo,
    drift_centre,
)
from .sigma_points import MerweScaledSigmaPoints
from .ukf import ukf_predict, ukf_update

__all__ = ["thermal_step_reference", "validate_dt", "gate_inputs", "covariance_ok", "update_decision",
           "input_reasons", "prepare_step", "finish_step", "step_info", "sequence_inputs", "sequence_winds", "run_by_steps",
           "per_filter", "BatchedThermalFilter"]


def validate_dt(dt_s: ArrayLike) -> NDArray:
    """``dt_s`` as an array, refusing non-finite or non-positive steps with the value named."""
    dt = np.asarray(dt_s, dtype=float)
    bad = ~(np.isfinite(dt) & (dt > 0))
    if np.any(bad):
        first = dt[bad].flat[0]
        raise ValueError(f"time step dt_s must be finite and > 0 s, got {float(first)!r}")
    return dt


def gate_inputs(e: NDArray, n: NDArray, z: NDArray, dt: NDArray) -> tuple[NDArray, ...]:
    """Inputs outside physical bounds, the same rule for every backend (issue 12).

    A finite ``w_hat`` beyond :data:`~thermaltrack.constants.MAX_W_HAT_MPS` or a finite
    position beyond :data:`~thermaltrack.constants.MAX_POSITION_M` makes the sample NaN,
    position and measurement (skipped, never applied: not even as a fresh filter's first
    placement); ``dt_s`` beyond :data:`~thermaltrack.constants.MAX_DT_S` is capped to it.
    Returns ``(e, n, z, dt, rejected, capped)``: the gated inputs and the masks of what was
    rejected and capped (NaN inputs are the ordinary skip, not rejections).
    """
    with np.errstate(invalid="ignore"):
        rejected = ((np.abs(z) > MAX_W_HAT_MPS) | (np.abs(e) > MAX_POSITION_M) | (np.abs(n) > MAX_POSITION_M))
        capped = dt > MAX_DT_S
    if np.any(rejected):
        z = np.where(rejected, np.nan, z)
        e = np.where(rejected, np.nan, e)
        n = np.where(rejected, np.nan, n)
    if np.any(capped):
        dt = np.minimum(dt, MAX_DT_S)
    return e, n, z, dt, rejected, capped


def input_reasons(e: NDArray, n: NDArray, z: NDArray) -> NDArray:
    """Per sample, why :func:`gate_inputs` rejects it: ``REASON_W_HAT``, ``REASON_POSITION``
    (the w_hat bound is named first when both are out) or 0 (int8 codes of contract.REASONS)."""
    with np.errstate(invalid="ignore"):
        pos = (np.abs(e) > MAX_POSITION_M) | (np.abs(n) > MAX_POSITION_M)
        w = np.abs(z) > MAX_W_HAT_MPS
    return np.where(w, REASON_W_HAT, np.where(pos, REASON_POSITION, 0)).astype(np.int8)


def covariance_ok(P: NDArray, rel: float = MIN_PIVOT_RATIO) -> NDArray:
    """Per covariance of ``P [B, 4, 4]`` (its lower triangle): finite and positive definite,
    every LDL^T pivot above ``rel`` times its diagonal entry (the guard, issue 12): with the
    leading principal minors D_k, d_k = D_{k+1} / D_k > rel P_kk as D_{k+1} > rel P_kk D_k.

    The minors' test is :func:`pivots_above`, which the compiled kernels' ``_cov_ok`` inlines."""
    P = np.asarray(P, dtype=float)
    p00, p10, p11 = P[:, 0, 0], P[:, 1, 0], P[:, 1, 1]
    p20, p21, p22 = P[:, 2, 0], P[:, 2, 1], P[:, 2, 2]
    p30, p31, p32, p33 = P[:, 3, 0], P[:, 3, 1], P[:, 3, 2], P[:, 3, 3]
    with np.errstate(all="ignore"):
        fin = np.all(np.isfinite(P.reshape(P.shape[0], 16)), axis=1)
        return fin & pivots_above(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, rel)


def pivots_above(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, rel):
    """Whether every LDL^T pivot of the symmetric 4x4 with this lower triangle is above
    ``rel`` times its diagonal entry, d_k > rel P_kk, without a division: the pivots are
    ratios of leading principal minors, d_k = D_{k+1} / D_k, so the test is
    D_{k+1} > rel P_kk D_k with D_1 = P_00 > 0 (Sylvester's criterion with a margin).

    Written once for both backends: numpy runs it over arrays (:func:`covariance_ok`), the
    compiled kernels inline it on scalars (``kernels._cov_ok``), so they decide alike. A
    covariance beyond ~1e77 (D_4 overflows) or below ~1e-77 (underflows) fails, far from
    any filter's."""
    # 2x2 minors of rows 0-1 (A) and rows 2-3 (B), columns (a, b); P symmetric
    a01 = p00 * p11 - p10 * p10
    a02 = p00 * p21 - p20 * p10
    a03 = p00 * p31 - p30 * p10
    a12 = p10 * p21 - p20 * p11
    a13 = p10 * p31 - p30 * p11
    a23 = p20 * p31 - p30 * p21
    b01 = p20 * p31 - p21 * p30
    b02 = p20 * p32 - p22 * p30
    b03 = p20 * p33 - p32 * p30
    b12 = p21 * p32 - p22 * p31
    b13 = p21 * p33 - p32 * p31
    b23 = p22 * p33 - p32 * p32
    d3 = (p20 * a12 - p21 * a02) + p22 * a01  # along row 2
    d4 = ((a01 * b23 - a02 * b13) + (a03 * b12 + a12 * b03)) + (a23 * b01 - a13 * b02)  # Laplace, rows 0-1
    return (p00 > 0.0) & (a01 > rel * p11 * p00) & (d3 > rel * p22 * a01) & (d4 > rel * p33 * d3)


def update_decision(x_new: NDArray, P_new: NDArray, nu: NDArray, S: NDArray, gate: float,
                    P_pred: NDArray | None = None) -> NDArray:
    """Per filter, whether an update is used (0) or why not: ``REASON_GATED`` (nu^2 / S above
    the innovation gate), ``REASON_NOT_FINITE`` (state, covariance, nu or S not finite),
    ``REASON_NOT_PD`` (:func:`covariance_ok` fails, or a variance left below
    MIN_VARIANCE_RATIO of its prediction ``P_pred``: rounding, not resolved). The kernels'
    ``_decide``, in numpy."""
    with np.errstate(all="ignore"):
        gated = nu * nu > gate * S
    fin = np.all(np.isfinite(x_new), axis=-1) & np.isfinite(nu) & np.isfinite(S)
    fin &= np.all(np.isfinite(P_new.reshape(P_new.shape[0], 16)), axis=1)
    pd = covariance_ok(P_new)
    if P_pred is not None:
        with np.errstate(invalid="ignore"):
            pd &= np.all(np.diagonal(P_new, axis1=-2, axis2=-1) > MIN_VARIANCE_RATIO * np.diagonal(P_pred, axis1=-2,
                                                                                                   axis2=-1), axis=-1)
    out = np.where(~pd, REASON_NOT_PD, 0)
    out = np.where(~fin, REASON_NOT_FINITE, out)
    return np.where(gated, REASON_GATED, out).astype(np.int8)


def _reported(x: NDArray, preset: ThermalFilterPreset) -> NDArray:
    """The state with the preset's clamps applied (eq.-free: Appendix A.1's clamps)."""
    out = x.copy()
    if preset.strength_clamp_mps is not None:
        out[..., 0] = np.clip(out[..., 0], *preset.strength_clamp_mps)
    if preset.radius_clamp_m is not None:
        out[..., 1] = np.clip(out[..., 1], *preset.radius_clamp_m)
    return out


def thermal_step_reference(
    x: NDArray,
    P: NDArray,
    east_m: NDArray,
    north_m: NDArray,
    w_hat_mps: NDArray,
    dt_s: NDArray,
    preset: ThermalFilterPreset,
    model: FilterModel,
    points: MerweScaledSigmaPoints,
    wind_east_mps: NDArray | None = None,
    wind_north_mps: NDArray | None = None,
) -> tuple[NDArray, NDArray, dict[str, NDArray]]:
    """One drift + reset test + predict + update + clamp for a batch ``x [B, 4]``, ``P [B, 4, 4]``.

    This is the readable reference built on the generic UKF; the fast kernels must agree
    with it. Per-filter inputs are ``[B]`` arrays. The wind (ENU [m/s], already
    sanitized: :func:`~thermaltrack.estimation.contract.sanitize_wind`; ``None`` is calm
    air) moves the centre first (contract.py's drift). Samples with a NaN are skipped:
    the filter's state (drifted) and covariance are returned unchanged for them.
    """
    if wind_east_mps is not None or wind_north_mps is not None:
        zero = np.zeros(x.shape[0])
        x = drift_centre(x, zero if wind_east_mps is None else wind_east_mps,
                         zero if wind_north_mps is None else wind_north_mps, dt_s)  # fmt: skip
    ok, e, n, z, x, P, reset = prepare_step(x, P, east_m, north_m, w_hat_mps, preset)
    Q = preset.process_noise_matrix(dt_s)
    xp, Pp = ukf_predict(x, P, Q, points, None)  # eq. 3.30-3.31

    def hx(X: NDArray, ee: NDArray, nn: NDArray) -> NDArray:
        return model.measure(X, ee[:, None], nn[:, None])[..., None]

    with np.errstate(all="ignore"):  # a poisoned step is the guard's to undo, not a warning
        upd = ukf_update(xp, Pp, z[:, None], np.array([[preset.measurement_noise]]), points, hx, e, n)
    return finish_step(ok, reset, x, P, upd.x, upd.P, upd.z_pred[:, 0], upd.innovation[:, 0], upd.S[:, 0, 0], preset,
                       P_pred=Pp)


def prepare_step(
    x: NDArray, P: NDArray, east_m: NDArray, north_m: NDArray, w_hat_mps: NDArray, preset: ThermalFilterPreset
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """The rules before a thermal filter's update, for a batch ``x [B, 4]``, ``P [B, 4, 4]``.

    Returns ``(ok, e, n, z, x, P, reset)``: which samples are usable (no NaN), the inputs
    with the unusable ones zeroed, and the state after the soft reset (section 4.3,
    Appendix A.1), tested against the reported estimate; a reset filter goes on with
    this sample's predict and update, as the thesis's code does. Shared by the UKF
    reference and the EKF.
    """
    ok = np.isfinite(east_m) & np.isfinite(north_m) & np.isfinite(w_hat_mps)
    e = np.where(ok, east_m, 0.0)
    n = np.where(ok, north_m, 0.0)
    z = np.where(ok, w_hat_mps, 0.0)
    reset = np.zeros(x.shape[0], dtype=bool)
    rep = _reported(x, preset)
    dist_limit = preset.reset_distance_m(rep[:, 1])
    if dist_limit is not None:
        reset = ok & (np.hypot(e - rep[:, 2], n - rep[:, 3]) > dist_limit)
        if np.any(reset):
            x = np.where(reset[:, None], preset.initial_state(e, n), x)
            P = np.where(reset[:, None, None], preset.initial_covariance_matrix, P)
    return ok, e, n, z, x, P, reset


def finish_step(
    ok: NDArray,
    reset: NDArray,
    x: NDArray,
    P: NDArray,
    x_new: NDArray,
    P_new: NDArray,
    z_hat: NDArray,
    nu: NDArray,
    S: NDArray,
    preset: ThermalFilterPreset,
    P_pred: NDArray | None = None,
) -> tuple[NDArray, NDArray, dict[str, NDArray]]:
    """The rules after an update: the clamps (``clamp_mode="state"``), then the innovation
    gate and the guard (:func:`update_decision`): a gated sample keeps the mean ``x`` and
    takes the predicted covariance ``P_pred`` (when that is a valid covariance, else ``P``);
    an update the guard refuses is undone (``x``, ``P`` kept: as before the update, after a
    soft reset). Skipped samples keep ``x``, ``P``. Returns ``(x, P, info)`` as
    :func:`thermal_step_reference` does; ``info["reason"]`` is the decision (int8 codes of
    contract.REASONS, 0 for an update made or a plain skip)."""
    if preset.clamp_mode == "state":
        x_new = _reported(x_new, preset)
    reason = np.where(ok, update_decision(x_new, P_new, nu, S, preset.innovation_gate_value, P_pred), 0).astype(np.int8)
    use = ok & (reason == 0)
    gated = reason == REASON_GATED
    P_keep = P
    if P_pred is not None and np.any(gated):
        P_keep = np.where((gated & covariance_ok(P_pred))[:, None, None], P_pred, P)
    info = {
        "predicted_mps": np.where(ok, z_hat, np.nan),
        "innovation_mps": np.where(ok, nu, np.nan),
        "innovation_var": np.where(ok, S, np.nan),
        "soft_reset": reset,
        "skipped": ~ok,
        "reason": reason,
    }
    return np.where(use[:, None], x_new, x), np.where(use[:, None, None], P_new, P_keep), info


def step_info(est: ThermalEstimate, out, last: dict, bad_wind: NDArray, code: NDArray) -> UpdateInfo:
    """A step's :class:`~thermaltrack.estimation.contract.UpdateInfo` (the UKF's and the EKF's):
    the estimate after it, ``last`` the step's per-filter arrays (predicted, innovation and its
    variance, soft reset, skipped), the refused winds and the reason codes (contract.REASONS);
    ``out`` shapes each array as the estimator reports it (a single filter's as scalars)."""
    return UpdateInfo(
        state=est.as_array(),
        covariance=est.covariance,
        predicted_mps=out(last["predicted_mps"]),
        innovation_mps=out(last["innovation_mps"]),
        innovation_var=out(last["innovation_var"]),
        soft_reset=out(last["soft_reset"]),
        skipped=out(last["skipped"]),
        estimate=est,
        bad_wind=out(bad_wind),
        reason=out(np.asarray(REASONS, dtype=object)[code]),
    )


def sequence_inputs(
    east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The arguments of a ``run`` over ``T`` samples as float arrays; a scalar ``dt_s`` is
    repeated ``T`` times, a bad one refused (:func:`validate_dt`)."""
    e = np.asarray(east_m, dtype=float)
    n = np.asarray(north_m, dtype=float)
    z = np.asarray(w_hat_mps, dtype=float)
    dt = validate_dt(dt_s)
    if dt.ndim == 0:
        dt = np.full(e.shape[0], float(dt))
    return e, n, z, dt


def run_by_steps(step, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike,
                 wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> FilterHistory:
    """A ``run`` as ``T`` calls of an estimator's ``step`` (the EKF and the batch fit; the UKF's
    compiled backend has its own whole-array kernel): inputs as :func:`sequence_inputs`."""
    e, n, z, dt = sequence_inputs(east_m, north_m, w_hat_mps, dt_s)
    we, wn, _ = sequence_winds(wind_east_mps, wind_north_mps, e.shape[0])
    infos = [step(e[k], n[k], z[k], dt[k], wind_east_mps=we if we.ndim == 0 else we[k],
                  wind_north_mps=wn if wn.ndim == 0 else wn[k]) for k in range(e.shape[0])]
    return FilterHistory(np.array([i.state for i in infos]), np.array([i.covariance for i in infos]),
                         np.array([i.innovation_mps for i in infos]), np.array([i.soft_reset for i in infos]),
                         np.array([i.skipped for i in infos]))


def per_filter(value: ArrayLike, name: str, m: int, single: bool) -> NDArray:
    """A per-step argument as a contiguous ``[m]`` float array: a scalar is repeated; a
    single filter (``single``) also takes a size-1 array; any other shape is refused."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(m, float(arr))
    arr = arr.reshape(-1) if single and arr.size == 1 else arr
    if arr.shape != (m,):
        raise ValueError(f"{name} must be a scalar or an array of shape ({m},), got shape {arr.shape}")
    return np.ascontiguousarray(arr)


class BatchedThermalFilter:
    """What the thermal UKF and EKF share around their arrays: one filter (``batch is None``,
    results ``[4]``) or a batch of ``M`` (``[M, 4]``), stored ``[M, ...]`` alike. A subclass
    gives ``batch``, ``preset``, ``_m`` (M), ``_x`` (the unclamped mean ``[M, 4]``) and
    ``_P`` (``[M, 4, 4]``)."""

    batch: int | None
    preset: ThermalFilterPreset
    model: FilterModel
    _m: int
    _x: NDArray
    _P: NDArray

    def _configure(self, preset: ThermalFilterPreset | str, model: FilterModel | str, batch: int | None) -> int:
        """Set ``preset``, ``model`` and ``batch`` from the constructor's arguments (names
        looked up, the batch checked); returns the number of filters M."""
        self.preset = get_preset(preset)
        self.model = get_filter_model(model)
        if batch is not None and (int(batch) != batch or batch < 1):
            raise ConfigurationError(f"batch must be a positive integer or None, got {batch!r}")
        self.batch = None if batch is None else int(batch)
        return 1 if batch is None else self.batch

    def _per_filter(self, value: ArrayLike, name: str) -> NDArray:
        return per_filter(value, name, self._m, self.batch is None)

    def _out(self, arr: NDArray) -> NDArray:
        return arr[0] if self.batch is None else arr

    @property
    def state(self) -> NDArray:
        """Reported estimate ``[..., 4]``: W [m/s], R [m], east [m], north [m] (clamped).
        Kept for old callers; new code reads ``estimate``."""
        return self._out(_reported(self._x, self.preset))

    @property
    def covariance(self) -> NDArray:
        """State covariance ``[..., 4, 4]``."""
        return self._out(self._P.copy())


def sequence_winds(wind_east_mps: ArrayLike, wind_north_mps: ArrayLike, T: int) -> tuple[NDArray, NDArray, bool]:
    """The wind arguments of a ``run`` as float arrays broadcastable to ``[T, ...]`` and
    whether there is any wind at all (a NaN is wind: it is refused and counted)."""
    we = np.asarray(wind_east_mps, dtype=float)
    wn = np.asarray(wind_north_mps, dtype=float)
    for w, name in ((we, "wind_east_mps"), (wn, "wind_north_mps")):
        if w.ndim > 0 and w.shape[0] != T:
            raise ValueError(f"{name} must be a scalar or have shape ({T},) or ({T}, M), got shape {w.shape}")
    windy = bool(np.any(we) or np.any(wn))
    return we, wn, windy


def _wind_at(w: NDArray, k: int) -> NDArray | float:
    """Step ``k`` of a run's wind argument (a scalar is every step's)."""
    return w if w.ndim == 0 else w[k]


def _is_zero(value: ArrayLike) -> bool:
    """Whether a wind argument is exactly no wind (the default 0.0 fast)."""
    if type(value) is float:
        return value == 0.0
    arr = np.asarray(value, dtype=float)
    return bool(np.all(arr == 0.0))
