"""Energy rate (netto) for flights without an airspeed sensor: the usual IGC case.

For each fix (local ENU, time ``t``; see docs/flights.md for the error budget):

1. **Airspeed** ``V``: the logged TAS when the logger has one (the IGC reader converts
   a logged IAS to TAS with the standard atmosphere, :mod:`thermaltrack.atmosphere`),
   else the wind triangle ``|v_g - w|`` with the ground velocity ``v_g`` from chord velocities between fixes and the wind ``w`` from
   :mod:`thermaltrack.flightlog.wind`. In a turn the chord is shorter than the arc;
   the chord speed is divided by ``sin(omega dt/2) / (omega dt/2)`` (see wind.py).
2. **Turn rate** ``omega``: the rate of change of the air-relative heading (of
   ``v_g - w``, so a steady turn in wind has a steady rate).
3. **Bank** from a coordinated level turn: ``tan(phi) = V omega / g``.
4. **Total energy** (TE compensation from airspeed, as a glider's TE variometer):
   ``h_e = h + V^2 / (2 g)`` with ``h`` the pressure altitude (GNSS altitude without
   one); ``dh_e/dt`` by central differences.
5. **Netto** (the air's vertical motion): ``w_hat = dh_e/dt + sink(V, phi)``, the sink
   polar's still-air sink [m/s, positive down] at that airspeed and bank (eq. 2.14 with
   the drag term as the polar and no thrust). Fixes with the engine on (ENL/MOP) or not
   flying (ground speed under ``min_flying_speed_mps`` over a 30 s median) give NaN.
6. A first-order low-pass with time constant ``time_constant_s`` (default 3 s: 1 s
   pressure altitude is quantised to 1 m, so a 2 s difference has +-0.35 m/s of
   quantisation noise alone).

The polar comes from the one registry, :mod:`thermaltrack.sensing.polar_presets`
(glider-class presets from XCSoar's polar store, the SBXC UAV, ArduPilot's default);
:func:`guess_polar` picks one from the flight. The names ``GLIDER_POLARS``,
``STANDARD_CLASS_15M``, ``ASG29_18M``, ``PARAGLIDER_EN_C``, ``PARAGLIDER_EN_B``,
``HANG_GLIDER`` and ``get_polar`` are re-exported here for older imports.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._numeric import median, nanmedian
from ..errors import ConfigurationError
from ..sensing.lowpass import BLOCK_TAUS, lowpass_series
from ..sensing.polar import ARDUPILOT_DEFAULT_POLAR, STANDARD_GRAVITY_MPS2, SinkPolar
from ..sensing.polar_presets import (
    ASG29_18M,
    HANG_GLIDER,
    PARAGLIDER_EN_B,
    PARAGLIDER_EN_C,
    POLAR_ALIASES,
    POLAR_PRESETS,
    STANDARD_CLASS_15M,
    get_polar,
)
from .flight import Flight
from .wind import WindSeries, chord_velocities

__all__ = [
    "GLIDER_POLARS", "STANDARD_CLASS_15M", "ASG29_18M", "PARAGLIDER_EN_C", "PARAGLIDER_EN_B", "HANG_GLIDER",
    "get_polar", "guess_polar", "NettoResult", "netto_from_flight",
]

#: the steady-flight bank limit of the compiled netto, 70 deg [rad] (np.radians's value, worked out once)
_BANK_LIMIT_RAD = float(np.radians(70.0))

#: every accepted preset name -> polar (the registry's, kept under its old name)
GLIDER_POLARS: dict[str, SinkPolar] = {a: POLAR_PRESETS[k].polar for a, k in POLAR_ALIASES.items()}


def guess_polar(flight: Flight, *, backend: str = "numpy") -> tuple[SinkPolar, str]:
    """A polar from the flight itself. Returns (polar, why).

    ArduPilot logs get ArduPilot's default soaring polar; IGC files the class their
    header names (paraglider, hang glider, 18 m / ASG 29 / open), else by median airspeed
    or ground speed in flight: below 16 m/s a paraglider, above a standard-class sailplane.
    ``backend="compiled"``: the chord speeds above 3 m/s in one numba pass
    (:func:`.front_passes.speeds_above`, the same values), their median as the reference takes it.
    """
    fk = _front_kernels(backend)
    if flight.kind in ("dataflash", "tlog"):
        return ARDUPILOT_DEFAULT_POLAR, "ArduPilot log: ArduPilot's default soaring polar (SOAR_POLAR_CD0/B/K)"
    text = " ".join(str(flight.meta.get(k, "")) for k in ("glider_model", "competition_class")).lower()
    if any(s in text for s in ("para", "pg ", "en-c", "en c", "en-b", "en b")):
        # the class the header names: EN B (or A) gliders sink more than EN C at lower speeds
        low = any(s in text for s in ("en-b", "en b", "en-a", "en a"))
        return (PARAGLIDER_EN_B if low else PARAGLIDER_EN_C), f"header says {text.strip()!r}"
    if any(s in text for s in ("hang", "delta", "hg ")):
        return HANG_GLIDER, f"header says {text.strip()!r}"
    if "18" in text or "29" in text or "open" in text:
        return ASG29_18M, f"header says {text.strip()!r}"
    tel = flight.telemetry
    if tel.airspeed_mps is not None and np.any(np.isfinite(tel.airspeed_mps)):
        v = nanmedian(tel.airspeed_mps)
    elif fk is not None:
        from ..estimation.kernel_aot import compiled

        fp = compiled("thermaltrack.flightlog.front_passes")   # built ahead of time, else the JIT's

        s = fp.speeds_above(tel.time_s, tel.east_m, tel.north_m, 3.0)
        v = median(s) if s.size else 0.0
    else:
        _, ve, vn, _ = chord_velocities(tel.time_s, tel.east_m, tel.north_m)
        s = np.hypot(ve, vn)
        v = median(s[s > 3.0]) if np.any(s > 3.0) else 0.0
    if v < 16.0:
        return PARAGLIDER_EN_C, f"median speed {v:.1f} m/s (paraglider range)"
    return STANDARD_CLASS_15M, f"median speed {v:.1f} m/s (sailplane range)"


@dataclass(frozen=True, eq=False)
class NettoResult:
    """Netto and its parts at every fix [n]; NaN where not flying or with the engine on."""

    time_s: np.ndarray
    w_hat_mps: np.ndarray      #: low-passed netto (what the filter gets)
    w_raw_mps: np.ndarray      #: before the low-pass
    te_rate_mps: np.ndarray    #: dh_e/dt
    sink_mps: np.ndarray       #: polar sink at (V, phi), positive down
    airspeed_mps: np.ndarray   #: airspeed used
    bank_rad: np.ndarray       #: bank from the turn rate
    turn_rate_rad_s: np.ndarray
    flying: np.ndarray         #: bool
    airspeed_source: str
    polar_name: str
    n_engine: int


def _median_filter(x: np.ndarray, t: np.ndarray, window_s: float) -> np.ndarray:
    """Running median over +-window_s/2 (the reference for :func:`_median_above`)."""
    lo = np.searchsorted(t, t - 0.5 * window_s)
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    idx = np.arange(t.size)
    k = int(idx[t.size // 2] - lo[t.size // 2]) if t.size else 0
    # evenly spaced fixes (the usual logger): every window away from the ends holds the
    # same k fixes either side, so one vectorised median does them (a loop of medians
    # was 0.4 s of a 4,000-fix flight); the ends and any uneven stretch one by one
    out = np.empty(t.size)
    inner = (lo == idx - k) & (hi == idx + k + 1)
    if k > 0 and t.size > 2 * k + 1 and np.any(inner):
        win = np.median(np.lib.stride_tricks.sliding_window_view(x, 2 * k + 1), axis=-1)   # centred at k..n-k-1
        sel = np.flatnonzero(inner)
        out[sel] = win[sel - k]
    else:
        inner[:] = False
    for j in np.flatnonzero(~inner):
        out[j] = np.median(x[lo[j]:hi[j]])
    return out


def _median_above(x: np.ndarray, t: np.ndarray, window_s: float, threshold: float) -> np.ndarray:
    """``_median_filter(x, t, window_s) > threshold`` without a median per sample.

    The median of ``m`` values exceeds ``v`` when more than half of them do (odd ``m``:
    at least ``(m+1)/2``); for even ``m`` with exactly ``m/2`` above, the mean of the two
    middle values decides, and only those (rare) windows are sorted. A window with a NaN
    has a NaN median (False), as np.median gives.
    """
    x = np.asarray(x, float)
    lo = np.searchsorted(t, t - 0.5 * window_s)
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    with np.errstate(invalid="ignore"):
        c_above = np.concatenate([[0], np.cumsum(x > threshold)])
    c_nan = np.concatenate([[0], np.cumsum(np.isnan(x))])
    m = hi - lo
    above = c_above[hi] - c_above[lo]
    out = 2 * above > m
    tie = np.flatnonzero((2 * above == m) & (m % 2 == 0))
    for k in tie:  # the ambiguous even windows only
        out[k] = bool(median(x[lo[k]:hi[k]]) > threshold)
    return out & (c_nan[hi] - c_nan[lo] == 0)


def _engine_mask(t: np.ndarray, engine_on: np.ndarray, after_s: float) -> np.ndarray:
    """True from each engine-on fix to ``after_s`` after it (a difference array, no loop)."""
    idx = np.flatnonzero(engine_on)
    ends = np.searchsorted(t, t[idx] + after_s, side="right")
    d = np.zeros(t.size + 1, np.int64)
    np.add.at(d, idx, 1)
    np.add.at(d, ends, -1)
    return np.cumsum(d[:-1]) > 0


#: the exact first-order low-pass over a whole series (one low-pass for every path: sensing.lowpass)
first_order_lowpass = lowpass_series


def _lowpass_compiled(fk, t: np.ndarray, x: np.ndarray, tau_s: float) -> np.ndarray:
    """:func:`~thermaltrack.sensing.lowpass.lowpass_series` with its loops compiled
    (:mod:`.front_kernels`): the finite samples, the blocks, the exponents and the sums in two
    passes, its exponentials (``exp``, ``expm1``) as numpy calls over the whole series between
    them instead of per block; the same values, bit for bit."""
    good, xg, anchor, big_a, neg_a, neg_z = fk.lowpass_prepare(np.asarray(t, float), np.asarray(x, float),
                                                               float(tau_s), BLOCK_TAUS)
    return fk.lowpass_apply(x.size, good, xg, np.exp(neg_a), np.expm1(neg_z), np.exp(big_a), anchor)


def _front_kernels(backend: str):
    """:mod:`.front_kernels` for ``backend="compiled"`` when numba is there, else None (numpy)."""
    if backend not in ("numpy", "compiled"):
        raise ConfigurationError(f"backend must be numpy or compiled, got {backend!r}")
    if backend == "numpy":
        return None
    from ..estimation.kernel_aot import compiled

    fk = compiled("thermaltrack.flightlog.front_kernels")   # built ahead of time, else the JIT's

    return fk if fk.NUMBA_AVAILABLE else None


def netto_from_flight(flight: Flight, wind: WindSeries, polar: SinkPolar, *, time_constant_s: float = 3.0,
                      use_logged_airspeed: bool = True, min_flying_speed_mps: float | None = None,
                      gravity_mps2: float = STANDARD_GRAVITY_MPS2, backend: str = "numpy") -> NettoResult:
    """Netto energy rate of a recorded flight (see the module docstring for each step).

    ``backend``: ``"numpy"`` or ``"compiled"`` (the unwrapping, the flying test's running
    median and the low-pass's loops in numba, :mod:`.front_kernels`: the same values, bit
    for bit; numpy when numba is missing).
    """
    fk = _front_kernels(backend)
    tel = flight.telemetry
    t = tel.time_s
    n = t.size
    g = gravity_mps2
    if fk is not None and n >= 3:
        return _netto_compiled(fk, flight, wind, polar, time_constant_s, use_logged_airspeed, min_flying_speed_mps, g)
    tm, ve, vn, dt = chord_velocities(t, tel.east_m, tel.north_m)
    we, wn = wind.at(tm)
    ae, an = ve - we, vn - wn                                  # air velocity (chords)
    heading = np.unwrap(np.arctan2(ae, an)) if fk is None else fk.unwrap(np.arctan2(ae, an))
    # turn rate at each fix: heading change between the chords either side
    omega = np.zeros(n)
    if n >= 3:
        omega[1:-1] = np.diff(heading) / np.diff(tm)
        omega[0], omega[-1] = omega[1], omega[-2]
    # chord speed -> arc speed, per chord, with the turn rate of its two ends
    om_chord = 0.5 * (omega[1:] + omega[:-1])
    half = 0.5 * np.abs(om_chord) * dt
    shrink = np.where(half > 1e-6, np.sin(np.minimum(half, np.pi / 2)) / np.maximum(half, 1e-12), 1.0)
    v_chord = np.hypot(ae, an) / shrink
    v_tri = np.interp(t, tm, v_chord)
    source = "wind triangle"
    v = v_tri
    if use_logged_airspeed and tel.airspeed_mps is not None:
        tas = np.asarray(tel.airspeed_mps, float)
        ok = np.isfinite(tas) & (tas > 5.0)
        if ok.mean() > 0.5:
            v = np.where(ok, tas, v_tri)
            source = "logged airspeed (wind triangle where missing)"
    vmin = getattr(polar, "min_sink_speed_mps", 10.0)
    # a quadratic polar is only good near its data: keep V within 0.8..3 x min-sink speed
    v_pol = np.clip(v, 0.8 * vmin, 3.0 * vmin)
    bank = np.arctan(v_pol * omega / g)
    bank = np.clip(bank, -np.radians(70.0), np.radians(70.0))  # beyond 70 deg is not steady flight
    h = np.asarray(flight.climb_alt_m, float)
    he = h + v_pol ** 2 / (2.0 * g)
    te = np.gradient(he, t) if n >= 2 else np.zeros(n)
    sink = np.asarray(polar.sink_mps(v_pol, bank), float)
    gs = np.interp(t, tm, np.hypot(ve, vn)) if n >= 2 else np.zeros(n)
    vfly = (0.5 * vmin) if min_flying_speed_mps is None else min_flying_speed_mps
    flying = _median_above(gs, t, 30.0, vfly) if fk is None else fk.median_above(gs, t, 30.0, float(vfly))
    return _netto_result(fk, flight, t, te, sink, v_pol, bank, omega, flying, source, polar, time_constant_s)


def _netto_result(fk, flight: Flight, t: np.ndarray, te: np.ndarray, sink: np.ndarray, v_pol: np.ndarray,
                  bank: np.ndarray, omega: np.ndarray, flying: np.ndarray, source: str, polar: SinkPolar,
                  time_constant_s: float) -> NettoResult:
    """Both backends' last steps: the engine's fixes out, the raw netto where flying, its
    low-pass (compiled when ``fk`` is given), the result."""
    raw = te + sink
    n_engine = 0
    if flight.engine_on is not None:
        # engine on and 30 s after it stops (the prop still windmilling / speed bleeding off)
        mask = _engine_mask(t, np.asarray(flight.engine_on, bool), 30.0)
        n_engine = int(mask.sum())
        flying &= ~mask
    raw = np.where(flying, raw, np.nan)
    out = lowpass_series(t, raw, time_constant_s) if fk is None else _lowpass_compiled(fk, t, raw, time_constant_s)
    return NettoResult(t, out, raw, te, sink, v_pol, bank, omega, flying, source,
                       getattr(polar, "name", "polar"), n_engine)


def _netto_compiled(fk, flight: Flight, wind: WindSeries, polar: SinkPolar, time_constant_s: float,
                    use_logged_airspeed: bool, min_flying_speed_mps: float | None, g: float) -> NettoResult:
    """:func:`netto_from_flight`'s steps (3 fixes or more) as four compiled passes
    (:mod:`.front_passes`: ``netto_chords``, ``netto_turn``, ``netto_speed``, ``netto_energy``)
    with numpy's ``arctan2``, ``sin`` and ``arctan`` over the whole flight between them, and the
    polar's own sink: the same operations in the same order, so the same bits (the numpy steps
    above are the reference: tests/test_front_kernels.py). About 40 numpy calls on short arrays
    a flight became 4 kernel calls (docs/maps.md)."""
    from ..estimation.kernel_aot import compiled

    fp = compiled("thermaltrack.flightlog.front_passes")   # built ahead of time, else the JIT's

    tel = flight.telemetry
    t = tel.time_s
    tm, ve, vn, dt, ae, an = fp.netto_chords(t, tel.east_m, tel.north_m, wind.time_s, wind.east_mps, wind.north_mps)
    omega, half, hc = fp.netto_turn(np.arctan2(ae, an), tm, dt, t.size)
    tas = np.zeros(0)
    if use_logged_airspeed and tel.airspeed_mps is not None:
        tas = np.asarray(tel.airspeed_mps, float)
    vmin = getattr(polar, "min_sink_speed_mps", 10.0)
    v_pol, arg, used = fp.netto_speed(np.sin(hc), half, ae, an, t, tm, tas, 0.8 * vmin, 3.0 * vmin, omega, g)
    source = "logged airspeed (wind triangle where missing)" if used else "wind triangle"
    bank = np.arctan(arg)
    vfly = (0.5 * vmin) if min_flying_speed_mps is None else min_flying_speed_mps
    te, flying = fp.netto_energy(bank, _BANK_LIMIT_RAD, np.asarray(flight.climb_alt_m, float), v_pol, t,
                                 2.0 * g, ve, vn, tm, 30.0, float(vfly))
    sink = np.asarray(polar.sink_mps(v_pol, bank), float)
    return _netto_result(fk, flight, t, te, sink, v_pol, bank, omega, flying, source, polar, time_constant_s)
