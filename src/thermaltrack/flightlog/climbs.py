"""Thermals as a pilot counts them: circling climbs, one per core.

1. **Circling** is the plain rule of :mod:`.circling` (igc_lib's): the bearing-change
   rate above ``min_turn_rate_deg_s`` (6 deg/s). Runs of circling fixes are joined over
   straight stretches up to ``max_straight_s`` (a pilot re-centring or widening a turn)
   and kept when they turn at least ``min_turns`` full circles (net): the centre is not
   observable without a circle (thesis section 4.1). No 60 s minimum: a short strong
   climb of two circles is a thermal.
2. **Lift**: turn by turn, circling in sink and circling in lift are cut apart (a
   pilot who circles in sink, then finds lift, has searched, then climbed); a single
   turn unlike both its neighbours goes with them.
3. **Cores**: per full turn, the centroid of its positions in the frame drifting with
   the air (the air-mass frame: a thermal carried by the wind stands still there). When
   a turn's centroid is farther than ``core_jump_factor`` circle radii (at least
   ``min_core_jump_m``) from the centroid of the turns before it in the same run, the
   pilot moved to another core: a new climb starts.
4. **Thermal or not**: a piece is a *thermal* when its mean climb (height gained / duration) is at
   least ``min_mean_climb_mps`` and it gained at least ``min_gain_m``; otherwise it is
   *circling without lift* (searching, or circling in sink), reported as such and never
   as a thermal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..estimation.thermal_fit import _made
from .circling import bearing_rate_deg_s

__all__ = ["ClimbConfig", "Climb", "find_climbs", "THERMAL", "NO_LIFT"]

THERMAL = "thermal"
NO_LIFT = "circling without lift"


@dataclass(frozen=True)
class ClimbConfig:
    """The thresholds of the segmentation (module docstring), all stated in the outputs."""

    min_turn_rate_deg_s: float = 6.0
    min_bearing_dt_s: float = 5.0
    max_straight_s: float = 12.0
    min_turns: float = 1.0
    core_jump_factor: float = 3.0
    min_core_jump_m: float = 150.0
    min_mean_climb_mps: float = 0.3
    min_gain_m: float = 20.0

    def describe(self) -> str:
        return (f"thermal = circling >= {self.min_turns:g} turn(s) with mean climb >= {self.min_mean_climb_mps:g} m/s "
                f"and gain >= {self.min_gain_m:g} m; circling = bearing rate > {self.min_turn_rate_deg_s:g} deg/s, "
                f"straight stretches up to {self.max_straight_s:g} s joined; a new core when the turn centroid "
                f"moves > max({self.core_jump_factor:g} circle radii, {self.min_core_jump_m:g} m)")


@dataclass(frozen=True)
class Climb:
    """A circling piece ``[start, end]`` (fix indices, inclusive) and what it is."""

    start: int
    end: int
    start_s: float
    end_s: float
    kind: str                  #: THERMAL or NO_LIFT
    mean_climb_mps: float
    height_gain_m: float
    turns: float               #: net full turns
    circle_east_m: float       #: centroid of the circles, air-mass frame [m]
    circle_north_m: float
    circle_radius_m: float     #: median distance of the positions from it [m]
    turn_direction: int        #: +1 right, -1 left

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def is_thermal(self) -> bool:
        return self.kind == THERMAL


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def find_climbs(time_s: npt.ArrayLike, east_air_m: npt.ArrayLike, north_air_m: npt.ArrayLike,
                climb_alt_m: npt.ArrayLike, *, east_m: npt.ArrayLike | None = None,
                north_m: npt.ArrayLike | None = None, config: ClimbConfig = ClimbConfig(),
                backend: str = "auto") -> list[Climb]:
    """Circling pieces, split by core, labelled thermal or no lift (module docstring).

    ``east_air_m``/``north_air_m``: positions in the frame drifting with the air (ground
    positions minus the wind's displacement; the ground positions without a wind);
    ``east_m``/``north_m``: ground positions for the bearing (default: the air frame's).
    ``backend``: ``"numpy"`` runs the code below (the reference: the bearing rate of
    :mod:`.circling`, then loops over runs, turns and pieces); ``"compiled"`` runs it as two
    compiled passes per flight (:func:`thermaltrack.estimation.offline_kernels.climb_runs`
    and ``climb_pieces``, numpy's arithmetic, so the same climbs bit for bit, tested;
    ``time_s`` increasing, as a Telemetry's); ``"auto"`` the compiled passes when numba (or
    its ahead-of-time build) is there, else the reference.
    """
    if backend not in ("auto", "numpy", "compiled"):
        raise ValueError(f"backend must be auto, numpy or compiled, got {backend!r}")
    t = np.asarray(time_s, float)
    ea = np.asarray(east_air_m, float)
    na = np.asarray(north_air_m, float)
    h = np.asarray(climb_alt_m, float)
    eg = ea if east_m is None else np.asarray(east_m, float)
    ng = na if north_m is None else np.asarray(north_m, float)
    if t.size < 4:
        return []
    if backend != "numpy":
        from ..estimation.kernel_aot import offline_kernels

        ok = offline_kernels()  # built ahead of time when it is (no numba start), else the JIT's
        if ok.NUMBA_AVAILABLE:
            return _climbs_compiled(ok, t, ea, na, h, eg, ng, config)
        if backend == "compiled":
            raise ValueError("no compiled climbs pass: numba is not installed")
    rate = bearing_rate_deg_s(t, eg, ng, min_bearing_dt_s=config.min_bearing_dt_s)
    with np.errstate(invalid="ignore"):
        circ = np.abs(rate) > config.min_turn_rate_deg_s
    runs = _runs(circ)
    # join runs over short straight stretches
    joined: list[list[int]] = []
    for a, b in runs:
        a = max(a - 1, 0)                  # the rate at a was measured over the leg into a
        if joined and t[a] - t[joined[-1][1]] <= config.max_straight_s:
            joined[-1][1] = b
        else:
            joined.append([a, b])
    # heading of the air-relative track for the turn count (air frame: a steady turn)
    hd = np.unwrap(np.arctan2(np.diff(ea), np.diff(na)))
    out: list[Climb] = []
    for a, b in joined:
        if b - a < 3:
            continue
        ca, cb = _circling_span(hd, a, b)
        pieces = [q for p in _split_cores(t, ea, na, hd, a, b, config) for q in _split_lift(t, h, hd, *p, config)]
        for s0, s1 in pieces:
            turned = _turned(hd, s0, s1) / (2 * np.pi)
            if turned < config.min_turns:
                continue
            dur = t[s1] - t[s0]
            if dur <= 0:
                continue
            gain = float(h[s1] - h[s0])
            mc = gain / dur
            # the circles' centroid and radius from the circles (the fit still uses every sample:
            # a glide in or out through the lift carries its profile)
            c0, c1 = (max(s0, ca), min(s1, cb)) if min(s1, cb) - max(s0, ca) >= 3 else (s0, s1)
            sl = slice(c0, c1 + 1)
            ce, cn = float(np.mean(ea[sl])), float(np.mean(na[sl]))
            r = float(np.median(np.hypot(ea[sl] - ce, na[sl] - cn)))
            kind = THERMAL if (mc >= config.min_mean_climb_mps and gain >= config.min_gain_m) else NO_LIFT
            sign = int(np.sign(hd[min(s1 - 1, hd.size - 1)] - hd[s0])) or 1
            # arctan2(east, north) grows clockwise seen from above: a right turn is +
            out.append(Climb(int(s0), int(s1), float(t[s0]), float(t[s1]), kind, float(mc), gain, float(turned),
                             ce, cn, r, sign))
    return out


#: the ground speed below which a leg has no bearing (bearing_rate_deg_s's default, which
#: find_climbs' reference path uses)
_MIN_BEARING_SPEED_MPS = float(bearing_rate_deg_s.__kwdefaults__["min_ground_speed_mps"])


def _climbs_compiled(ok, t: np.ndarray, ea: np.ndarray, na: np.ndarray, h: np.ndarray, eg: np.ndarray,
                     ng: np.ndarray, config: ClimbConfig) -> list[Climb]:
    """find_climbs as two compiled passes: :func:`~thermaltrack.estimation.offline_kernels.climb_runs`
    (the bearing rate, the joined circling runs, the unwrapped air-frame heading; the legs'
    ``arctan2`` from numpy) and :func:`~thermaltrack.estimation.offline_kernels.climb_pieces`
    (rows: start, end, mean climb, gain, turns, circle east, north, radius, thermal, direction)."""
    t, ea, na, h, eg, ng = (np.ascontiguousarray(a) for a in (t, ea, na, h, eg, ng))
    course = np.arctan2(np.diff(eg), np.diff(ng))
    course_air = course if (ea is eg and na is ng) else np.arctan2(np.diff(ea), np.diff(na))
    hd = np.empty(t.size - 1)
    runs = np.empty((t.size // 2 + 1, 2), np.int64)
    k = ok.climb_runs(t, eg, ng, course, course_air, float(config.min_bearing_dt_s), _MIN_BEARING_SPEED_MPS,
                      float(config.min_turn_rate_deg_s), float(config.max_straight_s), hd, runs)
    rows = np.empty((t.size + 1, 10))
    m = ok.climb_pieces(t, ea, na, h, hd, runs[:k], float(config.min_turns), float(config.core_jump_factor),
                        float(config.min_core_jump_m), float(config.min_mean_climb_mps), float(config.min_gain_m), rows)
    out = []
    ends = rows[:m, :2].astype(np.int64)
    times = t[ends].tolist()            # the climbs' start and end times (not the whole flight's as a list)
    for (s0, s1), (t0, t1), (mc, gain, turned, ce, cn, r, thermal, sign) in zip(ends.tolist(), times,
                                                                            rows[:m, 2:].tolist()):
        out.append(_made(Climb, start=s0, end=s1, start_s=t0, end_s=t1, kind=THERMAL if thermal else NO_LIFT,
                         mean_climb_mps=mc, height_gain_m=gain, turns=turned, circle_east_m=ce, circle_north_m=cn,
                         circle_radius_m=r, turn_direction=int(sign)))
    return out


def _turned(hd: np.ndarray, s0: int, s1: int) -> float:
    """Net heading change [rad] over the legs of fixes ``s0..s1`` (leg j joins fix j and j+1)."""
    j1 = min(s1 - 1, hd.size - 1)
    return float(abs(hd[j1] - hd[s0])) if j1 > s0 else 0.0


def _circling_span(hd: np.ndarray, a: int, b: int) -> tuple[int, int]:
    """The circles of the turning run ``[a, b]`` without its approach and exit.

    The circling starts at the latest fix a full turn of heading before the end of the
    first full turn, and ends at the earliest fix a full turn after the start of the last
    full turn. A run that turns steadily from ``a`` to ``b`` keeps both ends (a partial
    last turn included); a glide in or out, or S-turns whose heading swings back and forth
    (turning, by the bearing rate, but no circle), are left out, so the circles' centroid
    and radius are the circles'. ``(a, b)`` when there is no full turn.
    """
    legs = hd[a:b]                      # leg j joins fixes j and j + 1
    full = np.flatnonzero(np.abs(legs - legs[0]) >= 2 * np.pi) if legs.size else legs
    if full.size == 0:
        return a, b
    end = int(full[0])
    start = int(np.flatnonzero(np.abs(legs[end] - legs[:end + 1]) >= 2 * np.pi)[-1])
    # the end of the last full turn: the latest leg a full turn from an earlier one (the last
    # leg itself, unless the run's tail swings back, as S-turns after the circles do)
    reach = ((legs - np.minimum.accumulate(legs) >= 2 * np.pi) | (np.maximum.accumulate(legs) - legs >= 2 * np.pi))
    j_end = int(np.flatnonzero(reach)[-1])
    last = int(np.flatnonzero(np.abs(legs[j_end] - legs[:j_end + 1]) >= 2 * np.pi)[-1])
    stop = last + int(np.flatnonzero(np.abs(legs[last:] - legs[last]) >= 2 * np.pi)[0])
    return a + start, a + stop + 1


def _turns(hd: np.ndarray, a: int, b: int) -> list[tuple[int, int]]:
    """``[a, b]`` cut into full turns (fix index pairs); the partial rest is the last one."""
    k = a
    turns: list[tuple[int, int]] = []
    while k < b:
        full = np.flatnonzero(np.abs(hd[k:b] - hd[k]) >= 2 * np.pi)
        if full.size == 0:
            turns.append((k, b))
            break
        k1 = k + int(full[0]) + 1
        turns.append((k, min(k1, b)))
        k = k1
    return turns


def _split_lift(t, h, hd, a, b, config) -> list[tuple[int, int]]:
    """Cut ``[a, b]`` where the circling goes from sink to lift or back, turn by turn.

    Each full turn is labelled by its own climb (>= ``min_mean_climb_mps`` or not); a
    single turn whose neighbours both carry the other label takes theirs (one weak turn
    in a thermal, one lucky turn in sink); runs of equal labels are the pieces. A pilot
    circling in sink who then finds lift has circled without lift, then climbed.
    """
    turns = _turns(hd, a, b)
    if len(turns) < 3:
        return [(a, b)]
    climb = np.array([(h[s1] - h[s0]) / max(t[s1] - t[s0], 1e-9) for s0, s1 in turns])
    lift = climb >= config.min_mean_climb_mps
    if turns[-1] and _turned(hd, *turns[-1]) < 1.5 * np.pi:
        lift[-1] = lift[-2]                   # a partial last turn goes with the one before
    flip = np.zeros(lift.size, bool)
    flip[1:-1] = (lift[:-2] == lift[2:]) & (lift[1:-1] != lift[:-2])
    lift = np.where(flip, ~lift, lift)
    pieces: list[tuple[int, int]] = []
    p0 = turns[0][0]
    for i in range(1, len(turns)):
        if lift[i] != lift[i - 1]:
            pieces.append((p0, turns[i][0]))
            p0 = turns[i][0]
    pieces.append((p0, b))
    return pieces


def _split_cores(t, ea, na, hd, a, b, config) -> list[tuple[int, int]]:
    """Cut ``[a, b]`` where a full turn's centroid leaves the climb's circles so far."""
    turns = _turns(hd, a, b)
    if len(turns) < 2:
        return [(a, b)]
    pieces: list[tuple[int, int]] = []
    p0 = turns[0][0]
    acc_e, acc_n, acc_w = [], [], []
    radii = []
    for s0, s1 in turns:
        sl = slice(s0, s1 + 1)
        ce, cn = float(ea[sl].mean()), float(na[sl].mean())
        r = _median(np.hypot(ea[sl] - ce, na[sl] - cn))
        full = _turned(hd, s0, s1) >= 1.5 * np.pi
        if acc_w and full:
            me = _average(acc_e, acc_w)
            mn = _average(acc_n, acc_w)
            lim = max(config.core_jump_factor * _median(np.array(radii)), config.min_core_jump_m)
            if np.hypot(ce - me, cn - mn) > lim:
                pieces.append((p0, s0))
                p0 = s0
                acc_e, acc_n, acc_w, radii = [], [], [], []
        if full:
            acc_e.append(ce)
            acc_n.append(cn)
            acc_w.append(1.0)
            radii.append(r)
    pieces.append((p0, b))
    return pieces


def _median(x: np.ndarray) -> float:
    """``np.median`` of a 1-D array, the same value (the middle one, or the mean of the two
    middle ones; NaN when there is a NaN), without its per-call overhead: called per turn,
    np.median was a third of the climbs' time (docs/maps.md)."""
    n = x.size
    if n == 0:
        return float("nan")
    s = np.sort(x)
    if np.isnan(s[-1]):
        return float("nan")
    m = n // 2
    return float(s[m]) if n % 2 else float((s[m - 1] + s[m]) / 2.0)


def _average(a: list[float], w: list[float]) -> float:
    """``np.average(a, weights=w)``: sum(a * w) / sum(w), the same operations."""
    wa = np.asarray(w, float)
    return float(np.multiply(np.asarray(a, float), wa).sum() / wa.sum())
