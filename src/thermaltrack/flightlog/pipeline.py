"""From a flight log to thermals: wind, energy rate, tracking, and the circling reference.

:func:`analyse_flight` is what ``thermaltrack track`` runs:

1. circling segments (:mod:`.circling`, the igc_lib rule) -- for the wind and as the
   reference the thermals are compared with;
2. wind: ``"auto"`` takes the logged wind (IGC K records, MAVLink WIND) when there is
   one, else the circling drift; ``"log"``, ``"circling"``, ``"none"`` force one;
3. energy rate: the logged ``w_hat`` for a superlog replay; for telemetry with airspeed,
   attitude and accelerometer (an autopilot log) the sensing module's
   :class:`~thermaltrack.sensing.energy_rate.EnergyRate` (eq. 2.14); otherwise the
   no-airspeed netto path of :mod:`.igc_energy`; samples with the engine/throttle on are
   left out;
4. the thermal tracker over the flight (:func:`.tracking.track_flight` on
   :meth:`~thermaltrack.control.tracker.ThermalTracker.run`), the thermals drifting with
   that wind (recorded as the wind source: ``"telemetry"`` for a logged wind,
   ``"estimated"`` for the circling drift, ``"none"``), with the preset for the flight's
   circle radius unless one is given;
5. for the recorded flight as a whole (:mod:`.offline`, unless ``offline=False``): the
   flights within the file, the climbs (one per core; circling without lift apart), the
   smoothed filter and one fit per thermal with its uncertainty (``Analysis.offline``:
   the thermals ``thermaltrack track`` reports).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigurationError, InputError
from ..estimation.thermal_fit import _made
from ..presets import ThermalFilterPreset
from ..sensing.polar import SinkPolar, polar_at_mass
from .circling import CirclingSegment, detect_circling
from .deferred import _Deferred
from .flight import Flight
from .igc_energy import NettoResult, get_polar, guess_polar, netto_from_flight
from .offline import OfflineResult, offline_thermals
from .tracking import ClimbMatch, TrackResult, match_climbs, recorded_flight_preset, track_flight
from .wind import WindSeries, circling_wind, wind_from_log

__all__ = ["Analysis", "analyse_flight", "MIN_CLIMB_FOR_MATCH_MPS"]

#: circling climbs stronger than this must be matched by a thermal record (issue 6)
MIN_CLIMB_FOR_MATCH_MPS = 0.5


@dataclass(frozen=True, eq=False)
class Analysis(_Deferred):
    """What :func:`analyse_flight` found (``matches``: computed when first read)."""

    flight: Flight
    circling: list[CirclingSegment]
    wind: WindSeries
    polar: SinkPolar | None
    polar_reason: str
    energy_path: str
    w_hat_mps: np.ndarray
    netto: NettoResult | None
    result: TrackResult
    matches: list[ClimbMatch]
    preset_reason: str = ""
    offline: OfflineResult | None = None

    @property
    def thermals(self) -> list:
        """The trusted thermals (:mod:`.offline`) when computed, else the filter's records."""
        return self.offline.thermals if self.offline is not None else self.result.thermals

    @property
    def match_rate(self) -> float:
        return float(np.mean([m.matched for m in self.matches])) if self.matches else float("nan")


def analyse_flight(flight: Flight, *, polar: str | SinkPolar | None = None, wind: str = "auto",
                   preset: ThermalFilterPreset | str | None = None, model: str = "wharington",
                   progress: Callable[[int], None] | None = None, offline: bool = True,
                   backend: str = "auto", mass_kg: float | None = None, memory=None,
                   front_backend: str = "numpy") -> Analysis:
    """Run the whole chain on a flight (module docstring).

    ``memory`` (a :class:`~thermaltrack.estimation.memory.MemoryParams`) runs the thermal
    memory in the same pipeline; ``analysis.result.memory`` then holds it.

    ``preset=None`` picks RECORDED_FLIGHT, or RECORDED_FLIGHT_SLOW for a flight that
    circles tighter than 60 m (paragliders, hang gliders; :func:`.tracking.recorded_flight_preset`).
    ``backend``: the filter's (:func:`.tracking.track_flight`). ``mass_kg``: the glider's
    all-up mass, to which the polar is scaled (:func:`~thermaltrack.sensing.polar.polar_at_mass`).
    ``front_backend``: circling, wind and netto's, ``"numpy"`` (the reference; ``track``'s) or
    ``"compiled"`` (their loops in numba, :mod:`.front_kernels`, the same bits; ``map``'s).
    """
    tel = flight.telemetry
    if front_backend not in ("numpy", "compiled"):
        raise ConfigurationError(f"front_backend must be numpy or compiled, got {front_backend!r}")
    circ = detect_circling(tel.time_s, tel.east_m, tel.north_m, flight.climb_alt_m, backend=front_backend)
    if wind not in ("auto", "log", "circling", "none"):
        raise ConfigurationError(f"wind must be auto, log, circling or none, got {wind!r}")
    if wind == "none":
        ws, wind_source = WindSeries.zero(), "none"
    elif wind == "log" or (wind == "auto" and flight.logged_wind is not None):
        if flight.logged_wind is None:
            raise InputError("--wind log: this file has no logged wind", source=flight.source)
        ws, wind_source = wind_from_log(flight.logged_wind), "telemetry"  # the source's own wind, as the aircraft's
    else:
        ws, _ = circling_wind(tel.time_s, tel.east_m, tel.north_m, circ, backend=front_backend, fits=False)
        wind_source = "estimated"  # our estimate from the circling drift

    if preset is None:
        preset, preset_reason = recorded_flight_preset(flight, circ, None if ws.is_calm_assumption else ws,
                                                       backend=front_backend)
    else:
        preset_reason = "chosen by the caller"
    w, w_raw, path, netto, chosen, reason = _energy_rate(flight, ws, polar, mass_kg, front_backend)
    if np.count_nonzero(np.isfinite(w)) < 3:
        raise InputError("fewer than 3 samples in flight with an energy rate (on the ground the whole "
                         "time, engine running, or no airspeed): nothing to track", source=flight.source)
    calm = ws.is_calm_assumption
    result = track_flight(flight, w, wind=None if calm else ws, preset=preset, model=model,
                          progress=progress, wind_source="none" if calm else wind_source, backend=backend,
                          memory=memory, run_backend=front_backend)
    climbs = [c for c in circ if c.mean_climb_mps > MIN_CLIMB_FOR_MATCH_MPS]
    off = offline_thermals(flight, result, w_fit_mps=w_raw) if offline else None
    # the climbs' matches to the filter's records when first read (map never reads them, nor the records)
    return _made(Analysis, flight=flight, circling=circ, wind=ws, polar=chosen, polar_reason=reason, energy_path=path,
                 w_hat_mps=w, netto=netto, result=result, preset_reason=preset_reason, offline=off,
                 _deferred={"matches": lambda: {"matches": match_climbs(climbs, result, backend=front_backend)}})


def _energy_rate(flight: Flight, ws: WindSeries, polar: str | SinkPolar | None, mass_kg: float | None,
                 front_backend: str) -> tuple[np.ndarray, np.ndarray, str, NettoResult | None, SinkPolar | None, str]:
    """:func:`analyse_flight`'s step 3 (module docstring): the energy rate, low-passed and raw, and
    how it was made (path, the netto when computed, the polar and why it was chosen)."""
    tel = flight.telemetry
    netto = None
    chosen: SinkPolar | None = None
    reason = ""
    if flight.w_hat_mps is not None:
        if mass_kg is not None:
            raise InputError("a mass was given, but this file carries its own energy rate (superlog): "
                             "no polar is used", source=flight.source)
        w = np.asarray(flight.w_hat_mps, float)
        w_raw = w            # only the low-passed rate was logged
        path = "logged w_hat (superlog replay)"
    else:
        if polar is None:
            chosen, reason = guess_polar(flight, backend=front_backend)
        else:
            chosen, reason = get_polar(polar), "chosen by the user"
        if mass_kg is not None:
            chosen = polar_at_mass(chosen, mass_kg)
            reason += f"; scaled to the all-up mass {mass_kg:g} kg (speed and sink x sqrt(m / m_ref))"
        if tel.airspeed_mps is not None and tel.euler_rad is not None and tel.accel_body_mps2 is not None:
            from ..sensing.energy_rate import EnergyRate, EnergyRateConfig

            cfg = EnergyRateConfig(polar=chosen, kinetic_source="accel", min_airspeed_mps=3.0, name="autopilot log")
            er = EnergyRate(cfg, source=flight.source).compute(tel)
            w, w_raw = np.array(er.w_hat_mps, dtype=float), np.array(er.w_hat_raw_mps, dtype=float)
            path = "EnergyRate (eq. 2.14: airspeed, attitude, accelerometer)"
        else:
            netto = netto_from_flight(flight, ws, chosen, backend=front_backend)
            w, w_raw = netto.w_hat_mps, netto.w_raw_mps
            path = f"no-airspeed netto ({netto.airspeed_source})"
        if flight.engine_on is not None:
            w = np.where(flight.engine_on, np.nan, w)
            w_raw = np.where(flight.engine_on, np.nan, w_raw)
    return w, w_raw, path, netto, chosen, reason
