"""Simulated autopilot sensors: what the telemetry link carries, with noise.

From the true glider state the sensors make the columns of a
:class:`~thermaltrack.telemetry.Telemetry` record, at the telemetry rate of the run
(1 Hz as Table 4.3, or 20 Hz as the real link): GPS position (ENU about the home point)
and velocity (NED), true airspeed, attitude (roll, pitch, yaw; 3-2-1), and the
accelerometer's specific force in body axes (x forward, y right, z down).

Noise is white and Gaussian, independent per axis and per sample, drawn from the
``numpy.random.Generator`` handed in (so a seed reproduces a run). The accelerometer
reads the specific force f = a - g (NED, g = (0, 0, g0)) rotated into body axes with the
true attitude, so ``a_i = q f q^-1 + g`` (eq. 2.13) recovers the inertial acceleration
when the noise is zero.

The simulated autopilot also estimates the wind from its own noisy telemetry, as an
autopilot does (ArduPilot's AHRS wind, the Piccolo's): the wind triangle GPS velocity minus
true airspeed along the attitude, smoothed
(:class:`~thermaltrack.sensing.wind.WindTriangleEstimator`). The estimate rides with each
frame (``wind_east_mps, wind_north_mps``) and into each telemetry sample, where it stands for
the autopilot's WIND message. It uses only the noisy sensors, never the true air, and draws
no random numbers (a seed's noise is the same with or without it).

Frames: ENU for positions (east, north, up) [m]; NED for velocity and in the accelerometer
rotation; heading is the compass yaw [rad].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigurationError
from ..sensing.quaternion import quat_conjugate, quat_from_euler, rotate_vector
from ..sensing.wind import WindTriangleConfig, WindTriangleEstimator
from ..telemetry import TelemetrySample
from .glider import G_MPS2, GliderKinematics, GliderState

__all__ = ["SensorNoise", "NOISELESS", "PICCOLO_LIKE", "SensorFrame", "Sensors"]


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the white sensor noise (per axis, per sample).

    gps_position_sigma_m : horizontal GPS position [m]
    gps_height_sigma_m : GPS height [m]
    gps_velocity_sigma_mps : GPS velocity, each NED axis [m/s]
    airspeed_sigma_mps : true airspeed [m/s]
    attitude_sigma_rad : roll, pitch and yaw [rad]
    accel_sigma_mps2 : accelerometer, each body axis [m/s^2]
    """

    gps_position_sigma_m: float = 1.5
    gps_height_sigma_m: float = 2.5
    gps_velocity_sigma_mps: float = 0.1
    airspeed_sigma_mps: float = 0.3
    attitude_sigma_rad: float = float(np.deg2rad(0.5))
    accel_sigma_mps2: float = 0.1

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if not (np.isfinite(v) and v >= 0):
                raise ConfigurationError(f"SensorNoise: {name} must be finite and >= 0, got {v!r}")


#: No noise at all (tests of the sensing chain).
NOISELESS = SensorNoise(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
#: Our assumption for a Piccolo II class autopilot with a u-blox-class GPS (the thesis gives
#: no sensor noise figures): the defaults of :class:`SensorNoise`.
PICCOLO_LIKE = SensorNoise()


@dataclass(frozen=True)
class SensorFrame:
    """One telemetry instant for a batch of ``M`` aircraft, the readings with their noise
    (:class:`SensorNoise`); the wind fields are the simulated autopilot's estimate, NaN
    until it has one, None without an estimator."""

    time_s: float                    #: the instant [s]
    east_m: NDArray                  #: GPS position east ``[M]`` [m] (local ENU)
    north_m: NDArray                 #: GPS position north ``[M]`` [m]
    up_m: NDArray                    #: GPS height above ground ``[M]`` [m]
    vel_ned_mps: NDArray             #: GPS ground velocity ``[M, 3]`` (north, east, down) [m/s]
    airspeed_mps: NDArray            #: airspeed ``[M]`` [m/s] (never below 0)
    euler_rad: NDArray               #: attitude ``[M, 3]`` (roll, pitch, yaw) [rad], yaw in 0..2 pi
    accel_body_mps2: NDArray         #: accelerometer: body specific force ``[M, 3]`` [m/s^2]
    wind_east_mps: NDArray | None = None   #: the autopilot's wind east ``[M]`` [m/s]
    wind_north_mps: NDArray | None = None  #: the autopilot's wind north ``[M]`` [m/s]
    wind_std_mps: NDArray | None = None    #: its 1-sigma ``[M]`` [m/s]
    wind_valid: NDArray | None = None      #: bool ``[M]``: the autopilot would report it (converged)

    def sample(self, i: int) -> TelemetrySample:
        """Aircraft ``i`` as a :class:`TelemetrySample` (lat/lon left NaN: ENU is what the sim knows).

        The autopilot's wind goes into the sample's wind fields where the record has them
        (NaN while the estimate is not valid).
        """
        extra = {}
        if self.wind_east_mps is not None and _SAMPLE_HAS_WIND:
            ok = bool(self.wind_valid[i])
            extra = {"wind_east_mps": float(self.wind_east_mps[i]) if ok else float("nan"),
                     "wind_north_mps": float(self.wind_north_mps[i]) if ok else float("nan")}
        return TelemetrySample(
            time_s=self.time_s,
            lat_deg=float("nan"),
            lon_deg=float("nan"),
            alt_m=float("nan"),
            east_m=float(self.east_m[i]),
            north_m=float(self.north_m[i]),
            up_m=float(self.up_m[i]),
            vel_ned_mps=tuple(self.vel_ned_mps[i]),
            airspeed_mps=float(self.airspeed_mps[i]),
            euler_rad=tuple(self.euler_rad[i]),
            accel_body_mps2=tuple(self.accel_body_mps2[i]),
            **extra,
        )


_SAMPLE_HAS_WIND = "wind_east_mps" in getattr(TelemetrySample, "__dataclass_fields__", {})


class Sensors:
    """Turns true states into noisy :class:`SensorFrame` s.

    Parameters
    ----------
    noise : :class:`SensorNoise`
    rngs : one ``numpy.random.Generator`` per aircraft of the batch, so aircraft ``i``'s
        noise depends only on its own generator (a seed reproduces a run whatever the batch)
    wind_estimator : the autopilot's wind-triangle filter settings, or None for no estimate
    """

    def __init__(self, noise: SensorNoise, rngs, wind_estimator: WindTriangleConfig | None = WindTriangleConfig()):
        if isinstance(rngs, np.random.Generator):
            rngs = [rngs]
        self.noise = noise
        self.rngs = list(rngs)
        self.wind = WindTriangleEstimator(wind_estimator, batch=len(self.rngs)) if wind_estimator is not None else None
        nz = noise
        # per-sample draw: e, n, up, vn, ve, vd, airspeed, roll, pitch, yaw, fx, fy, fz
        self._sigma = np.array(
            [nz.gps_position_sigma_m] * 2 + [nz.gps_height_sigma_m] + [nz.gps_velocity_sigma_mps] * 3
            + [nz.airspeed_sigma_mps] + [nz.attitude_sigma_rad] * 3 + [nz.accel_sigma_mps2] * 3
        )

    def measure(self, t_s: float, s: GliderState, kin: GliderKinematics) -> SensorFrame:
        """Read every sensor at time ``t_s`` [s] for the states ``s`` and their kinematics."""
        euler = np.stack([s.bank_rad, kin.pitch_rad, s.heading_rad], axis=-1)  # roll, pitch, yaw
        q = quat_from_euler(euler)
        f_ned = kin.accel_ned_mps2 - np.array([0.0, 0.0, G_MPS2])  # specific force (eq. 2.13 inverted)
        f_body = rotate_vector(quat_conjugate(q), f_ned)
        return self._read(t_s, s.east_m, s.north_m, s.height_m, kin.vel_ned_mps, s.airspeed_mps, euler, f_body)

    def measure_truth(self, t_s: float, truth) -> SensorFrame:
        """Read every sensor at ``t_s`` [s] from an :class:`~thermaltrack.sim.aircraft.AircraftTruth`.

        The same noise, drawn in the same order, as :meth:`measure`; the attitude and the
        accelerometer's specific force come from the aircraft itself (a JSBSim model gives
        its own, at the sensor's place), so for the point mass both methods give the same frame.
        """
        return self._read(t_s, truth.east_m, truth.north_m, truth.height_m, truth.vel_ned_mps, truth.airspeed_mps,
                          truth.euler_rad, truth.specific_force_body_mps2)

    def _read(self, t_s: float, east_m, north_m, height_m, vel_ned_mps, airspeed_mps, euler_rad,
              specific_force_body_mps2) -> SensorFrame:
        """The noisy frame of the true values given (one draw of 13 per aircraft, in the order of
        ``_sigma``), with the autopilot's wind triangle on the noisy readings."""
        m = east_m.shape[0]
        if m != len(self.rngs):
            raise ConfigurationError(f"Sensors: {len(self.rngs)} random generators for a batch of {m} aircraft")
        noise = np.stack([rng.standard_normal(13) for rng in self.rngs]) * self._sigma
        euler_meas = euler_rad + noise[:, 7:10]
        euler_meas[:, 0] = np.clip(euler_meas[:, 0], -np.pi, np.pi)
        euler_meas[:, 1] = np.clip(euler_meas[:, 1], -np.pi / 2, np.pi / 2)
        euler_meas[:, 2] = np.mod(euler_meas[:, 2], 2.0 * np.pi)
        vel_meas = vel_ned_mps + noise[:, 3:6]
        airspeed_meas = np.maximum(airspeed_mps + noise[:, 6], 0.0)
        wind = {}
        if self.wind is not None:
            # the autopilot's own wind triangle on these noisy readings; a second reading at the
            # same instant is skipped by it ("time not increasing")
            w = self.wind.update_arrays(np.full(m, float(t_s)), vel_meas, airspeed_meas, euler_meas)
            wind = {"wind_east_mps": w.east_mps, "wind_north_mps": w.north_mps, "wind_std_mps": w.std_mps,
                    "wind_valid": np.asarray(w.valid, bool)}
        return SensorFrame(
            time_s=float(t_s),
            east_m=east_m + noise[:, 0],
            north_m=north_m + noise[:, 1],
            up_m=height_m + noise[:, 2],
            vel_ned_mps=vel_meas,
            airspeed_mps=airspeed_meas,
            euler_rad=euler_meas,
            accel_body_mps2=specific_force_body_mps2 + noise[:, 10:13],
            **wind,
        )
