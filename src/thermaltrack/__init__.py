"""thermaltrack: find and track atmospheric thermals with an Unscented Kalman Filter.

The package follows the block diagram of Hazard (2010):
telemetry -> energy rate (``sensing``) -> thermal filter (``estimation``) -> soaring
controller (``control``).

The names below are imported when first used (PEP 562 ``__getattr__``), so ``import
thermaltrack`` (and the ``thermaltrack`` command's start) does not pay for the filter's,
the sensing module's or scipy's imports until they are needed.
"""
from __future__ import annotations

from . import _dataclass_code
from ._lazy import lazy_exports

# before any of the package's dataclasses is defined: their generated methods' compiled
# code from thermaltrack/__pycache__ (30-40 ms of `thermaltrack track`'s start; _dataclass_code.py)
_dataclass_code.install()

__version__ = "0.1.0"

#: public name -> the module it lives in (imported on first access)
_LAZY: dict[str, str] = {
    "ThermalUKF": ".estimation.thermal_ukf",
    "UpdateInfo": ".estimation.thermal_ukf",
    "FILTER_MODELS": ".models",
    "gedeon": ".models",
    "get_filter_model": ".models",
    "wharington": ".models",
    "ARDUPILOT_DEFAULT_POLAR": ".sensing",
    "ENERGY_RATE_DEFAULT": ".sensing",
    "ENERGY_RATE_THESIS": ".sensing",
    "SBXC_POLAR": ".sensing",
    "SBXC_POLYNOMIAL_POLAR": ".sensing",
    "SBXC_THESIS_POLAR": ".sensing",
    "EnergyRate": ".sensing",
    "EnergyRateConfig": ".sensing",
    "PhysicalPolar": ".sensing",
    "PolynomialPolar": ".sensing",
    "Telemetry": ".telemetry",
    "TelemetrySample": ".telemetry",
    "presets": ".presets",
}

__all__ = ["ThermalUKF", "UpdateInfo", "presets", "wharington", "gedeon", "get_filter_model", "FILTER_MODELS", "__version__",
           "Telemetry", "TelemetrySample", "EnergyRate", "EnergyRateConfig", "ENERGY_RATE_DEFAULT", "ENERGY_RATE_THESIS",
           "PolynomialPolar", "PhysicalPolar", "SBXC_POLAR", "SBXC_POLYNOMIAL_POLAR", "SBXC_THESIS_POLAR",
           "ARDUPILOT_DEFAULT_POLAR"]


__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
