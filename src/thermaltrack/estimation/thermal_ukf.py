"""The thermal filter: a 4-state UKF on [W, R, x, y] (thesis section 3.5, Appendix A.2).

State (eq. 3.29): thermal strength W [m/s], radius R [m], centre east x and north y [m]
in the local ENU frame. Zero dynamics (eq. 3.30): the prediction only adds process noise
(eq. 3.31). One scalar measurement per step, the energy rate w_hat [m/s] at the
aircraft's position, modelled by Wharington or Gedeon (eq. 3.33-3.35).

On top of the estimator sit the thesis's ad-hoc rules (section 4.3, Appendix A.1), both
set by the preset: clamps on W and R, and a soft reset ("reboot") to the aircraft's
position when it is farther than the reset distance from the estimated centre.
"""
from __future__ import annotations

import weakref

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..constants import MAX_DT_S, MAX_POSITION_M, MAX_W_HAT_MPS
from ..errors import ConfigurationError
from ..models.filter_models import FilterModel
from ..presets import TABLE_4_1, ThermalFilterPreset
from .contract import (
    REASON_GATED,
    REASON_NOT_FINITE,
    FilterHistory,
    ThermalEstimate,
    UpdateInfo,
    drift_centre,
    sanitize_wind,
)
from . import kernel_aot
from .sigma_points import MerweScaledSigmaPoints
# the step's rules (thermal_step.py); finish_step, prepare_step, run_by_steps and per_filter are
# re-exported for the modules that import them from here
from .thermal_step import (  # noqa: F401
    BatchedThermalFilter,
    _is_zero,
    _reported,
    _wind_at,
    covariance_ok,
    finish_step,
    gate_inputs,
    input_reasons,
    per_filter,
    prepare_step,
    run_by_steps,
    sequence_inputs,
    sequence_winds,
    step_info,
    thermal_step_reference,
    update_decision,
    validate_dt,
)

__all__ = ["ThermalUKF", "UpdateInfo", "FilterHistory", "thermal_step_reference", "validate_dt", "gate_inputs",
           "covariance_ok", "update_decision", "input_reasons"]


#: scalar types the single-filter fast path takes without conversion
_FAST_SCALARS = frozenset({float, np.float64})


def _choose_backend(backend: str, model: FilterModel) -> tuple[str, str]:
    """(backend, reason) for ``backend="auto"|"numba"|"numpy"``."""
    if backend not in ("auto", "numba", "numpy"):
        raise ConfigurationError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    if backend == "numpy":
        return "numpy", "requested"
    from .kernel_layout import supports_model

    if supports_model(model) and kernel_aot.load() is not None:
        # built ahead of time from these kernels (kernel_aot.py): numba is installed, and
        # a whole-flight run of one filter needs no numba import
        return "numba", "compiled kernels (thermaltrack.estimation.kernels; one filter's run built ahead of time)"
    from . import kernels

    if not kernels.NUMBA_AVAILABLE:
        reason = kernels.NUMBA_UNAVAILABLE_REASON
    elif not kernels.supports_model(model):
        reason = f"the compiled kernels implement the built-in models only, not {model.name!r}"
    else:
        return "numba", "compiled kernels (thermaltrack.estimation.kernels)"
    if backend == "numba":
        raise ConfigurationError(f"backend 'numba' unavailable: {reason}")
    return "numpy", reason


class _NumpyStore:
    """The numpy backend's filter: plain mean ``x [M, 4]``, covariance ``P [M, 4, 4]``,
    flags, counters and what the last step did (no packed rows, nothing from the kernels)."""

    def __init__(self, m: int, preset: ThermalFilterPreset) -> None:
        self.x = np.full((m, 4), np.nan)
        self.P = np.broadcast_to(preset.initial_covariance_matrix, (m, 4, 4)).copy()
        self.init = np.zeros(m, dtype=bool)
        self.counts = {k: np.zeros(m, dtype=np.int64) for k in _COUNTERS}
        self.last = {k: np.full(m, np.nan) for k in ("predicted_mps", "innovation_mps", "innovation_var")}
        self.last.update(soft_reset=np.zeros(m, dtype=bool), skipped=np.zeros(m, dtype=bool))
        self.last["bad_wind"] = np.zeros(m, dtype=bool)
        self.last["reason"] = np.zeros(m, dtype=np.int8)

    def place(self, sel: NDArray, x: NDArray, P: NDArray) -> None:
        self.x[sel] = x
        self.P[sel] = P
        self.init[sel] = True

    def export(self) -> dict:
        return {"x": self.x.copy(), "P": self.P.copy(), "init": self.init.copy(),
                "counts": {k: v.copy() for k, v in self.counts.items()}}  # fmt: skip

    def load(self, d: dict) -> None:
        self.x[...], self.P[...], self.init[...] = d["x"], d["P"], d["init"]
        for k, v in d["counts"].items():
            if k in self.counts:
                self.counts[k][...] = v


#: the estimator's counters, by name (ThermalEstimate)
_COUNTERS = ("n_updates", "n_skipped", "n_soft_resets", "n_bad_wind", "n_gated", "n_guarded")


class _NumbaStore:
    """The compiled backend's filter: one packed row of ``kernels.WIDTH`` floats per filter
    (mean, covariance, flags, counters, last step, reported state) and the parameter vector.

    For one filter both live in one buffer, whose address the streaming entry takes."""

    def __init__(self, m: int, preset: ThermalFilterPreset, model: FilterModel, points: MerweScaledSigmaPoints,
                 single: bool) -> None:  # fmt: skip
        from . import kernel_layout

        self.k = k = kernel_layout  # the layouts only: numba is imported when a kernel runs
        self.params = k.pack_params(preset, model, points)
        self.S = k.new_state(m, self.params)
        self.addr = None
        if single:
            # the single-filter streaming fast path: one numba call, scalars in, status
            # out, parameters and row in one buffer (params and S are views of it)
            self.buf = np.concatenate([self.params, self.S[0]])
            self.params = self.buf[: k.N_PARAMS]
            self.S = self.buf[k.N_PARAMS :].reshape(1, k.WIDTH)
            self.addr = self.buf.ctypes.data  # the buffer lives as long as the filter
        self._counter_cols = dict(zip(_COUNTERS, (k.N_UPDATES, k.N_SKIPPED, k.N_RESETS, k.N_BAD_WIND, k.N_GATED,
                                                  k.N_GUARDED)))  # fmt: skip

    @property
    def x(self) -> NDArray:
        return self.S[:, self.k.X0 : self.k.X0 + 4]

    @property
    def P(self) -> NDArray:
        return self.S[:, self.k.P0 : self.k.P0 + 16].reshape(self.S.shape[0], 4, 4)

    @property
    def init(self) -> NDArray:
        return self.S[:, self.k.INIT] != 0.0

    @property
    def counts(self) -> dict[str, NDArray]:
        return {name: self.S[:, col].astype(np.int64) for name, col in self._counter_cols.items()}

    @property
    def last(self) -> dict[str, NDArray]:
        k, S = self.k, self.S
        return {"predicted_mps": S[:, k.PRED].copy(), "innovation_mps": S[:, k.INNOV].copy(),
                "innovation_var": S[:, k.INNOV_VAR].copy(), "soft_reset": S[:, k.SOFT_RESET] != 0.0,
                "skipped": S[:, k.SKIPPED] != 0.0, "reason": S[:, k.REASON].astype(np.int8)}  # fmt: skip

    def place(self, sel: NDArray, x: NDArray, P: NDArray, reported: NDArray) -> None:
        k = self.k
        self.S[sel, k.X0 : k.X0 + 4] = x
        self.S[sel, k.P0 : k.P0 + 16] = P.reshape(-1, 16)
        self.S[sel, k.REP : k.REP + 4] = reported
        self.S[sel, k.INIT] = 1.0

    def export(self) -> dict:
        return {"x": self.x.copy(), "P": self.P.copy(), "init": self.init.copy(), "counts": self.counts}

    def load(self, d: dict, reported: NDArray) -> None:
        k = self.k
        self.S[:, k.X0 : k.X0 + 4] = d["x"]
        self.S[:, k.P0 : k.P0 + 16] = np.asarray(d["P"]).reshape(-1, 16)
        self.S[:, k.REP : k.REP + 4] = reported
        self.S[:, k.INIT] = np.asarray(d["init"], dtype=float)
        for name, col in self._counter_cols.items():
            self.S[:, col] = d["counts"].get(name, 0)  # a filter saved before the counter existed: 0


class ThermalUKF(BatchedThermalFilter):
    """Streaming thermal tracker, one filter or a batch of independent filters.

    Parameters
    ----------
    preset : a :class:`~thermaltrack.presets.ThermalFilterPreset` or its name
        (default ``TABLE_4_1``, the open-loop configuration)
    model : ``"wharington"`` or ``"gedeon"`` (or a :class:`FilterModel`), the measurement
        model inside the filter (eq. 3.34, 3.35)
    batch : ``None`` for one filter (state ``[4]``), or ``M`` for ``M`` independent filters
        (state ``[M, 4]``); every per-step argument is then a scalar or an ``[M]`` array
    backend : ``"auto"`` (default) runs the compiled kernels of
        :mod:`thermaltrack.estimation.kernels` when numba is installed and the model is a
        built-in one, else the numpy reference :func:`thermal_step_reference`;
        ``"numba"`` insists on the kernels, ``"numpy"`` on the reference. Both give the
        same numbers (to rounding, tested); :attr:`backend_reason` says why one was chosen.

    Examples
    --------
    >>> from thermaltrack import ThermalUKF, presets
    >>> f = ThermalUKF(preset=presets.TABLE_4_1, model="wharington")
    >>> f.reset(0.0, 0.0)
    >>> state = f.update(10.0, 5.0, 1.2, 0.05)   # east_m, north_m, w_hat_mps, dt_s
    >>> info = f.step(10.5, 5.0, 1.3, 0.05, wind_east_mps=3.0, wind_north_mps=0.0)
    >>> round(float(info.estimate.radius_m), 1)
    100.0

    It implements the :class:`~thermaltrack.estimation.contract.ThermalEstimator`
    contract: :attr:`estimate` is the named record, ``step``/``run`` take the wind (the
    drift, see :mod:`~thermaltrack.estimation.contract`). A filter that was never reset
    starts at the aircraft's position on its first update, as the thesis initialises it
    (no prior knowledge of the thermal). Samples with a NaN position or energy rate are
    skipped and counted in :attr:`n_skipped`; ``dt_s <= 0`` raises ``ValueError``.
    """

    def __init__(
        self,
        preset: ThermalFilterPreset | str = TABLE_4_1,
        model: FilterModel | str = "wharington",
        batch: int | None = None,
        backend: str = "auto",
    ) -> None:
        m = self._configure(preset, model, batch)
        self.points = MerweScaledSigmaPoints(4, self.preset.alpha, self.preset.beta, self.preset.kappa)
        self.backend, self.backend_reason = _choose_backend(backend, self.model)
        self._stream = None
        self._fast_update = None
        self._gated = None  # n_rejected, n_dt_capped (counted before the kernels)
        self._input_reason = None  # the last step's input rejections (contract.REASONS codes)
        if self.backend == "numba":
            self._store = _NumbaStore(m, self.preset, self.model, self.points, single=self.batch is None)
            self._params, self._S = self._store.params, self._store.S
            if self.batch is None:
                self._stream_wind = None  # compiled on the first step in wind
                self._addr = self._store.addr
                self._rep = self._S[0, self._store.k.REP : self._store.k.REP + 4]
                self._fast_update = self._streaming_update()
                if type(self).update is ThermalUKF.update:
                    self.update = self._fast_update  # skips the method below: one call fewer
        else:
            self._store = _NumpyStore(m, self.preset)

    @property
    def _kernels(self):
        """The compiled kernels module, imported (numba with it) when a kernel first runs."""
        from . import kernels

        return kernels

    def _streaming_update(self):
        """:meth:`update` for one compiled filter as a plain function bound to this filter's
        entry point, buffer address and reported-state view: it skips Python's method
        binding and three attribute lookups a call (3-8 % of a call here, in four paired
        runs of 30 windows). The one place the fast path is written: :meth:`update`
        calls it too (a subclass that overrides ``update`` keeps its own)."""
        addr, copy, fast = self._addr, self._rep.copy, _FAST_SCALARS
        owner = weakref.ref(self)  # no reference cycle: the filter is freed as before

        def stream(*args):  # the first call makes the entry (a filter that only runs whole
            nonlocal stream  # sequences, as thermaltrack track's, never loads numba for it)
            from . import kernels

            stream = kernels.stream_entry()
            if (f := owner()) is not None:
                f._stream = stream
            return stream(*args)

        def general(east_m, north_m, w_hat_mps, dt_s):
            f = owner()
            f._advance(east_m, north_m, w_hat_mps, dt_s)
            return f.state

        wmax, pmax, dtmax = MAX_W_HAT_MPS, MAX_POSITION_M, MAX_DT_S

        def update(east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike) -> NDArray:
            # inside the bounds (gate_inputs) straight to the kernel; anything else (NaN too)
            # through the general path, which gates and counts
            if (type(dt_s) in fast and -wmax <= w_hat_mps <= wmax and -pmax <= east_m <= pmax
                    and -pmax <= north_m <= pmax and dt_s <= dtmax):
                try:
                    status = stream(addr, east_m, north_m, w_hat_mps, dt_s)
                except TypeError:  # not plain numbers: the general path sorts them out
                    return general(east_m, north_m, w_hat_mps, dt_s)
                if status < 0:
                    validate_dt(dt_s)  # raises, naming the value
                return copy()
            return general(east_m, north_m, w_hat_mps, dt_s)

        update.__doc__ = ThermalUKF.update.__doc__
        return update

    # -- copying and pickling -----------------------------------------------------------
    # The compiled entry point and the kernels module are not data, and the views into the
    # streaming buffer must point into the copy's own buffer: a copy is a new filter of the
    # same configuration given the same filter (copy.deepcopy, pickle, multiprocessing),
    # in a form either backend loads.
    def __getstate__(self) -> dict:
        return {"preset": self.preset, "model": self.model, "batch": self.batch, "backend": self.backend,
                "filter": self._store.export(), "input_counts": getattr(self, "_gated", None)}  # fmt: skip

    def __setstate__(self, state: dict) -> None:
        backend = state["backend"]
        if backend == "numba" and _choose_backend("auto", state["model"])[0] != "numba":
            backend = "auto"  # unpickled where numba is missing: the same filter on numpy
        self.__init__(state["preset"], state["model"], state["batch"], backend)
        self._load(state["filter"])
        g = state.get("input_counts")
        self._gated = None if g is None else {k: np.array(v) for k, v in g.items()}

    def _load(self, d: dict) -> None:
        if self.backend == "numba":
            self._store.load(d, _reported(np.asarray(d["x"], dtype=float), self.preset))
        else:
            self._store.load(d)

    # -- shape helpers ------------------------------------------------------------------
    @property
    def _m(self) -> int:
        return self._store.x.shape[0]

    @property
    def _x(self) -> NDArray:
        """The filter's own (unclamped) mean ``[M, 4]`` (a view)."""
        return self._store.x

    @property
    def _P(self) -> NDArray:
        """The covariance ``[M, 4, 4]`` (a view)."""
        return self._store.P

    # -- public state (``state``, ``covariance``: BatchedThermalFilter) -------------------
    @property
    def estimate(self) -> ThermalEstimate:
        """The reported estimate by name (clamped), its covariance and the counters."""
        c = dict(self._store.counts, n_rejected=self.n_rejected, n_dt_capped=self.n_dt_capped)
        return ThermalEstimate.from_array(self.state, self.covariance, **{k: self._out(v) for k, v in c.items()})

    @property
    def initialized(self) -> NDArray | bool:
        return self._out(np.array(self._store.init))

    @property
    def n_updates(self) -> NDArray:
        """Updates made, per filter ``[M]`` (``[1]`` for a single filter)."""
        return self._store.counts["n_updates"].copy()

    @property
    def n_skipped(self) -> NDArray:
        """Samples skipped for a NaN, per filter ``[M]``."""
        return self._store.counts["n_skipped"].copy()

    @property
    def n_soft_resets(self) -> NDArray:
        """Soft resets, per filter ``[M]``."""
        return self._store.counts["n_soft_resets"].copy()

    def _count_gated(self, rejected: ArrayLike, capped: ArrayLike) -> None:
        """Add per-filter counts (arrays of size 1 or M) of rejected samples and capped steps."""
        m = self._m
        if self._gated is None:
            self._gated = {"n_rejected": np.zeros(m, dtype=np.int64), "n_dt_capped": np.zeros(m, dtype=np.int64)}
        for key, v in (("n_rejected", rejected), ("n_dt_capped", capped)):
            self._gated[key] += np.broadcast_to(np.asarray(v, dtype=np.int64).reshape(-1), (m,))

    @property
    def n_rejected(self) -> NDArray:
        """Samples rejected as outside physical bounds (``gate_inputs``: |w_hat| > 50 m/s,
        |position| > 10,000 km), per filter; they are also in :attr:`n_skipped`."""
        g = getattr(self, "_gated", None)
        return np.zeros(self._m, dtype=np.int64) if g is None else g["n_rejected"].copy()

    @property
    def n_gated(self) -> NDArray:
        """Samples refused by the innovation gate (nu^2 / Pz above ``preset.innovation_gate``:
        the filter predicted over the step and kept its mean), per filter ``[M]``."""
        return self._store.counts["n_gated"].copy()

    @property
    def n_guarded(self) -> NDArray:
        """Updates undone by the guard (the state would not be finite or the covariance not
        positive definite: state and covariance kept as before the update), per filter ``[M]``."""
        return self._store.counts["n_guarded"].copy()

    @property
    def n_dt_capped(self) -> NDArray:
        """Steps whose ``dt_s`` was capped to ``MAX_DT_S`` (one hour), per filter."""
        g = getattr(self, "_gated", None)
        return np.zeros(self._m, dtype=np.int64) if g is None else g["n_dt_capped"].copy()

    @property
    def n_bad_wind(self) -> NDArray:
        """Steps whose wind was refused (non-finite or faster than MAX_WIND_MPS), per filter ``[M]``."""
        return self._store.counts["n_bad_wind"].copy()

    # -- resets -------------------------------------------------------------------------
    def _place(self, sel: NDArray, x: NDArray, P: NDArray) -> None:
        if self.backend == "numba":
            self._store.place(sel, x, P, _reported(x, self.preset))
        else:
            self._store.place(sel, x, P)

    def reset(self, east_m: ArrayLike, north_m: ArrayLike, mask: ArrayLike | None = None) -> None:
        """Full reset: state [W0, R0, east, north] and P0 of the preset, counters kept.

        ``mask`` (``[M]`` bool) resets only some filters of a batch.
        """
        e = self._per_filter(east_m, "east_m")
        n = self._per_filter(north_m, "north_m")
        sel = np.ones(self._m, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(self._m)
        if not np.all(np.isfinite(e[sel]) & np.isfinite(n[sel])):
            raise ValueError("reset position must be finite")
        x = self.preset.initial_state(e[sel], n[sel])
        self._place(sel, x, np.broadcast_to(self.preset.initial_covariance_matrix, (x.shape[0], 4, 4)))

    def set_state(self, state: ArrayLike, covariance: ArrayLike) -> None:
        """Set the state ``[..., 4]`` and covariance ``[..., 4, 4]`` directly."""
        x = np.array(state, dtype=float).reshape(self._m, 4)
        P = np.array(covariance, dtype=float).reshape(self._m, 4, 4)
        self._place(np.ones(self._m, dtype=bool), x, 0.5 * (P + np.swapaxes(P, -1, -2)))

    # -- the step -----------------------------------------------------------------------
    def _advance(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike,
                 wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> None:  # fmt: skip
        """One step for every filter; results land in the filter's store."""
        dt = self._per_filter(validate_dt(dt_s), "dt_s")
        e = self._per_filter(east_m, "east_m")
        n = self._per_filter(north_m, "north_m")
        z = self._per_filter(w_hat_mps, "w_hat_mps")
        self._input_reason = None
        e0, n0, z0 = e, n, z
        e, n, z, dt, rejected, capped = gate_inputs(e, n, z, dt)
        self._count_gated(rejected, capped)
        if np.any(rejected):
            self._input_reason = input_reasons(e0, n0, z0)
        windy = not (_is_zero(wind_east_mps) and _is_zero(wind_north_mps))
        if windy:
            we = self._per_filter(wind_east_mps, "wind_east_mps")
            wn = self._per_filter(wind_north_mps, "wind_north_mps")
        if self.backend == "numba":
            if windy and self.batch is None:  # one filter: the streaming entry with the wind
                if self._stream_wind is None:
                    self._stream_wind = self._kernels.stream_entry(wind=True)
                self._stream_wind(self._addr, float(e[0]), float(n[0]), float(z[0]), float(dt[0]),
                                  float(we[0]), float(wn[0]))  # fmt: skip
            elif windy:
                self._kernels.batch_update(self._params, self._S, e, n, z, dt, we, wn)
            else:
                self._kernels.batch_update(self._params, self._S, e, n, z, dt)
            return
        st = self._store
        x = st.x.copy()
        bad = np.zeros(self._m, dtype=bool)
        if windy:  # the drift first (contract.py), so a fresh placement is not drifted
            we, wn, bad = sanitize_wind(we, wn)
            x = drift_centre(x, we, wn, dt)
        fresh = ~st.init & np.isfinite(e) & np.isfinite(n)
        if np.any(fresh):
            x[fresh] = self.preset.initial_state(e[fresh], n[fresh])
            st.P[fresh] = self.preset.initial_covariance_matrix
            st.init[fresh] = True
        x, P, info = thermal_step_reference(x, st.P.copy(), e, n, z, dt, self.preset, self.model, self.points)
        st.x[...] = x
        st.P[...] = P
        st.last.update({k: info[k] for k in ("predicted_mps", "innovation_mps", "innovation_var",
                                             "soft_reset", "skipped", "reason")})  # fmt: skip
        st.last["bad_wind"] = bad
        st.counts["n_updates"] += ~info["skipped"] & (info["reason"] == 0)
        st.counts["n_gated"] += info["reason"] == REASON_GATED
        st.counts["n_guarded"] += info["reason"] >= REASON_NOT_FINITE
        st.counts["n_skipped"] += info["skipped"]
        st.counts["n_soft_resets"] += info["soft_reset"]
        st.counts["n_bad_wind"] += bad

    def step(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike, *,
             wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> UpdateInfo:  # fmt: skip
        """One drift + predict + update at the aircraft's position, with the preset's rules.

        Parameters
        ----------
        east_m, north_m : aircraft position in the local ENU frame [m]
        w_hat_mps : measured energy rate (atmospheric specific power) [m/s]
        dt_s : time since the previous sample [s], > 0
        wind_east_mps, wind_north_mps : the air mass's velocity over the ground during the
            step (ENU [m/s]); the centre drifts with it (contract.py). A non-finite or
            absurd wind is no drift, counted in :attr:`n_bad_wind`.
        """
        before = self._store.counts["n_bad_wind"].copy()
        self._advance(east_m, north_m, w_hat_mps, dt_s, wind_east_mps, wind_north_mps)
        last = self._store.last
        est = self.estimate
        code = last["reason"]
        if self._input_reason is not None:
            code = np.where(self._input_reason != 0, self._input_reason, code)
        return step_info(est, self._out, last, self._store.counts["n_bad_wind"] != before, code)

    def update(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike) -> NDArray:
        """One predict + update in calm air (see :meth:`step`, which also takes the wind);
        returns the reported state ``[..., 4]``.

        For a single filter given Python floats this is one call into the compiled
        kernel (the streaming fast path, :meth:`_streaming_update`); anything else goes
        through :meth:`step`'s argument handling.
        """
        if self._fast_update is not None:
            return self._fast_update(east_m, north_m, w_hat_mps, dt_s)
        self._advance(east_m, north_m, w_hat_mps, dt_s)
        return self.state

    def run(self, east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, dt_s: ArrayLike, *,
            wind_east_mps: ArrayLike = 0.0, wind_north_mps: ArrayLike = 0.0) -> FilterHistory:  # fmt: skip
        """Run over a whole sequence: inputs ``[T]`` or ``[T, M]`` (``dt_s`` and the wind may
        be scalars).

        Returns the history after each step. Equivalent to calling :meth:`step` T times
        (the compiled backend runs the whole sequence in one kernel call, filters in
        parallel threads).
        """
        e, n, z, dt = sequence_inputs(east_m, north_m, w_hat_mps, dt_s)
        T = e.shape[0]
        we, wn, windy = sequence_winds(wind_east_mps, wind_north_mps, T)
        if self.backend == "numba":
            return self._run_compiled(e, n, z, dt, we, wn, windy)
        states, covs, innov, resets, skips = [], [], [], [], []
        for k in range(T):
            if windy:
                info = self.step(e[k], n[k], z[k], dt[k], wind_east_mps=_wind_at(we, k), wind_north_mps=_wind_at(wn, k))
            else:
                info = self.step(e[k], n[k], z[k], dt[k])
            states.append(info.state)
            covs.append(info.covariance)
            innov.append(info.innovation_mps)
            resets.append(info.soft_reset)
            skips.append(info.skipped)
        return FilterHistory(np.array(states), np.array(covs), np.array(innov), np.array(resets), np.array(skips))

    def _run_compiled(self, e: NDArray, n: NDArray, z: NDArray, dt: NDArray, we: NDArray, wn: NDArray,
                      windy: bool) -> FilterHistory:  # fmt: skip
        T, m = e.shape[0], self._m

        def per_step(a: NDArray, name: str) -> NDArray:
            if a.ndim == 0:
                return np.full((T, m), float(a))
            if a.ndim == 1 or (a.ndim == 2 and a.shape[1] == 1 and m == 1):
                a = a.reshape(T, -1)
            if a.ndim != 2 or a.shape[0] != T or a.shape[1] not in (1, m):
                raise ValueError(f"{name} must have shape ({T},) or ({T}, {m}), got shape {a.shape}")
            return np.ascontiguousarray(np.broadcast_to(a, (T, m)))

        e, n, z, dt = (per_step(a, name) for a, name in ((e, "east_m"), (n, "north_m"), (z, "w_hat_mps"), (dt, "dt_s")))
        validate_dt(dt)
        e, n, z, dt, rejected, capped = gate_inputs(e, n, z, dt)  # the rule step() applies, per sample
        self._count_gated(rejected.sum(axis=0), capped.sum(axis=0))
        wind = {}
        if windy:
            wind = {"wind_east_mps": per_step(we, "wind_east_mps"), "wind_north_mps": per_step(wn, "wind_north_mps")}
        aot = kernel_aot.load() if m == 1 and kernel_aot.use_for_run(T) else None
        if aot is not None:  # the same loop built ahead of time: no numba start (kernel_aot.py)
            out = kernel_aot.run_one(aot, self._params, self._S, e, n, z, dt, **wind)
        else:
            out = self._kernels.run_filters(self._params, self._S, e, n, z, dt, keep="all", **wind)
        if self.batch is None:
            out = {key: val[:, 0] for key, val in out.items()}
        return FilterHistory(out["state"], out["covariance"], out["innovation_mps"], out["soft_reset"], out["skipped"])

    def __repr__(self) -> str:
        shape = "single" if self.batch is None else f"batch={self.batch}"
        return f"ThermalUKF(preset={self.preset.name}, model={self.model.name}, {shape}, backend={self.backend})"


