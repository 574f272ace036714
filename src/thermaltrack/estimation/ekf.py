"""Extended Kalman filter comparator on the same four states [W, R, x, y].

The approach of ArduPilot's soaring estimator (``libraries/AP_Soaring``,
``ExtendedKalmanFilter``): identity dynamics with additive process noise (eq. 3.30-3.32),
and a measurement update linearised with the analytic Jacobian of the thermal model
(:meth:`FilterModel.jacobian`, eq. 3.34-3.35) at the predicted state:

    P- = P + Rv
    H  = dz/dx (x-),  S = H P- H^T + Rn,  K = P- H^T / S
    x+ = x- + K (w_hat - h(x-)),  P+ = (I - K H) P- (I - K H)^T + K Rn K^T   (Joseph form)

It takes the same preset as :class:`~thermaltrack.estimation.ThermalUKF` (noise, initial
state and covariance, clamps, soft reset) and the same contract
(:mod:`~thermaltrack.estimation.contract`): ``reset``, ``step``, ``run`` and ``estimate``,
the centre drifting with the wind in the predict step as ArduPilot's does
(``x += wind dt``, applied first as in the UKF); ``update``, ``state``, ``batch=M`` too.
Batches are vectorised with numpy.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..models.filter_models import FilterModel
from ..presets import TABLE_4_1, ThermalFilterPreset
from .contract import (REASON_GATED, REASON_NOT_FINITE, FilterHistory, ThermalEstimate, UpdateInfo, drift_centre,
                       sanitize_wind)
from .thermal_step import (
    BatchedThermalFilter,
    _is_zero,
    finish_step,
    gate_inputs,
    input_reasons,
    prepare_step,
    run_by_steps,
    step_info,
    validate_dt,
)

__all__ = ["ThermalEKF", "ekf_step"]


def ekf_step(
    x: NDArray,
    P: NDArray,
    east_m: NDArray,
    north_m: NDArray,
    w_hat_mps: NDArray,
    dt_s: NDArray,
    preset: ThermalFilterPreset,
    model: FilterModel,
) -> tuple[NDArray, NDArray, dict[str, NDArray]]:
    """One reset test + predict + update + clamp for a batch ``x [B, 4]``, ``P [B, 4, 4]``.

    The rules around the estimator are those of :func:`thermal_step_reference`: the soft
    reset is tested on the reported state before the update, NaN samples are skipped.
    """
    ok, e, n, z, x, P, reset = prepare_step(x, P, east_m, north_m, w_hat_mps, preset)
    Pp = P + preset.process_noise_matrix(dt_s)  # eq. 3.31
    with np.errstate(all="ignore"):  # a poisoned step is the guard's to undo (finish_step)
        H = model.jacobian(x, e, n)  # [B, 4]
        z_hat = model.measure(x, e, n)
        PHt = np.einsum("bij,bj->bi", Pp, H)
        S = np.einsum("bi,bi->b", H, PHt) + preset.measurement_noise
        K = PHt / S[:, None]
        nu = z - z_hat
        x_new = x + K * nu[:, None]
        A = np.eye(4) - K[:, :, None] * H[:, None, :]
        P_new = A @ Pp @ np.swapaxes(A, -1, -2) + preset.measurement_noise * K[:, :, None] * K[:, None, :]
        P_new = 0.5 * (P_new + np.swapaxes(P_new, -1, -2))
    return finish_step(ok, reset, x, P, x_new, P_new, z_hat, nu, S, preset, P_pred=Pp)


class ThermalEKF(BatchedThermalFilter):
    """Streaming EKF thermal tracker, one filter or ``batch=M`` independent filters.

    Parameters
    ----------
    preset : a :class:`~thermaltrack.presets.ThermalFilterPreset` or its name
    model : ``"wharington"`` or ``"gedeon"`` (any :class:`FilterModel` with a Jacobian)
    batch : ``None`` for one filter (state ``[4]``) or ``M`` (state ``[M, 4]``)

    A filter that was never reset starts at the aircraft's first position; NaN samples
    are skipped and counted; ``dt_s <= 0`` raises ``ValueError``.
    """

    def __init__(
        self,
        preset: ThermalFilterPreset | str = TABLE_4_1,
        model: FilterModel | str = "wharington",
        batch: int | None = None,
    ) -> None:
        m = self._configure(preset, model, batch)
        self._x = np.full((m, 4), np.nan)
        self._P = np.broadcast_to(self.preset.initial_covariance_matrix, (m, 4, 4)).copy()
        self._initialized = np.zeros(m, dtype=bool)
        self.n_updates = np.zeros(m, dtype=np.int64)
        self.n_skipped = np.zeros(m, dtype=np.int64)
        self.n_soft_resets = np.zeros(m, dtype=np.int64)
        self.n_bad_wind = np.zeros(m, dtype=np.int64)
        # the hygiene counters (issue 12), as ThermalUKF's
        self.n_rejected = np.zeros(m, dtype=np.int64)
        self.n_dt_capped = np.zeros(m, dtype=np.int64)
        self.n_gated = np.zeros(m, dtype=np.int64)
        self.n_guarded = np.zeros(m, dtype=np.int64)

    @property
    def _m(self) -> int:
        return self._x.shape[0]

    @property
    def estimate(self) -> ThermalEstimate:
        """The reported estimate by name (clamped), its covariance and the counters."""
        counts = {k: self._out(getattr(self, k).copy()) for k in ("n_updates", "n_skipped", "n_soft_resets", "n_bad_wind",
                                                                  "n_rejected", "n_dt_capped", "n_gated", "n_guarded")}
        return ThermalEstimate.from_array(self.state, self.covariance, **counts)

    def reset(self, east_m: ArrayLike, north_m: ArrayLike, mask: ArrayLike | None = None) -> None:
        """Full reset to [W0, R0, east, north] and P0 (``mask`` selects filters of a batch)."""
        e = self._per_filter(east_m, "east_m")
        n = self._per_filter(north_m, "north_m")
        sel = np.ones(self._m, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(self._m)
        if not np.all(np.isfinite(e[sel]) & np.isfinite(n[sel])):
            raise ValueError("reset position must be finite")
        self._x[sel] = self.preset.initial_state(e[sel], n[sel])
        self._P[sel] = self.preset.initial_covariance_matrix
        self._initialized[sel] = True

    def step(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike, *,
             wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> UpdateInfo:  # fmt: skip
        """One drift + predict + update at the aircraft's position (ENU [m]), energy rate
        [m/s], dt [s], in the air mass moving at the wind (ENU [m/s], see contract.py)."""
        dt = self._per_filter(validate_dt(dt_s), "dt_s")
        e = self._per_filter(east_m, "east_m")
        n = self._per_filter(north_m, "north_m")
        z = self._per_filter(w_hat_mps, "w_hat_mps")
        # inputs outside physical bounds: rejected and counted, long steps capped (ThermalUKF's rule)
        e_in, n_in, z_in = e, n, z
        e, n, z, dt, rejected, capped = gate_inputs(e, n, z, dt)
        self.n_rejected += rejected
        self.n_dt_capped += capped
        bad = np.zeros(self._m, dtype=bool)
        if not (_is_zero(wind_east_mps) and _is_zero(wind_north_mps)):  # the drift first (contract.py)
            we, wn, bad = sanitize_wind(self._per_filter(wind_east_mps, "wind_east_mps"),
                                        self._per_filter(wind_north_mps, "wind_north_mps"))  # fmt: skip
            self._x = drift_centre(self._x, we, wn, dt)
            self.n_bad_wind += bad
        fresh = ~self._initialized & np.isfinite(e) & np.isfinite(n)
        if np.any(fresh):
            self.reset(e, n, mask=fresh)
        self._x, self._P, info = ekf_step(self._x, self._P, e, n, z, dt, self.preset, self.model)
        self.n_updates += ~info["skipped"] & (info["reason"] == 0)
        self.n_skipped += info["skipped"]
        self.n_gated += info["reason"] == REASON_GATED
        self.n_guarded += info["reason"] >= REASON_NOT_FINITE
        code = np.where(rejected, input_reasons(e_in, n_in, z_in), info["reason"]) if np.any(rejected) else info["reason"]
        self.n_soft_resets += info["soft_reset"]
        return step_info(self.estimate, self._out, info, bad, code)

    def update(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike) -> NDArray:
        """One predict + update; returns the reported state ``[..., 4]``."""
        return self.step(east_m, north_m, w_hat_mps, dt_s).state

    def run(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike, *,
            wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> FilterHistory:  # fmt: skip
        """Run over inputs ``[T]`` or ``[T, M]`` (``dt_s`` and the wind may be scalars); the
        history after each step."""
        return run_by_steps(self.step, east_m, north_m, w_hat_mps, dt_s, wind_east_mps, wind_north_mps)

    def __repr__(self) -> str:
        shape = "single" if self.batch is None else f"batch={self.batch}"
        return f"ThermalEKF(preset={self.preset.name}, model={self.model.name}, {shape})"
