"""Allen (2006) updraft model: height-dependent thermals with environmental sink.

Used only to *simulate* the atmosphere in closed-loop runs (thesis section 4.4,
Table 4.3), never inside the filter. The equations follow Allen's published MATLAB
routine ``run_model2_3`` (NASA DFRC 2005) as restated in the project digest; the
paper's equation numbers are cited beside each line.

Frames: positions are local ENU (x east, y north, z up) in metres; ``height_m`` is
height above ground (the model's z). The returned vertical wind is positive *up*.

Only the **nearest** updraft counts at a point (no superposition), as in the routine.

References
----------
[1] M. J. Allen, *Updraft Model for Development of Autonomous Soaring Uninhabited Air
    Vehicles*, AIAA 2006-1510 (NASA TM-2006-214542).
[2] M. W. Hazard, *Unscented Kalman Filtering for Real-Time Atmospheric Thermal
    Tracking*, M.S. thesis, NC State University, 2010, section 4.4, Table 4.3.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError

__all__ = [
    "ALLEN_SHAPE_TABLE",
    "AllenProfile",
    "allen_profile",
    "allen_shape_constants",
    "allen_updraft",
    "allen_updraft_count",
    "allen_mean_radius",
]

#: Bell-shape constants (r1/r2, k1, k2, k3, k4), Allen 2006 Table 1.
ALLEN_SHAPE_TABLE: NDArray = np.array(
    [
        [0.14, 1.5352, 2.5826, -0.0113, -0.1950],
        [0.25, 1.5265, 3.6054, -0.0176, -0.1265],
        [0.36, 1.4866, 4.8356, -0.0320, -0.0818],
        [0.47, 1.2042, 7.7904, 0.0848, -0.0445],
        [0.58, 0.8816, 13.9720, 0.3404, -0.0216],
        [0.69, 0.7067, 23.9940, 0.5689, -0.0099],
        [0.80, 0.6189, 42.7965, 0.7157, -0.0033],
    ]
)


def allen_shape_constants(r1r2: ArrayLike) -> NDArray:
    """Shape constants ``[..., 4]`` = (k1, k2, k3, k4) for the ratio r1/r2.

    The routine picks the first table row whose r1/r2 lies below the midpoint to the
    next row, and the last row otherwise.
    """
    r1r2 = np.asarray(r1r2, dtype=float)
    ratios = ALLEN_SHAPE_TABLE[:, 0]
    midpoints = 0.5 * (ratios[:-1] + ratios[1:])
    row = np.searchsorted(midpoints, r1r2, side="right")
    return ALLEN_SHAPE_TABLE[row, 1:]


def allen_mean_radius(height_m: ArrayLike, zi_m: float) -> NDArray:
    """Mean updraft outer radius rbar [m] (Allen eq. 12), before the radius gain."""
    zzi = np.asarray(height_m, dtype=float) / zi_m
    return 0.102 * np.cbrt(zzi) * (1.0 - 0.25 * zzi) * zi_m


@dataclass(frozen=True)
class AllenProfile:
    """Height-dependent quantities of the Allen updraft at one height (arrays broadcast).

    Attributes
    ----------
    zzi : z / zi [-]
    rbar_m : mean outer radius (eq. 12) [m]
    wbar_mps : mean updraft (eq. 11) [m/s], negative above zi/1.1
    r2_m : outer radius after the radius gain, at least 10 m [m]
    r1_m : inner radius (eq. 13) [m]
    wt_mps : mean updraft after the strength gain [m/s]
    wpeak_mps : peak updraft (eq. 15) [m/s]
    """

    zzi: NDArray
    rbar_m: NDArray
    wbar_mps: NDArray
    r2_m: NDArray
    r1_m: NDArray
    wt_mps: NDArray
    wpeak_mps: NDArray


def allen_profile(
    height_m: ArrayLike,
    zi_m: float,
    wstar_mps: float,
    *,
    radius_gain: float = 1.0,
    strength_gain: float = 1.0,
) -> AllenProfile:
    """Updraft size and strength at ``height_m`` (Allen eq. 11-15).

    Parameters
    ----------
    height_m : height above ground z [m]; values <= 0 are treated as the ground.
    zi_m : convective mixing-layer thickness zi [m], > 0
    wstar_mps : convective velocity scale w* [m/s]
    radius_gain, strength_gain : the routine's gains on r2 and on wbar [-]
    """
    if not zi_m > 0:
        raise ConfigurationError(f"Allen model: mixing-layer thickness zi must be > 0 m, got {zi_m!r}")
    z = np.maximum(np.asarray(height_m, dtype=float), 0.0)
    zzi = z / zi_m
    c = np.cbrt(zzi)
    rbar = 0.102 * c * (1.0 - 0.25 * zzi) * zi_m  # eq. 12
    wbar = wstar_mps * c * (1.0 - 1.1 * zzi)  # eq. 11
    r2 = np.maximum(10.0, rbar * radius_gain)
    r1r2 = np.where(r2 < 600.0, 0.0011 * r2 + 0.14, 0.8)  # eq. 13
    r1 = r1r2 * r2
    wt = wbar * strength_gain
    wpeak = 3.0 * wt * (r2**3 - r2**2 * r1) / (r2**3 - r1**3)  # eq. 15
    return AllenProfile(zzi, rbar, wbar, r2, r1, wt, wpeak)


def allen_updraft_count(area_east_m: float, area_north_m: float, height_m: float, zi_m: float, *, radius_gain: float = 1.0) -> int:
    """How many updrafts the routine would place in the area at ``height_m`` (Allen eq. 20).

    N = round(0.6 A_x A_y / (zi r2)).
    """
    prof = allen_profile(height_m, zi_m, 1.0, radius_gain=radius_gain)
    return int(np.round(0.6 * area_east_m * area_north_m / (zi_m * float(prof.r2_m))))


def allen_updraft(
    r_m: ArrayLike,
    height_m: ArrayLike,
    zi_m: float,
    wstar_mps: float,
    *,
    n_updrafts: int,
    area_m2: float,
    radius_gain: float = 1.0,
    strength_gain: float = 1.0,
    sink: bool = True,
) -> NDArray:
    """Vertical wind [m/s, up positive] at distance ``r_m`` from the nearest updraft centre.

    Implements the bell shape, the downdraft ring between 0.5 zi and 0.9 zi and the
    environmental sink that balances the updrafts' mass flux over the area
    (Allen eq. 11-23). The wind is zero at and above zi and at or below the ground.

    Parameters
    ----------
    r_m : horizontal distance from the nearest updraft centre [m]
    height_m : height above ground [m] (broadcasts against ``r_m``)
    zi_m : mixing-layer thickness [m]
    wstar_mps : convective velocity w* [m/s]
    n_updrafts : N, the number of updrafts sharing the area
    area_m2 : the area A they share [m^2]
    radius_gain, strength_gain : gains on r2 and on the mean updraft
    sink : environmental sink on (eq. 21-22)

    Raises
    ------
    ConfigurationError
        zi <= 0, or the updrafts cover more than the area (N pi rbar^2 >= A).
    """
    if not zi_m > 0:
        raise ConfigurationError(f"Allen model: mixing-layer thickness zi must be > 0 m, got {zi_m!r}")
    if not area_m2 > 0:
        raise ConfigurationError(f"Allen model: area must be > 0 m^2, got {area_m2!r}")
    r = np.abs(np.asarray(r_m, dtype=float))
    h = np.asarray(height_m, dtype=float)
    prof = allen_profile(h, zi_m, wstar_mps, radius_gain=radius_gain, strength_gain=strength_gain)
    zzi, r1, r2, wt, wpeak, wbar = prof.zzi, prof.r1_m, prof.r2_m, prof.wt_mps, prof.wpeak_mps, prof.wbar_mps
    At = n_updrafts * np.pi * prof.rbar_m**2
    if np.any(At >= area_m2):
        raise ConfigurationError(
            f"Allen model: {n_updrafts} updrafts of mean radius up to {float(np.max(prof.rbar_m)):.1f} m cover "
            f"{float(np.max(At)):.0f} m^2, more than the area of {area_m2:.0f} m^2 they share"
        )
    inside = (h > 0.0) & (h < zi_m)

    k = allen_shape_constants(r1 / r2)
    k1, k2, k3, k4 = k[..., 0], k[..., 1], k[..., 2], k[..., 3]
    rr2 = r / r2
    ws = np.maximum(0.0, 1.0 / (1.0 + (k1 * np.abs(rr2 + k3)) ** k2) + k4 * rr2)  # bell shape
    outer = r > r1
    w2 = ws * wpeak
    ring = (zzi > 0.5) & (zzi <= 0.9)  # downdraft ring between 0.5 zi and 0.9 zi
    swd = np.where(ring, 2.5 * (zzi - 0.5), 0.0)
    if np.any(ring):
        wl = np.where(outer & (rr2 < 2.0), (np.pi / 6.0) * np.sin(np.pi * rr2), 0.0)
        w2 = w2 + np.minimum(0.0, swd * wl) * wt
    if sink:
        # we/wpeak without dividing by wpeak (which is zero at z = zi/1.1): we = min(0, X wbar),
        # wpeak = c wbar, so we/wpeak = X/c where wbar > 0 and 0 otherwise.
        x = -At * (1.0 - swd) / (area_m2 - At)
        pos = wbar > 0.0
        we = np.where(pos, x * wbar, 0.0)  # eq. 21-22: min(0, x wbar) with x <= 0
        c = wpeak / np.where(pos, wbar, 1.0)
        we_over_wpeak = np.where(pos, x / np.where(pos, c, 1.0), 0.0)
        w = np.where(outer, w2 * (1.0 - we_over_wpeak) + we, w2)  # eq. 23
    else:
        w = w2
    return np.where(inside, w, 0.0)
