"""One low-pass (issue 17): thermaltrack.sensing.lowpass, used by the energy-rate sensor, the
automatic rule's copies of w_hat and the recorded flights' netto; the same numbers in all three."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thermaltrack.sensing.lowpass import lowpass_gain, lowpass_series, lowpass_step


def _series_by_steps(t, x, tau, form="exact"):
    y, t_y, out = math.nan, math.nan, np.full(len(x), np.nan)
    for k in range(len(x)):
        if math.isfinite(x[k]):
            y = lowpass_step(y, float(x[k]), float(t[k] - t_y), tau, form)
            t_y = float(t[k])
            out[k] = y
    return out


@pytest.mark.parametrize("dt_s", [0.05, 0.1, 1.0, 4.0])
def test_exact_step_response_at_any_rate(dt_s):
    # tau dy/dt = x - y, unit step: y(t) = 1 - exp(-t / tau) at every sample, whatever dt (ZOH is exact for a step)
    tau = 3.0
    t = np.arange(0.0, 30.0 + dt_s / 2, dt_s)
    x = np.ones_like(t)
    y = 0.0
    for k in range(1, t.size):
        y = lowpass_step(y, 1.0, dt_s, tau)
        assert y == pytest.approx(1.0 - math.exp(-t[k] / tau), rel=0, abs=1e-12)
    assert lowpass_series(t, np.r_[0.0, x[1:]], tau)[-1] == pytest.approx(1.0 - math.exp(-t[-1] / tau), abs=1e-12)


def test_thesis_form_is_appendix_a1():
    # Appendix A.1: w_hat = last + (w_hat - last) dt, tau = 1 s: ten 0.1 s steps of a unit step give 1 - 0.9^10
    y = 0.0
    for _ in range(10):
        y = lowpass_step(y, 1.0, 0.1, 1.0, "thesis")
    assert y == pytest.approx(1.0 - 0.9**10, abs=1e-15)
    assert lowpass_gain(2.0, 1.0, "thesis") == 1.0  # a step longer than tau takes the input
    assert lowpass_gain(np.array([0.5, 2.0]), 1.0, "thesis").tolist() == [0.5, 1.0]


def test_gain_keeps_its_digits_for_short_steps():
    # -expm1 rather than 1 - exp: at dt/tau = 1e-9 the naive form has lost half its digits
    g = lowpass_gain(1e-9, 1.0)
    assert g == pytest.approx(1e-9 - 0.5e-18, rel=1e-15)
    assert abs((1.0 - math.exp(-1e-9)) / 1e-9 - 1.0) > 1e-9  # the form it replaced, for the record
    assert lowpass_gain(np.array([1e-9]), 1.0)[0] == g


def test_missing_input_holds_and_first_sample_starts():
    assert lowpass_step(2.0, math.nan, 1.0, 3.0) == 2.0
    assert lowpass_step(math.nan, 5.0, math.nan, 3.0) == 5.0
    y = lowpass_step(np.array([np.nan, 1.0, 1.0]), np.array([4.0, np.nan, 3.0]), 1.0, 2.0)
    assert y[0] == 4.0 and y[1] == 1.0 and y[2] == pytest.approx(1.0 + 2.0 * (1.0 - math.exp(-0.5)), abs=1e-15)


@pytest.mark.parametrize("seed", range(3))
def test_series_equals_the_steps(seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.choice([0.1, 1.0, 4.0, 900.0], 5000, p=[0.3, 0.4, 0.299, 0.001]))
    x = rng.normal(0.5, 2.0, t.size)
    x[rng.random(t.size) < 0.05] = np.nan
    ref = _series_by_steps(t, x, 3.0)
    got = lowpass_series(t, x, 3.0)
    assert np.array_equal(np.isnan(ref), np.isnan(got))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)  # closed form vs recursion: a few ulps of |x| ~ 2


def test_energy_rate_keeps_its_numbers():
    # the sensor's step before issue 17 was y + (-math.expm1(-dt / tau)) (x - y): the same bits now
    rng = np.random.default_rng(9)
    y = 0.3
    for dt, x in zip(rng.uniform(0.01, 2.0, 500), rng.normal(0.0, 2.0, 500)):
        dt, x = float(dt), float(x)
        assert lowpass_step(y, x, dt, 1.0) == y + (-math.expm1(-dt / 1.0)) * (x - y)
        assert lowpass_step(y, x, dt, 1.0, "thesis") == y + min(dt / 1.0, 1.0) * (x - y)
        y = lowpass_step(y, x, dt, 1.0)


def test_energy_rate_sensor_uses_it():
    from thermaltrack import ENERGY_RATE_THESIS, EnergyRate, Telemetry

    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.05, 0.3, 400))
    n = t.size
    up = 500.0 + np.cumsum(rng.normal(0.0, 0.2, n))
    v = np.column_stack([np.zeros(n), np.full(n, 15.0), -np.gradient(up, t)])
    tel = Telemetry.from_enu(time_s=t, east_m=15.0 * t, north_m=np.zeros(n), up_m=up, home=(35.77, -78.67, 100.0),
                             vel_ned_mps=v, airspeed_mps=np.full(n, 15.0), euler_rad=np.zeros((n, 3)),
                             accel_body_mps2=np.tile([0.0, 0.0, -9.80665], (n, 1)), source="lp")
    for cfg, form in ((None, "exact"), (ENERGY_RATE_THESIS, "thesis")):
        sensor = EnergyRate() if cfg is None else EnergyRate(cfg)
        res = sensor.compute(tel)
        tau = sensor.config.time_constant_s
        ref = _series_by_steps(t, res.w_hat_raw_mps, tau, form)
        np.testing.assert_array_equal(res.w_hat_mps, ref)  # the same function, the same bits
        if form == "exact":  # the recorded flights' closed form gives the same numbers
            np.testing.assert_allclose(lowpass_series(t, res.w_hat_raw_mps, tau), res.w_hat_mps, rtol=0, atol=1e-12)


def test_automatic_rule_and_flight_netto_use_it():
    from thermaltrack.control.soaring import AutoSoaring, AutoSoaringParams, OrbitParams, SoaringController
    from thermaltrack.flightlog import igc_energy

    assert igc_energy.first_order_lowpass is lowpass_series
    params = AutoSoaringParams()
    rule = AutoSoaring(params)
    ctl = SoaringController(rule, OrbitParams.for_model("wharington"))
    rng = np.random.default_rng(2)
    w = rng.normal(0.0, 0.3, 200)  # weak air: the rule stays in cruise (entering restarts w_climb)
    w[[5, 6, 50]] = np.nan
    dts = rng.uniform(0.1, 1.5, w.size)
    y_trig = y_climb = np.full(1, np.nan)
    t = 0.0
    for k in range(w.size):
        t += dts[k]
        ctl.decide(t, dts[k], np.array([[2.0, 80.0, 0.0, 0.0]]), np.array([w[k]]), np.array([500.0]),
                   east_m=np.array([0.0]), north_m=np.array([0.0]), course_rad=np.array([0.0]))
        dt = np.array([dts[k]])  # the rule steps [M] arrays
        y_trig = lowpass_step(y_trig, np.array([w[k]]), dt, params.trigger_tau_s)
        y_climb = lowpass_step(y_climb, np.array([w[k]]), dt, params.climb_tau_s)
        assert rule.w_trigger[0] == y_trig[0] and rule.w_climb[0] == y_climb[0], k  # the same bits
    assert rule.phase[0] == 0


@pytest.mark.parametrize("tau_s", [0.5, 3.0])
def test_series_after_a_gap_of_thousands_of_time_constants(tau_s):
    """A logger's gap far longer than the series' 200-tau blocks (here up to 2,000 s, 4,000 tau):
    the low-pass starts again from the new samples, as the step recursion does, on both
    backends (before: e^-A overflowed past ~709 tau and every value after the gap was NaN)."""
    import warnings

    from thermaltrack.flightlog import front_kernels as fk
    from thermaltrack.flightlog.igc_energy import _lowpass_compiled

    t = np.concatenate([np.arange(0.0, 20.0), 1020.0 + np.arange(0.0, 20.0), 3020.0 + np.arange(0.0, 10.0)])
    x = np.concatenate([np.full(20, 1.0), np.full(20, 5.0), np.full(10, -2.0)]) + 0.01 * np.arange(50)
    steps = [x[0]]
    for k in range(1, t.size):
        steps.append(lowpass_step(steps[-1], float(x[k]), float(t[k] - t[k - 1]), tau_s))
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # no overflow on the way
        series = lowpass_series(t, x, tau_s)
        assert np.all(np.isfinite(series))
        np.testing.assert_allclose(series, steps, rtol=1e-12, atol=1e-12)
        if fk.NUMBA_AVAILABLE:
            np.testing.assert_array_equal(_lowpass_compiled(fk, t, x, tau_s), series)
