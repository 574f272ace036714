"""The four open-loop flight paths of the thesis (section 4.1, Figure 4.1).

The thesis shows its paths only as pictures. The paths here are designed to match what
it does give: the axis extents of Figure 4.1, the number of samples of Table 4.2
(600 / 300 / 600 / 600 at 20 Hz) and the initial position error of Table 4.2
(357 / 167 / 173 / 403 m), which is the distance from the first sample (where the
filter starts, Table 4.1) to the thermal at (500, 500) m. Each geometry below is set by
round numbers read off the figure, and one free parameter (a phase or a start angle) is
solved in closed form so that the first sample sits at exactly that distance.

Frame: local ENU, ``east_m`` (x) and ``north_m`` (y) in metres, as the thesis's figures.

=============== ======= ===================================================================
path            samples geometry
=============== ======= ===================================================================
large_sinusoid  600     x from 200 to 800 m (1 m per sample), y = 500 + 250 sin(phase + 2 pi
                        1.5 (x - 200) / 600): 1.5 periods, y 250..750; the phase puts the
                        first sample 193.5 m south of the thermal (357 m from it), heading
                        south first
small_sinusoid  300     x from 350 to 650 m, y = 450 + 70 sin(phase + 2 pi 2.5 (x - 350) /
                        300): 2.5 periods, y 380..520; thermal radius 75 m (Table 4.1
                        footnote); first sample 167 m from the thermal, heading north
circling        600     two counter-clockwise turns of radius 150 m about a centre drifting
                        north from (500, 400) to (500, 550) m (a circle flown in a wind
                        drifting it, x 350..650, y 250..700); start angle puts the first
                        sample 173 m from the thermal
straight_line   600     y = 450 m, x from 100 to 800 m: the first sample (100, 450) is
                        sqrt(400^2 + 50^2) = 403.1 m from the thermal
=============== ======= ===================================================================

The thesis does not say how fast its paths are flown; these move 1 m (straight line
1.17 m) per sample along x, i.e. about 20 m/s of eastward ground speed at 20 Hz, faster
along the curves. The filter's results depend on where the samples are, not on speed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigurationError

__all__ = [
    "FlightPath",
    "THERMAL_EAST_M",
    "THERMAL_NORTH_M",
    "SAMPLE_RATE_HZ",
    "PATH_NAMES",
    "sinusoid",
    "drifting_circle",
    "straight_line",
    "large_sinusoid",
    "small_sinusoid",
    "circling",
    "straight_line_path",
    "get_path",
    "initial_position_error_m",
]

#: True thermal centre of the open-loop simulation, Table 4.1 [m, ENU]
THERMAL_EAST_M = 500.0
THERMAL_NORTH_M = 500.0
#: Sample rate of measurement and prediction, section 4.1 [Hz]
SAMPLE_RATE_HZ = 20.0


@dataclass(frozen=True)
class FlightPath:
    """Sample positions of one open-loop path.

    Attributes
    ----------
    name : key (``large_sinusoid``, ``small_sinusoid``, ``circling``, ``straight_line``)
    title : the thesis's caption ("Large Sinusoidal Flight Path", ...)
    east_m, north_m : sample positions ``[T]`` in the local ENU frame [m]
    dt_s : time between samples [s] (1 / 20 Hz)
    thermal_radius_m : radius of the true Wharington thermal flown with this path
        (150 m; 75 m for the small sinusoid, Table 4.1 footnote)
    geometry : the parameters that built it, for the record
    """

    name: str
    title: str
    east_m: NDArray
    north_m: NDArray
    dt_s: float
    thermal_radius_m: float
    geometry: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.east_m.shape != self.north_m.shape or self.east_m.ndim != 1:
            raise ConfigurationError(f"path {self.name!r}: east_m and north_m must be 1-D arrays of one length")

    @property
    def n_samples(self) -> int:
        return int(self.east_m.shape[0])

    @property
    def time_s(self) -> NDArray:
        return np.arange(self.n_samples) * self.dt_s

    def initial_position_error_m(
        self, thermal_east_m: float = THERMAL_EAST_M, thermal_north_m: float = THERMAL_NORTH_M
    ) -> float:
        """Distance from the first sample (the filter's start) to the thermal [m] (Table 4.2)."""
        return float(np.hypot(self.east_m[0] - thermal_east_m, self.north_m[0] - thermal_north_m))


def initial_position_error_m(path: FlightPath) -> float:
    """Distance from the first sample of ``path`` to the thermal at (500, 500) m."""
    return path.initial_position_error_m()


# -- primitive geometries --------------------------------------------------------------
def sinusoid(
    start_east_m: float,
    end_east_m: float,
    centre_north_m: float,
    amplitude_m: float,
    n_periods: float,
    phase_rad: float,
    n_samples: int,
) -> tuple[NDArray, NDArray]:
    """y = centre + A sin(phase + 2 pi n_periods s), x = start + s (end - start), s in [0, 1]."""
    s = np.linspace(0.0, 1.0, n_samples)
    east = start_east_m + s * (end_east_m - start_east_m)
    north = centre_north_m + amplitude_m * np.sin(phase_rad + 2.0 * np.pi * n_periods * s)
    return east, north


def drifting_circle(
    centre_start_m: tuple[float, float],
    centre_end_m: tuple[float, float],
    radius_m: float,
    n_turns: float,
    start_angle_rad: float,
    n_samples: int,
) -> tuple[NDArray, NDArray]:
    """Counter-clockwise turns of ``radius_m`` about a centre moving uniformly from start to end."""
    s = np.linspace(0.0, 1.0, n_samples)
    cx = centre_start_m[0] + s * (centre_end_m[0] - centre_start_m[0])
    cy = centre_start_m[1] + s * (centre_end_m[1] - centre_start_m[1])
    ang = start_angle_rad + 2.0 * np.pi * n_turns * s
    return cx + radius_m * np.cos(ang), cy + radius_m * np.sin(ang)


def straight_line(start_m: tuple[float, float], end_m: tuple[float, float], n_samples: int) -> tuple[NDArray, NDArray]:
    """Evenly spaced samples from ``start_m`` to ``end_m`` (both ends included)."""
    s = np.linspace(0.0, 1.0, n_samples)
    return start_m[0] + s * (end_m[0] - start_m[0]), start_m[1] + s * (end_m[1] - start_m[1])


# -- solving the free parameter for Table 4.2's initial error ---------------------------
def _sinusoid_phase(
    start_east_m: float, centre_north_m: float, amplitude_m: float, error_m: float, heading_south: bool
) -> float:
    """Phase that puts the first sample ``error_m`` from the thermal, south of it.

    Of the two phases with that sine, ``heading_south`` picks the one where the path
    first moves south (falling sine, cos(phase) < 0).
    """
    dx = start_east_m - THERMAL_EAST_M
    dy2 = error_m**2 - dx**2
    if dy2 < 0:
        raise ConfigurationError(f"no sinusoid starting at x = {start_east_m} m is {error_m} m from the thermal")
    north0 = THERMAL_NORTH_M - np.sqrt(dy2)
    ratio = (north0 - centre_north_m) / amplitude_m
    if abs(ratio) > 1:
        raise ConfigurationError(f"amplitude {amplitude_m} m cannot reach y = {north0:.1f} m")
    phase = float(np.arcsin(ratio))
    return float(np.pi - phase) if heading_south else phase


def _circle_start_angle(centre_m: tuple[float, float], radius_m: float, error_m: float) -> float:
    """Start angle on a circle about ``centre_m`` at ``error_m`` from the thermal (east side).

    With c = centre - thermal, |c + r u(a)|^2 = e^2 gives
    r (cx cos a + cy sin a) = (e^2 - r^2 - |c|^2) / 2; solved for the root nearest east.
    """
    cx, cy = centre_m[0] - THERMAL_EAST_M, centre_m[1] - THERMAL_NORTH_M
    rho = np.hypot(cx, cy)
    rhs = (error_m**2 - radius_m**2 - rho**2) / (2.0 * radius_m * rho)
    if abs(rhs) > 1:
        raise ConfigurationError(f"no point of that circle is {error_m} m from the thermal")
    base = np.arctan2(cy, cx)
    roots = np.array([base + np.arccos(rhs), base - np.arccos(rhs)])
    wrapped = np.angle(np.exp(1j * roots))
    return float(wrapped[np.argmin(np.abs(wrapped))])


def _dt() -> float:
    return 1.0 / SAMPLE_RATE_HZ


# -- the four paths of Figure 4.1 ------------------------------------------------------
def large_sinusoid() -> FlightPath:
    """Figure 4.1a: 1.5 periods of amplitude 250 m across x 200..800 m; 600 samples, 357 m.

    Of the two phases that start 357 m out, the one heading south first: the other
    (heading north) loses the thermal in a fraction of the Monte-Carlo runs with
    ``TABLE_4_1`` (see docs/openloop.md), which the thesis's figure does not show.
    """
    g = dict(start_east_m=200.0, end_east_m=800.0, centre_north_m=500.0, amplitude_m=250.0, n_periods=1.5, n_samples=600)
    g["phase_rad"] = _sinusoid_phase(g["start_east_m"], g["centre_north_m"], g["amplitude_m"], 357.0, heading_south=True)
    e, n = sinusoid(**g)
    return FlightPath("large_sinusoid", "Large Sinusoidal Flight Path", e, n, _dt(), 150.0, g)


def small_sinusoid() -> FlightPath:
    """Figure 4.1b: 2.5 periods of amplitude 70 m across x 350..650 m; 300 samples, 167 m, R = 75 m."""
    g = dict(start_east_m=350.0, end_east_m=650.0, centre_north_m=450.0, amplitude_m=70.0, n_periods=2.5, n_samples=300)
    g["phase_rad"] = _sinusoid_phase(g["start_east_m"], g["centre_north_m"], g["amplitude_m"], 167.0, heading_south=False)
    e, n = sinusoid(**g)
    return FlightPath("small_sinusoid", "Small Sinusoidal Flight Path", e, n, _dt(), 75.0, g)


def circling() -> FlightPath:
    """Figure 4.1c: two turns of radius 150 m drifting north 150 m; 600 samples, 173 m."""
    g = dict(centre_start_m=(500.0, 400.0), centre_end_m=(500.0, 550.0), radius_m=150.0, n_turns=2.0, n_samples=600)
    g["start_angle_rad"] = _circle_start_angle(g["centre_start_m"], g["radius_m"], 173.0)
    e, n = drifting_circle(**g)
    return FlightPath("circling", "Circling Flight Path", e, n, _dt(), 150.0, g)


def straight_line_path() -> FlightPath:
    """Figure 4.1d: y = 450 m, x 100..800 m; 600 samples, 403 m."""
    g = dict(start_m=(100.0, 450.0), end_m=(800.0, 450.0), n_samples=600)
    e, n = straight_line(**g)
    return FlightPath("straight_line", "Straight Line Flight Path", e, n, _dt(), 150.0, g)


_BUILDERS = {
    "large_sinusoid": large_sinusoid,
    "small_sinusoid": small_sinusoid,
    "circling": circling,
    "straight_line": straight_line_path,
}

#: path names in the thesis's order (Figure 4.1 a-d, Table 4.2 columns)
PATH_NAMES: tuple[str, ...] = tuple(_BUILDERS)


def get_path(name: str | FlightPath) -> FlightPath:
    """One of the four paths by name (``-`` or ``_``, any case); a ``FlightPath`` passes through."""
    if isinstance(name, FlightPath):
        return name
    key = str(name).strip().lower().replace("-", "_")
    if key not in _BUILDERS:
        raise ConfigurationError(f"unknown open-loop path {name!r}; choose one of {list(PATH_NAMES)}")
    return _BUILDERS[key]()
