"""thermaltrack: find and track atmospheric thermals with an Unscented Kalman Filter.

The package follows the block diagram of Hazard (2010):
telemetry -> energy rate (``sensing``) -> thermal filter (``estimation``) -> soaring
controller (``control``).
"""
from __future__ import annotations

__version__ = "0.1.0"

from . import presets  # noqa: F401
from .estimation.thermal_ukf import ThermalUKF, UpdateInfo  # noqa: F401
from .models import FILTER_MODELS, gedeon, get_filter_model, wharington  # noqa: F401
from .sensing import (  # noqa: F401
    ARDUPILOT_DEFAULT_POLAR,
    ENERGY_RATE_DEFAULT,
    ENERGY_RATE_THESIS,
    SBXC_POLAR,
    SBXC_POLYNOMIAL_POLAR,
    SBXC_THESIS_POLAR,
    EnergyRate,
    EnergyRateConfig,
    PhysicalPolar,
    PolynomialPolar,
)
from .telemetry import Telemetry, TelemetrySample  # noqa: F401

__all__ = ["ThermalUKF", "UpdateInfo", "presets", "wharington", "gedeon", "get_filter_model", "FILTER_MODELS", "__version__",
           "Telemetry", "TelemetrySample", "EnergyRate", "EnergyRateConfig", "ENERGY_RATE_DEFAULT", "ENERGY_RATE_THESIS",
           "PolynomialPolar", "PhysicalPolar", "SBXC_POLAR", "SBXC_POLYNOMIAL_POLAR", "SBXC_THESIS_POLAR",
           "ARDUPILOT_DEFAULT_POLAR"]
