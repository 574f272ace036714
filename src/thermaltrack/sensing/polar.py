"""Sink polars: still-air sink rate of the aircraft as a function of airspeed and bank.

Sign convention (everywhere in thermaltrack): **sink is positive down**, in m/s. The drag
term of eq. 2.14, ``Va q CD S / Wt``, is exactly the still-air sink rate of steady
gliding flight at airspeed ``Va`` (D V / W), so ``w_hat = dh/dt + Vi.a_i/g + sink - Va T/Wt``.

Two forms:

* :class:`PolynomialPolar`, the thesis's MATLAB form (Appendix A.1):
  ``sink = p1 Va^2 + p2 Va + p3`` (level flight), corrected for bank by
  ``1 / cos(phi)^(3/2)``. The MATLAB code stores the coefficients negative-down; here
  they are positive-down (negate the code's ``polys`` to use them).
  Bank models: ``"thesis"`` evaluates the level polar at the *current* airspeed and
  multiplies by ``cos(phi)^-1.5`` (as the code does); ``"same_cl"`` evaluates it at the
  level-flight speed with the same lift coefficient, ``Va sqrt(cos phi)``, which makes the
  3/2-power law exact for any polar that depends on CL only (see ``docs/energy_rate.md``).
* :class:`PhysicalPolar`, in ArduPilot's parameters ``SOAR_POLAR_CD0``, ``SOAR_POLAR_B``,
  ``SOAR_POLAR_K`` (``K = 2 m g / (rho S)`` [m^2/s^2]): with ``CL0 = K / Va^2``,
  ``sink = Va (CD0 / CL0 + B CL0 / cos(phi)^2)``: a parabolic polar
  ``CD = CD0 + B CL^2`` at the load factor ``n = 1 / cos(phi)`` of a level turn.
  ArduPilot replaces cos(phi) by its two-term series ``1 - phi^2 / 2``
  (``small_angle_cos=True`` reproduces that; the default is the exact cosine).

Both are vectorised, return NaN where there is no steady flight (airspeed <= 0,
|bank| >= 90 deg) or where an input is NaN, and are frozen dataclasses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from ..constants import MAX_ALL_UP_MASS_KG, MIN_ALL_UP_MASS_KG, STANDARD_GRAVITY_MPS2
from ..errors import ConfigurationError, InputError

__all__ = [
    "SinkPolar",
    "PolynomialPolar",
    "PhysicalPolar",
    "fit_polynomial_polar",
    "fit_physical_polar",
    "SBXC_POLAR",
    "SBXC_POLYNOMIAL_POLAR",
    "SBXC_THESIS_POLAR",
    "ARDUPILOT_DEFAULT_POLAR",
    "STANDARD_GRAVITY_MPS2",
    "SEA_LEVEL_DENSITY_KGPM3",
]

SEA_LEVEL_DENSITY_KGPM3 = 1.225  # ISA sea level

BankModel = Literal["thesis", "same_cl"]


@runtime_checkable
class SinkPolar(Protocol):
    """Anything that gives the still-air sink rate [m/s, positive down]."""

    name: str

    def sink_mps(self, airspeed_mps: npt.ArrayLike, bank_rad: npt.ArrayLike = 0.0) -> np.ndarray:
        """Still-air sink rate [m/s], positive down, in a steady level turn at ``bank_rad``."""
        ...


def _cos_bank(bank_rad: npt.ArrayLike, small_angle: bool = False) -> np.ndarray:
    phi = np.asarray(bank_rad, dtype=float)
    c = 1.0 - 0.5 * phi * phi if small_angle else np.cos(phi)
    with np.errstate(invalid="ignore"):
        # cos(pi/2) is 6e-17 in floating point, not 0: treat |bank| within 1e-9 rad of 90 deg as vertical
        return np.where(c > 1e-9, c, np.nan)


@dataclass(frozen=True)
class PolynomialPolar:
    """Quadratic sink polar ``sink = p1 Va^2 + p2 Va + p3`` [m/s, positive down].

    Parameters
    ----------
    p1 : float
        [s/m]; positive for a real polar (sink rises at high speed).
    p2 : float
        [-].
    p3 : float
        [m/s].
    bank_model : {"same_cl", "thesis"}
        How bank enters: both divide by cos(phi)^1.5; ``"thesis"`` at the current airspeed
        (Appendix A.1), ``"same_cl"`` at the equivalent level speed ``Va sqrt(cos phi)``.
    name, reference : str
        What the polar is and where its numbers come from.
    reference_mass_kg : float, optional
        The all-up mass the coefficients are for [kg] (what :meth:`at_mass` scales from).
    """

    p1: float
    p2: float
    p3: float
    bank_model: BankModel = "same_cl"
    name: str = "polynomial"
    reference: str = ""
    reference_mass_kg: float | None = None

    def __post_init__(self) -> None:
        if not all(math.isfinite(float(p)) for p in (self.p1, self.p2, self.p3)):
            raise ConfigurationError(f"polar {self.name!r}: coefficients must be finite")
        if self.p1 <= 0.0:
            raise ConfigurationError(
                f"polar {self.name!r}: p1 = {self.p1} <= 0; sink is positive down here, so a real polar "
                "has p1 > 0 (the thesis's MATLAB coefficients are negative-down: negate them)"
            )
        if self.bank_model not in ("thesis", "same_cl"):
            raise ConfigurationError(f"polar {self.name!r}: bank_model must be 'thesis' or 'same_cl', got {self.bank_model!r}")

    def sink_level_mps(self, airspeed_mps: npt.ArrayLike) -> np.ndarray:
        """Level-flight sink [m/s, positive down] at airspeed [m/s]; NaN for airspeed <= 0."""
        v = np.asarray(airspeed_mps, dtype=float)
        with np.errstate(invalid="ignore"):
            s = (self.p1 * v + self.p2) * v + self.p3
            return np.where(v > 0.0, s, np.nan)

    def sink_mps(self, airspeed_mps: npt.ArrayLike, bank_rad: npt.ArrayLike = 0.0) -> np.ndarray:
        """Sink [m/s, positive down] in a steady turn at ``bank_rad`` (cos^-1.5 correction)."""
        c = _cos_bank(bank_rad)
        v = np.asarray(airspeed_mps, dtype=float)
        if self.bank_model == "same_cl":
            v = v * np.sqrt(c)
        return self.sink_level_mps(v) / c**1.5

    def at_mass(self, mass_kg: float) -> PolynomialPolar:
        """The polar at all-up mass ``mass_kg`` (ballast, a heavier pilot): at the same lift
        coefficient speed and sink scale by sqrt(k), k = m / m_ref, so ``sink'(V) = sqrt(k)
        sink(V / sqrt(k))``, which for the quadratic is ``p1 / sqrt(k), p2, p3 sqrt(k)``
        (the glide ratio at each lift coefficient is unchanged; Reichmann, *Cross-Country
        Soaring*, ch. on water ballast)."""
        k = _mass_ratio(self, mass_kg)
        r = math.sqrt(k)
        return replace(self, p1=self.p1 / r, p3=self.p3 * r, name=f"{self.name} at {mass_kg:g} kg",
                       reference_mass_kg=float(mass_kg))

    @property
    def min_sink_speed_mps(self) -> float:
        """Airspeed of minimum level sink [m/s] (vertex of the parabola)."""
        return -self.p2 / (2.0 * self.p1)

    @property
    def best_glide_speed_mps(self) -> float:
        """Airspeed of best level L/D [m/s] (tangent from the origin: Va^2 = p3 / p1)."""
        return math.sqrt(self.p3 / self.p1) if self.p3 > 0 else float("nan")

    @property
    def best_glide_ratio(self) -> float:
        """Best level glide ratio Va / sink (= L/D for small glide angles)."""
        v = self.best_glide_speed_mps
        return float(v / self.sink_level_mps(v))


@dataclass(frozen=True)
class PhysicalPolar:
    """Parabolic drag polar in ArduPilot's soaring parameters.

    ``CL0 = K / Va^2``; ``sink = Va (CD0 / CL0 + B CL0 / cos(phi)^2)`` [m/s, positive down].

    Parameters
    ----------
    cd0 : float
        Zero-lift drag coefficient (SOAR_POLAR_CD0) [-].
    b : float
        Induced drag factor, CD = CD0 + B CL^2 (SOAR_POLAR_B) [-]; 1 / (pi e AR).
    k_m2ps2 : float
        ``2 m g / (rho S)`` (SOAR_POLAR_K) [m^2/s^2].
    small_angle_cos : bool
        Use ArduPilot's ``cos(phi) ~ 1 - phi^2/2`` instead of the exact cosine.
    name, reference : str
        What the polar is and where its numbers come from.
    """

    cd0: float
    b: float
    k_m2ps2: float
    small_angle_cos: bool = False
    name: str = "physical"
    reference: str = ""
    reference_mass_kg: float | None = None

    def __post_init__(self) -> None:
        for label, value in (("cd0", self.cd0), ("b", self.b), ("k_m2ps2", self.k_m2ps2)):
            if not (math.isfinite(float(value)) and value > 0.0):
                raise ConfigurationError(f"polar {self.name!r}: {label} must be finite and > 0, got {value}")

    @classmethod
    def from_aircraft(
        cls,
        *,
        mass_kg: float,
        wing_area_m2: float,
        cd0: float,
        b: float,
        density_kgpm3: float = SEA_LEVEL_DENSITY_KGPM3,
        gravity_mps2: float = STANDARD_GRAVITY_MPS2,
        **kw: object,
    ) -> PhysicalPolar:
        """Polar from mass, wing area and air density: ``K = 2 m g / (rho S)``."""
        if mass_kg <= 0 or wing_area_m2 <= 0 or density_kgpm3 <= 0:
            raise ConfigurationError("mass, wing area and density must be > 0")
        kw.setdefault("reference_mass_kg", float(mass_kg))
        return cls(cd0=cd0, b=b, k_m2ps2=2.0 * mass_kg * gravity_mps2 / (density_kgpm3 * wing_area_m2), **kw)  # type: ignore[arg-type]

    @classmethod
    def from_design(
        cls,
        *,
        mass_kg: float,
        wing_area_m2: float,
        span_m: float,
        oswald: float,
        best_glide_ratio: float,
        density_kgpm3: float = SEA_LEVEL_DENSITY_KGPM3,
        gravity_mps2: float = STANDARD_GRAVITY_MPS2,
        **kw: object,
    ) -> PhysicalPolar:
        """Polar from a design sheet: ``B = 1 / (pi e AR)``, ``CD0 = 1 / (4 B (L/D)max^2)``.

        For a parabolic polar (L/D)max = 1 / (2 sqrt(CD0 B)), reached at CL = sqrt(CD0 / B).
        """
        if span_m <= 0 or not 0 < oswald <= 1 or best_glide_ratio <= 1:
            raise ConfigurationError("span must be > 0, oswald in (0, 1], best glide ratio > 1")
        aspect = span_m**2 / wing_area_m2
        b = 1.0 / (math.pi * oswald * aspect)
        cd0 = 1.0 / (4.0 * b * best_glide_ratio**2)
        return cls.from_aircraft(mass_kg=mass_kg, wing_area_m2=wing_area_m2, cd0=cd0, b=b,
                                 density_kgpm3=density_kgpm3, gravity_mps2=gravity_mps2, **kw)

    def sink_mps(self, airspeed_mps: npt.ArrayLike, bank_rad: npt.ArrayLike = 0.0) -> np.ndarray:
        """Sink [m/s, positive down] in a steady level turn at airspeed and bank."""
        v = np.asarray(airspeed_mps, dtype=float)
        c = _cos_bank(bank_rad, self.small_angle_cos)
        with np.errstate(invalid="ignore", divide="ignore"):
            vpos = np.where(v > 0.0, v, np.nan)
            cl0 = self.k_m2ps2 / (vpos * vpos)
            return vpos * (self.cd0 / cl0 + self.b * cl0 / (c * c))

    def at_mass(self, mass_kg: float) -> PhysicalPolar:
        """The polar at all-up mass ``mass_kg``: ``K = 2 m g / (rho S)`` scales with the mass
        (the same sqrt(m / m_ref) scaling of speed and sink as :meth:`PolynomialPolar.at_mass`)."""
        k = _mass_ratio(self, mass_kg)
        return replace(self, k_m2ps2=self.k_m2ps2 * k, name=f"{self.name} at {mass_kg:g} kg",
                       reference_mass_kg=float(mass_kg))

    @property
    def best_glide_speed_mps(self) -> float:
        """Airspeed of best level L/D [m/s]: CL = sqrt(CD0 / B)."""
        return math.sqrt(self.k_m2ps2 / math.sqrt(self.cd0 / self.b))

    @property
    def min_sink_speed_mps(self) -> float:
        """Airspeed of minimum level sink [m/s]: CL = sqrt(3 CD0 / B) (ignores stall)."""
        return math.sqrt(self.k_m2ps2 / math.sqrt(3.0 * self.cd0 / self.b))

    @property
    def best_glide_ratio(self) -> float:
        """(L/D)max = 1 / (2 sqrt(CD0 B))."""
        return 1.0 / (2.0 * math.sqrt(self.cd0 * self.b))


def _mass_ratio(polar: PolynomialPolar | PhysicalPolar, mass_kg: float) -> float:
    """m / m_ref for :meth:`at_mass`, with the reasons it cannot be."""
    if polar.reference_mass_kg is None:
        raise ConfigurationError(f"polar {polar.name!r} has no reference mass: it cannot be scaled to {mass_kg:g} kg "
                                 "(the glider-class presets have one; or pass a polar for your mass)")
    if not (math.isfinite(float(mass_kg)) and MIN_ALL_UP_MASS_KG <= mass_kg <= MAX_ALL_UP_MASS_KG):
        raise ConfigurationError(f"all-up mass {mass_kg!r} kg outside {MIN_ALL_UP_MASS_KG:g}..{MAX_ALL_UP_MASS_KG:g} kg")
    return float(mass_kg) / float(polar.reference_mass_kg)


def polar_at_mass(polar: SinkPolar, mass_kg: float) -> SinkPolar:
    """``polar`` scaled to all-up mass ``mass_kg`` (:meth:`PolynomialPolar.at_mass`); a polar
    type without a mass scaling is refused with the reason."""
    at_mass = getattr(polar, "at_mass", None)
    if at_mass is None:
        raise ConfigurationError(f"polar {getattr(polar, 'name', polar)!r} cannot be scaled to a mass")
    return at_mass(mass_kg)


def _clean_points(airspeed_mps: npt.ArrayLike, sink_mps: npt.ArrayLike, need: int) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(airspeed_mps, dtype=float).ravel()
    s = np.asarray(sink_mps, dtype=float).ravel()
    if v.shape != s.shape:
        raise InputError(f"polar fit: {v.size} airspeeds but {s.size} sink rates")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(s))):
        k = int(np.flatnonzero(~(np.isfinite(v) & np.isfinite(s)))[0])
        raise InputError(f"polar fit: point {k} is not finite (airspeed {v[k]}, sink {s[k]})")
    if np.any(v <= 0):
        k = int(np.flatnonzero(v <= 0)[0])
        raise InputError(f"polar fit: point {k} has airspeed {v[k]} <= 0")
    # distinct values by sorting (np.unique imports numpy.ma, 8 ms of `thermaltrack track`'s start)
    n_distinct = int(np.count_nonzero(np.diff(np.sort(v)))) + 1 if v.size else 0
    if n_distinct < need:
        raise InputError(f"polar fit needs at least {need} distinct airspeeds, got {n_distinct}")
    return v, s


def fit_polynomial_polar(
    airspeed_mps: npt.ArrayLike,
    sink_mps: npt.ArrayLike,
    *,
    bank_model: BankModel = "same_cl",
    name: str = "fitted polynomial",
    reference: str = "least-squares fit",
    reference_mass_kg: float | None = None,
) -> PolynomialPolar:
    """Least-squares quadratic ``sink = p1 V^2 + p2 V + p3`` through level-flight points.

    Parameters
    ----------
    airspeed_mps, sink_mps : array_like
        At least three distinct airspeeds [m/s] and their level sink [m/s, positive down].
    reference_mass_kg : the all-up mass the points were flown at [kg], if known
    """
    v, s = _clean_points(airspeed_mps, sink_mps, 3)
    a = np.column_stack([v * v, v, np.ones_like(v)])
    coef, *_ = np.linalg.lstsq(a, s, rcond=None)
    return PolynomialPolar(float(coef[0]), float(coef[1]), float(coef[2]), bank_model=bank_model, name=name, reference=reference,
                           reference_mass_kg=reference_mass_kg)


def fit_physical_polar(
    airspeed_mps: npt.ArrayLike,
    sink_mps: npt.ArrayLike,
    *,
    k_m2ps2: float,
    name: str = "fitted physical",
    reference: str = "least-squares fit",
) -> PhysicalPolar:
    """Least-squares CD0 and B through level-flight points, for a known K = 2 m g / (rho S).

    Level sink is ``CD0 V^3 / K + B K / V``: linear in (CD0, B) once K is known. K cannot
    come from sink data alone (only CD0/K and B K are observable), so it is an input.
    """
    v, s = _clean_points(airspeed_mps, sink_mps, 2)
    if not (math.isfinite(k_m2ps2) and k_m2ps2 > 0):
        raise ConfigurationError(f"k_m2ps2 must be finite and > 0, got {k_m2ps2}")
    a = np.column_stack([v**3 / k_m2ps2, k_m2ps2 / v])
    coef, *_ = np.linalg.lstsq(a, s, rcond=None)
    return PhysicalPolar(cd0=float(coef[0]), b=float(coef[1]), k_m2ps2=k_m2ps2, name=name, reference=reference)


# ---- presets ----------------------------------------------------------------------
# SBXC (the ALOFT airframe; section 4.4): 4.3 m span, "about 12 lb", max L/D 24:1,
# flown near 30 kt. The thesis gives no wing area, drag breakdown or polar data, and its
# vehicle-definition script (define_vehicle) is not printed. Assumptions, all ours:
#   mass 12 lb = 5.443 kg; wing area 0.90 m^2 (aspect ratio 20.5, typical of 4 m-class
#   cross-country RC sailplanes); Oswald factor 0.80 (low Reynolds number, fuselage);
#   ISA sea-level density 1.225 kg/m^3 (the flights were at a few hundred metres, where
#   rho is 2-4 % lower); parabolic polar; (L/D)max = 24 exactly.
# Results: B = 0.0194, CD0 = 0.0224, K = 96.8 m^2/s^2, best glide at 9.5 m/s with sink
# 0.40 m/s; at 30 kt (15.43 m/s) L/D is 15.9 and sink 0.97 m/s.
SBXC_POLAR = PhysicalPolar.from_design(
    mass_kg=12.0 * 0.45359237,
    wing_area_m2=0.90,
    span_m=4.3,
    oswald=0.80,
    best_glide_ratio=24.0,
    name="SBXC",
    reference="Hazard (2010) sec. 4.4 (span, mass, L/D); wing area, Oswald factor, density assumed (docs/energy_rate.md)",
)

# The thesis's form of the same aircraft: a quadratic least-squares fit of SBXC_POLAR
# over 9..25 m/s (the ALOFT speed range assumed). A quadratic cannot follow V^3 and 1/V
# exactly: the fit is within 3.9 cm/s of SBXC_POLAR over 9..25 m/s (2.1 cm/s over 10..22).
_FIT_SPEEDS = np.linspace(9.0, 25.0, 33)
SBXC_POLYNOMIAL_POLAR = fit_polynomial_polar(
    _FIT_SPEEDS, SBXC_POLAR.sink_mps(_FIT_SPEEDS), bank_model="same_cl", name="SBXC polynomial",
    reference="quadratic fit of SBXC_POLAR over 9..25 m/s; bank at equal CL",
)
#: As the thesis's MATLAB code applies it: cos^-1.5 at the current airspeed (Appendix A.1).
SBXC_THESIS_POLAR = PolynomialPolar(
    SBXC_POLYNOMIAL_POLAR.p1, SBXC_POLYNOMIAL_POLAR.p2, SBXC_POLYNOMIAL_POLAR.p3, bank_model="thesis",
    name="SBXC polynomial (thesis bank correction)",
    reference="SBXC_POLYNOMIAL_POLAR with the Appendix A.1 bank correction sink / cos(roll)^1.5",
)
del _FIT_SPEEDS

#: ArduPilot's default soaring polar (SOAR_POLAR_K = 25.6, CD0 = 0.027, B = 0.031),
#: with its small-angle cosine.
ARDUPILOT_DEFAULT_POLAR = PhysicalPolar(
    cd0=0.027, b=0.031, k_m2ps2=25.6, small_angle_cos=True, name="ArduPilot default",
    reference="ArduPilot AP_Soaring parameter defaults SOAR_POLAR_CD0/B/K",
)
