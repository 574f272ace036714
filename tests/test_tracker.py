"""ThermalTracker: the pipeline equals its parts composed by hand; gaps restart it; the rule restarts the filter."""
import math

import numpy as np
import pytest

from thermaltrack.control.soaring import AutoSoaringParams, OrbitParams, Phase, Reason, ManualSwitch, SoaringController
from thermaltrack.control.tracker import ThermalTracker
from thermaltrack.errors import ConfigurationError
from thermaltrack.estimation.thermal_ukf import ThermalUKF
from thermaltrack.models.filter_models import wharington
from thermaltrack.presets import TABLE_4_4_WHARINGTON
from thermaltrack.sensing.energy_rate import EnergyRate
from thermaltrack.telemetry import TelemetrySample

G = 9.80665


def circling(n, dt=1.0, centre=(60.0, 20.0), strength=2.5, radius=80.0, t0=0.0, rng=None):
    """Level 50 m circles at 11 m/s about the origin in a Wharington thermal; the climb is what the air gives."""
    from thermaltrack.sensing.polar import SBXC_POLAR

    V, r = 11.0, 50.0
    bank = math.atan(V * V / (G * r))
    out = []
    for k in range(n):
        t = t0 + k * dt
        a = V * t / r
        e, nn = r * math.sin(a), r * math.cos(a)
        w = float(wharington(e - centre[0], nn - centre[1], strength, radius))
        if rng is not None:
            w += rng.normal(0.0, 0.1)
        climb = w - float(SBXC_POLAR.sink_mps(V, bank))
        course = a + math.pi / 2
        out.append(TelemetrySample(
            time_s=t, lat_deg=math.nan, lon_deg=math.nan, alt_m=math.nan, east_m=e, north_m=nn, up_m=500.0,
            vel_ned_mps=(V * math.cos(course), V * math.sin(course), -climb), airspeed_mps=V,
            euler_rad=(bank, 0.0, course), accel_body_mps2=(0.0, 0.0, -G / math.cos(bank))))
    return out


def test_pipeline_equals_its_parts():
    samples = circling(120, rng=np.random.default_rng(3))
    tr = ThermalTracker(TABLE_4_4_WHARINGTON, "wharington", switch="manual", nominal_dt_s=1.0)
    er = EnergyRate()
    ukf = ThermalUKF(TABLE_4_4_WHARINGTON, "wharington", batch=1)
    sw = ManualSwitch(1)
    ctl = SoaringController(sw, OrbitParams.from_preset(TABLE_4_4_WHARINGTON))
    tr.set_switch(True)
    sw.set(True)
    for k, s in enumerate(samples):
        step = tr.update(s)
        w = er.update(s).w_hat_mps
        if k == 0:
            ukf.reset(s.east_m, s.north_m)
        info = ukf.step(s.east_m, s.north_m, w, 1.0)
        d = ctl.decide(s.time_s, 1.0, info.state, [w], [s.up_m])
        assert step.w_hat_mps[0] == w
        np.testing.assert_array_equal(step.estimate, np.atleast_2d(info.state))
        np.testing.assert_array_equal(step.covariance[0], info.covariance.reshape(4, 4))
        assert (step.centre_east_m[0], step.radius_m[0], step.reason[0]) == (d.centre_east_m[0], d.radius_m[0], d.reason[0])
    # and the filter found the thermal from the circles (the centre to within a few metres)
    x = step.estimate[0]
    assert math.hypot(x[2] - 60.0, x[3] - 20.0) < 10.0


def test_gap_restarts_filter_and_energy_rate():
    tr = ThermalTracker(TABLE_4_4_WHARINGTON, nominal_dt_s=0.1, gap_reset_s=3.0)
    a = circling(40)
    b = circling(10, t0=50.0)  # 11 s gap
    for s in a:
        step = tr.update(s)
    assert not step.fresh_start[0]
    step = tr.update(b[0])
    assert step.fresh_start[0] and step.dt_s[0] == pytest.approx(0.1)
    x = step.estimate[0]
    assert math.hypot(x[2] - b[0].east_m, x[3] - b[0].north_m) < 5.0  # restarted at the aircraft
    # time going backwards (a reboot) restarts too
    assert tr.update(a[0]).fresh_start[0]


def test_auto_rule_restarts_the_filter_at_the_aircraft_and_centres():
    tr = ThermalTracker(TABLE_4_4_WHARINGTON, switch="auto", auto=AutoSoaringParams(restart_ahead_m=0.0))
    steps = [tr.update(s) for s in circling(200, rng=np.random.default_rng(5))]
    k = next(i for i, s in enumerate(steps) if s.restarted[0])
    s0 = circling(200)[k]
    st = steps[k]
    assert st.reason[0] == Reason.THERMAL_FOUND and st.phase[0] == Phase.CENTRING
    assert st.estimate[0][2:] == pytest.approx([s0.east_m, s0.north_m])  # the filter starts at the aircraft
    assert (st.centre_east_m[0], st.centre_north_m[0]) == pytest.approx((s0.east_m, s0.north_m))
    later = [s for s in steps[k:] if s.phase[0] == Phase.THERMALLING]
    assert later, "never left centring"
    x = later[-1].estimate[0]
    assert math.hypot(x[2] - 60.0, x[3] - 20.0) < 20.0  # the thesis's "within 20 m" (repeated exact circles)
    assert later[-1].radius_m[0] <= 60.0  # capped (AutoSoaringParams.max_orbit_radius_m)


def test_bad_use():
    with pytest.raises(ConfigurationError):
        ThermalTracker(switch="sometimes")
    with pytest.raises(ConfigurationError):
        ThermalTracker(switch="auto").set_switch(True)
    with pytest.raises(ValueError, match="2 samples for 1"):
        ThermalTracker().update(circling(2))
    tr = ThermalTracker()
    bad = TelemetrySample(time_s=0.0, lat_deg=math.nan, lon_deg=math.nan, alt_m=math.nan, east_m=0.0, north_m=0.0,
                          up_m=500.0, vel_ned_mps=(10.0, 0.0, 0.0))  # no airspeed: the sensor cannot use it
    st = tr.update(bad)
    assert math.isnan(st.w_hat_mps[0]) and sum(tr.unusable.values()) == 1
