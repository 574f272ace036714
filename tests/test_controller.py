"""Soaring controller: orbit rule of Table 4.4, switches, the automatic rule (phases, restart, exits), reasons."""
import math

import numpy as np
import pytest

from thermaltrack.control.soaring import (
    AutoSoaring,
    AutoSoaringParams,
    ManualSwitch,
    OrbitParams,
    Phase,
    Reason,
    ScheduleSwitch,
    SoaringController,
)
from thermaltrack.errors import ConfigurationError

from thermaltrack.sensing.polar import SBXC_POLAR


def test_orbit_radius_table_4_4():
    # Table 4.4's orbit rule is the controller's, by filter model (issue 17: it was the filter preset's)
    w = OrbitParams.for_model("wharington")
    g = OrbitParams.for_model("gedeon")
    np.testing.assert_allclose(w.radius_m([30.0, 50.0, 120.0]), [50.0, 50.0, 120.0])  # R_hat, at least 50 m
    np.testing.assert_allclose(g.radius_m([80.0, 100.0, 250.0]), [50.0, 50.0, 125.0])  # R_hat / 2, at least 50 m
    capped = OrbitParams.for_model("wharington", max_orbit_radius_m=60.0)
    np.testing.assert_allclose(capped.radius_m([30.0, 55.0, 120.0]), [50.0, 55.0, 60.0])
    assert OrbitParams.for_model("wharington", max_orbit_radius_m=10.0).max_orbit_radius_m == 50.0
    with pytest.raises(ConfigurationError, match="no orbit rule for filter model 'allen'"):
        OrbitParams.for_model("allen")


def test_controller_orbits_the_estimate():
    sw = ManualSwitch(batch=2)
    c = SoaringController(sw, OrbitParams.for_model("wharington"))
    est = np.array([[2.0, 80.0, 10.0, 20.0], [2.0, 30.0, -5.0, 7.0]])
    d = c.decide(0.0, 1.0, est, np.zeros(2), np.full(2, 500.0))
    assert not d.soaring.any() and list(d.reason) == [Reason.MANUAL_OFF] * 2
    sw.set([True, False])
    d = c.decide(1.0, 1.0, est, np.zeros(2), np.full(2, 500.0))
    assert list(d.soaring) == [True, False]
    assert list(d.reason) == [Reason.MANUAL_ON, Reason.MANUAL_OFF]
    assert list(d.phase) == [Phase.THERMALLING, Phase.CRUISE] and not d.restart.any()
    np.testing.assert_allclose(d.centre_east_m, [10.0, -5.0])
    np.testing.assert_allclose(d.centre_north_m, [20.0, 7.0])
    np.testing.assert_allclose(d.radius_m, [80.0, 50.0])


def test_no_estimate_means_no_orbit():
    sw = ManualSwitch(batch=1)
    sw.set(True)
    c = SoaringController(sw)
    d = c.decide(0.0, 1.0, np.full((1, 4), np.nan), np.zeros(1), np.full(1, 500.0))
    assert not d.soaring[0] and d.reason[0] == Reason.NO_ESTIMATE


def test_schedule_switch():
    s = ScheduleSwitch(((10.0, 20.0), (30.0, 40.0)))
    c = SoaringController(s)
    est = np.array([[2.0, 80.0, 0.0, 0.0]])
    got = [bool(c.decide(t, 1.0, est, np.zeros(1), np.full(1, 500.0)).soaring[0]) for t in (5, 10, 19.9, 20, 35, 45)]
    assert got == [False, True, True, False, True, False]
    assert c.decide(15.0, 1.0, est, np.zeros(1), np.ones(1)).reason[0] == Reason.SCHEDULE_ON
    with pytest.raises(ConfigurationError):
        ScheduleSwitch(((10.0, 5.0),))
    with pytest.raises(ConfigurationError):
        ScheduleSwitch(((10.0, 30.0), (20.0, 40.0)))


# ---- the automatic rule ------------------------------------------------------------------

P_WIDE = np.diag([1.0, 100.0, 1000.0, 1000.0])  # the preset's P0: sigma 31.6 m, not confident
P_TIGHT = np.diag([0.1, 10.0, 4.0, 4.0])  # sigma 2 m: confident


class Air:
    """Drives an AutoSoaring controller with a w_hat(t), a height(t) and a fixed estimate."""

    def __init__(self, params=AutoSoaringParams(), est=(2.0, 80.0, 30.0, 40.0), cov=P_WIDE):
        self.c = SoaringController(AutoSoaring(params, SBXC_POLAR), OrbitParams.for_model("wharington", 60.0))
        self.est, self.cov = np.array([est]), cov[None]

    def run(self, w_of_t, h_of_t=lambda t: 500.0, t0=0.0, T=400.0, dt=1.0):
        rows = []
        for k in range(int(T / dt)):
            t = t0 + k * dt
            d = self.c.decide(t, dt, self.est, np.array([w_of_t(t)]), np.array([h_of_t(t)]), covariance=self.cov,
                              east_m=np.array([100.0]), north_m=np.array([-50.0]), course_rad=np.array([math.pi / 2]))
            rows.append((t, d))
        return rows


def test_expected_thermalling_sink_is_the_polar_in_the_centring_turn():
    a = AutoSoaringParams(thermalling_airspeed_mps=11.0, centring_radius_m=50.0)
    bank = math.atan(11.0 ** 2 / (9.80665 * 50.0))  # 13.9 deg
    assert a.expected_sink_mps(SBXC_POLAR) == pytest.approx(float(SBXC_POLAR.sink_mps(11.0, bank)), rel=1e-12)
    assert 0.4 < a.expected_sink_mps(SBXC_POLAR) < 0.6  # the SBXC near its minimum-sink speed


def test_trigger_on_expected_climb_with_first_order_lag_and_restart_at_the_aircraft():
    p = AutoSoaringParams(trigger_climb_mps=0.7, trigger_tau_s=3.0, restart_ahead_m=20.0)
    air = Air(p)
    rows = air.run(lambda t: 0.0 if t < 50 else 3.0, T=80.0)
    on = [t for t, d in rows if d.soaring[0]]
    # a 3 m/s step through a = 1 - exp(-1/3) per sample: engage at the first k with
    # 3 (1 - (1 - a)^k) - s_th >= 0.7
    s_th = p.expected_sink_mps(SBXC_POLAR)
    k = next(k for k in range(1, 20) if 3.0 * (1 - math.exp(-k / 3.0)) - s_th >= 0.7)
    assert on[0] == 50.0 + (k - 1)
    first = dict(rows)[on[0]]
    assert first.reason[0] == Reason.THERMAL_FOUND and first.restart[0] and first.phase[0] == Phase.CENTRING
    # restart 20 m ahead along the ground course (east): the centring orbit's centre, at its radius
    assert (first.restart_east_m[0], first.restart_north_m[0]) == pytest.approx((120.0, -50.0))
    assert (first.centre_east_m[0], first.centre_north_m[0], first.radius_m[0]) == pytest.approx((120.0, -50.0, 50.0))
    assert all(d.reason[0] == Reason.CRUISE for t, d in rows if t < 50)
    assert sum(bool(d.restart[0]) for _, d in rows) == 1


def test_centring_until_confident_then_orbit_the_estimate():
    air = Air(AutoSoaringParams(confident_sigma_m=10.0, max_centring_s=1000.0), est=(2.0, 80.0, 110.0, -40.0))
    rows = air.run(lambda t: 3.0, T=30.0)
    # wide covariance and the estimate within the centring radius of the restart point: keep centring
    assert [d.reason[0] for _, d in rows[1:]] == [Reason.CENTRING] * (len(rows) - 1)
    air.cov = P_TIGHT[None]
    d = air.run(lambda t: 3.0, t0=30.0, T=2.0)[-1][1]
    assert d.phase[0] == Phase.THERMALLING and d.reason[0] == Reason.THERMALLING
    # orbit the estimate at R_hat = 80 m capped at 60 m
    assert (d.centre_east_m[0], d.centre_north_m[0], d.radius_m[0]) == pytest.approx((110.0, -40.0, 60.0))


def test_centring_ends_when_the_estimate_moves_off_or_on_time():
    # estimate 100 m from the restart point (> centring radius): the lift is elsewhere, go there
    air = Air(AutoSoaringParams(max_centring_s=1000.0), est=(2.0, 80.0, 200.0, -50.0))
    rows = air.run(lambda t: 3.0, T=5.0)
    assert rows[0][1].phase[0] == Phase.CENTRING and rows[1][1].phase[0] == Phase.THERMALLING
    air = Air(AutoSoaringParams(max_centring_s=20.0), est=(2.0, 80.0, 110.0, -40.0))
    rows = air.run(lambda t: 3.0, T=40.0)
    t_th = next(t for t, d in rows if d.phase[0] == Phase.THERMALLING)
    assert t_th == pytest.approx(20.0, abs=1.0)


def test_weak_thermal_left_after_min_thermal_and_weak_for_then_min_cruise():
    p = AutoSoaringParams(exit_climb_mps=0.2, climb_tau_s=30.0, weak_for_s=20.0, min_thermal_s=60.0, min_cruise_s=30.0)
    air = Air(p, cov=P_TIGHT)
    s_th = p.expected_sink_mps(SBXC_POLAR)
    # strong 10..40 s, then air that gives an expected climb of only 0.1 m/s, strong again from 200 s
    w = lambda t: 3.0 if 10 <= t < 40 else (s_th + 0.1 if t < 200 else 3.0)  # noqa: E731
    rows = air.run(w, T=400.0)
    t_on = next(t for t, d in rows if d.soaring[0])
    t_off = next(t for t, d in rows if t > t_on and not d.soaring[0])
    assert t_off - t_on >= 60.0  # min_thermal_s, although the air went weak at t = 40
    assert dict(rows)[t_off].reason[0] == Reason.THERMAL_WEAK
    # w_climb (tau 30 s) starts from w_trigger on entry, rises towards 3 until t = 39, then
    # must fall to below s_th + 0.2 (deviation from s_th + 0.1 under 0.1) and stay there 20 s
    w_entry = 3.0 - (3.0 - (s_th + 0.1)) * math.exp(-(t_on - 10.0 + 1.0) / 3.0)  # w_trigger from s_th + 0.1
    d0 = 3.0 - (3.0 - w_entry) * math.exp(-(39.0 - t_on) / 30.0) - (s_th + 0.1)
    t_weak = 40.0 + math.ceil(30.0 * math.log(d0 / 0.1)) - 1.0
    assert t_off == pytest.approx(max(t_on + 60.0, t_weak + 19.0), abs=1.0)
    t_on2 = next(t for t, d in rows if t > t_off and d.soaring[0])
    assert t_on2 - t_off >= 30.0 and t_on2 >= 200.0


def test_hysteresis_between_trigger_and_exit():
    p = AutoSoaringParams(trigger_climb_mps=0.7, exit_climb_mps=0.2, min_thermal_s=0.0, weak_for_s=0.0, min_cruise_s=0.0)
    s_th = p.expected_sink_mps(SBXC_POLAR)
    mid = s_th + 0.45  # expected climb between exit and trigger
    assert not any(d.soaring[0] for _, d in Air(p).run(lambda t: mid, T=300.0))
    rows = Air(p, cov=P_TIGHT).run(lambda t: 3.0 if t < 20 else mid, T=300.0)
    first = next(i for i, (_, d) in enumerate(rows) if d.soaring[0])
    assert all(d.soaring[0] for _, d in rows[first:])


def test_alt_lost_and_ceiling():
    # soaring but sinking below the entry height: ALT_LOST after min_thermal_s
    air = Air(AutoSoaringParams(min_thermal_s=60.0), cov=P_TIGHT)
    rows = air.run(lambda t: 3.0, h_of_t=lambda t: 500.0 - 0.5 * t, T=100.0)
    t_on = next(t for t, d in rows if d.soaring[0])
    t_off = next(t for t, d in rows if t > t_on and not d.soaring[0])
    assert dict(rows)[t_off].reason[0] == Reason.ALT_LOST and t_off - t_on == pytest.approx(60.0, abs=1.0)
    # the ceiling ends soaring at once, and no thermal is entered above it
    air = Air(AutoSoaringParams(max_height_m=1000.0), cov=P_TIGHT)
    rows = air.run(lambda t: 3.0, h_of_t=lambda t: 990.0 + t, T=20.0)
    reasons = [d.reason[0] for _, d in rows]
    assert Reason.THERMAL_FOUND in reasons and reasons[-1] == Reason.CRUISE
    assert Reason.ALT_TOO_HIGH in reasons
    assert all(not d.soaring[0] for t, d in rows if 990.0 + t >= 1000.0)


def test_batch_members_independent():
    c = SoaringController(AutoSoaring(AutoSoaringParams(), batch=2))
    est = np.tile([2.0, 80.0, 0.0, 0.0], (2, 1))
    for k in range(10):
        d = c.decide(float(k), 1.0, est, np.array([3.0, 0.0]), np.full(2, 500.0), covariance=np.tile(P_WIDE, (2, 1, 1)),
                     east_m=np.zeros(2), north_m=np.zeros(2), course_rad=np.zeros(2))
    assert list(d.soaring) == [True, False]


@pytest.mark.parametrize("cls, changes, match", [
    (AutoSoaringParams, {"trigger_climb_mps": 0.5, "exit_climb_mps": 0.5}, "hysteresis"),
    (AutoSoaringParams, {"trigger_tau_s": 0.0}, "trigger_tau_s"),
    (AutoSoaringParams, {"centring_radius_m": 0.0}, "centring_radius_m"),
    (OrbitParams, {"min_orbit_radius_m": 0.0}, "min_orbit_radius_m"),
    (OrbitParams, {"min_orbit_radius_m": 50.0, "max_orbit_radius_m": 40.0}, "max_orbit_radius_m"),
], ids=["hysteresis", "tau", "centring-radius", "min-radius", "max-below-min"])
def test_bad_configuration(cls, changes, match):
    """Each bad value is refused with a one-line error naming it."""
    with pytest.raises(ConfigurationError, match=match):
        cls(**changes)


# ---- the area: the drift would carry the orbit out ------------------------------------------

def test_drift_out_of_area_stops_a_manual_orbit():
    from thermaltrack.control.soaring import AreaParams

    area = AreaParams(0.0, 0.0, radius_m=1000.0, lookahead_s=60.0)
    sw = ManualSwitch(batch=3)
    sw.set(True)
    c = SoaringController(sw, OrbitParams.for_model("wharington"), area=area)
    est = np.array([[2.0, 60.0, 900.0, 0.0]] * 3)
    # orbit radius 60 m about (900, 0); in 60 s a 4 m/s wind moves it to 1140 m: 1200 > 1000 m, out;
    # a 0.5 m/s wind to 930 m: 990 m, in; the same wind blowing back towards the centre: in
    d = c.decide(0.0, 1.0, est, np.zeros(3), np.full(3, 500.0), wind_east_mps=np.array([4.0, 0.5, -4.0]),
                 wind_north_mps=np.zeros(3))
    assert list(d.soaring) == [False, True, True]
    assert list(d.reason) == [Reason.DRIFT_OUT_OF_AREA, Reason.MANUAL_ON, Reason.MANUAL_ON]
    # without an area (or with no wind given) nothing changes
    d0 = SoaringController(sw, OrbitParams.for_model("wharington")).decide(
        0.0, 1.0, est, np.zeros(3), np.full(3, 500.0), wind_east_mps=np.full(3, 4.0), wind_north_mps=np.zeros(3))
    assert d0.soaring.all()
    with pytest.raises(ConfigurationError):
        AreaParams(radius_m=0.0)


def test_drift_out_of_area_ends_automatic_thermalling_and_blocks_entry():
    from thermaltrack.control.soaring import AreaParams

    area = AreaParams(0.0, 0.0, radius_m=500.0, lookahead_s=30.0)
    c = SoaringController(AutoSoaring(AutoSoaringParams(min_cruise_s=0.0), SBXC_POLAR),
                          OrbitParams.for_model("wharington", 60.0), area=area)
    est = np.array([[2.0, 80.0, 300.0, 0.0]])
    rows = []
    for k in range(120):
        t = float(k)
        est[0, 2] = 300.0 + 3.0 * t          # the estimate drifts east with a 3 m/s wind
        d = c.decide(t, 1.0, est, np.array([3.0]), np.array([500.0]), covariance=P_TIGHT[None],
                     east_m=est[:, 2] + 60.0, north_m=np.zeros(1), course_rad=np.zeros(1),
                     wind_east_mps=np.array([3.0]), wind_north_mps=np.zeros(1))
        rows.append((t, d))
    reasons = [int(d.reason[0]) for _, d in rows]
    assert Reason.THERMALLING in reasons                     # it engaged while the drift kept it inside
    t_out = next(t for t, d in rows if d.reason[0] == Reason.DRIFT_OUT_OF_AREA)
    # out once 300 + 3 t + 3 * 30 + 60 > 500: t > 16.7 s
    assert t_out == 17.0
    after = [d for t, d in rows if t > t_out]
    assert not any(d.soaring[0] for d in after) and all(d.phase[0] == Phase.CRUISE for d in after)
