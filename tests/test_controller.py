"""Soaring controller: orbit rule of Table 4.4, schedule, automatic switch with hysteresis, reasons."""
import numpy as np
import pytest

from thermaltrack.control.soaring import (
    EnergyRateSwitch,
    ManualSwitch,
    OrbitParams,
    Reason,
    ScheduleSwitch,
    SoaringController,
)
from thermaltrack.errors import ConfigurationError
from thermaltrack.presets import TABLE_4_4_GEDEON, TABLE_4_4_WHARINGTON


def test_orbit_radius_table_4_4():
    w = OrbitParams.from_preset(TABLE_4_4_WHARINGTON)
    g = OrbitParams.from_preset(TABLE_4_4_GEDEON)
    np.testing.assert_allclose(w.radius_m([30.0, 50.0, 120.0]), [50.0, 50.0, 120.0])  # R_hat, at least 50 m
    np.testing.assert_allclose(g.radius_m([80.0, 100.0, 250.0]), [50.0, 50.0, 125.0])  # R_hat / 2, at least 50 m


def test_controller_orbits_the_estimate():
    sw = ManualSwitch(batch=2)
    c = SoaringController(sw, OrbitParams.from_preset(TABLE_4_4_WHARINGTON))
    est = np.array([[2.0, 80.0, 10.0, 20.0], [2.0, 30.0, -5.0, 7.0]])
    d = c.decide(0.0, 1.0, est, np.zeros(2), np.full(2, 500.0))
    assert not d.soaring.any() and list(d.reason) == [Reason.MANUAL_OFF] * 2
    sw.set([True, False])
    d = c.decide(1.0, 1.0, est, np.zeros(2), np.full(2, 500.0))
    assert list(d.soaring) == [True, False]
    assert list(d.reason) == [Reason.MANUAL_ON, Reason.MANUAL_OFF]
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


def run_auto(sw, w_of_t, T=400.0, dt=1.0, h=500.0):
    rows = []
    for k in range(int(T / dt)):
        t = k * dt
        on, reason = sw(t, dt, np.array([w_of_t(t)]), np.array([h]))
        rows.append((t, bool(on[0]), int(reason[0])))
    return rows


def test_auto_switch_enters_on_trigger_with_first_order_lag():
    sw = EnergyRateSwitch(on_threshold_mps=1.5, off_threshold_mps=1.0, trigger_tau_s=3.0, min_off_s=0.0)
    rows = run_auto(sw, lambda t: 0.0 if t < 50 else 3.0, T=80.0)
    t_on = next(t for t, on, r in rows if on)
    # a step of 3 m/s through exp(-dt/tau) reaches 1.5 m/s after tau ln 2 = 2.08 s: third sample (t = 52)
    assert t_on == 52.0
    assert [r for t, on, r in rows if t == t_on][0] == Reason.THERMAL_FOUND
    assert all(r == Reason.CRUISE for t, on, r in rows if t < 50)


def test_auto_switch_leaves_weak_thermal_after_min_on_and_stays_off():
    sw = EnergyRateSwitch(on_threshold_mps=1.5, off_threshold_mps=1.0, trigger_tau_s=3.0, climb_tau_s=30.0,
                          min_on_s=90.0, min_off_s=45.0)
    # strong thermal from t = 10 to 40, weak (0.5 m/s) afterwards, strong again at 150..400
    w = lambda t: 3.0 if 10 <= t < 40 else (0.5 if t < 150 else 3.0)  # noqa: E731
    rows = run_auto(sw, w, T=400.0)
    t_on = next(t for t, on, r in rows if on)
    t_off = next(t for t, on, r in rows if t > t_on and not on)
    assert t_off - t_on >= 90.0  # min_on_s, although the air went weak at t = 40
    assert [r for t, on, r in rows if t == t_off][0] == Reason.THERMAL_WEAK
    t_on2 = next(t for t, on, r in rows if t > t_off and on)
    assert t_on2 - t_off >= 45.0  # min_off_s
    assert t_on2 >= 150.0


def test_auto_switch_hysteresis():
    # 1.2 m/s lies between the thresholds: never enters from cruise ...
    sw = EnergyRateSwitch(on_threshold_mps=1.5, off_threshold_mps=1.0, min_off_s=0.0, min_on_s=0.0)
    assert not any(on for _, on, _ in run_auto(sw, lambda t: 1.2, T=300.0))
    # ... and, once in, never leaves
    sw = EnergyRateSwitch(on_threshold_mps=1.5, off_threshold_mps=1.0, min_off_s=0.0, min_on_s=0.0)
    rows = run_auto(sw, lambda t: 3.0 if t < 20 else 1.2, T=300.0)
    first = next(i for i, (_, on, _) in enumerate(rows) if on)
    assert all(on for _, on, _ in rows[first:])


def test_auto_switch_ceiling():
    sw = EnergyRateSwitch(min_off_s=0.0, max_height_m=1000.0)
    rows = run_auto(sw, lambda t: 3.0, T=20.0, h=999.0)
    assert rows[-1][1]
    on, reason = sw(21.0, 1.0, np.array([3.0]), np.array([1000.0]))
    assert not on[0] and reason[0] == Reason.ALT_TOO_HIGH


def test_auto_switch_batch_members_independent():
    sw = EnergyRateSwitch(min_off_s=0.0)
    for k in range(10):
        on, _ = sw(float(k), 1.0, np.array([3.0, 0.0]), np.array([500.0, 500.0]))
    assert list(on) == [True, False]


def test_bad_switch_configuration():
    with pytest.raises(ConfigurationError, match="hysteresis"):
        EnergyRateSwitch(on_threshold_mps=1.0, off_threshold_mps=1.0)
    with pytest.raises(ConfigurationError):
        EnergyRateSwitch(trigger_tau_s=0.0)
    with pytest.raises(ConfigurationError):
        OrbitParams(min_orbit_radius_m=0.0)
