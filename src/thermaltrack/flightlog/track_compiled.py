"""The archive path's form of :func:`.tracking.track_flight`'s run and record cutting
(``track_flight(..., run_backend="compiled")``; the tracker and the numpy record cutting in
:mod:`.tracking` stay the reference, which ``thermaltrack track`` runs).

:func:`run_compiled` is ``ThermalTracker.run`` over a recorded flight without the tracker's and
the filter's objects: the steps in one compiled pass (:func:`.track_kernels.recorded_steps`), the
filter restarted at each gap as ``ThermalUKF.reset`` places it and run straight in its compiled
one-filter loop; :func:`cut_records_compiled` the near spans and the record rules in another
(:func:`.track_kernels.record_spans`). The same result bit for bit (tests/test_track_kernels.py);
docs/maps.md has what it saves.
"""
from __future__ import annotations

import numpy as np

from ..presets import ThermalFilterPreset
from .flight import Flight
from .tracking import ThermalRecord, _records_of
from .wind import WindSeries

__all__ = ["run_compiled", "cut_records_compiled"]


#: per (preset, model): the compiled filter's parameter vector, a fresh row and its model code
_RECORDED_FILTERS: dict[tuple[int, str], tuple[ThermalFilterPreset, np.ndarray, np.ndarray, int]] = {}


def _recorded_filter(preset: ThermalFilterPreset, model: str) -> tuple[np.ndarray, np.ndarray, int]:
    """``(params, fresh row, model code)`` of the compiled filter for ``preset`` and ``model``,
    from a :class:`~thermaltrack.estimation.ThermalUKF` made once (making one costs more than
    a flight's filter loop)."""
    key = (id(preset), str(model))
    hit = _RECORDED_FILTERS.get(key)
    if hit is None or hit[0] is not preset:
        from ..estimation.kernel_layout import _MODEL
        from ..estimation.thermal_ukf import ThermalUKF

        f = ThermalUKF(preset=preset, model=model, backend="numba")
        params = np.array(f._params, dtype=np.float64)
        hit = (preset, params, f._S[0].copy(), int(params[_MODEL] != 0.0))
        _RECORDED_FILTERS[key] = hit
    return hit[1], hit[2], hit[3]


def run_compiled(preset: ThermalFilterPreset, model: str, tel, w: np.ndarray, wind: WindSeries, source: str,
                 displacement: tuple[np.ndarray, np.ndarray] | None = None):
    """``ThermalTracker(preset, model, wind_source=source).run(tel, w_hat_mps=w,
    wind_mps=_step_wind(...))`` (track_flight's reference) without the tracker's and the
    filter's objects, whose construction and argument handling were most of a 1,800-fix
    flight's filter run (docs/maps.md): the steps, gaps, drift and input gating in one
    compiled pass (:func:`.track_kernels.recorded_steps`), the filter restarted at each gap
    as ``ThermalUKF.reset`` places it, straight in its compiled one-filter loop
    (:mod:`thermaltrack.estimation.kernels`, the loop ``ThermalUKF.run`` calls). The same
    numbers, bit for bit (tests/test_track_kernels.py). ``displacement``: the wind's
    displacement at every fix when the caller has it (else computed here). Returns the run
    and the steps."""
    from ..constants import MAX_DT_S, MAX_POSITION_M, MAX_W_HAT_MPS
    from ..control.tracker import WIND_SOURCES, TrackerRun
    from ..errors import ConfigurationError
    from ..estimation.kernel_aot import compiled, run_one_loops
    from ..estimation.kernel_layout import _EMPTY_1, _P0, _R0, _RHI, _RLO, _W0, _WHI, _WLO, INIT, P0, REP, X0

    recorded_steps = compiled("thermaltrack.flightlog.track_kernels").recorded_steps   # built ahead of time, else the JIT's

    if source not in WIND_SOURCES:   # ThermalTracker's own check
        raise ConfigurationError(f"ThermalTracker: wind_source must be one of {', '.join(WIND_SOURCES)}, got {source!r}")
    params, row, gedeon = _recorded_filter(preset, model)
    windy = not wind.is_calm_assumption
    if windy:
        de_all, dn_all = displacement if displacement is not None else wind.displacement(tel.time_s)
    else:
        de_all = dn_all = np.zeros(0)
    steps = recorded_steps(np.asarray(tel.time_s, float), np.asarray(tel.east_m, float), np.asarray(tel.north_m, float),
                           w, np.asarray(tel.alt_m, float), np.asarray(de_all, float), np.asarray(dn_all, float), windy,
                           MAX_W_HAT_MPS, MAX_POSITION_M, MAX_DT_S)
    idx, t, e, n, z, alt, dt, gap, we, wn, known, g, _, _ = steps
    m = idx.size
    ge, gn, gz, gdt = (g[i].reshape(m, 1) for i in range(4))
    X = np.empty((m, 1, 4))
    PP = np.empty((m, 1, 4, 4))
    innov = np.empty((m, 1))
    resets = np.empty((m, 1), dtype=np.bool_)
    skipped = np.empty((m, 1), dtype=np.bool_)
    s = row.copy()
    w0, r0 = float(params[_W0]), float(params[_R0])
    p_diag = params[_P0:_P0 + 4]
    wlo, whi, rlo, rhi = (float(params[i]) for i in (_WLO, _WHI, _RLO, _RHI))
    run_one = run_one_loops()[gedeon]   # built ahead of time, else the JIT's (kernels._RUN_ONE)
    cuts = np.flatnonzero(gap).tolist() + [m]
    for a, b in zip(cuts[:-1], cuts[1:]):
        # ThermalUKF.reset at the piece's first sample: the preset's W0, R0 there, P0, the clamped report
        s[X0:X0 + 4] = (w0, r0, e[a], n[a])
        s[P0:P0 + 16] = 0.0
        s[P0:P0 + 16:5] = p_diag
        s[REP:REP + 4] = (min(max(w0, wlo), whi), min(max(r0, rlo), rhi), e[a], n[a])
        s[INIT] = 1.0
        if windy and (np.any(we[a:b]) or np.any(wn[a:b])):
            wind_e, wind_n, piece_windy = we[a:b].reshape(-1, 1), wn[a:b].reshape(-1, 1), True
        else:
            wind_e = wind_n = _EMPTY_1
            piece_windy = False
        run_one(params, s, ge[a:b], gn[a:b], gz[a:b], gdt[a:b], wind_e, wind_n, piece_windy, 2,
                X[a:b], PP[a:b], innov[a:b], resets[a:b], skipped[a:b])
    run = TrackerRun(idx, t, dt, z, X.reshape(m, 4), PP.reshape(m, 4, 4), resets.reshape(m), gap, we, wn, known,
                     source, None, None)
    return run, steps


def cut_records_compiled(flight: Flight, run, wind: WindSeries, near_distance_m: float,
                          max_gap_s: float, rules: tuple[float, float, float]) -> tuple[list[ThermalRecord], np.ndarray]:
    """:func:`.tracking._near_span_bounds` and :func:`.tracking._cut_records_fast` in one compiled pass
    (:func:`.track_kernels.record_spans`), then the records (:func:`.tracking._records_of`).
    ``run``: :func:`run_compiled`'s; the steps' positions, altitudes and ground-track legs are
    taken again from the telemetry at the run's samples (the same values as
    :func:`.track_kernels.recorded_steps` gave the run: a record cut later need not keep them)."""
    from ..estimation.kernel_aot import compiled

    tk = compiled("thermaltrack.flightlog.track_kernels")   # built ahead of time, else the JIT's
    record_spans, turns = tk.record_spans, tk.turns

    min_duration_s, min_strength_mps, min_turn_deg = rules
    tel = flight.telemetry
    idx, t, z = run.index, run.time_s, run.w_hat_mps
    e, n = np.asarray(tel.east_m, float)[idx], np.asarray(tel.north_m, float)[idx]
    alt = np.asarray(tel.alt_m, float)[idx]
    d_east, d_north = np.empty(idx.size), np.empty(idx.size)
    d_east[:1] = d_north[:1] = np.nan   # recorded_steps' legs: none into the first step
    np.subtract(e[1:], e[:-1], out=d_east[1:])
    np.subtract(n[1:], n[:-1], out=d_north[1:])
    # _cut_records' turns: numpy's arctan2 over the flight (its last bit is numpy's, not libm's)
    dpsi = turns(np.arctan2(d_east, d_north))
    s0, s1, gain, mean_w, base, top, in_thermal, k = record_spans(
        t, z, e, n, run.state, run.soft_reset, alt, dpsi, float(near_distance_m), float(max_gap_s),
        float(min_duration_s), float(min_strength_mps), float(np.radians(min_turn_deg)))
    return _records_of(flight, run, s0[:k], s1[:k], gain[:k], mean_w[:k], base[:k], top[:k], wind), in_thermal
