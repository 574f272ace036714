"""Synthetic flight archives with known thermal hotspots: the ground truth a map is checked on.

An archive is ``n_days`` days over one area (local ENU about ``ArchiveConfig.centre``),
each with its own wind (uniform with height) and thermal strength, and ``n_hotspots``
persistent hotspots: fixed trigger points on the ground that work on a given day with the
hotspot's own reliability. A working hotspot releases thermals that rise at their core
strength ``W`` and drift with the day's wind, so the bubble a pilot meets at height ``h``
above the ground is ``wind * h / W`` downwind of the trigger, and its centre keeps
drifting with the wind while the pilot climbs in it (what the tracker's drifting frame
assumes, eq. 3.30 with the wind added). Each day the trigger itself moves by a few
hundred metres (``trigger_jitter_m``), as real house thermals do.

Flights (:class:`GliderClass`: sailplanes, a hang glider, a paraglider, each with its
polar from :mod:`thermaltrack.sensing.polar_presets`, its speeds, circle radius and fix
interval) take off from one of the airfields, climb straight on tow to ``tow_height_m``,
then fly a tour of the nearer hotspots: a straight glide at cruise speed (sink from the
polar) to each, a circling climb in it when it works that day (climb = Wharington lift at
the circle radius minus the polar's sink in the turn; eq. 2.3), a fly-through when it
does not (a pass without a thermal: what the map's probability counts). A few thermals
per flight sit at random places (``random_thermals``): the false hotspots a map must not
report. Positions get an AR(1) GNSS error, pressure altitude is rounded to 1 m.

The kinematics are closed-form per segment (vectorised numpy, no integration loop), so an
archive of thousands of flights is written in a minute; the IGC text is aerofiles' writer's
(``aerofiles.igc.Writer``). :func:`generate_archive` returns :class:`ArchiveTruth`.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..geo import HomePoint, enu_to_geodetic
from ..sensing.polar import STANDARD_GRAVITY_MPS2
from ..sensing.polar_presets import get_polar

__all__ = ["GliderClass", "GLIDER_CLASSES", "ArchiveConfig", "Hotspot", "Day", "FlightTruth", "ThermalTruth",
           "ArchiveTruth", "generate_archive", "fly_synthetic"]


@dataclass(frozen=True)
class GliderClass:
    """One kind of aircraft in the archive."""

    name: str
    glider_type: str            #: the IGC header's glider type (HFGTY)
    polar: str                  #: polar preset name
    cruise_speed_mps: float     #: airspeed between thermals
    circle_speed_mps: float     #: airspeed while circling
    circle_radius_m: float
    fix_interval_s: int
    range_km: float             #: how far from the airfield its tour goes
    share: float                #: share of the archive's flights


GLIDER_CLASSES: tuple[GliderClass, ...] = (
    GliderClass("standard", "Discus 2b", "discus2b", 36.0, 25.0, 90.0, 2, 30.0, 0.45),
    GliderClass("18m", "ASG 29E 18m", "asg29-18m", 40.0, 26.0, 100.0, 4, 35.0, 0.25),
    GliderClass("hangglider", "Hang glider", "hangglider", 15.0, 12.0, 45.0, 2, 18.0, 0.15),
    GliderClass("paraglider", "Paraglider EN C", "paraglider-en-c", 10.0, 9.0, 30.0, 1, 12.0, 0.15),
)


@dataclass(frozen=True)
class ArchiveConfig:
    """What a synthetic archive holds (module docstring)."""

    n_flights: int = 200                #: flights written, each an IGC file
    n_hotspots: int = 20                #: persistent trigger points on the ground
    n_days: int = 20                    #: days, each with its own wind and thermal strength
    seed: int = 0                       #: of the one generator everything is drawn from, in order
    centre: tuple[float, float, float] = (47.0, 11.0, 600.0)   #: lat, lon [deg], field elevation [m MSL]
    area_radius_m: float = 20000.0      #: hotspots lie within this radius of the centre
    min_spacing_m: float = 6000.0       #: between hotspots (several H3 cells at resolution 7)
    n_airfields: int = 3                #: take-off places, within 0.2-0.6 of the area radius
    hotspots_per_flight: tuple[int, int] = (4, 8)   #: (fewest, most) hotspots a tour visits
    random_thermals: tuple[int, int] = (0, 2)   #: per flight, thermals away from any hotspot
    trigger_jitter_m: float = 250.0     #: 1-sigma of a trigger's move from day to day [m]
    tow_height_m: float = 600.0         #: height of the release from the straight tow [m]
    classes: tuple[GliderClass, ...] = GLIDER_CLASSES
    start_date: _dt.date = _dt.date(2024, 5, 1)
    pilot_names: bool = True            #: write HFPLT pilot names / HFGID registrations (privacy tests)


@dataclass(frozen=True)
class Hotspot:
    index: int
    lat_deg: float
    lon_deg: float
    east_m: float
    north_m: float
    reliability: float          #: probability it works on a day
    strength_mps: float         #: core strength on an average day


@dataclass(frozen=True)
class Day:
    date: str
    wind_east_mps: float        #: the air's velocity over the ground
    wind_north_mps: float
    strength_factor: float      #: multiplies every hotspot's strength
    top_agl_m: float            #: where climbs end (cloud base)
    working: tuple[int, ...]    #: hotspots that work that day


@dataclass(frozen=True)
class ThermalTruth:
    hotspot: int                #: -1 for a random thermal
    trigger_lat_deg: float      #: the thermal's ground source that day
    trigger_lon_deg: float
    strength_mps: float
    radius_m: float
    start_s: float              #: circling start/end on the flight clock [s]
    end_s: float
    base_m: float               #: MSL
    top_m: float


@dataclass(frozen=True)
class FlightTruth:
    path: str
    day: int
    glider_class: str
    n_fixes: int
    passes: tuple[int, ...]     #: hotspots flown to (climbed in or not)
    thermals: tuple[ThermalTruth, ...]


@dataclass(frozen=True, eq=False)
class ArchiveTruth:
    config: ArchiveConfig
    hotspots: tuple[Hotspot, ...]
    days: tuple[Day, ...]
    flights: tuple[FlightTruth, ...] = field(default=())

    @property
    def n_fixes(self) -> int:
        return sum(f.n_fixes for f in self.flights)

    def to_json(self) -> dict:
        cfg = asdict(self.config)
        cfg["start_date"] = self.config.start_date.isoformat()
        return {"config": cfg, "hotspots": [asdict(h) for h in self.hotspots], "days": [asdict(d) for d in self.days],
                "flights": [asdict(f) for f in self.flights], "n_fixes": self.n_fixes}


def _place_hotspots(cfg: ArchiveConfig, rng: np.random.Generator, home: HomePoint) -> tuple[Hotspot, ...]:
    pts: list[tuple[float, float]] = []
    tries = 0
    while len(pts) < cfg.n_hotspots:
        tries += 1
        if tries > 100000:
            raise ValueError(f"cannot place {cfg.n_hotspots} hotspots {cfg.min_spacing_m:.0f} m apart "
                             f"within {cfg.area_radius_m:.0f} m")
        r = cfg.area_radius_m * math.sqrt(rng.random())
        a = rng.uniform(0, 2 * math.pi)
        p = (r * math.sin(a), r * math.cos(a))
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) >= cfg.min_spacing_m for q in pts):
            pts.append(p)
    e = np.array([p[0] for p in pts])
    n = np.array([p[1] for p in pts])
    lat, lon, _ = enu_to_geodetic(e, n, np.zeros(e.size), home)
    rel = rng.uniform(0.55, 0.95, e.size)
    w = rng.uniform(2.0, 3.5, e.size)
    return tuple(Hotspot(i, float(lat[i]), float(lon[i]), float(e[i]), float(n[i]), float(rel[i]), float(w[i]))
                 for i in range(e.size))


def _make_days(cfg: ArchiveConfig, rng: np.random.Generator, hotspots: tuple[Hotspot, ...]) -> tuple[Day, ...]:
    days = []
    for d in range(cfg.n_days):
        speed = rng.uniform(0.0, 8.0)
        frm = rng.uniform(0, 2 * math.pi)  # the direction the wind comes from
        working = tuple(h.index for h in hotspots if rng.random() < h.reliability)
        days.append(Day((cfg.start_date + _dt.timedelta(days=d)).isoformat(), -speed * math.sin(frm),
                        -speed * math.cos(frm), float(rng.uniform(0.8, 1.3)), float(rng.uniform(1400.0, 2200.0)),
                        working))
    return tuple(days)


class _Track:
    """Accumulates a flight's samples segment by segment (ground frame ENU, height AGL)."""

    def __init__(self, dt_s: float):
        self.dt = dt_s
        self.t: list[np.ndarray] = []
        self.e: list[np.ndarray] = []
        self.n: list[np.ndarray] = []
        self.h: list[np.ndarray] = []
        self.now = 0.0
        self.pos = (0.0, 0.0, 0.0)

    def add(self, t: np.ndarray, e: np.ndarray, n: np.ndarray, h: np.ndarray) -> None:
        if t.size == 0:
            return
        self.t.append(t)
        self.e.append(e)
        self.n.append(n)
        self.h.append(h)
        self.now = float(t[-1])
        self.pos = (float(e[-1]), float(n[-1]), float(h[-1]))

    def times(self, duration_s: float) -> np.ndarray:
        k = max(int(duration_s // self.dt), 1)
        return self.now + self.dt * np.arange(1, k + 1)

    def arrays(self) -> tuple[np.ndarray, ...]:
        return tuple(np.concatenate(x) for x in (self.t, self.e, self.n, self.h))


def _ground_speed(d_e: float, d_n: float, airspeed: float, we: float, wn: float) -> float:
    """Speed over the ground along the unit track (d_e, d_n) at ``airspeed`` in wind (we, wn)."""
    dw = d_e * we + d_n * wn
    disc = airspeed ** 2 - (we * we + wn * wn) + dw * dw
    return max(dw + math.sqrt(max(disc, 0.0)), 1.0)


def _glide(tr: _Track, target: tuple[float, float], cls: GliderClass, sink: float, wind: tuple[float, float],
           floor_m: float) -> bool:
    """Straight glide to ``target``; False (and stop at the floor) when the height runs out."""
    e0, n0, h0 = tr.pos
    de, dn = target[0] - e0, target[1] - n0
    dist = math.hypot(de, dn)
    if dist < 1.0:
        return True
    ue, un = de / dist, dn / dist
    gs = _ground_speed(ue, un, cls.cruise_speed_mps, *wind)
    dur = dist / gs
    ok = h0 - sink * dur > floor_m
    if not ok:
        dur = max((h0 - floor_m) / sink, tr.dt)
    t = tr.times(dur)
    s = (t - tr.now) * gs
    tr.add(t, e0 + ue * s, n0 + un * s, h0 - sink * (t - tr.now))
    return ok


def fly_synthetic(cls: GliderClass, day: Day, hotspots: tuple[Hotspot, ...], airfield: tuple[float, float],
                  rng: np.random.Generator, cfg: ArchiveConfig) -> tuple[np.ndarray, ...]:
    """One flight: (time_s, east_m, north_m, height_agl_m, thermals, passes) -- see the module docstring.

    The steps draw from ``rng`` in a fixed order (tow, tour, each stop, nothing on the way
    home), so an archive is the same for the same seed.
    """
    polar = get_polar(cls.polar)
    bank = math.atan(cls.circle_speed_mps ** 2 / (STANDARD_GRAVITY_MPS2 * cls.circle_radius_m))
    air = _Air(wind=(day.wind_east_mps, day.wind_north_mps),
               sink_cruise=float(polar.sink_mps(np.array([cls.cruise_speed_mps]), np.array([0.0]))[0]),
               sink_circle=float(polar.sink_mps(np.array([cls.circle_speed_mps]), np.array([bank]))[0]))
    tr = _Track(float(cls.fix_interval_s))
    _ground_and_tow(tr, airfield, rng, cfg)
    thermals: list[ThermalTruth] = []
    passes: list[int] = []
    home = HomePoint(*cfg.centre)
    for stop in _tour(tr, cls, hotspots, airfield, rng, cfg):
        if stop[2] >= 0:
            passes.append(stop[2])
        going, thermal = _visit(tr, stop, cls, day, hotspots, air, rng, cfg, home)
        if thermal is not None:
            thermals.append(thermal)
        if not going:
            break
    _land(tr, airfield, cls, air)
    return (*tr.arrays(), tuple(thermals), tuple(passes))


#: the lowest a synthetic glider glides down to before it gives up a stop [m above the field]
_FLOOR_M = 250.0


@dataclass(frozen=True)
class _Air:
    wind: tuple[float, float]   #: the day's wind, ENU [m/s]
    sink_cruise: float          #: still-air sink at cruise speed, wings level [m/s]
    sink_circle: float          #: still-air sink at circling speed and bank [m/s]


def _ground_and_tow(tr: _Track, airfield: tuple[float, float], rng: np.random.Generator, cfg: ArchiveConfig) -> None:
    """60 s standing at the airfield, then the tow: a straight climb at 2.5 m/s into a random direction."""
    e0, n0 = airfield
    t = tr.times(60.0)
    tr.add(np.concatenate([[0.0], t]), np.full(t.size + 1, e0), np.full(t.size + 1, n0), np.zeros(t.size + 1))
    a = rng.uniform(0, 2 * math.pi)
    t = tr.times(cfg.tow_height_m / 2.5)
    s = (t - tr.now) * 30.0
    tr.add(t, e0 + math.sin(a) * s, n0 + math.cos(a) * s, 2.5 * (t - tr.now))


def _tour(tr: _Track, cls: GliderClass, hotspots: tuple[Hotspot, ...], airfield: tuple[float, float],
          rng: np.random.Generator, cfg: ArchiveConfig) -> list[tuple[float, float, int]]:
    """The stops (east, north, hotspot index or -1 for a random thermal): some hotspots within
    range and a few random places, in nearest-neighbour order from the end of the tow."""
    e0, n0 = airfield
    near = [h for h in hotspots if math.hypot(h.east_m - e0, h.north_m - n0) < cls.range_km * 1000.0]
    k = int(rng.integers(cfg.hotspots_per_flight[0], cfg.hotspots_per_flight[1] + 1))
    chosen = list(rng.permutation(len(near))[:k]) if near else []
    stops: list[tuple[float, float, int]] = [(near[i].east_m, near[i].north_m, near[i].index) for i in chosen]
    n_rand = int(rng.integers(cfg.random_thermals[0], cfg.random_thermals[1] + 1))
    for _ in range(n_rand):
        r = cls.range_km * 1000.0 * math.sqrt(rng.random())
        b = rng.uniform(0, 2 * math.pi)
        stops.append((e0 + r * math.sin(b), n0 + r * math.cos(b), -1))
    order: list[tuple[float, float, int]] = []
    cur = tr.pos[:2]
    while stops:
        j = min(range(len(stops)), key=lambda i: math.hypot(stops[i][0] - cur[0], stops[i][1] - cur[1]))
        order.append(stops.pop(j))
        cur = order[-1][:2]
    return order


def _visit(tr: _Track, stop: tuple[float, float, int], cls: GliderClass, day: Day, hotspots: tuple[Hotspot, ...],
           air: _Air, rng: np.random.Generator, cfg: ArchiveConfig,
           home: HomePoint) -> tuple[bool, ThermalTruth | None]:
    """Fly to one stop and climb there if its thermal works today: (height left to go on, the
    thermal climbed or None). A hotspot that does not work today is flown through (a pass)."""
    se, sn, hid = stop
    trig_e = se + rng.normal(0.0, cfg.trigger_jitter_m)
    trig_n = sn + rng.normal(0.0, cfg.trigger_jitter_m)
    if not (hid < 0 or hid in day.working):
        return _glide(tr, (se, sn), cls, air.sink_cruise, air.wind, _FLOOR_M), None
    w_core = (hotspots[hid].strength_mps if hid >= 0 else rng.uniform(1.8, 3.0)) * day.strength_factor
    radius = rng.uniform(1.6, 2.2) * cls.circle_radius_m
    ce, cn = _bubble_on_arrival(tr, cls, air, trig_e, trig_n, w_core)
    phase0 = rng.uniform(0, 2 * math.pi)
    entry = (ce + cls.circle_radius_m * math.sin(phase0), cn + cls.circle_radius_m * math.cos(phase0))
    if not _glide(tr, entry, cls, air.sink_cruise, air.wind, _FLOOR_M):
        return False, None
    climb = w_core * math.exp(-(cls.circle_radius_m / radius) ** 2) - air.sink_circle   # eq. 2.3 at the circle
    top = day.top_agl_m * rng.uniform(0.85, 1.0)
    if climb < 0.3 or top <= tr.pos[2] + 100.0:
        return True, None
    t0, h0 = tr.now, tr.pos[2]
    # the bubble's centre at the entry time, then drifting with the wind (air-mass frame circle)
    c0e = tr.pos[0] - cls.circle_radius_m * math.sin(phase0)
    c0n = tr.pos[1] - cls.circle_radius_m * math.cos(phase0)
    t = tr.times((top - h0) / climb)
    u = t - t0
    turn = 1.0 if rng.random() < 0.5 else -1.0
    ph = phase0 + turn * cls.circle_speed_mps / cls.circle_radius_m * u
    tr.add(t, c0e + air.wind[0] * u + cls.circle_radius_m * np.sin(ph),
           c0n + air.wind[1] * u + cls.circle_radius_m * np.cos(ph), h0 + climb * u)
    tlat, tlon, _ = enu_to_geodetic(np.array([trig_e]), np.array([trig_n]), np.zeros(1), home)
    return True, ThermalTruth(hid, float(tlat[0]), float(tlon[0]), float(w_core), float(radius), float(t0),
                              float(tr.now), float(h0 + cfg.centre[2]), float(h0 + climb * u[-1] + cfg.centre[2]))


def _bubble_on_arrival(tr: _Track, cls: GliderClass, air: _Air, trig_e: float, trig_n: float,
                       w_core: float) -> tuple[float, float]:
    """Where the bubble met at the glider's height will be when it arrives: released ``h / W``
    before from the trigger and drifting with the wind since (module docstring), two iterations."""
    h_now = tr.pos[2]
    ce, cn = trig_e + air.wind[0] * h_now / w_core, trig_n + air.wind[1] * h_now / w_core
    for _ in range(2):
        gs = _ground_speed(1.0, 0.0, cls.cruise_speed_mps, 0.0, 0.0)
        arrive = math.hypot(ce - tr.pos[0], cn - tr.pos[1]) / gs
        h_arr = max(tr.pos[2] - air.sink_cruise * arrive, _FLOOR_M)
        ce = trig_e + air.wind[0] * (h_arr / w_core + arrive)
        cn = trig_n + air.wind[1] * (h_arr / w_core + arrive)
    return ce, cn


def _land(tr: _Track, airfield: tuple[float, float], cls: GliderClass, air: _Air) -> None:
    """Glide home (height permitting), descend at 3 m/s along the field, then 60 s on the ground."""
    _glide(tr, airfield, cls, air.sink_cruise, air.wind, _FLOOR_M)
    e1, n1, h1 = tr.pos
    t = tr.times(h1 / 3.0 + 1.0)
    tr.add(t, e1 + cls.circle_speed_mps * (t - tr.now), np.full(t.size, n1), np.maximum(h1 - 3.0 * (t - tr.now), 0.0))
    t = tr.times(60.0)
    tr.add(t, np.full(t.size, tr.pos[0]), np.full(t.size, tr.pos[1]), np.zeros(t.size))


def _ar1(rng: np.random.Generator, n: int, dt_s: float, sigma: float, tau_s: float) -> np.ndarray:
    """AR(1) noise, by a linear filter (scipy.signal.lfilter: no loop over samples)."""
    from scipy.signal import lfilter

    a = math.exp(-dt_s / tau_s)
    e = sigma * math.sqrt(1 - a * a) * rng.standard_normal(n)
    e[0] = sigma * rng.standard_normal()
    return lfilter([1.0], [1.0, -a], e)


def _write_igc(path: Path, t: np.ndarray, lat: np.ndarray, lon: np.ndarray, palt: np.ndarray, galt: np.ndarray,
               start: _dt.datetime, cls: GliderClass, pilot: str | None, registration: str | None) -> None:
    from aerofiles.igc import Writer

    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        w = Writer(fh)
        w.write_logger_id("XSY", "TT1", validate=False)
        w.write_date(start.date())
        w.write_pilot(pilot or "")
        w.write_glider_type(cls.glider_type)
        w.write_glider_id(registration or "")
        w.write_competition_class(cls.name)
        t0 = start.hour * 3600 + start.minute * 60 + start.second
        for k in range(t.size):
            tod = int(t0 + t[k]) % 86400
            w.write_fix(_dt.time(tod // 3600, (tod // 60) % 60, tod % 60), latitude=float(lat[k]),
                        longitude=float(lon[k]), valid=True, pressure_alt=int(palt[k]), gps_alt=int(galt[k]))
    tmp.replace(path)


def generate_archive(out_dir: str | Path, config: ArchiveConfig = ArchiveConfig()) -> ArchiveTruth:
    """Write ``config.n_flights`` IGC files into ``out_dir`` (plus ``truth.json``); return the truth."""
    cfg = config
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg.seed)
    home = HomePoint(*cfg.centre)
    hotspots = _place_hotspots(cfg, rng, home)
    days = _make_days(cfg, rng, hotspots)
    ang = rng.uniform(0, 2 * math.pi, cfg.n_airfields)
    rad = rng.uniform(0.2, 0.6, cfg.n_airfields) * cfg.area_radius_m
    airfields = [(float(r * math.sin(a)), float(r * math.cos(a))) for r, a in zip(rad, ang)]
    shares = np.array([c.share for c in cfg.classes])
    flights = []
    for i in range(cfg.n_flights):
        cls = cfg.classes[int(rng.choice(len(cfg.classes), p=shares / shares.sum()))]
        d = int(rng.integers(cfg.n_days))
        af = airfields[int(rng.integers(len(airfields)))]
        t, e, n, h, thermals, passes = fly_synthetic(cls, days[d], hotspots, af, rng, cfg)
        m = t.size
        e = e + _ar1(rng, m, cls.fix_interval_s, 2.0, 30.0)
        n = n + _ar1(rng, m, cls.fix_interval_s, 2.0, 30.0)
        galt = cfg.centre[2] + h + _ar1(rng, m, cls.fix_interval_s, 3.0, 60.0)
        palt = np.round(cfg.centre[2] + h - 40.0)
        lat, lon, _ = enu_to_geodetic(e, n, np.zeros(m), home)
        start = _dt.datetime.fromisoformat(days[d].date).replace(hour=9, minute=0) + _dt.timedelta(
            seconds=int(rng.integers(0, 4 * 3600)))
        name = f"{days[d].date}_{cls.name}_{i:05d}.igc"
        _write_igc(out / name, t, lat, lon, palt, np.round(galt), start, cls,
                   f"Pilot Number{i}" if cfg.pilot_names else None, f"D-{i:04d}" if cfg.pilot_names else None)
        flights.append(FlightTruth(name, d, cls.name, int(m), passes, thermals))
    truth = ArchiveTruth(cfg, hotspots, days, tuple(flights))
    tmp = out / "truth.json.part"
    tmp.write_text(json.dumps(truth.to_json(), indent=1, default=str))
    tmp.replace(out / "truth.json")
    return truth

