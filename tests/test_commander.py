"""The commander: DO_REPOSITION fields (ArduPlane semantics), safety refusals, rate limit,
move thresholds, acks and retries; and the companion's state machine over a fake link
(engage / restore / pilot override / link loss / gap reset / foreign and malformed packets),
all without sockets and on an injected clock.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

pytest.importorskip("pymavlink")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from thermaltrack.errors import LinkError  # noqa: E402
from thermaltrack.geo import HomePoint, enu_to_geodetic, geodetic_to_enu  # noqa: E402
from thermaltrack.link.commander import (  # noqa: E402
    CommanderConfig, OrbitCommander, OrbitRequest, Outcome, SafetyLimits, check_orbit, orbit_command,
)
from thermaltrack.link.mavlink_companion import AUTO_MODE, GUIDED_MODE, LiveCompanion, LiveConfig  # noqa: E402

HOME = HomePoint(35.7275, -78.6960, 120.0)


class Sink:
    def __init__(self):
        self.msgs = []

    def send(self, msg):
        self.msgs.append(copy.copy(msg))  # as sent: a resend changes the confirmation field


def _cmd(sink=None, **cfg):
    limits = cfg.pop("limits", SafetyLimits(fence_radius_m=1000.0, min_alt_m=60.0))
    logs = []
    c = OrbitCommander(sink or Sink(), HOME, 1, 1, limits, CommanderConfig(**cfg), log=logs.append)
    return c, logs


def _ack(command, result=mavlink.MAV_RESULT_ACCEPTED):
    return mavlink.MAVLink_command_ack_message(command, result, 0, 0, 0, 0)


def test_do_reposition_fields_follow_arduplane():
    req = OrbitRequest(357.4, 315.9, 80.0, 400.0)
    m = orbit_command(req, HOME, 1, 1, "cw")
    assert m.get_type() == "COMMAND_INT" and m.command == mavlink.MAV_CMD_DO_REPOSITION
    assert m.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert m.param1 == -1.0
    assert m.param2 == mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    assert m.param3 == 80.0 and m.param4 == 0.0 and m.z == 400.0
    assert orbit_command(req, HOME, 1, 1, "ccw").param4 == 1.0
    e, n, _ = geodetic_to_enu(m.x * 1e-7, m.y * 1e-7, HOME.alt_m, HOME)
    assert (float(e), float(n)) == pytest.approx((357.4, 315.9), abs=0.02)  # 1e-7 deg ~ 1.1 cm


def test_safety_checks():
    lim = SafetyLimits(fence_radius_m=500.0, min_alt_m=60.0, max_alt_m=2000.0, max_orbit_radius_m=300.0)
    assert check_orbit(OrbitRequest(300.0, 0.0, 200.0, 100.0), lim) is None  # touches the fence from inside
    assert check_orbit(OrbitRequest(300.0, 0.0, 200.5, 100.0), lim) is Outcome.OUTSIDE_FENCE
    assert check_orbit(OrbitRequest(0.0, 0.0, 50.0, 59.9), lim) is Outcome.BELOW_MIN_ALT
    assert check_orbit(OrbitRequest(0.0, 0.0, 50.0, 2001.0), lim) is Outcome.ABOVE_MAX_ALT
    assert check_orbit(OrbitRequest(0.0, 0.0, 0.0, 100.0), lim) is Outcome.RADIUS_INVALID
    assert check_orbit(OrbitRequest(0.0, 0.0, 301.0, 100.0), lim) is Outcome.RADIUS_INVALID
    assert check_orbit(OrbitRequest(math.nan, 0.0, 50.0, 100.0), lim) is Outcome.NOT_FINITE


def test_wandering_estimate_never_commands_outside_fence_or_below_min_alt():
    rng = np.random.default_rng(3)
    sink = Sink()
    lim = SafetyLimits(fence_radius_m=800.0, min_alt_m=100.0)
    c, logs = _cmd(sink, limits=lim, min_interval_s=0.0, move_threshold_m=0.0, radius_threshold_m=0.0)
    centre = np.zeros(2)
    for k in range(3000):  # a random walk that leaves the fence and comes back
        centre += rng.normal(0.0, 25.0, 2)
        req = OrbitRequest(float(centre[0]), float(centre[1]), float(rng.uniform(40, 250)), float(rng.uniform(50, 500)))
        c.request_orbit(req, now_s=k * 0.1, vehicle_time_s=k * 0.1)
        if c.awaiting(mavlink.MAV_CMD_DO_REPOSITION):
            c.on_ack(_ack(mavlink.MAV_CMD_DO_REPOSITION), now_s=k * 0.1)
    assert c.n_refused > 100 and c.n_sent > 100
    # every refusal counted and kept; a repeated one logged at most once per refusal_log_s (5 s)
    assert len(c.refusals) == min(c.n_refused, 1000)
    n_logged = sum("orbit refused" in s for s in logs)
    assert 0 < n_logged < c.n_refused
    assert n_logged >= len({(round(t // 5.0), o) for t, o, _ in c.refusals})
    for m in sink.msgs:
        e, n, _ = geodetic_to_enu(m.x * 1e-7, m.y * 1e-7, HOME.alt_m, HOME)
        assert math.hypot(float(e), float(n)) + m.param3 <= lim.fence_radius_m + 0.05
        assert m.z >= lim.min_alt_m


def test_rate_limit_and_move_threshold():
    sink = Sink()
    c, _ = _cmd(sink, min_interval_s=1.0, move_threshold_m=10.0, radius_threshold_m=10.0)
    r = OrbitRequest(100.0, 100.0, 80.0, 300.0)
    assert c.request_orbit(r, now_s=0.0, vehicle_time_s=10.0) is Outcome.SENT
    assert c.request_orbit(r, now_s=0.0, vehicle_time_s=10.1) is Outcome.AWAITING_ACK
    c.on_ack(_ack(mavlink.MAV_CMD_DO_REPOSITION), now_s=0.05)
    assert c.active_orbit == r
    moved = OrbitRequest(130.0, 100.0, 80.0, 300.0)
    assert c.request_orbit(moved, now_s=0.1, vehicle_time_s=10.5) is Outcome.RATE_LIMITED
    assert c.request_orbit(OrbitRequest(105.0, 105.0, 85.0, 300.0), now_s=0.2, vehicle_time_s=11.5) is Outcome.NOT_MOVED
    assert c.request_orbit(moved, now_s=0.2, vehicle_time_s=11.5) is Outcome.SENT
    assert len(sink.msgs) == 2


def test_retries_then_give_up_and_negative_acks():
    sink = Sink()
    c, logs = _cmd(sink, ack_timeout_s=0.5, max_retries=2)
    assert c.set_mode(AUTO_MODE, now_s=0.0)
    assert not c.set_mode(AUTO_MODE, now_s=0.1)  # still waiting for the first
    assert c.poll(now_s=0.4) == [] and len(sink.msgs) == 1
    c.poll(now_s=0.5)
    c.poll(now_s=1.0)
    assert len(sink.msgs) == 3 and [m.confirmation for m in sink.msgs] == [0, 1, 2]
    gave_up = c.poll(now_s=1.5)
    assert len(gave_up) == 1 and gave_up[0].result is None and gave_up[0].attempts == 3
    assert len(sink.msgs) == 3 and not c.busy
    assert any("no COMMAND_ACK after 3 attempts" in s for s in logs)
    # DENIED is an answer: reported, not retried
    c.request_orbit(OrbitRequest(0.0, 0.0, 60.0, 200.0), now_s=2.0, vehicle_time_s=0.0)
    res = c.on_ack(_ack(mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_RESULT_DENIED), now_s=2.1)
    assert res.result_name == "DENIED" and c.active_orbit is None and not c.busy
    assert c.poll(now_s=10.0) == [] and len(sink.msgs) == 4
    # an ack for a command we never sent is not ours
    assert c.on_ack(_ack(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT), now_s=3.0) is None


def test_suspended_sends_nothing():
    sink = Sink()
    c, logs = _cmd(sink)
    c.request_orbit(OrbitRequest(0.0, 0.0, 60.0, 200.0), now_s=0.0, vehicle_time_s=0.0)
    c.suspend("link lost")
    assert not c.busy
    assert c.request_orbit(OrbitRequest(50.0, 0.0, 60.0, 200.0), now_s=1.0, vehicle_time_s=5.0) is Outcome.SUSPENDED
    assert not c.set_mode(AUTO_MODE, now_s=1.0)
    assert c.poll(now_s=10.0) == [] and len(sink.msgs) == 1
    # refusals are still decided (and logged) while suspended
    assert c.request_orbit(OrbitRequest(5000.0, 0.0, 60.0, 200.0), now_s=1.0, vehicle_time_s=6.0) is Outcome.OUTSIDE_FENCE
    c.resume("back")
    assert c.request_orbit(OrbitRequest(50.0, 0.0, 60.0, 200.0), now_s=2.0, vehicle_time_s=7.0) is Outcome.SENT


# ---- the companion's state machine over a fake link ------------------------------------

class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class FakeLink:
    """A connection whose ``mav`` encodes what the companion sends; tests decode it."""

    def __init__(self):
        self.buf = bytearray()
        self.mav = mavlink.MAVLink(self, srcSystem=1, srcComponent=191)
        self.vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.other = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
        self._dec = mavlink.MAVLink(None)
        self.address = "fake"

    def write(self, b):
        self.buf += b

    def sent(self):
        msgs = self._dec.parse_buffer(bytes(self.buf)) or []
        self.buf.clear()
        return [m for m in msgs if m.get_type() != "HEARTBEAT"]

    def from_vehicle(self, msg, mav=None):
        """The message as the companion would receive it (packed and parsed, so ids are set)."""
        dec = mavlink.MAVLink(None)
        return dec.parse_buffer(msg.pack(mav or self.vehicle))[0]


def _heartbeat(mode):
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, mavlink.MAV_STATE_ACTIVE, 3)


class Flight:
    """Feeds the companion a circling glider in a thermal at (200, 100) m, 10 Hz."""

    def __init__(self, **cfg):
        self.link, self.clock = FakeLink(), FakeClock()
        cfg.setdefault("engage", "cli")
        cfg.setdefault("home", HOME)
        cfg.setdefault("target_system", 1)
        self.c = LiveCompanion(self.link, LiveConfig(**cfg), clock=self.clock)
        self.c.link_ok = True
        self.c.target_system, self.c.target_component = 1, 1  # as connect() adopts it
        self.c.last_heartbeat_s = self.clock()
        self.c.mode = AUTO_MODE
        from thermaltrack.link.commander import OrbitCommander
        from thermaltrack.link.mavlink_companion import _SendOnly
        self.c.commander = OrbitCommander(_SendOnly(self.link), HOME, 1, 1, self.c.config.limits, self.c.config.commander,
                                          log=lambda s: self.c._event("command", s))
        self.c._set_home(HOME, "test")
        self.t_ms = 1000
        self.k = 0
        self.mode = AUTO_MODE  # what the vehicle's heartbeat says
        self.heartbeats = True

    def rx(self, msg, mav=None):
        self.c.handle(self.link.from_vehicle(msg, mav))

    def fix(self, n=1, dt_ms=100, height=400.0):
        for _ in range(n):
            if self.heartbeats and self.k % 10 == 0:
                self.rx(_heartbeat(self.mode))
            a = 2 * math.pi * self.k / 300.0
            e, nn = 200.0 + 60.0 * math.cos(a), 100.0 + 60.0 * math.sin(a)
            lat, lon, alt = enu_to_geodetic(e, nn, height, HOME)
            self.rx(mavlink.MAVLink_attitude_message(self.t_ms, 0.4, 0.0, a, 0, 0, 0))
            self.rx(mavlink.MAVLink_vfr_hud_message(15.0, 15.0, 0, 0, float(alt), 1.0))
            self.rx(mavlink.MAVLink_scaled_imu_message(self.t_ms, 0, 0, -1090, 0, 0, 0, 0, 0, 0, 0))
            self.rx(mavlink.MAVLink_global_position_int_message(
                self.t_ms, int(float(lat) * 1e7), int(float(lon) * 1e7), int(float(alt) * 1000), int(height * 1000),
                int(-15 * math.sin(a) * 100), int(15 * math.cos(a) * 100), -100, 0))
            self.t_ms += dt_ms
            self.k += 1
            self.clock.t += dt_ms / 1000.0
            self.c.check_link()

    def ack_all(self):
        for m in self.link.sent():
            if m.get_type() in ("COMMAND_INT", "COMMAND_LONG"):
                self.rx(_ack(m.command))

    def engage_in_guided(self):
        """Switch on from the command line; the vehicle acks the commands and reports GUIDED."""
        self.c.request_engage(True)
        self.fix(1)
        self.ack_all()
        self.mode = GUIDED_MODE
        self.rx(_heartbeat(GUIDED_MODE))


def test_cli_engage_then_disengage_restores_mode_and_mission_item():
    f = Flight()
    f.rx(mavlink.MAVLink_mission_current_message(3, 5, 2, 0))
    f.fix(20)
    f.c.request_engage(True)
    f.fix(1)
    sent = f.link.sent()
    assert [m.command for m in sent] == [mavlink.MAV_CMD_DO_REPOSITION] and f.c.engaged
    f.rx(_ack(mavlink.MAV_CMD_DO_REPOSITION))
    f.mode = GUIDED_MODE
    f.rx(_heartbeat(GUIDED_MODE))
    f.fix(30)
    f.ack_all()
    f.c.request_engage(False)
    f.fix(1)
    sent = f.link.sent()
    by_cmd = {m.command: m for m in sent}
    assert by_cmd[mavlink.MAV_CMD_DO_SET_MISSION_CURRENT].param1 == 3
    assert by_cmd[mavlink.MAV_CMD_DO_SET_MODE].param2 == AUTO_MODE
    assert not f.c.engaged


def test_pilot_mode_change_releases_without_restoring():
    f = Flight()
    f.fix(10)
    f.engage_in_guided()
    f.fix(5)
    f.ack_all()
    f.mode = 11
    f.rx(_heartbeat(11))  # the pilot switched to RTL
    assert not f.c.engaged
    f.fix(20)
    assert f.link.sent() == []  # no mode restore, no more orbits
    assert any("by someone else" in e.text for e in f.c.events_of("engage"))
    # only a fresh switch-on engages again
    f.c.request_engage(False)
    f.fix(1)
    f.c.request_engage(True)
    f.fix(1)
    assert [m.command for m in f.link.sent()] == [mavlink.MAV_CMD_DO_REPOSITION] and f.c.engaged


def test_link_loss_holds_then_recovers_on_the_fake_clock():
    f = Flight(heartbeat_timeout_s=3.0)
    f.fix(10)
    f.engage_in_guided()
    f.heartbeats = False
    f.clock.t += 2.9
    f.c.check_link()
    assert f.c.link_ok
    f.clock.t += 0.2
    f.c.check_link()
    assert not f.c.link_ok and "link lost" in f.c.holds
    f.fix(50)  # telemetry still trickles in; nothing may be sent
    assert f.link.sent() == []
    f.heartbeats = True
    f.rx(_heartbeat(GUIDED_MODE))
    assert f.c.link_ok and not f.c.holds
    sent = f.link.sent()  # the stream requests again
    assert all(m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL for m in sent)
    f.fix(15)
    assert any(m.command == mavlink.MAV_CMD_DO_REPOSITION for m in f.link.sent())


def test_gap_resets_the_filter_and_min_altitude_disengages():
    f = Flight(gap_reset_s=3.0, limits=SafetyLimits(fence_radius_m=1000.0, min_alt_m=300.0))
    f.fix(30)
    assert f.c.n_gap_resets == 0
    f.fix(1, dt_ms=5000)  # a 5 s gap (of telemetry and heartbeats)
    f.rx(_heartbeat(AUTO_MODE))
    f.fix(1)
    assert f.c.n_gap_resets == 1
    x = f.c.estimate
    assert math.hypot(x[2] - f.c.last_sample.east_m, x[3] - f.c.last_sample.north_m) < 5.0
    f.engage_in_guided()
    assert f.c.engaged
    f.fix(15, height=250.0)  # sank below the minimum altitude
    assert not f.c.engaged
    assert any("BELOW_MIN_ALT" in e.text for e in f.c.events_of("command"))
    assert all(m.command != mavlink.MAV_CMD_DO_REPOSITION for m in f.link.sent())


def test_foreign_and_malformed_packets_are_ignored():
    f = Flight()
    f.fix(5)
    n = f.c.n_fixes
    f.rx(_heartbeat(GUIDED_MODE), mav=f.link.other)
    f.rx(mavlink.MAVLink_global_position_int_message(9999, 1, 1, 0, 0, 0, 0, 0, 0), mav=f.link.other)
    assert f.c.mode == AUTO_MODE and f.c.n_fixes == n
    assert f.c.ignored["foreign system 42"] == 2
    dec = mavlink.MAVLink(None)
    dec.robust_parsing = True
    junk = dec.parse_buffer(bytes(np.random.default_rng(1).integers(0, 256, 300, dtype=np.uint8)))
    for m in junk or []:
        f.c.handle(m)
    assert f.c.ignored["malformed"] >= 1
    f.fix(5)
    assert f.c.n_fixes == n + 5


# ---- vehicle identity, home, engagement hysteresis, request retries (issue 12) ---------

class ScriptedVehicles:
    """A connection for ``connect()``: a spoofer (system 42) whose heartbeats come first and
    which never answers, and the vehicle (system 1), which acknowledges what is sent to it
    and then streams position fixes. One message per receive; the fake clock advances 20 ms."""

    def __init__(self, clock, vehicle_answers=True):
        self.link = FakeLink()
        self.mav = self.link.mav
        self.address = "scripted"
        self.clock = clock
        self.queue = [(_heartbeat(AUTO_MODE), self.link.other)] * 3
        self.vehicle_answers = vehicle_answers
        self.t_ms = 0
        self.to_vehicle = []

    def recv_match(self, blocking=False, timeout=None):
        self.clock.t += 0.02
        for m in self.link.sent():
            if m.get_type() == "COMMAND_LONG":
                self.to_vehicle.append(m)
                if m.target_system == 1 and self.vehicle_answers:
                    self.queue.append((_ack(m.command), self.link.vehicle))
        self.t_ms += 20
        if self.t_ms % 200 == 0:
            self.queue.append((_heartbeat(AUTO_MODE), self.link.vehicle))
            self.queue.append((_heartbeat(AUTO_MODE), self.link.other))
            if any(m.target_system == 1 for m in self.to_vehicle) and self.vehicle_answers:
                lat, lon, alt = enu_to_geodetic(0.0, 0.0, 300.0, HOME)
                self.queue.append((mavlink.MAVLink_global_position_int_message(
                    self.t_ms, int(float(lat) * 1e7), int(float(lon) * 1e7), int(float(alt) * 1000), 300000,
                    1500, 0, 0, 0), self.link.vehicle))
        if not self.queue:
            return None
        msg, mav = self.queue.pop(0)
        return self.link.from_vehicle(msg, mav)


def test_spoofed_heartbeats_first_do_not_capture_the_companion():
    clock = FakeClock()
    conn = ScriptedVehicles(clock)
    logs = []
    c = LiveCompanion(conn, LiveConfig(engage="cli", connect_timeout_s=10.0), clock=clock, log=logs.append)
    c.connect()
    assert c.target_system == 1
    assert any("another vehicle on the link" in s and "system 42" in s for s in logs), logs
    assert any("2 vehicles on the link: following system 1" in s for s in logs), logs
    # the spoofer was asked (it claims to be an autopilot) but never answered; nothing else went to it
    to_42 = [m for m in conn.to_vehicle if m.target_system == 42]
    assert to_42 and all(m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL for m in to_42)


def test_target_system_pins_and_a_silent_link_is_a_clear_error():
    clock = FakeClock()
    c = LiveCompanion(ScriptedVehicles(clock), LiveConfig(engage="cli", connect_timeout_s=2.0, target_system=42),
                      clock=clock)
    with pytest.raises(LinkError, match=r"no vehicle \(--target-system 42\) answered.*system 42/1.*no acknowledgement"):
        c.connect()
    clock = FakeClock()
    c = LiveCompanion(ScriptedVehicles(clock, vehicle_answers=False), LiveConfig(engage="cli", connect_timeout_s=2.0),
                      clock=clock)
    with pytest.raises(LinkError, match="no vehicle answered"):
        c.connect()


def test_home_is_asked_until_answered_and_no_orbit_before_it():
    f = Flight(home=None)
    f.c.home = None
    f.c.assembler = None
    f.c.home_source = None
    f.c.request_engage(True)
    for _ in range(5):  # 5 s: HOME_POSITION asked again and again (the vehicle never answers)
        f.fix(10)
        f.ack_all()
    sent = f.link.sent()
    assert f.c.n_home_requests >= 4 and f.c.n_fixes == 0 and f.c.n_fixes_before_home == 50
    assert all(m.command != mavlink.MAV_CMD_DO_REPOSITION for m in sent) and not f.c.engaged
    home_msg = mavlink.MAVLink_home_position_message(
        int(HOME.lat_deg * 1e7), int(HOME.lon_deg * 1e7), int(HOME.alt_m * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0)
    f.rx(home_msg)
    assert f.c.home_source == "HOME_POSITION"
    f.fix(5)
    assert f.c.engaged
    # a HOME_POSITION 100 m north later is an event: fence and origin move, the filter restarts
    moved = enu_to_geodetic(0.0, 100.0, 0.0, HOME)
    f.rx(mavlink.MAVLink_home_position_message(int(float(moved[0]) * 1e7), int(float(moved[1]) * 1e7),
                                               int(HOME.alt_m * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0))
    assert any("home changed by 100 m" in e.text for e in f.c.events_of("home"))
    assert abs(f.c.commander.home.lat_deg - float(moved[0])) <= 1e-7  # HOME_POSITION carries 1e-7 deg


def test_min_altitude_disengage_holds_off_and_keeps_the_prior_mode():
    lim = SafetyLimits(fence_radius_m=1000.0, min_alt_m=300.0)
    f = Flight(limits=lim, engage_holdoff_s=30.0, min_alt_hysteresis_m=20.0)
    f.fix(10, height=330.0)
    f.c.request_engage(True)
    f.fix(1, height=330.0)
    f.ack_all()
    f.mode = GUIDED_MODE
    f.fix(20, height=330.0)
    f.ack_all()
    assert f.c.engaged and f.c.n_engagements == 1
    # the height noise straddles the minimum (the thrash); the AUTO restore is slow to show
    heights = [298.0, 303.0, 297.0, 304.0] * 25
    for h in heights:
        f.fix(1, height=h)
        f.ack_all()
    assert f.c.n_engagements == 1 and not f.c.engaged
    assert sum("below the minimum altitude" in e.text for e in f.c.events_of("engage")) == 1
    # the restore is sent (and resent while the heartbeat still says GUIDED), never a new orbit
    assert f.c._restoring
    # after the hold-off (30 s) and back above min + 20 m, a new engagement gives back AUTO, not GUIDED
    f.fix(320, height=325.0)
    f.ack_all()
    assert f.c.n_engagements == 2
    assert f.c.engagement.prior_mode == AUTO_MODE


def test_stream_requests_are_acknowledged_one_by_one_and_retried():
    f = Flight(commander=CommanderConfig(ack_timeout_s=0.5, max_retries=1))
    f.link.sent()
    f.c._request_streams()
    f.heartbeats = True
    got = []
    for k in range(60):
        f.fix(1)
        for m in f.link.sent():
            if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                got.append(int(m.param1))
                if len(got) > 4:  # the first four never acknowledged (lost): resent until they are
                    f.rx(_ack(m.command))
    assert f.c.streams_acked == {"GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SCALED_IMU", "WIND",
                                 "MISSION_CURRENT", "RC_CHANNELS"}
    assert len(got) > 7 and f.c.n_stream_requests >= 7
    # the achieved rate: 10 Hz fixes give 10 Hz (1 / median interval of time_boot_ms)
    assert f.c.achieved_rate_hz == pytest.approx(10.0, rel=1e-6)


def test_rate_short_of_the_request_asks_again():
    f = Flight()
    f.c.streams_acked = {"GLOBAL_POSITION_INT"}
    f.fix(100, dt_ms=250)  # the vehicle's default 4 Hz: 25 s
    assert f.c.achieved_rate_hz == pytest.approx(4.0, rel=1e-6)
    assert f.c.n_rate_rerequests >= 1
    assert any("telemetry at 4.0 Hz, asked 10 Hz" in e.text for e in f.c.events_of("link"))
