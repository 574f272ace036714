"""The compiled kernels' data layouts (parameter vector, state row, status codes) and
the packing of a preset into them, without numba: what :mod:`.kernels` compiles against
and what a filter on the compiled backend holds, so that a filter can be made, and its
rows read, before numba is imported (or without it, through :mod:`.kernel_aot`'s
ahead-of-time build). :mod:`.kernels` re-exports every name here; numba freezes them as
its globals when it compiles.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..constants import MIN_PIVOT_RATIO, MIN_VARIANCE_RATIO
from ..models.filter_models import FilterModel, gedeon_from_d2, wharington_from_d2
from ..presets import NOISE_SCALINGS, ThermalFilterPreset
from .sigma_points import MerweScaledSigmaPoints

#: the compiled kernels' model codes (FilterModel.name -> code): the parameter vector's
#: _MODEL here and offline_kernels' model argument
MODEL_CODES = {"wharington": 0, "gedeon": 1}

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
_MODEL = 23  # 0 Wharington, 1 Gedeon (MODEL_CODES)
_GATE = 24  # innovation gate on nu^2 / Pz (inf: off)
_PIVOT = 25  # MIN_PIVOT_RATIO: the guard's smallest relative pivot of an accepted covariance
_VRATIO = 26  # MIN_VARIANCE_RATIO: the guard's smallest P+_jj / P-_jj
N_PARAMS = 27

# state row
X0 = 0  # 0..3 mean [W, R, x, y]
P0 = 4  # 4..19 covariance, row-major
INIT = 20  # 1.0 once the filter has been placed at the aircraft
N_UPDATES, N_SKIPPED, N_RESETS = 21, 22, 23
PRED, INNOV, INNOV_VAR, SOFT_RESET, SKIPPED = 24, 25, 26, 27, 28
REP = 29  # 29..32 reported (clamped) state
_PP = 33  # 33..48 scratch: predicted covariance
_L = 49  # 49..64 scratch: its factor
N_BAD_WIND = 65  # steps whose wind was refused (non-finite or faster than MAX_WIND_MPS)
N_GATED = 66  # samples refused by the innovation gate (predicted over, mean kept)
N_GUARDED = 67  # updates undone by the guard (state not finite / covariance not positive definite)
REASON = 68  # why the last step did not update: contract.REASON_* (0: it did, or a plain skip)
WIDTH = 72

# the guard's decision (_decide): use the update, or the contract.REASON_* code of why not
# (the kernels decide these three; the input bounds are decided before them)
USE_UPDATE = 0

STATUS_UPDATED = 0
STATUS_RESET = 1  # soft reset, then updated
STATUS_SKIPPED = 2  # NaN sample, nothing changed
STATUS_GATED = 3  # innovation gate: predicted over, mean kept
STATUS_GUARDED = 4  # the update was undone by the guard (kept as before the update)
STATUS_BAD_DT = -1  # dt not finite or <= 0, nothing changed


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
    p[_GATE] = preset.innovation_gate_value
    p[_PIVOT] = MIN_PIVOT_RATIO
    p[_VRATIO] = MIN_VARIANCE_RATIO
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


_EMPTY_STATE = np.empty((0, 0, 4))
_EMPTY_COV = np.empty((0, 0, 4, 4))
_EMPTY_1 = np.empty((0, 0))
_EMPTY_B = np.empty((0, 0), dtype=np.bool_)


def _wind_inputs(wind_east_mps, wind_north_mps, shape):
    """(we, wn, windy) for the drivers: ``[T, M]`` contiguous float64, or empty and
    ``windy=False`` when there is no wind (then the calm-air code runs, bit for bit)."""
    if wind_east_mps is None and wind_north_mps is None:
        return _EMPTY_1, _EMPTY_1, False
    we = np.zeros(shape) if wind_east_mps is None else wind_east_mps
    wn = np.zeros(shape) if wind_north_mps is None else wind_north_mps
    we = np.ascontiguousarray(np.broadcast_to(np.asarray(we, dtype=np.float64), shape))
    wn = np.ascontiguousarray(np.broadcast_to(np.asarray(wn, dtype=np.float64), shape))
    if not (np.any(we) or np.any(wn)):  # all zero (NaN counts as non-zero: it is counted)
        return _EMPTY_1, _EMPTY_1, False
    return we, wn, True
