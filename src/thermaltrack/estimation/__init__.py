"""Estimation: sigma points (eq. 3.8-3.14), a generic additive UKF (eq. 3.15-3.28) and the
thermal filter with its presets, clamps and reset logic (section 3.5, Appendix A.2)."""
from .sigma_points import MerweScaledSigmaPoints, SigmaPointScheme, matrix_sqrt  # noqa: F401
from .thermal_ukf import FilterHistory, ThermalUKF, UpdateInfo, thermal_step_reference  # noqa: F401
from .ukf import (  # noqa: F401
    UKFUpdate,
    UnscentedKalmanFilter,
    cross_covariance,
    ukf_predict,
    ukf_update,
    unscented_transform,
)
