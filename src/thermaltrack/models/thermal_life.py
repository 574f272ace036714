"""A livelier sky: many Allen thermals that are born, live and die, drifting with the wind.

:class:`ThermalField` (Table 4.3's sky) holds a few thermals for ever. For many-thermal
experiments (endurance, cross-country) :class:`LivelySky` holds, per simulated aircraft
(one sky per seed, batched as the closed loop batches its runs), a seeded population of
Allen (2006) thermals:

Births
    A Poisson process in time and space: on average ``density_per_km2`` thermals are alive
    at once over ``area_m``, so they are born at the rate ``density * area / mean life``,
    uniformly over the area, from one mean life before ``t = 0`` (the sky is in its steady
    state from the start) to the end of the run.
Life cycle (stated)
    Each thermal lives ``L`` seconds, ``L`` uniform in ``lifetime_s * [1 - spread, 1 + spread]``.
    Its strength gain follows ``f(a)`` of its age ``a``: ``sin^2(pi a / (2 g L))`` while it
    grows (the first ``g = grow_fraction`` of its life), 1 while mature, ``cos^2`` over the
    last ``d = decay_fraction`` of its life, 0 before its birth and after its death.
    Its peak strength gain is ``exp(N(0, strength_spread))`` (log-normal, median 1) times
    ``strength_gain``.
Drift
    Every centre moves with the uniform wind, ``centre(t) = centre_at_birth + wind (t - t_birth)``
    (a thermal born at ``t_b`` at ``p`` is at ``p + wind (t - t_b)``; positions are drawn as
    those at birth).
Updraft
    At a point only the nearest *living* thermal counts (Allen's rule), its updraft the
    Allen bell (eq. 11-23, :func:`~thermaltrack.models.allen.allen_updraft`) with its
    strength gain ``f(a)`` times its peak; the environmental sink balances the mass flux of
    the ``density * area`` thermals alive on average (eq. 21-22). Where none lives nearby
    (beyond twice its outer radius) the air is the environmental sink alone.

It offers the air the aircraft flies in (``vertical_wind``, ``horizontal_wind``:
:class:`~thermaltrack.sim.aircraft.FieldAir` takes it), batched: positions ``[M]`` are one
point per sky. Frames: local ENU [m], heights above ground [m], wind (east, north) [m/s].
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError
from ..geo import rectangle_area_m2
from .allen import allen_mean_radius, allen_profile, allen_updraft

__all__ = ["SkyParams", "LivelySky", "life_factor"]


@dataclass(frozen=True)
class SkyParams:
    """A lively sky (module docstring).

    density_per_km2 : thermals alive at once per square kilometre, on average [1/km^2]
    area_m : (east_min, east_max, north_min, north_max) where they are born [m]
    zi_m, wstar_mps : Allen's mixing-layer thickness [m] and convective velocity [m/s]
    lifetime_s : mean life of a thermal [s]; ``lifetime_spread`` its relative spread (uniform) [-]
    grow_fraction, decay_fraction : the parts of its life it grows and decays in [-]
    strength_spread : standard deviation of the log of each thermal's peak strength gain [-]
    strength_gain, radius_gain : Allen's gains on every thermal [-]
    sink : environmental sink on (Allen eq. 21-22)
    wind_mps : uniform wind (east, north) that carries the thermals [m/s]
    duration_s : the sky is made for times [0, duration_s] [s]
    """

    density_per_km2: float = 0.5
    area_m: tuple[float, float, float, float] = (-4000.0, 4000.0, -4000.0, 4000.0)
    zi_m: float = 1200.0
    wstar_mps: float = 2.0
    lifetime_s: float = 1200.0
    lifetime_spread: float = 0.5
    grow_fraction: float = 0.15
    decay_fraction: float = 0.3
    strength_spread: float = 0.25
    strength_gain: float = 1.0
    radius_gain: float = 1.0
    sink: bool = True
    wind_mps: tuple[float, float] = (0.0, 0.0)
    duration_s: float = 3600.0

    def __post_init__(self) -> None:
        e0, e1, n0, n1 = (float(v) for v in self.area_m)
        if not (e1 > e0 and n1 > n0 and all(math.isfinite(v) for v in (e0, e1, n0, n1))):
            raise ConfigurationError(f"SkyParams: area {self.area_m} must be finite with max > min")
        for name in ("density_per_km2", "zi_m", "lifetime_s", "duration_s", "strength_gain", "radius_gain"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigurationError(f"SkyParams: {name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.wstar_mps) and self.wstar_mps >= 0):
            raise ConfigurationError(f"SkyParams: wstar_mps must be >= 0, got {self.wstar_mps!r}")
        if not 0 <= self.lifetime_spread < 1:
            raise ConfigurationError(f"SkyParams: lifetime_spread must be in [0, 1), got {self.lifetime_spread!r}")
        if not (0 < self.grow_fraction and 0 < self.decay_fraction and self.grow_fraction + self.decay_fraction <= 1):
            raise ConfigurationError("SkyParams: grow_fraction, decay_fraction > 0 and their sum <= 1")
        if not (math.isfinite(self.strength_spread) and self.strength_spread >= 0):
            raise ConfigurationError(f"SkyParams: strength_spread must be >= 0, got {self.strength_spread!r}")
        if not all(math.isfinite(float(w)) for w in self.wind_mps):
            raise ConfigurationError("SkyParams: wind must be finite")
        # Allen's coverage limit with the thermals alive on average
        rbar = float(allen_mean_radius(self.zi_m, self.zi_m)) * self.radius_gain
        if self.n_alive_mean * math.pi * rbar**2 >= self.area_m2:
            raise ConfigurationError(f"SkyParams: {self.density_per_km2:g} thermals per km^2 of radius {rbar:.0f} m "
                                     "cover more than the area")  # fmt: skip

    @property
    def area_m2(self) -> float:
        return rectangle_area_m2(self.area_m)

    @property
    def n_alive_mean(self) -> float:
        """Thermals alive at once on average over the area."""
        return self.density_per_km2 * self.area_m2 / 1e6

    def replace(self, **changes) -> "SkyParams":
        from dataclasses import replace

        return replace(self, **changes)

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def life_factor(age_s: ArrayLike, life_s: ArrayLike, grow_fraction: float, decay_fraction: float) -> NDArray:
    """The life cycle's strength factor ``f(a)`` in [0, 1] (module docstring)."""
    a = np.asarray(age_s, dtype=float)
    L = np.asarray(life_s, dtype=float)
    g, d = grow_fraction * L, decay_fraction * L
    with np.errstate(invalid="ignore", divide="ignore"):
        grow = np.sin(0.5 * np.pi * np.clip(a / g, 0.0, 1.0)) ** 2
        decay = np.cos(0.5 * np.pi * np.clip((a - (L - d)) / d, 0.0, 1.0)) ** 2
    f = np.minimum(grow, decay)
    return np.where((a >= 0.0) & (a <= L), f, 0.0)


class LivelySky:
    """``batch`` independent lively skies, sky ``i`` drawn from ``default_rng(seeds[i])``.

    Parameters
    ----------
    params : :class:`SkyParams`
    seeds : one sky per seed (the batch)

    Attributes (arrays ``[M, K]``, K the largest population, padded with never-living thermals):
    ``birth_s``, ``life_s``, ``east0_m``, ``north0_m`` (the centre at birth), ``peak_gain``.
    """

    def __init__(self, params: SkyParams, seeds: ArrayLike = (0,)):
        self.params = p = params
        seeds = [int(s) for s in np.atleast_1d(seeds)]
        if not seeds:
            raise ConfigurationError("LivelySky: at least one seed")
        self.seeds = tuple(seeds)
        self.batch = len(seeds)
        t0 = -p.lifetime_s * (1.0 + p.lifetime_spread)
        span = p.duration_s - t0
        rate = p.n_alive_mean / p.lifetime_s  # births per second over the area
        e0, e1, n0, n1 = p.area_m
        pops = []
        for s in seeds:
            rng = np.random.default_rng(s)
            k = int(rng.poisson(rate * span))
            pops.append((rng.uniform(t0, p.duration_s, k),
                         p.lifetime_s * rng.uniform(1.0 - p.lifetime_spread, 1.0 + p.lifetime_spread, k),
                         rng.uniform(e0, e1, k), rng.uniform(n0, n1, k),
                         np.exp(rng.normal(0.0, p.strength_spread, k)) if p.strength_spread > 0 else np.ones(k)))
        K = max(1, max(len(x[0]) for x in pops))
        self.birth_s = np.full((self.batch, K), np.inf)
        self.life_s = np.ones((self.batch, K))
        self.east0_m = np.full((self.batch, K), 1e12)
        self.north0_m = np.full((self.batch, K), 1e12)
        self.peak_gain = np.zeros((self.batch, K))
        for i, (b, L, e, n, g) in enumerate(pops):
            k = len(b)
            self.birth_s[i, :k], self.life_s[i, :k], self.east0_m[i, :k], self.north0_m[i, :k] = b, L, e, n
            self.peak_gain[i, :k] = g
        self.wind_mps = (float(p.wind_mps[0]), float(p.wind_mps[1]))

    # -- the thermals --------------------------------------------------------------------
    def gains_at(self, t_s: float) -> NDArray:
        """Each thermal's strength gain ``[M, K]`` at ``t_s`` (life cycle times peak; 0 unborn or dead)."""
        p = self.params
        return p.strength_gain * self.peak_gain * life_factor(t_s - self.birth_s, self.life_s, p.grow_fraction,
                                                               p.decay_fraction)

    def centres_at(self, t_s: float) -> NDArray:
        """Every thermal's centre ``[M, K, 2]`` (east, north) at ``t_s`` [m], drifted since its birth."""
        age = np.where(np.isfinite(self.birth_s), t_s - self.birth_s, 0.0)
        return np.stack([self.east0_m + self.wind_mps[0] * age, self.north0_m + self.wind_mps[1] * age], axis=-1)

    def alive_at(self, t_s: float) -> NDArray:
        """Which thermals live at ``t_s`` ``[M, K]``."""
        return self.gains_at(t_s) > 0.0

    def nearest_living(self, east_m: ArrayLike, north_m: ArrayLike, t_s: float) -> tuple[NDArray, NDArray, NDArray]:
        """Per sky, the nearest living thermal to the point ``[M]``: (index, distance [m], strength gain)."""
        c = self.centres_at(t_s)
        gain = self.gains_at(t_s)
        e = np.broadcast_to(np.asarray(east_m, dtype=float), (self.batch,))
        n = np.broadcast_to(np.asarray(north_m, dtype=float), (self.batch,))
        d = np.hypot(e[:, None] - c[..., 0], n[:, None] - c[..., 1])
        d = np.where(gain > 0.0, d, np.inf)
        k = np.argmin(d, axis=1)
        rows = np.arange(self.batch)
        return k, d[rows, k], gain[rows, k]

    # -- the air -------------------------------------------------------------------------
    def vertical_wind(self, east_m: ArrayLike, north_m: ArrayLike, height_m: ArrayLike, t_s: float = 0.0) -> NDArray:
        """Vertical air velocity [m/s, up] at one point per sky ``[M]`` (module docstring)."""
        p = self.params
        _, r, gain = self.nearest_living(east_m, north_m, t_s)
        h = np.broadcast_to(np.asarray(height_m, dtype=float), (self.batch,))
        n_alive = max(1, int(round(p.n_alive_mean)))
        # no living thermal near: only the environmental sink (a thermal of gain 0 far away)
        far = ~np.isfinite(r)
        r = np.where(far, 1e6, r)
        # a floor on the gain: Allen eq. 23 divides by the peak (0 for a gain of 0)
        gain = np.maximum(np.where(far, 0.0, gain), 1e-9)
        return allen_updraft(r, h, p.zi_m, p.wstar_mps, n_updrafts=n_alive, area_m2=p.area_m2,
                             radius_gain=p.radius_gain, strength_gain=gain, sink=p.sink)

    def horizontal_wind(self, east_m: ArrayLike, north_m: ArrayLike, height_m: ArrayLike | None = None):
        """The uniform wind (east, north) [m/s] at the points."""
        shape = np.shape(east_m)
        return np.full(shape, self.wind_mps[0]), np.full(shape, self.wind_mps[1])

    def peak_updraft_mps(self, height_m: float) -> float:
        """The peak updraft of a mature thermal of median strength at ``height_m`` [m/s] (Allen eq. 15)."""
        p = self.params
        return float(allen_profile(height_m, p.zi_m, p.wstar_mps, radius_gain=p.radius_gain,
                                   strength_gain=p.strength_gain).wpeak_mps)  # fmt: skip
