"""The one telemetry record every source yields (simulator, flight log, live link).

:class:`Telemetry` is columnar: one numpy array per quantity, all of the same length
``n``, sample ``k`` being row ``k`` of every column. :class:`TelemetrySample` is one row
as plain floats/tuples, for streaming consumers (``EnergyRate.update``, the live link).

Frames and units (SI throughout)
--------------------------------
======================  =========  =================================================
column                  shape      meaning
======================  =========  =================================================
``time_s``              [n]        time [s], float, strictly increasing, finite
``lat_deg``             [n]        geodetic latitude [deg]
``lon_deg``             [n]        longitude [deg]
``alt_m``               [n]        altitude [m], WGS-84 ellipsoidal height (or MSL, in
                                   the same datum as ``home``; see :mod:`thermaltrack.geo`)
``east_m``              [n]        local ENU x (east) about ``home`` [m]
``north_m``             [n]        local ENU y (north) about ``home`` [m]
``up_m``                [n]        local ENU z (up) about ``home`` [m]
``vel_ned_mps``         [n, 3]     inertial (ground) velocity, NED: (Vn, Ve, Vd) [m/s];
                                   Vd positive down, so dh/dt = -Vd
``airspeed_mps``        [n] / None true airspeed [m/s]
``euler_rad``           [n,3]/None attitude roll, pitch, yaw [rad], aerospace 3-2-1
                                   (yaw, then pitch, then roll), body FRD -> NED
``accel_body_mps2``     [n,3]/None accelerometer specific force in body axes
                                   (x forward, y right, z down) [m/s^2]; level and at
                                   rest it reads about (0, 0, -9.81)
``throttle``            [n] / None throttle setting, 0..1
``thrust_n``            [n] / None propulsive thrust along the flight path [N]
``accel_bias_mps2``     [n,3]/None accelerometer bias estimate [m/s^2], body axes;
                                   subtracted from ``accel_body_mps2`` by the sensor
``wind_east_mps``       [n] / None the source's own estimate of the horizontal wind
``wind_north_mps``      [n] / None (the air mass's velocity over the ground, the
                                   direction it blows *towards*), ENU east and north
                                   [m/s]: autopilot WIND / XKF2 / NKF2, IGC K record,
                                   the simulated autopilot's estimate; NaN where the
                                   source had none at that time. Both or neither;
                                   ``hypot(east, north) <= MAX_WIND_MPS``
                                   (:mod:`thermaltrack.constants`)
======================  =========  =================================================

Metadata: ``source`` (file name or stream name, used in every error message) and
``home`` (:class:`~thermaltrack.geo.HomePoint`, the ENU origin).

NaN is allowed in every data column (a sensor dropout) but never in ``time_s``;
infinities are refused everywhere. Columns are stored as read-only float64 copies, so a
``Telemetry`` cannot be changed after it is validated; use :func:`dataclasses.replace`
to derive a new one (it is validated again).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator, Sequence
from contextvars import ContextVar
from dataclasses import dataclass, field
from math import isfinite
from typing import Any, overload

import numpy as np
import numpy.typing as npt

from .constants import (
    MAX_ACCEL_MPS2,
    MAX_AIRSPEED_MPS,
    MAX_ALTITUDE_M,
    MAX_VELOCITY_MPS,
    MAX_WIND_MPS,
    MIN_ALTITUDE_M,
    STANDARD_GRAVITY_MPS2,
)
from .errors import InputError
from .geo import HomePoint, as_home, enu_to_geodetic, geodetic_to_enu

__all__ = ["Telemetry", "TelemetrySample", "SCALAR_COLUMNS", "VECTOR_COLUMNS", "OPTIONAL_COLUMNS", "WIND_COLUMNS"]

Vec3 = tuple[float, float, float]

#: Columns of shape [n].
SCALAR_COLUMNS: tuple[str, ...] = (
    "time_s", "lat_deg", "lon_deg", "alt_m", "east_m", "north_m", "up_m",
    "airspeed_mps", "throttle", "thrust_n", "wind_east_mps", "wind_north_mps",
)
#: Columns of shape [n, 3].
VECTOR_COLUMNS: tuple[str, ...] = ("vel_ned_mps", "euler_rad", "accel_body_mps2", "accel_bias_mps2")
#: Columns that may be ``None`` (absent from the source).
OPTIONAL_COLUMNS: tuple[str, ...] = (
    "airspeed_mps", "euler_rad", "accel_body_mps2", "throttle", "thrust_n", "accel_bias_mps2",
    "wind_east_mps", "wind_north_mps",
)
#: The wind pair: both columns present or neither.
WIND_COLUMNS: tuple[str, str] = ("wind_east_mps", "wind_north_mps")
_ALL_COLUMNS = SCALAR_COLUMNS[:7] + ("vel_ned_mps",) + OPTIONAL_COLUMNS

# Plausible ranges (inclusive), per column; for vector columns they bound each component
# (euler has one range per component). Wide enough for any sailplane or small UAV, tight
# enough to catch unit mistakes (knots vs m/s is inside; degrees for radians is not;
# feet for metres in altitude usually is not caught -- the readers must get units right).
#: The one table of plausibility limits: the Telemetry's checks and the MAVLink decoder's
#: (flightlog.mavlink_messages, shared by the log readers and the live link).
PLAUSIBLE_RANGES: dict[str, Any] = {
    "lat_deg": (-90.0, 90.0),
    "lon_deg": (-180.0, 360.0),
    "alt_m": (MIN_ALTITUDE_M, MAX_ALTITUDE_M),
    "east_m": (-2.0e6, 2.0e6),
    "north_m": (-2.0e6, 2.0e6),
    "up_m": (-5.0e5, 5.0e5),   # includes the curvature drop of a far tangent plane
    "vel_ned_mps": (-MAX_VELOCITY_MPS, MAX_VELOCITY_MPS),
    "airspeed_mps": (0.0, MAX_AIRSPEED_MPS),
    "euler_rad": ((-np.pi - 1e-6, np.pi + 1e-6), (-np.pi / 2 - 1e-6, np.pi / 2 + 1e-6), (-2 * np.pi - 1e-6, 2 * np.pi + 1e-6)),
    "accel_body_mps2": (-MAX_ACCEL_MPS2, MAX_ACCEL_MPS2),
    "throttle": (0.0, 1.0),
    "thrust_n": (0.0, 1.0e4),
    "accel_bias_mps2": (-5.0 * STANDARD_GRAVITY_MPS2, 5.0 * STANDARD_GRAVITY_MPS2),
    "wind_east_mps": (-MAX_WIND_MPS, MAX_WIND_MPS),   # the speed is checked too (_check_wind)
    "wind_north_mps": (-MAX_WIND_MPS, MAX_WIND_MPS),
}
_UNITS = {
    "lat_deg": "deg", "lon_deg": "deg", "alt_m": "m", "east_m": "m", "north_m": "m", "up_m": "m",
    "vel_ned_mps": "m/s", "airspeed_mps": "m/s", "euler_rad": "rad", "accel_body_mps2": "m/s^2",
    "throttle": "", "thrust_n": "N", "accel_bias_mps2": "m/s^2", "wind_east_mps": "m/s", "wind_north_mps": "m/s",
}


@dataclass(frozen=True)
class TelemetrySample:
    """One telemetry sample (row ``k`` of a :class:`Telemetry`), as plain numbers.

    Same field names, units and frames as :class:`Telemetry` (see the module docstring);
    vector fields are 3-tuples; optional fields are ``None`` when the source lacks them;
    unknown values may be NaN. Position fields may be NaN for a consumer that does not
    need them (the energy-rate sensor needs only time, velocity, airspeed, attitude,
    acceleration and thrust).
    """

    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    east_m: float
    north_m: float
    up_m: float
    vel_ned_mps: Vec3
    airspeed_mps: float | None = None
    euler_rad: Vec3 | None = None
    accel_body_mps2: Vec3 | None = None
    throttle: float | None = None
    thrust_n: float | None = None
    accel_bias_mps2: Vec3 | None = None
    wind_east_mps: float | None = None
    wind_north_mps: float | None = None

    def __post_init__(self) -> None:
        if (self.wind_east_mps is None) != (self.wind_north_mps is None):
            raise InputError("wind_east_mps and wind_north_mps must both be given or both be None")
        for name in SCALAR_COLUMNS:
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, float(v))
        for name in VECTOR_COLUMNS:
            v = getattr(self, name)
            if v is not None:
                t = tuple(float(x) for x in v)
                if len(t) != 3:
                    raise InputError(f"{name} must have 3 components, got {len(t)}")
                object.__setattr__(self, name, t)

    @classmethod
    def from_geodetic(
        cls,
        *,
        time_s: float,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        home: HomePoint | tuple[float, ...],
        vel_ned_mps: Sequence[float],
        **optional: Any,
    ) -> TelemetrySample:
        """Build a sample from lat/lon/alt, computing ENU about ``home`` (for live links).

        ``optional`` takes the optional fields by name (``airspeed_mps=...``, ...).
        """
        e, n, u = geodetic_to_enu(lat_deg, lon_deg, alt_m, home)
        return cls(time_s=time_s, lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m,
                   east_m=float(e), north_m=float(n), up_m=float(u), vel_ned_mps=tuple(vel_ned_mps),  # type: ignore[arg-type]
                   **optional)


def _as_column(name: str, value: Any, n: int | None, source: str) -> np.ndarray:
    """A read-only float64 copy of one column, shape-checked ([n] or [n, 3]).

    An array that is already such a column (float64, read-only, owning its memory: what this
    function returns) is taken as it is: nothing can change it, so a copy would only cost
    time (``from_geodetic`` then the constructor, ``replace``, each copied every column)."""
    vector = name in VECTOR_COLUMNS
    if (type(value) is np.ndarray and (value.dtype is _F8 or value.dtype == _F8) and value.base is None
            and not value.flags.writeable):
        arr = value
    else:
        try:
            arr = np.array(value, dtype=float, copy=True)
        except (TypeError, ValueError) as exc:
            raise InputError(f"column {name} is not numeric ({exc})", source=source) from exc
        arr.setflags(write=False)
    if vector:
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise InputError(f"column {name} must have shape [n, 3], got {list(arr.shape)}", source=source)
    elif arr.ndim != 1:
        raise InputError(f"column {name} must have shape [n], got {list(arr.shape)}", source=source)
    if n is not None and arr.shape[0] != n:
        raise InputError(f"column {name} has {arr.shape[0]} samples but time_s has {n}", source=source)
    return arr


_F8 = np.dtype(np.float64)
#: whole-array min and max, one C call each (``ndarray.min`` / ``.max`` without their Python wrappers)
_min, _max = np.minimum.reduce, np.maximum.reduce
#: the columns ``from_geodetic`` has range-checked, ``{name: array}``, while it builds the record:
#: ``__post_init__`` skips that very array (an identity test) for that column only
_PRECHECKED: ContextVar[dict[str, np.ndarray]] = ContextVar("thermaltrack_telemetry_prechecked", default={})


def _where(k: int, t: np.ndarray | None) -> str:
    return f"sample {k}, t = {t[k]:.3f} s" if t is not None and k < t.shape[0] else f"sample {k}"


def _check_range(name: str, arr: np.ndarray, source: str, t: np.ndarray | None = None) -> None:
    """Refuse infinities and out-of-range values (NaN passes: a dropout)."""
    rng = PLAUSIBLE_RANGES.get(name)
    if rng is not None and not isinstance(rng[0], tuple) and arr.size:
        # the usual case in two reductions: every value within the (finite) range, so none
        # is infinite either; a NaN makes min/max NaN and takes the full check below
        lo, hi = rng
        if lo <= _min(arr, axis=None) and _max(arr, axis=None) <= hi:
            return
    bad_inf = np.isinf(arr)
    if bad_inf.any():
        k = int(np.argwhere(bad_inf)[0][0])
        raise InputError(f"column {name} is infinite", source=source, where=_where(k, t))
    rng = PLAUSIBLE_RANGES.get(name)
    if rng is None:
        return
    ranges = rng if isinstance(rng[0], tuple) else None
    with np.errstate(invalid="ignore"):
        if ranges is None:
            lo, hi = rng
            bad = (arr < lo) | (arr > hi)
        else:
            lo_arr = np.array([r[0] for r in ranges])
            hi_arr = np.array([r[1] for r in ranges])
            bad = (arr < lo_arr) | (arr > hi_arr)
    if bad.any():
        idx = np.argwhere(bad)[0]
        k = int(idx[0])
        unit = _UNITS.get(name, "")
        if arr.ndim == 2:
            c = int(idx[1])
            lo, hi = ranges[c] if ranges is not None else rng
            value = arr[k, c]
            what = f"column {name}[:, {c}] = {value:g} {unit} is outside the plausible range {lo:g}..{hi:g}"
        else:
            lo, hi = rng
            what = f"column {name} = {arr[k]:g} {unit} is outside the plausible range {lo:g}..{hi:g}"
        raise InputError(what, source=source, where=_where(k, t))


def _check_wind(east: np.ndarray | None, north: np.ndarray | None, source: str, t: np.ndarray | None) -> None:
    """The wind pair: both or neither, and a speed no larger than ``MAX_WIND_MPS``."""
    if east is None and north is None:
        return
    if east is None or north is None:
        raise InputError("wind_east_mps and wind_north_mps must both be given or both be None", source=source)
    with np.errstate(invalid="ignore"):
        bad = np.hypot(east, north) > MAX_WIND_MPS
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"wind speed {float(np.hypot(east[k], north[k])):g} m/s is above the plausible "
                         f"{MAX_WIND_MPS:g} m/s", source=source, where=_where(k, t))


@dataclass(frozen=True, eq=False)
class Telemetry:
    """Columnar flight telemetry; see the module docstring for every column's frame and unit.

    Construct directly with every column (positions in both geodetic and ENU form), or
    through :meth:`from_geodetic` (ENU computed about ``home``), :meth:`from_enu`
    (lat/lon/alt computed from ``home``) or :meth:`from_samples`.

    Supports ``len(tel)``, ``tel[k]`` -> :class:`TelemetrySample`, ``tel[a:b]`` (and
    integer or boolean index arrays) -> :class:`Telemetry`, and iteration by sample.

    Raises
    ------
    InputError
        On construction, naming ``source``, the column and the first bad sample: unequal
        lengths, wrong shapes, non-finite or non-increasing ``time_s``, infinities, values
        outside a plausible range.
    """

    time_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    up_m: np.ndarray
    vel_ned_mps: np.ndarray
    airspeed_mps: np.ndarray | None = None
    euler_rad: np.ndarray | None = None
    accel_body_mps2: np.ndarray | None = None
    throttle: np.ndarray | None = None
    thrust_n: np.ndarray | None = None
    accel_bias_mps2: np.ndarray | None = None
    wind_east_mps: np.ndarray | None = None
    wind_north_mps: np.ndarray | None = None
    source: str = "<telemetry>"
    home: HomePoint = field(default=HomePoint(0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        source = str(self.source)
        object.__setattr__(self, "source", source)
        object.__setattr__(self, "home", as_home(self.home, source=source))
        t = _as_column("time_s", self.time_s, None, source)
        n = t.shape[0]
        # the usual case: finite ends, every step positive (so all finite and increasing); else find the bad one
        if n == 0 or (isfinite(t[0]) and isfinite(t[-1]) and (n == 1 or _min(t[1:] - t[:-1]) > 0.0)):
            pass
        elif not np.all(np.isfinite(t)):
            k = int(np.argwhere(~np.isfinite(t))[0][0])
            raise InputError(f"time_s is {t[k]} (time must be finite)", source=source, where=f"sample {k}")
        elif n > 1:
            dt = np.diff(t)
            bad = np.flatnonzero(dt <= 0.0)
            if bad.size:
                k = int(bad[0]) + 1
                raise InputError(
                    f"time is not strictly increasing: t[{k - 1}] = {float(t[k - 1])!r} s, t[{k}] = {float(t[k])!r} s",
                    source=source, where=f"sample {k}",
                )
        object.__setattr__(self, "time_s", t)
        pre = _PRECHECKED.get()
        for name in _ALL_COLUMNS[1:]:
            value = getattr(self, name)
            if value is None:
                if name not in OPTIONAL_COLUMNS:
                    raise InputError(f"column {name} is missing", source=source)
                continue
            arr = _as_column(name, value, n, source)
            if pre.get(name) is not arr:
                _check_range(name, arr, source, t)
            object.__setattr__(self, name, arr)
        _check_wind(self.wind_east_mps, self.wind_north_mps, source, t)

    # ---- constructors -------------------------------------------------------------
    @classmethod
    def from_geodetic(
        cls,
        *,
        time_s: npt.ArrayLike,
        lat_deg: npt.ArrayLike,
        lon_deg: npt.ArrayLike,
        alt_m: npt.ArrayLike,
        vel_ned_mps: npt.ArrayLike | None = None,
        home: HomePoint | tuple[float, ...] | None = None,
        source: str = "<telemetry>",
        velocity_backend: str = "numpy",
        **optional: Any,
    ) -> Telemetry:
        """Telemetry from geodetic positions; local ENU computed about ``home``.

        Parameters
        ----------
        time_s, lat_deg, lon_deg, alt_m : array_like, [n]
            Time [s], latitude, longitude [deg], altitude [m].
        vel_ned_mps : array_like [n, 3], optional
            Ground velocity NED [m/s]. When omitted (e.g. an IGC file, positions only) it
            is estimated from the ENU track by central differences (``numpy.gradient``,
            second-order), which smooths over one sample either side.
        home : HomePoint or (lat_deg, lon_deg, alt_m), optional
            ENU origin; defaults to the first sample with finite lat, lon and alt.
        source : str
            Name of the file or stream, used in error messages.
        velocity_backend : {"numpy", "compiled"}
            How the omitted velocity is estimated: ``numpy.gradient`` (the reference) or the
            same arithmetic in one numba pass
            (:func:`thermaltrack.flightlog.front_passes.velocity_from_track`, the same bits;
            the archive path's; numpy when numba is missing).
        **optional
            The optional columns by name: ``airspeed_mps``, ``euler_rad``,
            ``accel_body_mps2``, ``throttle``, ``thrust_n``, ``accel_bias_mps2``,
            ``wind_east_mps`` and ``wind_north_mps`` (together).
        """
        if velocity_backend not in ("numpy", "compiled"):
            from .errors import ConfigurationError

            raise ConfigurationError(f"velocity_backend must be numpy or compiled, got {velocity_backend!r}")
        t = _as_column("time_s", time_s, None, source)
        lat = _as_column("lat_deg", lat_deg, t.shape[0], source)
        lon = _as_column("lon_deg", lon_deg, t.shape[0], source)
        alt = _as_column("alt_m", alt_m, t.shape[0], source)
        for name, arr in (("lat_deg", lat), ("lon_deg", lon), ("alt_m", alt)):
            _check_range(name, arr, source, t)
        if home is None:
            if lat.size and isfinite(lat[0]) and isfinite(lon[0]) and isfinite(alt[0]):
                k = 0   # the rule: the first sample (no mask of every sample for it)
            else:
                ok = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt))
                if ok.size == 0:
                    raise InputError("no sample with a finite position to take as home", source=source)
                k = int(ok[0])
            home = HomePoint(float(lat[k]), float(lon[k]), float(alt[k]))
        hp = as_home(home, source=source)
        return cls._in_both_frames(t, (lat, lon, alt), geodetic_to_enu(lat, lon, alt, hp), hp, vel_ned_mps, source,
                                   optional, velocity_backend == "compiled", checked=("lat_deg", "lon_deg", "alt_m"))

    @classmethod
    def from_enu(
        cls,
        *,
        time_s: npt.ArrayLike,
        east_m: npt.ArrayLike,
        north_m: npt.ArrayLike,
        up_m: npt.ArrayLike,
        home: HomePoint | tuple[float, ...],
        vel_ned_mps: npt.ArrayLike | None = None,
        source: str = "<telemetry>",
        **optional: Any,
    ) -> Telemetry:
        """Telemetry from local ENU positions about ``home``; lat/lon/alt computed.

        Used by the simulators. Parameters as :meth:`from_geodetic`, with positions
        ``east_m``, ``north_m``, ``up_m`` [m] and a required ``home``. When
        ``vel_ned_mps`` is omitted it is estimated from the track by central differences.
        """
        t = _as_column("time_s", time_s, None, source)
        e = _as_column("east_m", east_m, t.shape[0], source)
        n = _as_column("north_m", north_m, t.shape[0], source)
        u = _as_column("up_m", up_m, t.shape[0], source)
        hp = as_home(home, source=source)
        return cls._in_both_frames(t, enu_to_geodetic(e, n, u, hp), (e, n, u), hp, vel_ned_mps, source, optional)

    @classmethod
    def _in_both_frames(cls, t: np.ndarray, geodetic: tuple[np.ndarray, ...], enu: tuple[np.ndarray, ...],
                        hp: HomePoint, vel_ned_mps: npt.ArrayLike | None, source: str,
                        optional: dict[str, Any], compiled_velocity: bool = False,
                        checked: tuple[str, ...] = ()) -> Telemetry:
        """The record from its positions in both frames (``from_geodetic``, ``from_enu``); the
        velocity estimated from the ENU track when it is not given; ``checked``: the geodetic
        columns the caller has range-checked (the constructor does not check them again)."""
        (lat, lon, alt), (e, n, u) = geodetic, enu
        for arr in (*geodetic, *enu):
            # the conversion's fresh arrays (pymap3d's) are this record's alone: read-only, the
            # constructor keeps them without a copy (_as_column); the caller's are copies already
            if arr.flags.writeable and arr.base is None and arr.dtype == np.float64:
                arr.setflags(write=False)
        if vel_ned_mps is None:
            vel_ned_mps = (_velocity_compiled(t, e, n, u, source) if compiled_velocity
                           else _velocity_from_track(t, e, n, u, source))
        token = _PRECHECKED.set(dict(zip(checked, geodetic))) if checked else None
        try:
            return cls(time_s=t, lat_deg=lat, lon_deg=lon, alt_m=alt, east_m=e, north_m=n, up_m=u,
                       vel_ned_mps=vel_ned_mps, source=source, home=hp, **optional)
        finally:
            if token is not None:
                _PRECHECKED.reset(token)

    @classmethod
    def from_samples(
        cls,
        samples: Iterable[TelemetrySample],
        *,
        home: HomePoint | tuple[float, ...],
        source: str = "<telemetry>",
    ) -> Telemetry:
        """Stack samples into columns (positions are taken as given, not recomputed).

        An optional field must be present in every sample or in none; a mix is refused
        (use NaN for a single missing value).
        """
        rows = list(samples)
        n = len(rows)
        cols: dict[str, Any] = {}
        for name in _ALL_COLUMNS:
            present = [getattr(s, name) is not None for s in rows]
            if n and any(present) and not all(present):
                k = present.index(False) if present[0] else present.index(True)
                raise InputError(f"field {name} is present in some samples but not others",
                                 source=source, where=f"sample {k}")
            if n == 0:
                cols[name] = np.zeros((0, 3)) if name in VECTOR_COLUMNS else np.zeros(0)
                if name in OPTIONAL_COLUMNS:
                    cols[name] = None
            elif all(present):
                cols[name] = [getattr(s, name) for s in rows]
            else:
                cols[name] = None
        return cls(**cols, source=source, home=home)

    # ---- container protocol ---------------------------------------------------------
    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    @overload
    def __getitem__(self, index: int) -> TelemetrySample: ...
    @overload
    def __getitem__(self, index: slice | np.ndarray | Sequence[int]) -> Telemetry: ...

    def __getitem__(self, index: Any) -> TelemetrySample | Telemetry:
        if isinstance(index, (int, np.integer)):
            k = int(index)
            n = len(self)
            if not -n <= k < n:
                raise IndexError(f"sample {k} out of range for telemetry of {n} samples ({self.source})")
            return self.sample(k)
        cols = {name: (None if getattr(self, name) is None else getattr(self, name)[index])
                for name in _ALL_COLUMNS}
        return Telemetry(**cols, source=self.source, home=self.home)

    def __iter__(self) -> Iterator[TelemetrySample]:
        for k in range(len(self)):
            yield self.sample(k)

    def sample(self, k: int) -> TelemetrySample:
        """Row ``k`` as a :class:`TelemetrySample`."""
        vals: dict[str, Any] = {}
        for name in _ALL_COLUMNS:
            col = getattr(self, name)
            if col is None:
                vals[name] = None
            elif name in VECTOR_COLUMNS:
                vals[name] = tuple(float(x) for x in col[k])
            else:
                vals[name] = float(col[k])
        return TelemetrySample(**vals)

    # ---- conveniences ---------------------------------------------------------------
    @property
    def columns(self) -> tuple[str, ...]:
        """Names of the data columns present (not ``None``)."""
        return tuple(name for name in _ALL_COLUMNS if getattr(self, name) is not None)

    @property
    def climb_rate_mps(self) -> np.ndarray:
        """dh/dt [m/s], positive up, from the NED velocity: ``-vel_ned_mps[:, 2]``."""
        return -self.vel_ned_mps[:, 2]

    @property
    def bank_rad(self) -> np.ndarray | None:
        """Roll angle [rad] (``euler_rad[:, 0]``), or ``None`` without attitude."""
        return None if self.euler_rad is None else self.euler_rad[:, 0]

    @property
    def wind_mps(self) -> np.ndarray | None:
        """The source's wind estimate as ``[n, 2]`` (east, north) [m/s], or ``None`` without one."""
        if self.wind_east_mps is None or self.wind_north_mps is None:
            return None
        return np.column_stack([self.wind_east_mps, self.wind_north_mps])

    @property
    def duration_s(self) -> float:
        """Time from first to last sample [s] (0 for fewer than two samples)."""
        return float(self.time_s[-1] - self.time_s[0]) if len(self) > 1 else 0.0

    def replace(self, **changes: Any) -> Telemetry:
        """A new, re-validated Telemetry with some columns or metadata replaced."""
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        span = f"{self.time_s[0]:.3f}..{self.time_s[-1]:.3f} s" if len(self) else "empty"
        return f"Telemetry(source={self.source!r}, n={len(self)}, {span}, columns={list(self.columns)})"


def _velocity_from_track(t: np.ndarray, e: np.ndarray, n: np.ndarray, u: np.ndarray, source: str) -> np.ndarray:
    """NED velocity estimated from an ENU track by second-order central differences."""
    if t.shape[0] < 2:
        raise InputError("cannot estimate velocity from fewer than 2 samples; give vel_ned_mps", source=source)
    edge = 2 if t.shape[0] >= 3 else 1
    # the three axes in one call along the time axis: the same coefficients times the same
    # values per sample as three calls (numpy broadcasts them), the spacing worked out once
    ve, vn, vu = np.gradient(np.stack([e, n, u]), t, axis=1, edge_order=edge)
    vel = np.column_stack([vn, ve, -vu])
    vel.setflags(write=False)   # a fresh array: the constructor keeps it without a copy
    return vel


def _velocity_compiled(t: np.ndarray, e: np.ndarray, n: np.ndarray, u: np.ndarray, source: str) -> np.ndarray:
    """:func:`_velocity_from_track` in one numba pass (the same bits; 3 ``np.gradient`` calls and
    their temporaries were ~0.07 us per fix of an archive's flight); numpy without numba."""
    from .estimation.kernel_aot import compiled

    fp = compiled("thermaltrack.flightlog.front_passes")   # built ahead of time, else the JIT's

    if not fp.NUMBA_AVAILABLE or t.shape[0] < 2:
        return _velocity_from_track(t, e, n, u, source)
    vel = fp.velocity_from_track(t, e, n, u)
    vel.setflags(write=False)
    return vel
