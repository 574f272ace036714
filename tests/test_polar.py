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


# ---- the preset registry (sensing.polar_presets) -----------------------------------

def test_registry_glider_classes_reproduce_their_three_points():
    from thermaltrack.sensing.polar_presets import GLIDER_CLASS_POINTS, get_polar

    for key, pts in GLIDER_CLASS_POINTS.items():
        pol = get_polar(key)
        v = np.asarray(pts.speeds_kmh) / 3.6
        # a quadratic through three points is exact
        assert pol.sink_mps(v) == pytest.approx(pts.sinks_mps, abs=1e-9), key
        assert "XCSoar" in pol.reference and f"{pts.reference_mass_kg:g} kg" in pol.reference
        assert pol.p1 > 0 and pol.min_sink_speed_mps > 0


@pytest.mark.parametrize("name, low, high", [
    ("discus2b", 38, 50),          # standard class: about 42-45
    ("asg29-18m", 45, 60),         # 18 m class: about 50
    ("paraglider-en-c", 7, 11),
    ("paraglider-en-b", 7, 10),
    ("hangglider", 9, 16),
    ("sbxc", 23.9, 24.1),          # the design value of the thesis's airframe
])
def test_registry_best_glide_in_the_class_range(name, low, high):
    from thermaltrack.sensing.polar_presets import get_polar

    assert low < get_polar(name).best_glide_ratio < high


def test_registry_names_case_insensitive_aliases_and_identity():
    from thermaltrack.flightlog import igc_energy
    from thermaltrack.sensing.polar_presets import POLAR_ALIASES, POLAR_PRESETS, get_polar, polar_names

    assert get_polar("SBXC") is SBXC_POLAR          # the object the closed-loop sim and live link import
    assert get_polar("ArduPilot") is ARDUPILOT_DEFAULT_POLAR
    assert get_polar(" Paraglider_EN_B ") is get_polar("paraglider-en-b")
    assert get_polar("ASG29") is get_polar("asg29-18m") is igc_energy.ASG29_18M
    assert get_polar("standard") is get_polar("discus2b") is igc_energy.STANDARD_CLASS_15M
    # every old name of flightlog.igc_energy still resolves, to the registry's object
    for old in ("standard", "asg29", "18m", "paraglider", "paraglider-en-b", "hangglider", "sbxc", "ardupilot"):
        assert igc_energy.get_polar(old) is get_polar(old) is igc_energy.GLIDER_POLARS[old]
    assert set(polar_names()) == set(POLAR_PRESETS)
    assert all(v in POLAR_PRESETS for v in POLAR_ALIASES.values())
    assert get_polar(SBXC_THESIS_POLAR) is SBXC_THESIS_POLAR   # a polar object passes through
    with pytest.raises(ConfigurationError, match="unknown polar 'jumbo'.*discus2b"):
        get_polar("jumbo")
    with pytest.raises(ConfigurationError):
        get_polar(42)  # type: ignore[arg-type]
