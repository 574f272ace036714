"""The batch regression baseline of section 4.2 (ALOFT; Edwards 2008).

A nonlinear least-squares fit of the thermal model, w(aircraft) = f(r; W, R, x, y)
(eq. 2.3 / 2.4), over a queue of recent samples: at most ``queue_size`` = 90 samples
taken at 2 Hz, i.e. every ``decimation`` = 10th sample of the 20 Hz stream (45 s of
flight). Each time a sample joins the queue the fit is redone with
``scipy.optimize.least_squares`` and the model's analytic Jacobian, warm-started from the
previous fit (and, when that start already beats the warm fit, from the strongest sample
in the queue; the lower cost wins). W and R are bounded, the centre to the neighbourhood
of the queued samples. It implements the estimator contract of the filters
(:mod:`~thermaltrack.estimation.contract`: ``reset``, ``step``, ``run``, ``estimate``; and
``update`` per sample, ``state``) so the three estimators run on identical samples.

Drift. The thermal model is stationary in the air mass, so the queue is kept in the
air-mass frame: each sample is stored relative to the drift accumulated since the last
reset (the sum of wind x dt over every step, skipped ones too), the fit is made there, and
the reported centre is the fit's plus the accumulated drift (where the thermal is now).

Its known weakness, which the thesis shows (Figures 4.5, 4.6) and our tests show too:
the queue forgets. Once the aircraft leaves the thermal, new samples (far away, w ~ 0)
push the informative ones near the core out of the queue, and the fit degrades or
becomes undetermined, while a recursive filter keeps what it learned.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError
from ..models.filter_models import FilterModel, get_filter_model
from ..presets import TABLE_4_1, ThermalFilterPreset, get_preset
from .contract import FilterHistory, ThermalEstimate, UpdateInfo, sanitize_wind
from .thermal_ukf import _is_zero, per_filter, run_by_steps, validate_dt

__all__ = ["BatchFitConfig", "BatchThermalFit", "SECTION_4_2"]


@dataclass(frozen=True)
class BatchFitConfig:
    """How the batch fit samples and fits (section 4.2), each setting's meaning beside it.

    The bounds of W and R hold when the preset has no clamps: without them a queue that does
    not pin the thermal down lets the fit run off to W -> infinity with the centre far away,
    where exp(-d/R^2) is tiny; ALOFT's fit is bounded the same way. The centre is looked for
    where the thermal was measured: in the box around the queued samples widened by
    ``centre_margin_m``.
    """

    queue_size: int = 90             #: samples kept (section 4.2: 90, i.e. 45 s at 2 Hz)
    decimation: int = 10             #: keep every n-th incoming sample (20 Hz -> 2 Hz: 10)
    min_samples: int = 6             #: samples needed before the first fit (4 parameters)
    strength_bounds_mps: tuple[float, float] = (0.0, 10.0)  #: W's bounds in the fit [m/s]
    radius_bounds_m: tuple[float, float] = (10.0, 1000.0)   #: R's bounds in the fit [m]
    centre_margin_m: float = 300.0   #: the centre's box: the samples' box widened by this [m]
    max_nfev: int = 100              #: function evaluations per fit (least_squares)

    def __post_init__(self) -> None:
        if self.queue_size < 4 or self.decimation < 1 or not 4 <= self.min_samples <= self.queue_size:
            raise ConfigurationError(f"batch fit: need queue_size >= min_samples >= 4 and decimation >= 1, got {self}")
        (wl, wh), (rl, rh) = self.strength_bounds_mps, self.radius_bounds_m
        if not (wl < wh and 0 < rl < rh) or self.max_nfev < 1 or not self.centre_margin_m > 0:
            raise ConfigurationError("batch fit: need ordered bounds with R > 0, and max_nfev >= 1")


#: section 4.2: a queue of 90 samples at 2 Hz out of the 20 Hz stream
SECTION_4_2 = BatchFitConfig()


class _OneFit:
    """Queue and current fit of one estimator."""

    def __init__(self, preset: ThermalFilterPreset, config: BatchFitConfig) -> None:
        self.queue: deque[tuple[float, float, float]] = deque(maxlen=config.queue_size)
        self.theta = np.full(4, np.nan)
        self.cov = np.diag(np.asarray(preset.initial_covariance, dtype=float))
        self.seen = 0
        self.n_fits = 0
        self.last_cost = np.nan
        self.drift = np.zeros(2)  #: the air mass's displacement since the last reset (ENU [m])
        self.n_updates = 0
        self.n_skipped = 0
        self.n_bad_wind = 0


class BatchThermalFit:
    """Batch least-squares thermal estimator over a sliding queue (section 4.2).

    Parameters
    ----------
    preset : initial guess [W0, R0, first aircraft position] and initial covariance come
        from it (default ``TABLE_4_1``, as section 4.2); its W and R clamps, when present,
        bound the fit (else ``config``'s bounds)
    model : ``"wharington"`` or ``"gedeon"``
    batch : ``None`` for one estimator or ``M`` independent ones (a Python loop over
        ``M`` fits; the fit is the expensive part)
    config : queue size, decimation, fit limits (:data:`SECTION_4_2`)

    ``update`` takes every sample of the stream; every ``decimation``-th valid sample
    (the first, the 11th, ...) joins the queue and triggers a fit. NaN samples are
    skipped; ``dt_s <= 0`` raises. ``covariance`` is the fit's (J^T J)^-1 s^2.
    """

    def __init__(
        self,
        preset: ThermalFilterPreset | str = TABLE_4_1,
        model: FilterModel | str = "wharington",
        batch: int | None = None,
        config: BatchFitConfig = SECTION_4_2,
    ) -> None:
        self.preset = get_preset(preset)
        self.model = get_filter_model(model)
        self.config = config
        if batch is not None and (int(batch) != batch or batch < 1):
            raise ConfigurationError(f"batch must be a positive integer or None, got {batch!r}")
        self.batch = None if batch is None else int(batch)
        self._fits = [_OneFit(self.preset, config) for _ in range(1 if batch is None else self.batch)]
        w_b = self.preset.strength_clamp_mps or config.strength_bounds_mps
        r_b = self.preset.radius_clamp_m or config.radius_bounds_m
        lo = [w_b[0], r_b[0], -np.inf, -np.inf]
        hi = [w_b[1], r_b[1], np.inf, np.inf]
        self._bounds = (np.array(lo), np.array(hi))

    # -- shape helpers ------------------------------------------------------------------
    def _per_filter(self, value: ArrayLike, name: str) -> NDArray:
        return per_filter(value, name, len(self._fits), self.batch is None)

    def _out(self, arr: NDArray) -> NDArray:
        return arr[0] if self.batch is None else arr

    # -- public state -------------------------------------------------------------------
    @property
    def state(self) -> NDArray:
        """Current fit ``[..., 4]``: W [m/s], R [m], east [m], north [m] (NaN before any
        sample); the centre where the thermal is now (the fit's plus the drift)."""
        return self._out(np.array([f.theta + np.array([0.0, 0.0, f.drift[0], f.drift[1]]) for f in self._fits]))

    @property
    def estimate(self) -> ThermalEstimate:
        """The current fit by name, its covariance and the counters (no soft resets: 0)."""
        counts = {k: self._out(np.array([getattr(f, k) for f in self._fits], dtype=np.int64))
                  for k in ("n_updates", "n_skipped", "n_bad_wind")}  # fmt: skip
        counts["n_soft_resets"] = self._out(np.zeros(len(self._fits), dtype=np.int64))
        return ThermalEstimate.from_array(self.state, self.covariance, **counts)

    @property
    def covariance(self) -> NDArray:
        return self._out(np.array([f.cov for f in self._fits]))

    @property
    def queue_length(self) -> NDArray:
        return self._out(np.array([len(f.queue) for f in self._fits]))

    @property
    def n_fits(self) -> NDArray:
        return self._out(np.array([f.n_fits for f in self._fits]))

    def queue(self, i: int = 0) -> NDArray:
        """The queue of estimator ``i`` as ``[Q, 3]``: east [m], north [m], w_hat [m/s]; the
        positions in the air-mass frame (minus the drift since the last reset)."""
        return np.array(self._fits[i].queue, dtype=float).reshape(-1, 3)

    def reset(self, east_m: ArrayLike, north_m: ArrayLike, mask: ArrayLike | None = None) -> None:
        """Empty the queues and start again from [W0, R0, east, north] (the drift from zero);
        ``mask`` (``[M]`` bool) resets only some estimators of a batch."""
        e = self._per_filter(east_m, "east_m")
        n = self._per_filter(north_m, "north_m")
        sel = np.ones(len(self._fits), dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(-1)
        if not np.all(np.isfinite(e[sel]) & np.isfinite(n[sel])):
            raise ValueError("reset position must be finite")
        for f, ee, nn, on in zip(self._fits, e, n, sel):
            if not on:
                continue
            f.queue.clear()
            f.drift = np.zeros(2)
            f.seen = 0
            f.theta = self.preset.initial_state(ee, nn)
            f.cov = self.preset.initial_covariance_matrix.copy()

    # -- the fit ------------------------------------------------------------------------
    def _fit(self, f: _OneFit) -> None:
        q = np.array(f.queue)
        e, n, w = q[:, 0], q[:, 1], q[:, 2]
        model = self.model

        def residual(theta: NDArray) -> NDArray:
            return model.measure(theta, e, n) - w

        def jac(theta: NDArray) -> NDArray:
            return model.jacobian(theta, e, n)

        lo, hi = self._bounds[0].copy(), self._bounds[1].copy()
        pad = self.config.centre_margin_m
        lo[2:] = e.min() - pad, n.min() - pad
        hi[2:] = e.max() + pad, n.max() + pad
        def fit_from(x0: NDArray):
            from scipy.optimize import least_squares  # here: scipy.optimize costs 0.4 s to import

            return least_squares(residual, np.clip(x0, lo, hi), jac=jac, bounds=(lo, hi), method="trf",
                                 x_scale="jac", max_nfev=self.config.max_nfev)  # fmt: skip

        # warm start from the previous fit. A second start at the strongest queued sample
        # gets the fit out of a basin where the centre sits far off with a tiny R (no
        # gradient left); it is tried only when its starting cost already beats the warm
        # fit's optimum, and the lower cost wins
        sol = fit_from(f.theta)
        j = int(np.argmax(w))
        cold = np.clip(np.array([w[j], self.preset.initial_radius_m, e[j], n[j]]), lo, hi)
        if 0.5 * np.sum(residual(cold) ** 2) < sol.cost:
            other = fit_from(cold)
            if other.cost < sol.cost:
                sol = other
        f.theta = sol.x
        f.n_fits += 1
        f.last_cost = float(sol.cost)
        dof = max(len(w) - 4, 1)
        s2 = 2.0 * sol.cost / dof
        with np.errstate(all="ignore"):  # an undetermined fit has an (honestly) huge covariance
            f.cov = np.linalg.pinv(sol.jac.T @ sol.jac) * s2

    def _offer(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike,
               wind_east_mps: ArrayLike, wind_north_mps: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:  # fmt: skip
        """One sample for every estimator; returns (predicted_mps, skipped, bad_wind) ``[M]``."""
        dt = self._per_filter(validate_dt(dt_s), "dt_s")
        e = self._per_filter(east_m, "east_m")
        n = self._per_filter(north_m, "north_m")
        z = self._per_filter(w_hat_mps, "w_hat_mps")
        m = len(self._fits)
        bad = np.zeros(m, dtype=bool)
        windy = not (_is_zero(wind_east_mps) and _is_zero(wind_north_mps))
        if windy:
            we, wn, bad = sanitize_wind(self._per_filter(wind_east_mps, "wind_east_mps"),
                                        self._per_filter(wind_north_mps, "wind_north_mps"))  # fmt: skip
        pred = np.full(m, np.nan)
        skipped = np.zeros(m, dtype=bool)
        for i, (f, ee, nn, zz) in enumerate(zip(self._fits, e, n, z)):
            if windy:  # the air mass moved during this step, sampled or not (contract.py)
                f.drift = np.array([f.drift[0] + we[i] * dt[i], f.drift[1] + wn[i] * dt[i]])
                f.n_bad_wind += int(bad[i])
            if not (np.isfinite(ee) and np.isfinite(nn) and np.isfinite(zz)):
                skipped[i] = True
                f.n_skipped += 1
                continue
            ea, na = ee - f.drift[0], nn - f.drift[1]  # the air-mass frame
            if f.seen == 0 and not np.all(np.isfinite(f.theta)):
                f.theta = self.preset.initial_state(ea, na)
            pred[i] = float(self.model.measure(f.theta, ea, na))
            f.n_updates += 1
            take = f.seen % self.config.decimation == 0
            f.seen += 1
            if take:
                f.queue.append((float(ea), float(na), float(zz)))
                if len(f.queue) >= self.config.min_samples:
                    self._fit(f)
        return pred, skipped, bad

    def update(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike) -> NDArray:
        """Offer one sample (ENU [m], energy rate [m/s], dt [s]) in calm air; returns the
        current fit ``[..., 4]``."""
        self._offer(east_m, north_m, w_hat_mps, dt_s, 0.0, 0.0)
        return self.state

    def step(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike, *,
             wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> UpdateInfo:  # fmt: skip
        """Offer one sample in an air mass moving at the wind (ENU [m/s]); what it did.

        ``predicted_mps`` is the previous fit's energy rate at the aircraft, the innovation
        the measurement minus it; ``innovation_var`` is not defined for a batch fit (NaN).
        """
        z = self._per_filter(w_hat_mps, "w_hat_mps")
        pred, skipped, bad = self._offer(east_m, north_m, w_hat_mps, dt_s, wind_east_mps, wind_north_mps)
        est = self.estimate
        return UpdateInfo(
            state=est.as_array(),
            covariance=est.covariance,
            predicted_mps=self._out(pred),
            innovation_mps=self._out(np.where(skipped, np.nan, z - pred)),
            innovation_var=self._out(np.full(len(self._fits), np.nan)),
            soft_reset=self._out(np.zeros(len(self._fits), dtype=bool)),
            skipped=self._out(skipped),
            estimate=est,
            bad_wind=self._out(bad),
        )

    def run(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike, *,
            wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> FilterHistory:  # fmt: skip
        """Feed a whole sequence ``[T]`` or ``[T, M]`` (``dt_s`` and the wind may be scalars);
        the history after each sample (``.state [T, ..., 4]``)."""
        return run_by_steps(self.step, east_m, north_m, w_hat_mps, dt_s, wind_east_mps, wind_north_mps)

    def __repr__(self) -> str:
        shape = "single" if self.batch is None else f"batch={self.batch}"
        return f"BatchThermalFit(preset={self.preset.name}, model={self.model.name}, {shape}, queue={self.config.queue_size})"
