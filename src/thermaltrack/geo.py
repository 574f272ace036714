"""Geodesy: latitude/longitude/altitude <-> local ENU about a home point.

The local frame of thermaltrack is ENU (x east, y north, z up, metres) with its origin
at a home point, as in the thesis's MATLAB loop (Appendix A.1), which turned lat/lon into
(northing, easting) with its own helper and wished for a projection library instead.
Here the conversion is pymap3d's exact ellipsoidal transform (WGS-84 by default), so a
round trip is good to well under a millimetre over the few tens of kilometres a soaring
flight covers.

Altitudes: pymap3d takes heights above the ellipsoid. Sources that report height above
mean sea level can be used as long as the home altitude is given in the same datum: the
local ``up_m`` is then the height above home, and the geoid's slope over a flight
(centimetres per kilometre) is far below what matters for thermal tracking.
"""
from __future__ import annotations

import importlib
import sys
from math import isfinite
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from ._lazy import import_without
from .errors import InputError

# pymap3d's package imports dateutil's parser (for str2dt: times given as text; the
# conversions here take numbers): 9-18 ms of `thermaltrack track`'s start (docs/flights.md,
# "Speed"). Imported as if it were not there, then given back to pymap3d's module as the
# dateutil package, whose own __getattr__ imports the parser at str2dt's first use.
pymap3d = import_without("pymap3d", ("dateutil.parser",))
_timeconv = sys.modules.get("pymap3d.timeconv")
if _timeconv is not None and not hasattr(_timeconv, "dateutil"):
    try:
        _timeconv.dateutil = importlib.import_module("dateutil")
    except ImportError:  # not installed: pymap3d's own fallback (str2dt asks for it)
        pass
del _timeconv

#: WGS-84 (pymap3d's default ellipsoid, made once: pymap3d builds it anew in every call without one)
_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")

__all__ = ["HomePoint", "geodetic_to_enu", "enu_to_geodetic", "as_home", "rectangle_area_m2"]

ArrayLike = npt.ArrayLike


class HomePoint(NamedTuple):
    """Origin of the local ENU frame.

    Attributes
    ----------
    lat_deg : float
        Geodetic latitude [deg], -90..90.
    lon_deg : float
        Longitude [deg], -180..360.
    alt_m : float
        Altitude [m] (ellipsoidal, or MSL if the data it anchors are MSL too).
    """

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


def as_home(home: HomePoint | tuple[float, float] | tuple[float, float, float], *, source: str | None = None) -> HomePoint:
    """Coerce ``(lat_deg, lon_deg[, alt_m])`` into a checked :class:`HomePoint`.

    Raises
    ------
    InputError
        If the point has the wrong number of values, or is not finite, or is out of range.
    """
    if type(home) is HomePoint:
        lat, lon, alt = home
        if (type(lat) is float and type(lon) is float and type(alt) is float and isfinite(alt)
                and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 360.0):
            return home   # already a checked point (the checks below, on plain floats, pass): itself
    try:
        values = tuple(float(v) for v in home)  # type: ignore[union-attr]
    except (TypeError, ValueError) as exc:
        raise InputError(f"home point must be (lat_deg, lon_deg[, alt_m]) numbers, got {home!r}", source=source) from exc
    if len(values) not in (2, 3):
        raise InputError(f"home point must be (lat_deg, lon_deg[, alt_m]), got {len(values)} values", source=source)
    hp = HomePoint(*values)
    if not all(np.isfinite(values)):
        raise InputError(f"home point must be finite, got {hp}", source=source)
    if not -90.0 <= hp.lat_deg <= 90.0:
        raise InputError(f"home latitude {hp.lat_deg} deg is outside -90..90", source=source)
    if not -180.0 <= hp.lon_deg <= 360.0:
        raise InputError(f"home longitude {hp.lon_deg} deg is outside -180..360", source=source)
    return hp


def geodetic_to_enu(
    lat_deg: ArrayLike,
    lon_deg: ArrayLike,
    alt_m: ArrayLike,
    home: HomePoint | tuple[float, ...] | np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic coordinates to local ENU about ``home`` (WGS-84, pymap3d.geodetic2enu).

    Parameters
    ----------
    lat_deg, lon_deg : array_like
        Latitude and longitude [deg].
    alt_m : array_like
        Altitude [m], same datum as ``home.alt_m``.
    home : HomePoint or (lat_deg, lon_deg, alt_m), or ndarray [n, 3]
        Origin of the local frame, or one origin per point (lat_deg, lon_deg, alt_m rows).

    Returns
    -------
    east_m, north_m, up_m : ndarray
        Local tangent-plane coordinates [m]; x east, y north, z up. NaN in gives NaN out.
    """
    return _about_home(pymap3d.geodetic2enu, (lat_deg, lon_deg, alt_m), home)


def enu_to_geodetic(
    east_m: ArrayLike,
    north_m: ArrayLike,
    up_m: ArrayLike,
    home: HomePoint | tuple[float, ...] | np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local ENU about ``home`` to geodetic coordinates (WGS-84, pymap3d.enu2geodetic).

    Parameters
    ----------
    east_m, north_m, up_m : array_like
        Local coordinates [m]; x east, y north, z up.
    home : HomePoint or (lat_deg, lon_deg, alt_m), or ndarray [n, 3]
        Origin of the local frame, or one origin per point (lat_deg, lon_deg, alt_m rows).

    Returns
    -------
    lat_deg, lon_deg, alt_m : ndarray
        Latitude, longitude [deg] and altitude [m] in the datum of ``home.alt_m``.
    """
    return _about_home(pymap3d.enu2geodetic, (east_m, north_m, up_m), home)


def _about_home(transform: Any, coords: tuple[ArrayLike, ArrayLike, ArrayLike],
                home: HomePoint | tuple[float, ...] | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A pymap3d transform between geodetic and ENU about ``home`` (degrees), float arrays in and out;
    ``home`` one origin, or an array ``[n, 3]`` of one (lat_deg, lon_deg, alt_m) per point."""
    if isinstance(home, np.ndarray) and home.ndim == 2:   # an origin per point [n, 3] (a batch of flights)
        lat0, lon0, h0 = home[:, 0], home[:, 1], home[:, 2]
    else:
        hp = as_home(home)
        lat0, lon0, h0 = hp.lat_deg, hp.lon_deg, hp.alt_m
    a, b, c = coords
    out = transform(np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(c, dtype=float),
                    lat0, lon0, h0, ell=_WGS84, deg=True)
    return np.asarray(out[0], dtype=float), np.asarray(out[1], dtype=float), np.asarray(out[2], dtype=float)


def rectangle_area_m2(bounds_m: tuple[float, float, float, float]) -> float:
    """The area [m^2] of a local rectangle given as (east_min, east_max, north_min, north_max) [m]
    (a sky's ``area_m``)."""
    e0, e1, n0, n1 = bounds_m
    return float((e1 - e0) * (n1 - n0))
