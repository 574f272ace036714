"""The per-climb thermal fit: unbiased where the data determine the centre, an ellipse
that covers the truth at its stated probability, and flags where the data cannot tell.

Samples: an aircraft circling a Wharington thermal (eq. 2.3) a set distance off its
centre, energy rate with white noise 0.3 m/s (so the fit's noise model is right and the
coverage can be checked against its nominal 95 %).

On one steady circle the squared distance to any point is an affine function of the
position on the circle (|p - c|^2 = r^2 + |o - c|^2 + 2 (p - o).(o - c), o the circle's
centre), so W exp(-d^2/R^2) sampled there is A exp(-k s): two numbers and a direction for
three unknowns (W, R and the distance to the core). A single circle fixes the direction
to the core, not the distance; circles at two places (the pilot re-centring) fix both."""
from __future__ import annotations

import numpy as np
import pytest

from thermaltrack.estimation.thermal_fit import (CENTRE_BOUNDED, CENTRE_FITTED, CENTRE_OUTSIDE, ThermalFitConfig,
                                                 chi2_1dof, chi2_2dof, ellipse_axes, fit_thermal)

W, R = 2.5, 100.0


def _circles(offset_m, radius_m=60.0, turns=5, per_turn=30, noise=0.3, seed=0, W=W, R=R, centre=(500.0, -200.0)):
    rng = np.random.default_rng(seed)
    a = np.linspace(0, 2 * np.pi * turns, turns * per_turn, endpoint=False)
    e = centre[0] + offset_m[0] + radius_m * np.sin(a)
    n = centre[1] + offset_m[1] + radius_m * np.cos(a)
    w = W * np.exp(-((e - centre[0]) ** 2 + (n - centre[1]) ** 2) / R**2) + noise * rng.standard_normal(a.size)
    return e, n, w, (centre[0] + offset_m[0], centre[1] + offset_m[1]), radius_m


def _recentred(seed):
    """Three turns 60 m east of the core, then three turns 30 m north-west of it."""
    e1, n1, w1, _, rc = _circles((60.0, 0.0), turns=3, seed=seed)
    e2, n2, w2, _, _ = _circles((-20.0, 25.0), turns=3, seed=seed + 1000)
    e, n, w = np.concatenate([e1, e2]), np.concatenate([n1, n2]), np.concatenate([w1, w2])
    return e, n, w, (float(np.mean(e)), float(np.mean(n))), rc


def test_one_circle_fixes_the_direction_to_the_core_not_the_distance():
    e, n, w, cc, rc = _circles((80.0, 0.0), seed=0)
    fit = fit_thermal(e, n, w, seed=[2.0, 150.0, cc[0], cc[1]], circle_centre_m=cc, circle_radius_m=rc,
                      config=ThermalFitConfig(centre_sd_factor=5.0, position_sd_m=0.0))
    a, b, az = ellipse_axes(fit.centre_cov_m2, 0.95)
    assert a > 10.0 * b                                # a line, not a point
    assert az == pytest.approx(90.0, abs=5.0)          # along the offset (east)
    assert abs(fit.state[3] - (-200.0)) < 3.0 * np.sqrt(fit.centre_cov_m2[1, 1]) + 1.0


def test_recentred_circles_give_the_centre_and_the_ellipse_covers_it():
    inside = 0
    errs = []
    n_runs = 60
    for seed in range(n_runs):
        e, n, w, cc, rc = _recentred(seed)
        # a wide centre prior: the data, not the circles, must place the centre
        fit = fit_thermal(e, n, w, seed=[2.0, 150.0, cc[0], cc[1]], circle_centre_m=cc, circle_radius_m=rc,
                          config=ThermalFitConfig(centre_sd_factor=5.0, position_sd_m=0.0))
        d = fit.state[2:] - np.array([500.0, -200.0])
        errs.append(np.hypot(*d))
        inside += float(d @ np.linalg.solve(fit.centre_cov_m2, d)) <= chi2_2dof(0.95)
        assert fit.converged
    assert np.median(errs) < 8.0                # 20-60 m off the circles' centroid to start with
    # nominal 95 %: binomial sd over 60 runs is 2.8 %, so >= 85 % is 3.5 sd below
    assert inside / n_runs >= 0.85


def _two_places(o1, o2, seed, radius_m=30.0, noise=0.3):
    """Three 30 m turns at ``o1`` from the core, three at ``o2`` (the circles' centroid between)."""
    e1, n1, w1, _, _ = _circles(o1, radius_m=radius_m, turns=3, seed=seed, noise=noise)
    e2, n2, w2, _, _ = _circles(o2, radius_m=radius_m, turns=3, seed=seed + 1000, noise=noise)
    e, n, w = np.concatenate([e1, e2]), np.concatenate([n1, n2]), np.concatenate([w1, w2])
    return e, n, w, (float(np.mean(e)), float(np.mean(n))), radius_m


def test_a_core_the_data_place_outside_the_circles_is_reported_there_and_flagged():
    # both places 60-70 m east of the core, the circles' centroid 62 m (2 circle radii) from it:
    # the data exclude the circled area, so the truncated prior gives way and says so
    inside, errs = 0, []
    for seed in range(40):
        e, n, w, cc, rc = _two_places((70.0, 0.0), (50.0, 30.0), seed)
        fit = fit_thermal(e, n, w, seed=[2.0, 150.0, cc[0], cc[1]], circle_centre_m=cc, circle_radius_m=rc)
        assert fit.centre_status == CENTRE_OUTSIDE and fit.bound_cost > chi2_1dof(0.95)
        assert np.array_equal(fit.state[2:], fit.unbounded_centre_m)
        assert np.hypot(*(fit.state[2:] - np.array(cc))) > rc
        d = fit.state[2:] - np.array([500.0, -200.0])
        errs.append(np.hypot(*d))
        inside += float(d @ np.linalg.solve(fit.centre_cov_m2, d)) <= chi2_2dof(0.95)
    assert np.median(errs) < 20.0               # 62 m for the circles' centroid
    assert inside >= 34                         # nominal 95 % of 40 (binomial: P(< 34) = 1.4 %)


def test_an_optimum_beyond_the_circles_is_bounded_to_them_when_the_data_allow():
    # the core 27 m (0.9 circle radius) from the circles' centroid, noisy lift: in some runs
    # the data's optimum falls outside the circled area without the data excluding it; the
    # centre is then the area's best point on its edge, flagged, closer to the truth than the
    # optimum outside (the truth is inside the area), and the ellipse still holds that optimum
    bounded = 0
    for seed in range(40):
        e, n, w, cc, rc = _two_places((32.0, -10.0), (22.0, 14.0), seed, noise=0.6)
        fit = fit_thermal(e, n, w, seed=[2.0, 150.0, cc[0], cc[1]], circle_centre_m=cc, circle_radius_m=rc)
        ub = fit.unbounded_centre_m
        if fit.centre_status == CENTRE_FITTED:
            assert np.hypot(*(fit.state[2:] - np.array(cc))) <= rc and np.array_equal(fit.state[2:], ub)
            continue
        assert fit.centre_status == CENTRE_BOUNDED and fit.centre_bounded
        bounded += 1
        assert np.hypot(*(fit.state[2:] - np.array(cc))) == pytest.approx(rc, abs=1e-6)   # on the edge
        assert np.hypot(*(ub - np.array(cc))) > rc and 0.0 <= fit.bound_cost <= chi2_1dof(0.95)
        truth = np.array([500.0, -200.0])
        assert np.hypot(*(fit.state[2:] - truth)) < np.hypot(*(ub - truth))
        v = ub - fit.state[2:]
        assert float(v @ np.linalg.solve(fit.centre_cov_m2, v)) <= chi2_2dof(0.95)
    assert bounded >= 3                         # measured: 5 of 40 (the case is exercised)


def test_without_the_bound_the_fit_is_the_untruncated_one():
    e, n, w, cc, rc = _two_places((32.0, -10.0), (22.0, 14.0), 17, noise=0.6)   # a bounded run above
    kw = dict(seed=[2.0, 150.0, cc[0], cc[1]], circle_centre_m=cc, circle_radius_m=rc)
    bounded = fit_thermal(e, n, w, **kw)
    free = fit_thermal(e, n, w, **kw, config=ThermalFitConfig(centre_bound_factor=None))
    assert bounded.centre_status == CENTRE_BOUNDED and free.centre_status == CENTRE_FITTED
    assert np.array_equal(free.state[2:], bounded.unbounded_centre_m)
    assert chi2_1dof(0.95) == pytest.approx(3.8415, abs=1e-4)


def test_centred_circles_in_a_wide_thermal_leave_w_and_r_undetermined():
    # on a circle about the centre the lift is the same all round: only W exp(-r^2/R^2)
    # is measured, W and R trade off (a flat likelihood along that curve)
    e, n, w, cc, rc = _circles((0.0, 0.0), radius_m=40.0, R=400.0, W=2.0, seed=3, noise=0.3)
    fit = fit_thermal(e, n, w, seed=[2.0, 200.0, cc[0], cc[1]], circle_centre_m=cc, circle_radius_m=rc)
    assert not (fit.strength_measured and fit.radius_measured)
    # the centre still is where the circles are, within its ellipse
    a, b, _ = ellipse_axes(fit.centre_cov_m2, 0.95)
    assert np.hypot(*(fit.state[2:] - np.array(cc))) <= a


def test_a_number_at_a_bound_is_flagged():
    e, n, w, cc, rc = _circles((20.0, 0.0), W=30.0, R=100.0, seed=4)   # beyond the 12 m/s bound
    fit = fit_thermal(e, n, w, seed=[5.0, 100.0, cc[0], cc[1]], circle_centre_m=cc, circle_radius_m=rc)
    assert fit.strength_at_bound and not fit.strength_measured
    assert fit.state[0] == pytest.approx(ThermalFitConfig().strength_bounds_mps[1])


def test_too_few_samples_is_an_error():
    with pytest.raises(ValueError, match="at least 6 samples"):
        fit_thermal([0, 1, 2], [0, 1, 2], [1, 1, 1], seed=[1, 100, 0, 0], circle_centre_m=(0, 0), circle_radius_m=30)


def test_ellipse_axes():
    a, b, az = ellipse_axes([[400.0, 0.0], [0.0, 100.0]], 0.95)
    k = np.sqrt(chi2_2dof(0.95))
    assert a == pytest.approx(20.0 * k) and b == pytest.approx(10.0 * k) and az == pytest.approx(90.0)
    assert chi2_2dof(1 - np.exp(-2.0)) == pytest.approx(4.0)     # the 2-sigma ellipse holds 86.5 %
