"""The energy-rate figure: the project's simulator flies the pass, the files are written, and
the JSON numbers agree with the physics and with the noise that was injected."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from thermaltrack.report.energy_rate_figure import FIGURE_NOISE, simulate_thermal_pass, write_energy_rate_figure
from thermaltrack.sensing import ENERGY_RATE_DEFAULT, EnergyRate
from thermaltrack.sensing.polar import SBXC_POLAR, SBXC_THESIS_POLAR
from thermaltrack.sim.sensors import NOISELESS

G = 9.80665
SETTLE_S = 5.0   # the summary's errors start after this (energy_rate_figure._errors)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("erf")
    summary = write_energy_rate_figure(out, seed=0)
    clean = simulate_thermal_pass(seed=0, noise=NOISELESS)
    return out, summary, clean


def _predicted_raw_sigma(v, bank, accel_mag):
    """1-sigma of raw w_hat from the injected white noise, per sample (eq. 2.14 term by term).

    climb -Vd: sigma_v; kinetic Vi.a_i/g: accelerometer noise |Vi| sigma_a / g, attitude
    noise tilting the specific force |f| = g / cos(phi) across Vi: |Vi| sigma_att / cos(phi)
    (pitch and yaw noise both project onto the body y axis, cos^2 + sin^2 = 1), velocity
    noise sigma_v |a| / g; drag term: the polar slope times sigma_airspeed.
    """
    nz = FIGURE_NOISE
    slope = (SBXC_POLAR.sink_mps(v + 0.01, bank) - SBXC_POLAR.sink_mps(v - 0.01, bank)) / 0.02
    var = (nz.gps_velocity_sigma_mps**2
           + (v * nz.accel_sigma_mps2 / G) ** 2
           + (v * nz.attitude_sigma_rad / np.cos(bank)) ** 2
           + (nz.gps_velocity_sigma_mps * accel_mag / G) ** 2
           + (slope * nz.airspeed_sigma_mps) ** 2)
    return np.sqrt(var)


def test_files_written_and_summary_complete(run):
    out, summary, _ = run
    png = (out / "energy_rate.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    on_disk = json.loads((out / "energy_rate.json").read_text())
    assert on_disk["results"]["default"]["raw_rms_error_mps"] == pytest.approx(summary["results"]["default"]["raw_rms_error_mps"])
    assert "thermaltrack.sim" in on_disk["simulator"]
    # 120 s at 20 Hz, errors counted from t = 5 s
    assert on_disk["results"]["default"]["samples"] == round((120.0 - SETTLE_S) * 20.0) + 1
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*.tmp"))  # atomic writes left nothing behind


def test_the_flight_is_the_one_described(run):
    _, summary, clean = run
    ac = summary["aircraft"]
    r = ac["circle_radius_m"]
    # the autopilot orbits the centre at the commanded radius ...
    assert r == pytest.approx(ac["orbit_radius_cmd_m"], abs=3.0)
    # ... with the bank of a coordinated turn there, tan(phi) = V^2 / (g r)
    v = ac["airspeed_while_circling_mps"]
    assert ac["bank_deg_while_circling"] == pytest.approx(math.degrees(math.atan(v * v / (G * r))), abs=1.0)
    # the strongest air it met is the Wharington core at the circle radius or closer (eq. 2.3)
    w, big_r = summary["thermal"]["strength_mps"], summary["thermal"]["radius_m"]
    assert w * math.exp(-((r + 3.0) / big_r) ** 2) <= summary["true_w_max_mps"] <= w
    # it started and ended in still air (420 m and ~700 m from a 150 m thermal)
    assert abs(clean.true_w_mps[0]) < 0.01 and abs(clean.true_w_mps[-1]) < 0.1


def test_raw_error_is_the_injected_noise(run):
    _, summary, clean = run
    res = summary["results"]["default"]
    t = clean.telemetry.time_s
    ok = t >= SETTLE_S
    # without noise the sensor recovers the air to the sim's discretisation and eq. 2.14's
    # inertial-vs-air kinetic energy (which differ by d(climb w)/dt / g in the thermal's gradient)
    clean_err = EnergyRate(ENERGY_RATE_DEFAULT).compute(clean.telemetry).w_hat_raw_mps - clean.true_w_mps
    model_rms = float(np.sqrt(np.mean(clean_err[ok] ** 2)))
    assert model_rms < 0.03
    # the noise-free run flies the same path (the autopilot steers on the true state)
    acc = np.linalg.norm(np.gradient(clean.telemetry.vel_ned_mps, t, axis=0), axis=1)
    sigma = float(np.sqrt(np.mean(_predicted_raw_sigma(clean.true_airspeed_mps, clean.bank_rad, acc)[ok] ** 2)))
    noise_rms = math.sqrt(max(res["raw_rms_error_mps"] ** 2 - model_rms**2, 0.0))
    # sample rms of 2301 samples scatters by ~1.5 %; the term-by-term budget is good to ~10 %
    assert 0.85 * sigma < noise_rms < 1.15 * sigma, (noise_rms, sigma)
    # unbiased: the mean of white noise over ~2300 samples is within a few sigma / sqrt(n)
    assert abs(res["raw_mean_error_mps"]) < 4 * sigma / math.sqrt(res["samples"]) + 0.01
    # the 1 s low-pass at 20 Hz keeps alpha / (2 - alpha) of the white noise's variance
    alpha = -math.expm1(-1.0 / (20.0 * res["time_constant_s"]))
    assert res["rms_error_vs_lowpassed_truth_mps"] < math.hypot(1.3 * sigma * math.sqrt(alpha / (2 - alpha)), model_rms)
    assert res["rms_error_vs_lowpassed_truth_mps"] < res["raw_rms_error_mps"]


def test_thesis_configuration_bias_is_its_polar(run):
    _, summary, clean = run
    ok = clean.telemetry.time_s >= SETTLE_S
    # the thesis config evaluates its quadratic with cos^-1.5 at the current airspeed; the
    # simulated glider sinks by the physical SBXC polar: the raw bias is the difference
    bias = SBXC_THESIS_POLAR.sink_mps(clean.true_airspeed_mps, clean.bank_rad) - SBXC_POLAR.sink_mps(
        clean.true_airspeed_mps, clean.bank_rad)
    d = summary["results"]["thesis"]["raw_mean_error_mps"] - summary["results"]["default"]["raw_mean_error_mps"]
    assert d == pytest.approx(float(np.mean(bias[ok])), abs=0.01)
    assert d > 0.02  # reads high while circling (docs/energy_rate.md)


def test_seeded():
    a = simulate_thermal_pass(seed=1, duration_s=10.0)
    b = simulate_thermal_pass(seed=1, duration_s=10.0)
    c = simulate_thermal_pass(seed=2, duration_s=10.0)
    assert np.array_equal(a.telemetry.vel_ned_mps, b.telemetry.vel_ned_mps)
    assert not np.array_equal(a.telemetry.vel_ned_mps, c.telemetry.vel_ned_mps)
    np.testing.assert_array_equal(a.true_w_mps, c.true_w_mps)  # noise never steers the flight
