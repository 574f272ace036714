"""The one result every flight-log reader returns: telemetry plus what a log adds to it."""
from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..telemetry import Telemetry

__all__ = ["Flight", "LoggedWind"]


@dataclass(frozen=True, eq=False)
class LoggedWind:
    """Wind the logger or autopilot wrote (IGC K-record WDI/WVE, MAVLink WIND).

    ``time_s`` on the flight's clock [s]; ``east_mps``/``north_mps`` are the velocity of
    the air over the ground (the direction the wind blows *towards*) [m/s].
    """

    time_s: np.ndarray
    east_mps: np.ndarray
    north_mps: np.ndarray
    origin: str


@dataclass(frozen=True, eq=False)
class Flight:
    """A recorded flight, as read from a file.

    Attributes
    ----------
    telemetry : Telemetry
        The samples (``time_s`` is seconds since ``start_utc``); ``alt_m`` is the GNSS
        altitude (MSL) when the source has a usable one.
    kind : str
        ``"igc"``, ``"dataflash"``, ``"tlog"`` or ``"superlog"``.
    start_utc : datetime or None
        UTC time of ``time_s == 0`` (None when the source has no absolute time).
    pressure_alt_m : [n] or None
        Barometric (pressure) altitude [m]; the better source of dh/dt when present.
    logged_wind : LoggedWind or None
        Wind written in the log.
    w_hat_mps, soaring_latch : [n] or None
        Logged energy rate and soaring latch (a superlog replay).
    engine_on : [n] bool or None
        Engine noise / motor flag above threshold (IGC ENL or MOP; MAVLink throttle).
    skipped : dict
        What the reader dropped and why: ``{reason: count}`` (documented skips).
    notes : tuple of str
        Fallbacks the reader took ("pressure altitude missing: GPS altitude used", ...).
    meta : dict
        Header facts (glider type, logger, pilot...).
    """

    telemetry: Telemetry
    kind: str
    start_utc: _dt.datetime | None = None
    pressure_alt_m: np.ndarray | None = None
    logged_wind: LoggedWind | None = None
    w_hat_mps: np.ndarray | None = None
    soaring_latch: np.ndarray | None = None
    engine_on: np.ndarray | None = None
    skipped: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def source(self) -> str:
        return self.telemetry.source

    @property
    def climb_alt_m(self) -> np.ndarray:
        """The altitude to differentiate for climb: pressure altitude when present, else ``alt_m``."""
        return self.pressure_alt_m if self.pressure_alt_m is not None else self.telemetry.alt_m

    def utc(self, time_s: float) -> _dt.datetime | None:
        """UTC datetime of a flight time [s] (None without ``start_utc``)."""
        if self.start_utc is None or not np.isfinite(time_s):
            return None
        return self.start_utc + _dt.timedelta(seconds=float(time_s))

    def epoch_s(self, time_s: np.ndarray) -> np.ndarray:
        """UNIX epoch seconds of flight times (flight-relative times without ``start_utc``)."""
        t = np.asarray(time_s, dtype=float)
        return t if self.start_utc is None else t + self.start_utc.timestamp()

    def summary(self) -> str:
        skipped = ", ".join(f"{n} {why}" for why, n in self.skipped.items() if n) or "none"
        return (f"{self.source}: {self.kind}, {len(self.telemetry)} samples over "
                f"{self.telemetry.duration_s / 3600:.2f} h; skipped: {skipped}")
