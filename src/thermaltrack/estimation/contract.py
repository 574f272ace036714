"""The estimator contract: one named state record and one protocol for every thermal estimator.

:class:`ThermalEstimate` is what an estimator knows about the thermal, by name: strength
W [m/s], radius R [m], centre east x and north y [m] in the local ENU frame (the thesis's
state, eq. 3.29), its covariance and the estimator's counters. Callers read these fields,
never a position in an array; :meth:`ThermalEstimate.as_array` gives the thesis's order
(W, R, x, y) where an array is wanted (plots, exports).

:class:`ThermalEstimator` is the protocol :class:`~thermaltrack.estimation.ThermalUKF`,
:class:`~thermaltrack.estimation.ThermalEKF` and
:class:`~thermaltrack.estimation.BatchThermalFit` implement: ``reset``, ``step``, ``run``
and ``estimate``, with the per-step inputs named, the drift among them.

Drift. ``wind_east_mps, wind_north_mps`` is the air mass's horizontal velocity over the
ground (ENU [m/s]) during the step. The thesis's zero dynamics (eq. 3.30) hold in the air
mass, so over the ground the centre moves with it: the predict step is

    x- = x + u_east dt,  y- = y + u_north dt,  W- = W,  R- = R,   P- = P + Rv (eq. 3.31)

(a known translation: the covariance is unchanged by it). The drift is applied first, to
the previous estimate, so that everything after it (the soft-reset test, a placement at
the aircraft, the update) sees the thermal where it is at this sample's time. That makes
the filter in a uniformly moving air mass exactly the still-air filter run in the
air-mass frame (positions minus the accumulated drift), which the tests check for every
backend. A skipped sample (NaN position or energy rate) still drifts: the air moved.
Wind 0 (the default) gives exactly the thesis's filter. A non-finite wind, or one faster
than :data:`~thermaltrack.constants.MAX_WIND_MPS`, is treated as no drift for that step
and counted in ``n_bad_wind``; it never reaches the state.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..constants import MAX_WIND_MPS

__all__ = [
    "ThermalEstimate",
    "ThermalEstimator",
    "UpdateInfo",
    "FilterHistory",
    "STATE_FIELDS",
    "sanitize_wind",
    "drift_centre",
    "REASONS",
    "REASON_W_HAT",
    "REASON_POSITION",
    "REASON_GATED",
    "REASON_NOT_FINITE",
    "REASON_NOT_PD",
]

#: the fields of the thesis's state vector, in its order (eq. 3.29)
STATE_FIELDS = ("strength_mps", "radius_m", "east_m", "north_m")

#: why a step did not update the filter (:attr:`UpdateInfo.reason`; issue 12), by code:
#: 1, 2 the sample is outside physical bounds (rejected before the filter, counted in
#: ``n_rejected``; the bounds are in :mod:`thermaltrack.constants`); 3 the innovation gate
#: (``n_gated``: the filter predicted over the step and kept its mean); 4, 5 the guard
#: (``n_guarded``: the update was undone, state and covariance kept as before it).
#: "" (code 0): the update was made, or a NaN sample was skipped (``skipped``).
REASONS = ("", "w_hat outside bounds", "position outside bounds", "innovation gate",
           "update not finite", "covariance not positive definite")
REASON_W_HAT, REASON_POSITION, REASON_GATED, REASON_NOT_FINITE, REASON_NOT_PD = 1, 2, 3, 4, 5


@dataclass(frozen=True)
class ThermalEstimate:
    """A thermal estimate by name (eq. 3.29); arrays ``[M]`` for a batch, 0-d for one filter.

    Each field's meaning and unit stands beside it. The counters are ``None`` where unknown
    (e.g. one step of a recorded history) or where the estimator has none; the hygiene
    counters (issue 12) are the UKF's and the EKF's.
    """

    strength_mps: NDArray            #: W, the core updraft [m/s], as reported (the preset's clamps applied)
    radius_m: NDArray                #: R, the Gaussian's radius [m] (clamped as W)
    east_m: NDArray                  #: centre east in the local ENU frame [m]
    north_m: NDArray                 #: centre north in the local ENU frame [m]
    covariance: NDArray              #: ``[..., 4, 4]`` in the order (W, R, x, y) [SI units squared]
    n_updates: NDArray | None = None      #: measurement updates done
    n_skipped: NDArray | None = None      #: samples with a NaN position or energy rate (state unchanged)
    n_soft_resets: NDArray | None = None  #: soft resets (aircraft beyond the reset distance)
    n_bad_wind: NDArray | None = None     #: steps whose wind was not finite or above MAX_WIND_MPS (no drift)
    n_rejected: NDArray | None = None     #: samples outside physical bounds (hygiene)
    n_dt_capped: NDArray | None = None    #: steps capped to ``MAX_DT_S`` (hygiene)
    n_gated: NDArray | None = None        #: samples refused by the innovation gate (hygiene)
    n_guarded: NDArray | None = None      #: updates undone by the guard: non-finite or not positive definite

    def as_array(self) -> NDArray:
        """``[..., 4]`` in the thesis's order (W, R, x, y)."""
        return np.stack([np.asarray(getattr(self, f), dtype=float) for f in STATE_FIELDS], axis=-1)

    @classmethod
    def from_array(cls, state: ArrayLike, covariance: ArrayLike | None = None, **counters: ArrayLike) -> ThermalEstimate:
        """The named record of a state array ``[..., 4]`` (W, R, x, y); ``covariance``
        ``[..., 4, 4]`` or ``None`` (NaN). The one place that knows the positions."""
        s = np.asarray(state, dtype=float)
        if s.shape[-1:] != (4,):
            raise ValueError(f"a thermal state has 4 entries (W, R, x, y) on its last axis, got shape {s.shape}")
        cov = np.full(s.shape + (4,), np.nan) if covariance is None else np.asarray(covariance, dtype=float)
        return cls(s[..., 0], s[..., 1], s[..., 2], s[..., 3], cov, **counters)

    def distance_m(self, east_m: ArrayLike, north_m: ArrayLike) -> NDArray:
        """Horizontal distance [m] from the estimated centre to a point (ENU)."""
        return np.hypot(np.asarray(east_m, dtype=float) - self.east_m, np.asarray(north_m, dtype=float) - self.north_m)


@dataclass(frozen=True)
class UpdateInfo:
    """What one update did, per filter (leading batch shape of the filter, or scalars)."""

    state: NDArray  #: reported state [..., 4] (W, R, x, y) after the update (kept for old callers)
    covariance: NDArray  #: covariance [..., 4, 4] after the update
    predicted_mps: NDArray  #: predicted energy rate z_hat before the update
    innovation_mps: NDArray  #: w_hat - z_hat
    innovation_var: NDArray  #: innovation variance Pz (eq. 3.24)
    soft_reset: NDArray  #: bool, the filter was reset to the aircraft before this update
    skipped: NDArray  #: bool, the sample had a NaN and was skipped (the state only drifted)
    estimate: ThermalEstimate | None = None  #: the estimate after the step, by name
    bad_wind: NDArray | bool = False  #: bool, this step's wind was refused (no drift)
    #: why the sample was not used (:data:`REASONS`; "" when it was, or for a NaN skip)
    reason: NDArray | str = ""


@dataclass(frozen=True)
class FilterHistory:
    """A whole run: states ``[T, ..., 4]``, covariances ``[T, ..., 4, 4]`` and flags ``[T, ...]``."""

    state: NDArray
    covariance: NDArray
    innovation_mps: NDArray
    soft_reset: NDArray
    skipped: NDArray

    @property
    def estimate(self) -> ThermalEstimate:
        """The history by name: each field ``[T, ...]`` (counters unknown: ``None``)."""
        return ThermalEstimate.from_array(self.state, self.covariance)


@runtime_checkable
class ThermalEstimator(Protocol):
    """What every thermal estimator offers (ThermalUKF, ThermalEKF, BatchThermalFit).

    Positions are the aircraft's in the local ENU frame [m], ``w_hat_mps`` the measured
    energy rate [m/s], ``dt_s`` the time since the previous sample [s] (> 0), and the wind
    the air mass's velocity over the ground (ENU [m/s]) during the step (the drift, see
    the module docstring). Each argument is a scalar or an ``[M]`` array for a batch;
    ``run`` takes ``[T]`` or ``[T, M]``.
    """

    @property
    def estimate(self) -> ThermalEstimate: ...

    def reset(self, east_m: ArrayLike, north_m: ArrayLike, mask: ArrayLike | None = None) -> None: ...

    def step(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike, *,
             wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> UpdateInfo: ...  # fmt: skip

    def run(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike, *,
            wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> FilterHistory: ...  # fmt: skip


def sanitize_wind(wind_east_mps: ArrayLike, wind_north_mps: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """``(east, north, bad)``: the wind with every refused entry set to 0 and where that was.

    Refused: a non-finite component or a speed above :data:`MAX_WIND_MPS` (compared
    squared, as the compiled kernels do, so both refuse the same winds)."""
    we = np.asarray(wind_east_mps, dtype=float)
    wn = np.asarray(wind_north_mps, dtype=float)
    we, wn = np.broadcast_arrays(we, wn)
    with np.errstate(invalid="ignore", over="ignore"):
        ok = np.isfinite(we) & np.isfinite(wn) & (we * we + wn * wn <= MAX_WIND_MPS * MAX_WIND_MPS)
    return np.where(ok, we, 0.0), np.where(ok, wn, 0.0), ~ok


def drift_centre(x: NDArray, wind_east_mps: NDArray, wind_north_mps: NDArray, dt_s: NDArray) -> NDArray:
    """The predict step's drift for states ``x [B, 4]``: the centre moved by wind x dt
    (see the module docstring); a new array. The wind must be sanitized already."""
    out = np.array(x, dtype=float, copy=True)
    out[:, 2] = out[:, 2] + wind_east_mps * dt_s
    out[:, 3] = out[:, 3] + wind_north_mps * dt_s
    return out
