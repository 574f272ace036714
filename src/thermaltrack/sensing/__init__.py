"""Thermal sensing: telemetry -> atmospheric specific power w_hat (thesis section 2.2).

* :mod:`.quaternion`: attitude quaternions, scalar first, 3-2-1 (Appendix A.3).
* :mod:`.polar`: still-air sink polars (polynomial and CD0/B/K forms), fits, the SBXC and
  ArduPilot presets.
* :mod:`.polar_presets`: the one registry of polar presets by name (glider classes from
  XCSoar's polar store, SBXC, ArduPilot): :func:`get_polar`, :func:`polar_names`.
* :mod:`.energy_rate`: the :class:`EnergyRate` sensor (eq. 2.14) and its configuration.
* :mod:`.wind`: wind from the aircraft's own motion: the wind triangle (airspeed, attitude,
  GPS velocity; what an autopilot does) and the circling drift (no airspeed; as XCSoar).
"""
from __future__ import annotations

from .._lazy import lazy_exports

#: public name -> its module (imported on first use: ../_lazy.py)
_LAZY: dict[str, str] = {
    "ENERGY_RATE_DEFAULT": ".energy_rate", "ENERGY_RATE_THESIS": ".energy_rate", "EnergyRate": ".energy_rate",
    "EnergyRateConfig": ".energy_rate", "EnergyRateReading": ".energy_rate", "EnergyRateResult": ".energy_rate",
    "ARDUPILOT_DEFAULT_POLAR": ".polar", "SBXC_POLAR": ".polar", "SBXC_POLYNOMIAL_POLAR": ".polar",
    "SBXC_THESIS_POLAR": ".polar", "PhysicalPolar": ".polar", "PolynomialPolar": ".polar", "SinkPolar": ".polar",
    "fit_physical_polar": ".polar", "fit_polynomial_polar": ".polar", "POLAR_PRESETS": ".polar_presets",
    "describe_polars": ".polar_presets", "get_polar": ".polar_presets", "polar_names": ".polar_presets",
    "quat_conjugate": ".quaternion", "quat_from_euler": ".quaternion", "quat_multiply": ".quaternion",
    "quat_to_dcm": ".quaternion", "rotate_vector": ".quaternion", "CirclingWindEstimator": ".wind",
    "WindEstimate": ".wind", "WindEstimateSeries": ".wind", "WindTriangleEstimator": ".wind",
}

__all__ = [
    "EnergyRate", "EnergyRateConfig", "EnergyRateResult", "EnergyRateReading",
    "ENERGY_RATE_DEFAULT", "ENERGY_RATE_THESIS",
    "SinkPolar", "PolynomialPolar", "PhysicalPolar", "fit_polynomial_polar", "fit_physical_polar",
    "SBXC_POLAR", "SBXC_POLYNOMIAL_POLAR", "SBXC_THESIS_POLAR", "ARDUPILOT_DEFAULT_POLAR",
    "POLAR_PRESETS", "get_polar", "polar_names", "describe_polars",
    "quat_from_euler", "quat_conjugate", "quat_multiply", "rotate_vector", "quat_to_dcm",
    "WindEstimate", "WindEstimateSeries", "WindTriangleEstimator", "CirclingWindEstimator",
]

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
