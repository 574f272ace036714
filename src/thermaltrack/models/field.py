"""A field of Allen thermals sharing an area, optionally drifting with a horizontal wind.

The field is the simulated atmosphere of the closed-loop runs (thesis section 4.4,
Table 4.3). At a point only the nearest updraft counts (Allen's rule), the environmental
sink balances the updrafts' mass flux over the area, and strength and size depend on
height through zi and w* (see :mod:`thermaltrack.models.allen`).

Frames: local ENU, x east, y north (metres), heights above ground (metres, up),
vertical wind positive up, horizontal wind as (east, north) components [m/s].

Wind: a steady horizontal wind profile (:class:`~thermaltrack.models.wind.WindProfile`)
carries every thermal downwind. The column at the profile's reference height drifts with
the wind there, ``centre(t) = centre(0) + wind(h_ref) * t``; under shear the column leans,
its centre at height ``h`` displaced by ``integral_{h_ref}^{h} (wind(z) - wind(h_ref)) dz / w_rise``
(the rise speed ``w_rise`` defaults to w*; the model and its sources are in
:mod:`thermaltrack.models.wind`). In a uniform wind the column stays vertical. The same wind,
at the aircraft's height, is what the glider simulator adds to its airspeed, so aircraft
and thermals drift together, as they do in the air (thesis chapter 5).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError
from ..geo import rectangle_area_m2
from .allen import allen_mean_radius, allen_updraft
from .wind import WindProfile, thermal_offset_m

__all__ = ["ThermalField"]


@dataclass(frozen=True)
class ThermalField:
    """Several Allen thermals in a rectangular area.

    Parameters
    ----------
    centres_m : sequence of (east, north) thermal centres at t = 0 [m]
    zi_m : mixing-layer thickness zi [m], > 0
    wstar_mps : convective velocity scale w* [m/s] ("nominal strength" of Table 4.3)
    area_m : (east_min, east_max, north_min, north_max) of the area the thermals share [m];
        the environmental sink spreads their mass flux over it
    radius_gain, strength_gain : Allen's gains on the outer radius and the mean updraft
    sink : environmental sink on (Allen eq. 21-22)
    wind_mps : uniform horizontal wind (east, north) [m/s] that carries the thermals (the
        short form of ``wind=WindProfile.uniform(east, north)``)
    wind : a :class:`~thermaltrack.models.wind.WindProfile` (shear with height); when given,
        ``wind_mps`` must be left at (0, 0) or equal its reference wind, and is set to it
    rise_mps : thermal rise speed w_rise [m/s] of the lean model; default w*
    street_spacing_m : in a wind, each thermal repeats every this many metres along the wind,
        upwind and downwind (a thermal street: a source that keeps triggering, or a cloud street
        passing over), all drifting together; 0 (default): each thermal once. The copies lie
        outside the area's bookkeeping (the environmental sink spreads only the given thermals'
        flux over it). Without wind it has no effect.

    Raises
    ------
    ConfigurationError
        zi <= 0, an empty or inverted area, no thermals, a thermal outside the area, or
        more thermals than the area holds (N pi rbar^2 >= A at the height where rbar is
        largest, z = zi).
    """

    centres_m: tuple[tuple[float, float], ...]
    zi_m: float
    wstar_mps: float
    area_m: tuple[float, float, float, float]
    radius_gain: float = 1.0
    strength_gain: float = 1.0
    sink: bool = True
    wind_mps: tuple[float, float] = (0.0, 0.0)
    wind: WindProfile | None = None
    rise_mps: float | None = None
    street_spacing_m: float = 0.0
    _centres: NDArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        centres = np.asarray(self.centres_m, dtype=float)
        if centres.ndim != 2 or centres.shape[1] != 2 or centres.shape[0] < 1:
            raise ConfigurationError(f"ThermalField: centres_m must be a list of (east, north) pairs, got shape {centres.shape}")
        if not np.all(np.isfinite(centres)):
            raise ConfigurationError("ThermalField: thermal centres must be finite numbers")
        if not (np.isfinite(self.zi_m) and self.zi_m > 0):
            raise ConfigurationError(f"ThermalField: mixing-layer thickness zi must be > 0 m, got {self.zi_m!r}")
        e0, e1, n0, n1 = (float(v) for v in self.area_m)
        if not (e1 > e0 and n1 > n0):
            raise ConfigurationError(f"ThermalField: area {self.area_m} must have east_max > east_min and north_max > north_min")
        outside = ~((centres[:, 0] >= e0) & (centres[:, 0] <= e1) & (centres[:, 1] >= n0) & (centres[:, 1] <= n1))
        if np.any(outside):
            k = int(np.flatnonzero(outside)[0])
            raise ConfigurationError(f"ThermalField: thermal {k + 1} at {tuple(centres[k])} lies outside the area {self.area_m}")
        # rbar (eq. 12) is largest at z = zi: 0.102 * 0.75 * zi.
        rbar_max = float(allen_mean_radius(self.zi_m, self.zi_m))
        covered = centres.shape[0] * np.pi * rbar_max**2
        if covered >= self.area_m2:
            raise ConfigurationError(
                f"ThermalField: {centres.shape[0]} thermals of mean radius up to {rbar_max:.0f} m "
                f"(zi = {self.zi_m:g} m) cover {covered:.0f} m^2, more than the {self.area_m2:.0f} m^2 area allows"
            )
        wm = (float(self.wind_mps[0]), float(self.wind_mps[1]))
        if self.wind is None:
            object.__setattr__(self, "wind", WindProfile.uniform(*wm))
        elif wm != (0.0, 0.0) and wm != self.wind.reference_mps:
            raise ConfigurationError(f"ThermalField: wind_mps {wm} differs from the wind profile's reference wind "
                                     f"{self.wind.reference_mps}; give one of them")
        object.__setattr__(self, "wind_mps", self.wind.reference_mps)
        if self.rise_mps is None:
            object.__setattr__(self, "rise_mps", float(self.wstar_mps))
        if not self.wind.is_uniform and not (np.isfinite(self.rise_mps) and self.rise_mps > 0):
            raise ConfigurationError(f"ThermalField: thermal rise speed must be > 0 m/s under shear, got {self.rise_mps!r}")
        if not (np.isfinite(self.street_spacing_m) and self.street_spacing_m >= 0):
            raise ConfigurationError(f"ThermalField: street spacing must be >= 0 m, got {self.street_spacing_m!r}")
        if 0 < self.street_spacing_m < 4.0 * rbar_max:
            raise ConfigurationError(f"ThermalField: street spacing {self.street_spacing_m:g} m would overlap the "
                                     f"thermals (mean radius up to {rbar_max:.0f} m); use at least {4 * rbar_max:.0f} m")
        object.__setattr__(self, "_centres", centres)
        object.__setattr__(self, "centres_m", tuple(map(tuple, centres.tolist())))

    @property
    def n_thermals(self) -> int:
        return int(self._centres.shape[0])

    @property
    def area_m2(self) -> float:
        return rectangle_area_m2(self.area_m)

    @property
    def leans(self) -> bool:
        """Whether the thermal columns lean (the wind changes with height)."""
        return not self.wind.is_uniform

    def lean_m(self, height_m: ArrayLike) -> tuple[NDArray, NDArray]:
        """Offset (east, north) [m] of every column at ``height_m`` from its centre at the reference height."""
        if not self.leans:
            z = np.zeros(np.shape(height_m))
            return z, z
        return thermal_offset_m(self.wind, height_m, float(self.rise_mps))

    def centres_at(self, t_s: ArrayLike = 0.0, height_m: ArrayLike | None = None) -> NDArray:
        """Thermal centres ``[..., N, 2]`` (east, north) [m] at time ``t_s`` after drift.

        Without ``height_m`` the centres at the wind profile's reference height (in a uniform
        wind: at every height); with it, the leaning column's centre at that height
        (``t_s`` and ``height_m`` broadcast).
        """
        t = np.asarray(t_s, dtype=float)[..., None, None]
        c = self._centres + np.asarray(self.wind_mps, dtype=float) * t
        if height_m is not None and self.leans:
            le, ln = self.lean_m(height_m)
            c = c + np.stack([le, ln], axis=-1)[..., None, :]
        return c

    def nearest(self, east_m: ArrayLike, north_m: ArrayLike, t_s: ArrayLike = 0.0,
                height_m: ArrayLike | None = None) -> tuple[NDArray, NDArray]:
        """Index of the nearest thermal and the horizontal distance to it [m]."""
        d = self.distances(east_m, north_m, t_s, height_m)
        idx = np.argmin(d, axis=-1)
        return idx, np.take_along_axis(d, idx[..., None], axis=-1)[..., 0]

    def distances(self, east_m: ArrayLike, north_m: ArrayLike, t_s: ArrayLike = 0.0,
                  height_m: ArrayLike | None = None) -> NDArray:
        """Horizontal distance ``[..., N]`` from the point to every thermal centre [m] (at ``height_m``)."""
        c = self.centres_at(t_s, height_m)
        de = np.asarray(east_m, dtype=float)[..., None] - c[..., 0]
        dn = np.asarray(north_m, dtype=float)[..., None] - c[..., 1]
        speed = float(np.hypot(*self.wind_mps))
        if self.street_spacing_m > 0 and speed > 0:
            # the nearest copy along the wind: the along-wind offset wrapped into [-S/2, S/2]
            ue, un = self.wind_mps[0] / speed, self.wind_mps[1] / speed
            a = de * ue + dn * un
            shift = self.street_spacing_m * np.round(a / self.street_spacing_m)
            de, dn = de - shift * ue, dn - shift * un
        return np.hypot(de, dn)

    def vertical_wind(self, east_m: ArrayLike, north_m: ArrayLike, height_m: ArrayLike, t_s: ArrayLike = 0.0) -> NDArray:
        """Vertical air velocity [m/s, up positive] at the points (Allen eq. 11-23), leaning columns included."""
        r = np.min(self.distances(east_m, north_m, t_s, height_m if self.leans else None), axis=-1)
        return allen_updraft(
            r,
            height_m,
            self.zi_m,
            self.wstar_mps,
            n_updrafts=self.n_thermals,
            area_m2=self.area_m2,
            radius_gain=self.radius_gain,
            strength_gain=self.strength_gain,
            sink=self.sink,
        )

    def horizontal_wind(self, east_m: ArrayLike, north_m: ArrayLike, height_m: ArrayLike | None = None) -> tuple[NDArray, NDArray]:
        """Horizontal wind (east, north) [m/s] at the points (steady; the profile's at ``height_m``,
        its reference wind without a height)."""
        if height_m is None:
            shape = np.broadcast(np.asarray(east_m), np.asarray(north_m)).shape
            return np.full(shape, float(self.wind_mps[0])), np.full(shape, float(self.wind_mps[1]))
        shape = np.broadcast(np.asarray(east_m), np.asarray(north_m), np.asarray(height_m)).shape
        we, wn = self.wind.at(height_m)
        return np.broadcast_to(we, shape).copy(), np.broadcast_to(wn, shape).copy()
