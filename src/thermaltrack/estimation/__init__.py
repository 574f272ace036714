"""Estimation: sigma points (eq. 3.8-3.14), a generic additive UKF (eq. 3.15-3.28), the
thermal filter with its presets, clamps and reset logic (section 3.5, Appendix A.2), its
EKF and batch-fit comparators, and the contract all three implement (contract.py)."""
from .._lazy import lazy_exports

#: public name -> its module (imported on first use: ../_lazy.py)
_LAZY: dict[str, str] = {
    "BatchFitConfig": ".batch_fit", "BatchThermalFit": ".batch_fit", "STATE_FIELDS": ".contract",
    "FilterHistory": ".contract", "ThermalEstimate": ".contract", "ThermalEstimator": ".contract",
    "UpdateInfo": ".contract", "sanitize_wind": ".contract", "ThermalEKF": ".ekf",
    "MerweScaledSigmaPoints": ".sigma_points", "SigmaPointScheme": ".sigma_points",
    "matrix_sqrt": ".sigma_points", "ThermalUKF": ".thermal_ukf", "thermal_step_reference": ".thermal_ukf",
    "UKFUpdate": ".ukf", "UnscentedKalmanFilter": ".ukf", "cross_covariance": ".ukf", "ukf_predict": ".ukf",
    "ukf_update": ".ukf", "unscented_transform": ".ukf",
}

__all__ = list(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
