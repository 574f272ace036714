"""Tests of thermaltrack.sensing.polar: sink polars, bank corrections, least-squares fits."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from thermaltrack.errors import ConfigurationError, InputError
from thermaltrack.sensing.polar import (
    ARDUPILOT_DEFAULT_POLAR,
    SBXC_POLAR,
    SBXC_POLYNOMIAL_POLAR,
    SBXC_THESIS_POLAR,
    PhysicalPolar,
    PolynomialPolar,
    SinkPolar,
    fit_physical_polar,
    fit_polynomial_polar,
)

G = 9.80665
RHO = 1.225


def _sink_from_forces(v, bank, mass, area, cd0, b):
    """Oracle: steady level turn, lift W / cos(bank), parabolic drag; sink = D V / W."""
    w = mass * G
    q = 0.5 * RHO * v * v
    cl = w / (math.cos(bank) * q * area)
    drag = q * area * (cd0 + b * cl * cl)
    return drag * v / w


@pytest.mark.parametrize("v", [8.0, 12.0, 15.43, 22.0])
@pytest.mark.parametrize("bank_deg", [0.0, 20.0, 45.0])
def test_physical_polar_matches_force_balance(v, bank_deg):
    pol = PhysicalPolar.from_aircraft(mass_kg=5.0, wing_area_m2=0.8, cd0=0.025, b=0.02)
    ref = _sink_from_forces(v, math.radians(bank_deg), 5.0, 0.8, 0.025, 0.02)
    assert float(pol.sink_mps(v, math.radians(bank_deg))) == pytest.approx(ref, rel=1e-12)


def test_ardupilot_small_angle_cosine():
    phi = math.radians(30.0)
    v = 10.0
    p = ARDUPILOT_DEFAULT_POLAR
    cl0 = 25.6 / v**2
    c = 1.0 - phi * phi / 2.0
    assert float(p.sink_mps(v, phi)) == pytest.approx(v * (0.027 / cl0 + 0.031 * cl0 / c**2), rel=1e-12)
    exact = PhysicalPolar(cd0=0.027, b=0.031, k_m2ps2=25.6)
    assert float(exact.sink_mps(v, phi)) < float(p.sink_mps(v, phi))  # series cos is smaller


def test_same_cl_three_halves_law_is_exact_for_a_cl_only_polar():
    # sink_turn(V, phi) = sink_level(V sqrt(cos phi)) / cos(phi)^1.5 for any polar in CL only
    v = np.linspace(8.0, 25.0, 20)
    for phi in np.radians([10.0, 30.0, 50.0]):
        c = math.cos(phi)
        np.testing.assert_allclose(SBXC_POLAR.sink_mps(v, phi), SBXC_POLAR.sink_mps(v * math.sqrt(c)) / c**1.5, rtol=1e-12)


def test_polynomial_bank_models():
    p = PolynomialPolar(0.01, -0.2, 1.5, bank_model="thesis")
    phi = math.radians(40.0)
    c = math.cos(phi)
    v = 14.0
    level = 0.01 * v * v - 0.2 * v + 1.5
    assert float(p.sink_mps(v, phi)) == pytest.approx(level / c**1.5, rel=1e-12)
    q = PolynomialPolar(0.01, -0.2, 1.5, bank_model="same_cl")
    vl = v * math.sqrt(c)
    assert float(q.sink_mps(v, phi)) == pytest.approx((0.01 * vl * vl - 0.2 * vl + 1.5) / c**1.5, rel=1e-12)
    assert float(q.sink_mps(v, 0.0)) == pytest.approx(level, rel=1e-12)


def test_design_sheet_preset_sbxc():
    # (L/D)max = 24 by construction; check it by maximising V / sink numerically.
    res = minimize_scalar(lambda v: -v / float(SBXC_POLAR.sink_mps(v)), bounds=(5.0, 30.0), method="bounded",
                          options={"xatol": 1e-8})
    assert -res.fun == pytest.approx(24.0, rel=1e-8)
    assert res.x == pytest.approx(SBXC_POLAR.best_glide_speed_mps, rel=1e-5)
    assert SBXC_POLAR.best_glide_ratio == pytest.approx(24.0)
    # K = 2 m g / (rho S) with the documented assumptions (12 lb, 0.90 m^2, ISA sea level)
    assert SBXC_POLAR.k_m2ps2 == pytest.approx(2 * 12 * 0.45359237 * G / (RHO * 0.90), rel=1e-12)
    # B = 1 / (pi e AR), AR = 4.3^2 / 0.90, e = 0.8
    assert SBXC_POLAR.b == pytest.approx(1 / (math.pi * 0.8 * 4.3**2 / 0.90), rel=1e-12)


def test_sbxc_polynomial_fit_close_to_physical():
    v = np.linspace(9.0, 25.0, 200)
    err = np.abs(SBXC_POLYNOMIAL_POLAR.sink_level_mps(v) - SBXC_POLAR.sink_mps(v))
    assert err.max() < 0.04  # documented: 3.9 cm/s
    assert SBXC_THESIS_POLAR.p1 == SBXC_POLYNOMIAL_POLAR.p1 and SBXC_THESIS_POLAR.bank_model == "thesis"
    for pol in (SBXC_POLAR, SBXC_POLYNOMIAL_POLAR, SBXC_THESIS_POLAR, ARDUPILOT_DEFAULT_POLAR):
        assert isinstance(pol, SinkPolar)


def test_fit_polynomial_recovers_coefficients():
    v = np.array([9.0, 11.0, 13.0, 16.0, 20.0, 24.0])
    s = 0.011 * v**2 - 0.19 * v + 1.2
    p = fit_polynomial_polar(v, s)
    assert (p.p1, p.p2, p.p3) == pytest.approx((0.011, -0.19, 1.2), rel=1e-9)


def test_fit_polynomial_with_noise_within_standard_error():
    rng = np.random.default_rng(7)
    v = np.repeat(np.linspace(9.0, 24.0, 16), 4)
    sigma = 0.02
    truth = np.array([0.011, -0.19, 1.2])
    a = np.column_stack([v * v, v, np.ones_like(v)])
    p = fit_polynomial_polar(v, a @ truth + rng.normal(0, sigma, v.size))
    se = sigma * np.sqrt(np.diag(np.linalg.inv(a.T @ a)))
    assert np.all(np.abs(np.array([p.p1, p.p2, p.p3]) - truth) < 4 * se)


def test_fit_physical_recovers_cd0_and_b():
    v = np.linspace(8.0, 25.0, 12)
    p = fit_physical_polar(v, SBXC_POLAR.sink_mps(v), k_m2ps2=SBXC_POLAR.k_m2ps2)
    assert p.cd0 == pytest.approx(SBXC_POLAR.cd0, rel=1e-9)
    assert p.b == pytest.approx(SBXC_POLAR.b, rel=1e-9)


def test_no_steady_flight_gives_nan():
    for pol in (SBXC_POLAR, SBXC_POLYNOMIAL_POLAR, SBXC_THESIS_POLAR):
        out = pol.sink_mps(np.array([15.0, 0.0, -3.0, 15.0, np.nan]), np.array([0.0, 0.0, 0.0, math.radians(90.0), 0.0]))
        assert np.isfinite(out[0]) and np.all(np.isnan(out[1:]))


def test_bad_configuration_and_fit_input():
    with pytest.raises(ConfigurationError, match="negative-down"):
        PolynomialPolar(-0.012, 0.21, -1.35)  # the MATLAB sign convention
    with pytest.raises(ConfigurationError):
        PolynomialPolar(0.01, -0.2, 1.0, bank_model="cos2")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="cd0"):
        PhysicalPolar(cd0=0.0, b=0.02, k_m2ps2=90.0)
    with pytest.raises(InputError, match="at least 3"):
        fit_polynomial_polar([10.0, 12.0], [0.5, 0.6])
    with pytest.raises(InputError, match="point 1 is not finite"):
        fit_polynomial_polar([10.0, 12.0, 14.0], [0.5, np.nan, 0.7])
    with pytest.raises(InputError, match="<= 0"):
        fit_physical_polar([0.0, 12.0, 14.0], [0.5, 0.6, 0.7], k_m2ps2=90.0)
    with pytest.raises(InputError, match="3 airspeeds but 2"):
        fit_polynomial_polar([10.0, 12.0, 14.0], [0.5, 0.6])
