"""Physical and sanity constants used in more than one module (SI units, units in the names).

A flat module of named constants, each with its source; import them from here rather than
writing the number again.
"""
from __future__ import annotations

__all__ = ["MAX_WIND_MPS", "STANDARD_GRAVITY_MPS2", "MAX_W_HAT_MPS", "MAX_POSITION_M", "MAX_DT_S",
           "DEFAULT_INNOVATION_GATE", "MIN_PIVOT_RATIO", "MIN_VARIANCE_RATIO",
           "MIN_ALL_UP_MASS_KG", "MAX_ALL_UP_MASS_KG", "MIN_ALTITUDE_M", "MAX_ALTITUDE_M", "MAX_AIRSPEED_MPS",
           "MAX_VELOCITY_MPS", "MAX_ACCEL_MPS2", "MAX_DURATION_S",
           "MAX_SEEDS", "MEAN_EARTH_RADIUS_M"]

#: standard acceleration of gravity g0 [m/s^2] (CGPM 1901; ISO 80000-3, exact by definition)
STANDARD_GRAVITY_MPS2 = 9.80665

#: the Earth's mean radius R1 = (2a + b) / 3 of WGS-84 [m] (IUGG; Moritz, Geodetic Reference
#: System 1980): the sphere of the flat-Earth distances between nearby fixes (the IGC readers'
#: plausibility checks), where geo.py's ellipsoid (pymap3d) is more than they need
MEAN_EARTH_RADIUS_M = 6371008.8

#: the largest horizontal wind [m/s] a thermal tracker accepts as a drift: above it (or
#: non-finite) a wind input is treated as no drift for that step and counted. 60 m/s is
#: above the strongest jet-stream core winds at soaring heights (WMO: jet streams are
#: "at least 30 m/s", cores rarely above 100 m/s at 10 km; soaring is done far below)
#: and far above any wind a glider can soar a thermal in; a larger value is a bad input
#: (units mix-up, a decoding mistake, a failed estimator), not weather. Fixed in PLAN.md
#: (interface 1); the telemetry readers use it too.
MAX_WIND_MPS = 60.0

#: the largest energy-rate measurement |w_hat| [m/s] a thermal filter takes: above it the
#: sample is rejected (skipped and counted in ``n_rejected``). The strongest thermals give
#: about 10 m/s (thunderstorm updrafts 20-30 m/s, where no glider soars); 50 m/s is no
#: weather but a bad input (issue 12: one w_hat = 1e6 moved the centre by millions of metres).
MAX_W_HAT_MPS = 50.0

#: the largest |east|, |north| [m] of an aircraft position in a filter's local frame: beyond
#: it the sample is rejected and counted (a 1e300 position made the Gedeon filter NaN).
#: 10,000 km is a quarter of the Earth's circumference: no local ENU frame reaches it.
MAX_POSITION_M = 1.0e7

#: the longest step [s] a thermal filter predicts over: a longer ``dt_s`` is capped to it and
#: counted in ``n_dt_capped`` (``dt_s = 1e300`` overflowed the process noise and the
#: covariance lost positive definiteness). An hour is far beyond any tracker's gap reset.
MAX_DT_S = 3600.0

#: the default innovation gate of a thermal filter (``ThermalFilterPreset.innovation_gate``):
#: a sample whose normalized innovation squared nu^2 / Pz (nu = w_hat - z_hat, Pz the
#: innovation variance of eq. 3.24; chi-square with 1 degree of freedom for a consistent
#: filter) exceeds it is not used: the filter predicts over the step and keeps its mean.
#: 10^4 is a 100-sigma innovation: never reached by the thesis's runs (the largest in
#: the open-loop, closed-loop and flight runs is stated in docs/numerics.md), so the
#: published results are unchanged, while an outlier inside the input bounds (a 49 m/s
#: sample against Rn = 0.1 (m/s)^2 is about 150 sigma) is refused.
DEFAULT_INNOVATION_GATE = 1.0e4

#: the smallest pivot of a covariance's LDL^T factorization, relative to the diagonal entry
#: it belongs to (d_j / P_jj, which is 1 / (P_jj (P^-1)_jj), between 0 and 1), that a
#: thermal filter accepts after an update: below it (or a covariance that is not finite)
#: the update is undone (the guard, issue 12). 1e-12 is far below what a working filter
#: shows (docs/numerics.md) and far above the rounding at which LAPACK's Cholesky and the
#: closed-form factor can disagree (a few 1e-16), so both backends and any checker agree
#: that an accepted covariance is positive definite.
MIN_PIVOT_RATIO = 1.0e-12

#: the smallest fraction of its predicted value a variance may keep after one update, for
#: the guard to accept the update: P+_jj > MIN_VARIANCE_RATIO * P-_jj. The update subtracts
#: K Pxz from P-; what is left below ~1e-13 P-_jj is the subtraction's rounding, its sign
#: a matter of the order of operations (so the two backends could take different decisions
#: on it). A working filter never gets near: a variance shrinks to 1e-12 of itself in one
#: step only if the predicted measurement's variance is 10^12 times the measurement noise.
MIN_VARIANCE_RATIO = 1.0e-12
#: the all-up masses [kg] a sink polar may be scaled to (``--mass``): from a 1 kg model
#: glider to 1,000 kg, above the heaviest two-seat sailplanes' 850 kg maximum take-off mass
#: (EASA CS-22 sailplanes with water ballast); outside it a mass is a units mix-up.
MIN_ALL_UP_MASS_KG = 1.0
MAX_ALL_UP_MASS_KG = 1000.0

# Plausibility limits of telemetry, the one table every reader and the live decoder use
# (telemetry.py's per-column ranges are built from them). Wide enough for any sailplane or
# small UAV, tight enough to catch unit mistakes (degrees for radians, mm for m).

#: altitude above the WGS-84 ellipsoid or mean sea level [m]: the Dead Sea shore is -430 m,
#: the highest sailplane flight (Perlan 2, 2018) 23,202 m
MIN_ALTITUDE_M = -1000.0
MAX_ALTITUDE_M = 50000.0
#: true airspeed [m/s]: 150 m/s (290 kt) is twice a sailplane's never-exceed speed
MAX_AIRSPEED_MPS = 150.0
#: each component of a ground velocity [m/s] (also the largest ground speed between fixes)
MAX_VELOCITY_MPS = 300.0
#: each component of a body acceleration [m/s^2]: 50 g, beyond any airframe's structure
MAX_ACCEL_MPS2 = 50.0 * STANDARD_GRAVITY_MPS2

#: the longest simulated time a run accepts [s] (about 11.6 days; the thesis's runs are minutes):
#: the commands' --duration and the simulators' duration_s
MAX_DURATION_S = 1.0e6

#: Monte-Carlo seeds run as one batch held in memory (issue 12: 10^8 seeds reached 3 GB in
#: seconds): at most this many per run; more as several runs with other first seeds
MAX_SEEDS = 10_000
