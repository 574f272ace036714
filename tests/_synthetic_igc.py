"""Synthetic IGC flights from physics, with known truth (for tests of the recorded-flight path).

The project's simulator flies the aircraft *in the air mass* (``sim.glider.PointMassGlider``
with a glider-class polar from the registry, steered by ``sim.autopilot.Autopilot``): it
cruises along a leg, orbits each thermal's centre for a set time (the pilot centring
perfectly), and cruises on. Thermals are Allen (2006) updrafts with environmental sink
(``models.allen``) or Wharington (eq. 2.3). A uniform wind carries the air mass, so the
ground track is the air track plus ``wind * t`` and each thermal's ground centre drifts
with the wind.

:func:`write_igc` turns a truth track into an IGC file: B records at a chosen fix
interval, lat/lon in the format's 0.001 min resolution (1.85 m north), pressure altitude
(rounded to 1 m; optionally all zero, as some loggers write), GNSS altitude with a slowly
varying error (AR(1), sigma 3 m, 60 s), horizontal GNSS error (AR(1), sigma 2 m, 30 s),
optionally a TAS or an IAS extension (IAS from the ISA density at the pressure altitude), and a start time of day that may cross midnight.
"""
from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from thermaltrack.geo import HomePoint, enu_to_geodetic
from thermaltrack.models.allen import allen_updraft
from thermaltrack.models.filter_models import wharington
from thermaltrack.sensing.polar_presets import get_polar
from thermaltrack.sim.autopilot import Autopilot, AutopilotParams, Route
from thermaltrack.sim.glider import GliderParams, GliderState, PointMassGlider

HOME = HomePoint(47.0, 11.0, 600.0)   # field elevation 600 m MSL


@dataclass(frozen=True)
class Aircraft:
    polar: str
    airspeed_mps: float
    orbit_radius_m: float
    glider_type: str            # the IGC header's glider type
    max_bank_deg: float = 50.0


SAILPLANE = Aircraft("asg29-18m", 25.0, 80.0, "ASG 29E")
STANDARD = Aircraft("discus2b", 24.0, 75.0, "Discus 2b")
PARAGLIDER = Aircraft("paraglider-en-c", 10.0, 30.0, "Paraglider EN C")
PARAGLIDER_B = Aircraft("paraglider-en-b", 9.5, 28.0, "Paraglider EN B")
HANGGLIDER = Aircraft("hangglider", 13.0, 40.0, "Hang glider")
#: one aircraft of every glider class of the polar registry
GLIDER_CLASSES = {"18m": SAILPLANE, "standard": STANDARD, "paraglider-en-c": PARAGLIDER,
                  "paraglider-en-b": PARAGLIDER_B, "hangglider": HANGGLIDER}


@dataclass(frozen=True)
class Thermal:
    east_m: float               # centre in the air-mass frame [m]
    north_m: float
    circle_s: float             # how long the pilot circles in it [s]
    orbit_offset_m: tuple[float, float] = (0.0, 0.0)   # the pilot circles this far off the centre


@dataclass(frozen=True, eq=False)
class Truth:
    """The simulated flight at ``dt_s``: air-frame and ground positions, height, the air."""

    aircraft: Aircraft
    time_s: np.ndarray
    east_m: np.ndarray          # ground frame
    north_m: np.ndarray
    height_m: np.ndarray        # above the field
    airspeed_mps: np.ndarray
    w_air_mps: np.ndarray       # vertical wind at the aircraft
    circling: np.ndarray        # [n] index of the thermal being orbited, -1 otherwise
    thermals: tuple[Thermal, ...]
    wind_mps: tuple[float, float]

    def centre_ground(self, k: int, t_s: float) -> tuple[float, float]:
        th = self.thermals[k]
        return th.east_m + self.wind_mps[0] * t_s, th.north_m + self.wind_mps[1] * t_s

    def windows(self) -> list[tuple[int, float, float]]:
        """(thermal, start, end) of each orbit."""
        out = []
        for k in range(len(self.thermals)):
            sel = np.flatnonzero(self.circling == k)
            if sel.size:
                out.append((k, float(self.time_s[sel[0]]), float(self.time_s[sel[-1]])))
        return out

    def mean_climb(self, t0: float, t1: float) -> float:
        h0, h1 = np.interp([t0, t1], self.time_s, self.height_m)
        return float((h1 - h0) / (t1 - t0))


def fly(aircraft: Aircraft, thermals: tuple[Thermal, ...], *, wind_mps=(4.0, -2.0), model: str = "allen",
        strength_mps: float = 3.0, radius_m: float = 150.0, duration_s: float = 1500.0, start_height_m: float = 1200.0,
        lift_mps=None, route_m=None, dt_s: float = 0.5, zi_m: float = 2200.0, wstar_mps: float = 4.0) -> Truth:
    """Fly the flight plan (module docstring). ``lift_mps(east, north, t)`` replaces the thermals' air."""
    polar = get_polar(aircraft.polar)
    v = aircraft.airspeed_mps
    glider = PointMassGlider(polar.sink_mps, GliderParams(airspeed_mps=v, min_airspeed_mps=0.5 * v,
                                                          max_airspeed_mps=2.5 * v,
                                                          max_bank_rad=math.radians(aircraft.max_bank_deg),
                                                          max_roll_rate_radps=math.radians(30.0)))
    route = Route(route_m or ((-1000.0, 0.0), (60000.0, 0.0)))
    ap = Autopilot(route, AutopilotParams(airspeed_mps=v, orbit_airspeed_mps=v))
    centres = np.array([(th.east_m, th.north_m) for th in thermals]) if thermals else np.zeros((0, 2))
    area = 40000.0 * 8000.0

    def air(e, n, h, t):
        if lift_mps is not None:
            return np.asarray(lift_mps(e, n, t), float)
        if not len(thermals):
            return np.zeros_like(e)
        d = np.min(np.hypot(e[:, None] - centres[None, :, 0], n[:, None] - centres[None, :, 1]), axis=1)
        if model == "allen":
            return allen_updraft(d, h, zi_m, wstar_mps, n_updrafts=len(thermals), area_m2=area)
        return np.asarray(wharington(d, 0.0, strength_mps, radius_m), float)

    wp0 = route.array[0]
    wp1 = route.array[1]
    heading = math.atan2(wp1[0] - wp0[0], wp1[1] - wp0[1])
    s = GliderState.initial(wp0[0], wp0[1], start_height_m, heading, v)
    s = glider.trimmed(s, air(s.east_m, s.north_m, s.height_m, 0.0))
    target = np.array([1])
    vel = (np.full(1, v * math.cos(heading)), np.full(1, v * math.sin(heading)))
    n = int(round(duration_s / dt_s)) + 1
    rec = {k: np.empty(n) for k in ("e", "n", "h", "v", "w")}
    circ = np.full(n, -1)
    state = [-1, 0.0]                   # thermal being orbited, time the orbit started
    done = set()
    for j in range(n):
        t = j * dt_s
        w = air(s.east_m, s.north_m, s.height_m, t)
        rec["e"][j], rec["n"][j], rec["h"][j], rec["v"][j], rec["w"][j] = (
            s.east_m[0], s.north_m[0], s.height_m[0], s.airspeed_mps[0], w[0])
        k_on = state[0]
        if k_on < 0:
            for k, th in enumerate(thermals):
                if k not in done and math.hypot(s.east_m[0] - th.east_m, s.north_m[0] - th.north_m) < aircraft.orbit_radius_m:
                    state[:] = [k, t]
                    k_on = k
                    break
        elif t - state[1] > thermals[k_on].circle_s:
            done.add(k_on)
            state[:] = [-1, 0.0]
            k_on = -1
        circ[j] = k_on
        orbit = np.array([k_on >= 0])
        ce = thermals[k_on].east_m + thermals[k_on].orbit_offset_m[0] if k_on >= 0 else 0.0
        cn = thermals[k_on].north_m + thermals[k_on].orbit_offset_m[1] if k_on >= 0 else 0.0
        cmd = ap.command(s.east_m, s.north_m, vel, target, orbit=orbit, orbit_east_m=np.array([ce]),
                         orbit_north_m=np.array([cn]), orbit_radius_m=np.array([aircraft.orbit_radius_m]))
        target = cmd.target
        s, kin = glider.step(s, cmd.bank_rad, cmd.airspeed_mps, w, (0.0, 0.0), dt_s)
        vel = (kin.vel_ned_mps[:, 0], kin.vel_ned_mps[:, 1])
        if s.height_m[0] < 50.0:
            raise RuntimeError(f"synthetic flight landed at t = {t:.0f} s: give it more lift or less time")
    t = np.arange(n) * dt_s
    return Truth(aircraft, t, rec["e"] + wind_mps[0] * t, rec["n"] + wind_mps[1] * t, rec["h"], rec["v"], rec["w"],
                 circ, tuple(thermals), tuple(wind_mps))


def two_thermal_flight(ac: Aircraft, offset1_m: tuple[float, float] = (0.0, 0.0),
                       offset2_m: tuple[float, float] = (0.0, 0.0)) -> Truth:
    """The two-thermal flight of issue 18's checks for a glider class (by its circle radius:
    paraglider, hang glider, sailplane), the pilot circling ``offset*_m`` (east, north) [m]
    off each core: tests/test_trusted_thermals.py and experiments/trusted_thermals.py."""
    o1, o2 = offset1_m, offset2_m
    if ac.orbit_radius_m < 50.0:        # paragliders
        return fly(ac, (Thermal(1500.0, 0.0, 300.0, o1), Thermal(5000.0, 0.0, 300.0, o2)), wind_mps=(3.0, 1.0),
                   model="wharington", strength_mps=2.5, radius_m=80.0, duration_s=1300.0, start_height_m=800.0)
    if ac.orbit_radius_m < 60.0:        # the hang glider
        return fly(ac, (Thermal(2000.0, 0.0, 300.0, o1), Thermal(6500.0, 0.0, 300.0, o2)), wind_mps=(-3.0, 2.0),
                   model="allen", duration_s=1300.0, start_height_m=900.0)
    return fly(ac, (Thermal(4000.0, 0.0, 300.0, o1), Thermal(14000.0, 0.0, 300.0, o2)), wind_mps=(4.0, -2.0),
               model="allen", duration_s=1400.0)


def _ar1(rng, n, dt_s, sigma, tau_s):
    a = math.exp(-dt_s / tau_s)
    x = np.empty(n)
    x[0] = sigma * rng.standard_normal()
    e = sigma * math.sqrt(1 - a * a) * rng.standard_normal(n)
    for k in range(1, n):
        x[k] = a * x[k - 1] + e[k]
    return x


def _dm(value: float, deg_digits: int, pos: str, neg: str) -> str:
    hemi = pos if value >= 0 else neg
    v = abs(value)
    deg = int(v)
    mmin = int(round((v - deg) * 60000.0))
    if mmin == 60000:
        deg, mmin = deg + 1, 0
    return f"{deg:0{deg_digits}d}{mmin:05d}{hemi}"


def write_igc(path: Path, truth: Truth, *, fix_s: int = 1, pressure: str = "ok", tas: bool = False, ias: bool = False,
              start_utc: dt.datetime = dt.datetime(2024, 6, 21, 11, 0, 0), seed: int = 0,
              qne_offset_m: float = -40.0) -> Path:
    """Write ``truth`` as an IGC file (module docstring). ``pressure``: ``"ok"`` or ``"zero"``."""
    rng = np.random.default_rng(seed)
    step = int(round(fix_s / (truth.time_s[1] - truth.time_s[0])))
    idx = np.arange(0, truth.time_s.size, step)
    t = truth.time_s[idx]
    n = idx.size
    e = truth.east_m[idx] + _ar1(rng, n, fix_s, 2.0, 30.0)
    nn = truth.north_m[idx] + _ar1(rng, n, fix_s, 2.0, 30.0)
    galt = HOME.alt_m + truth.height_m[idx] + _ar1(rng, n, fix_s, 3.0, 60.0)
    lat, lon, _ = enu_to_geodetic(e, nn, np.zeros(n), HOME)
    palt = HOME.alt_m + truth.height_m[idx] + qne_offset_m
    lines = ["AXXX001 synthetic", f"HFDTE{start_utc:%d%m%y}", "HFPLTPILOTINCHARGE:test",
             f"HFGTYGLIDERTYPE:{truth.aircraft.glider_type}", "HFCIDCOMPETITIONID:T1"]
    if tas or ias:
        lines.append("I013638TAS" if tas else "I013638IAS")
    if ias:
        from thermaltrack.atmosphere import tas_from_ias

        to_ias = 1.0 / tas_from_ias(1.0, palt)        # what the airspeed indicator reads
    tod0 = start_utc.hour * 3600 + start_utc.minute * 60 + start_utc.second
    for k in range(n):
        tod = int(round(tod0 + t[k])) % 86400
        hh, mm, ss = tod // 3600, (tod // 60) % 60, tod % 60
        pa = 0 if pressure == "zero" else int(round(palt[k]))
        rec = (f"B{hh:02d}{mm:02d}{ss:02d}{_dm(lat[k], 2, 'N', 'S')}{_dm(lon[k], 3, 'E', 'W')}A"
               f"{pa:05d}{int(round(galt[k])):05d}")
        if tas:
            rec += f"{int(round(truth.airspeed_mps[idx[k]] * 3.6)):03d}"
        elif ias:
            rec += f"{int(round(truth.airspeed_mps[idx[k]] * to_ias[k] * 3.6)):03d}"
        lines.append(rec)
    path.write_text("\r\n".join(lines) + "\r\n", encoding="ascii")
    return path
