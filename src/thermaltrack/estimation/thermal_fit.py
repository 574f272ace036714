"""One thermal from all of its circles: a maximum-a-posteriori fit over a whole climb.

The filter (section 3.5) sees each sample once, in order; an estimate made early in a
climb never hears of the circles after it, and one made at the end carries the
linearisation of the first circles (its start a circle radius off, Appendix A.1's
reset onto the aircraft). For a recorded flight all the samples of a climb are known,
so the thermal's parameters ``theta = [W, R, x, y]`` (eq. 3.29) are fitted to all of
them at once, in the frame that drifts with the air (where the thermal stands still,
eq. 3.30's zero dynamics):

    minimise  sum_k ((h(theta; e_k, n_k) - z_k) / sigma)^2 + (theta - mu0)^T P0^-1 (theta - mu0)

``h`` the filter's measurement model (Wharington eq. 3.34 or Gedeon eq. 3.35), a
Levenberg-Marquardt (Gauss-Newton with damping) iteration with the model's analytic
Jacobian, W and R kept within physical bounds. The covariance is the Laplace
approximation at the optimum, ``(J^T J / sigma^2 + P0^-1)^-1``. That is the iterated
(re-linearised) form of the RTS smoother (:mod:`.smoother`) for a constant state.

The prior ``(mu0, P0)`` says what is known without the energy rate: the pilot circles
round what they feel as the core, so the circles' centroid is a measurement of the
centre with an uncertainty of half a circle radius (``centre_sd_factor``; measured on the
real flights: with one circle radius 2 of 8 paraglider centres left the circles, docs/flights.md); W and R get
wide priors. ``sigma`` is the rms residual, inflated for the correlation of successive
samples (the netto is low-passed and the TE error oscillates once per circle): ``n``
samples carry the information of ``n / tau`` independent ones, ``tau`` the residuals'
integrated autocorrelation time (Sokal's windowed estimate).

Without a measured airspeed the netto carries a once-per-circle TE error from the wind's
error (docs/flights.md, error budget: amplitude about ``V omega dw / g``); on a steady
circle that is the same signal as the lift gradient of an off-centre thermal (a function
of the heading, and the position on the circle is the heading turned by 90 deg). Fitting
that term as a nuisance parameter was tried and gave worse centres on the synthetic
flights (docs/flights.md); the circles' prior is what keeps such a centre honest.

**Bounded by the circles.** The pilot circles round the core: the prior above is that
Gaussian truncated to the circled area (``centre_bound_factor`` circle radii about the
centroid, the area docs/flights.md measures "inside the circles" by). Where the loops are
small against the thermal, the lift seen on them fixes the direction of its gradient and
``d / R^2`` (``d`` the distance to the core: on a steady circle ``W exp(-|p-c|^2/R^2)`` is
``A exp(-2 (p-o).(o-c) / R^2)``), not ``d`` itself: the likelihood runs nearly flat along
that direction beyond the loops and the Gaussian prior's tail alone decides how far out
the optimum lies. With the truncated prior the optimum is the untruncated one when that
lies inside the area, else the best point on its edge (the posterior restricted to the
edge: W, R and the angle; on the edge the Gaussian prior is a constant). That point is
kept only while the data do not exclude the area: ``-2 ln`` of the posterior ratio of
the edge point to the untruncated optimum at most ``chi2_1dof(bound_probability)``
(3.84); beyond it the prior is contradicted and the data's optimum is reported, flagged
"outside the circles". The covariance is the Laplace one at the reported point, not
shrunk by the truncation (conservative: a bounded centre's ellipse still reaches out to
where the data's optimum lay).

The centre's covariance adds the logger's own position error (``position_sd_m``, per
axis): the GNSS error is correlated over tens of seconds and does not average out over a
climb, and the circles' centroid carries it.

What the data did not determine is said, never reported as measured:

* ``at_bound``: the optimum sits on a bound of W or R (the number is the bound);
* ``determined``: the posterior standard deviation is below half the prior's; else the
  likelihood is flat in that direction (a pilot centred in a wide thermal sees the same
  lift all round the circle: W and R trade off, only ``W exp(-r^2/R^2)`` is measured);
* ``centre_status``: ``fitted``, ``bounded by the circles`` or ``outside the circles`` (above).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..models.filter_models import FILTER_MODELS, FilterModel, get_filter_model

__all__ = ["ThermalFit", "ThermalFitConfig", "fit_thermal", "fit_thermals", "ellipse_axes", "chi2_2dof", "chi2_1dof",
           "CENTRE_FITTED", "CENTRE_BOUNDED", "CENTRE_OUTSIDE"]

#: the centre's status: the optimum lies inside the circled area
CENTRE_FITTED = "fitted"
#: the unbounded optimum lay outside the circled area, the data do not exclude the area
#: (likelihood ratio below the 95 % quantile): the centre is the best point of the area
CENTRE_BOUNDED = "bounded by the circles"
#: the data exclude the circled area at 95 %: the unbounded optimum is reported
CENTRE_OUTSIDE = "outside the circles"


def chi2_2dof(probability: float) -> float:
    """Quantile of the chi-square distribution with 2 degrees of freedom: -2 ln(1 - p)."""
    return -2.0 * math.log1p(-probability)


def chi2_1dof(probability: float) -> float:
    """Quantile of the chi-square distribution with 1 degree of freedom (``scipy.stats.chi2.ppf(p, 1)``)."""
    from statistics import NormalDist

    return NormalDist().inv_cdf(0.5 + 0.5 * probability) ** 2


def ellipse_axes(cov_2x2: ArrayLike, probability: float = 0.95) -> tuple[float, float, float]:
    """(semi-major [m], semi-minor [m], azimuth of the major axis [deg from north, clockwise])
    of the ellipse holding the centre with ``probability`` (Gaussian, 2 dof)."""
    c = np.asarray(cov_2x2, float)
    vals, vecs = np.linalg.eigh(0.5 * (c + c.T))
    k = chi2_2dof(probability)
    a = math.sqrt(max(vals[1], 0.0) * k)
    b = math.sqrt(max(vals[0], 0.0) * k)
    ve, vn = vecs[0, 1], vecs[1, 1]
    az = math.degrees(math.atan2(ve, vn)) % 180.0
    return a, b, az


@dataclass(frozen=True)
class ThermalFitConfig:
    """Priors and bounds of the per-climb fit (module docstring).

    centre_sd_m : prior sd of the centre about the circles' centroid, as a multiple of
        the circle radius (``centre_sd_factor``) but at least ``min_centre_sd_m``
    strength_bounds_mps, radius_bounds_m : physical bounds; an optimum on one is flagged
    strength_prior_sd_mps, radius_prior_sd_m : the wide priors' standard deviations
    determined_ratio : posterior sd / prior sd below this = determined by the data
    position_sd_m : the logger's position error added to the centre's covariance [m]
    centre_bound_factor : the circled area's radius, in circle radii (the measure of "the
        centre inside the circles", docs/flights.md); the centre's prior is the Gaussian
        above truncated to it (module docstring, "Bounded by the circles"); None: no bound
    bound_probability : the circled area is kept unless the data exclude it at this level
        (likelihood ratio against the unbounded optimum above ``chi2_1dof``)
    """

    centre_sd_factor: float = 0.5
    position_sd_m: float = 3.0
    min_centre_sd_m: float = 20.0
    strength_bounds_mps: tuple[float, float] = (0.2, 12.0)
    radius_bounds_m: tuple[float, float] = (10.0, 1000.0)
    strength_prior_sd_mps: float = 3.0
    radius_prior_sd_m: float = 150.0
    determined_ratio: float = 0.5
    max_iter: int = 40
    centre_bound_factor: float | None = 1.0
    bound_probability: float = 0.95


@dataclass(frozen=True)
class ThermalFit:
    """The fitted thermal: ``state`` [W, R, east, north] (air-mass frame) and its covariance."""

    state: NDArray
    covariance: NDArray
    sigma_mps: float             #: per-sample noise used (rms residual, correlation-inflated)
    n_samples: int
    n_effective: float
    strength_at_bound: bool
    radius_at_bound: bool
    strength_determined: bool
    radius_determined: bool
    prior_mean: NDArray
    prior_sd: NDArray
    converged: bool
    centre_status: str = CENTRE_FITTED   #: CENTRE_FITTED, CENTRE_BOUNDED or CENTRE_OUTSIDE
    unbounded_centre_m: NDArray | None = None  #: the optimum without the circled area's bound [east, north]
    bound_cost: float = 0.0              #: -2 ln(posterior ratio) of the bounded to the unbounded optimum

    @property
    def centre_bounded(self) -> bool:
        """The centre is the circled area's best point, not the (outside) optimum of the data."""
        return self.centre_status == CENTRE_BOUNDED

    @property
    def strength_measured(self) -> bool:
        """W is a number the data gave (not a bound, not the prior)."""
        return self.strength_determined and not self.strength_at_bound

    @property
    def radius_measured(self) -> bool:
        return self.radius_determined and not self.radius_at_bound

    @property
    def centre_cov_m2(self) -> NDArray:
        return self.covariance[2:, 2:]


#: a step smaller than this in every parameter ends the iteration: W [m/s], R [m], centre [m]
_STEP_TOL = np.array([1e-3, 0.1, 0.1, 0.1])


def _solve_map(h, jac, e, n, z, start, mu0, info0, sigma, lo, hi, max_iter, step_tol=_STEP_TOL):
    """Levenberg-Marquardt on the MAP cost from ``start``; returns (theta, cost, converged)."""
    theta = np.clip(np.asarray(start, float).copy(), lo, hi)

    def cost(th):
        r = (h(th, e, n) - z) / sigma
        d = th - mu0
        return float(r @ r + d @ info0 @ d)

    c0 = cost(theta)
    lam = 1e-3
    converged = False
    for _ in range(max_iter):
        J = jac(theta, e, n) / sigma                 # [n, 4]
        r = (h(theta, e, n) - z) / sigma
        A = J.T @ J + info0
        g = J.T @ r + info0 @ (theta - mu0)
        step_ok = False
        for _ in range(12):
            try:
                dtheta = np.linalg.solve(A + lam * np.diag(np.diag(A)), -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            cand = np.clip(theta + dtheta, lo, hi)
            c1 = cost(cand)
            if c1 < c0:
                step_ok = True
                break
            lam *= 10.0
        if not step_ok:
            converged = True                          # no descent left: a (local) optimum
            break
        small = np.all(np.abs(cand - theta) <= step_tol) or c0 - c1 <= 1e-6 * c0
        theta, c0, lam = cand, c1, max(lam / 10.0, 1e-9)
        if small:
            converged = True
            break
    return theta, c0, converged


def _solve_bounded(h, jac, e, n, z, theta, mu0, info0, sigma, lo, hi, max_iter, centre_m, bound_m):
    """The MAP on the circled area's edge ``|c - centre_m| = bound_m`` (the truncated prior's
    optimum when the unbounded one lies outside, the cost being convex along the way there):
    W, R and the angle of the centre about ``centre_m``, from the unbounded optimum's angle.
    On that circle the centre's Gaussian prior is a constant, so only W and R keep theirs."""
    o = np.asarray(centre_m, float)
    a0 = math.atan2(theta[3] - o[1], theta[2] - o[0])

    def full(p):
        return np.array([p[0], p[1], o[0] + bound_m * math.cos(p[2]), o[1] + bound_m * math.sin(p[2])])

    def h3(p, e_, n_):
        return h(full(p), e_, n_)

    def jac3(p, e_, n_):
        J = jac(full(p), e_, n_)
        return np.column_stack([J[:, 0], J[:, 1], J[:, 2:] @ np.array([-bound_m * math.sin(p[2]),
                                                                      bound_m * math.cos(p[2])])])

    info3 = np.diag([info0[0, 0], info0[1, 1], 0.0])
    p, _, converged = _solve_map(h3, jac3, e, n, z, np.array([theta[0], theta[1], a0]),
                                 np.array([mu0[0], mu0[1], a0]), info3, sigma,
                                 np.array([lo[0], lo[1], -np.inf]), np.array([hi[0], hi[1], np.inf]), max_iter,
                                 step_tol=np.array([_STEP_TOL[0], _STEP_TOL[1], _STEP_TOL[2] / bound_m]))
    return full(p), converged


def _bound_to_circles(mdl, e, n, z, theta, mu0, info0, sigma, lo, hi, config, bound_m):
    """The truncated prior's optimum for an untruncated one ``theta`` outside the circled area
    (module docstring, "Bounded by the circles"): the edge's best point while the data do not
    exclude the area. Returns (edge point, its covariance, converged, status, bound_cost); the
    covariance is the untruncated Laplace one at the edge point (before the position error)."""
    h, jac = mdl.measure, mdl.jacobian

    def post(th):   # -2 ln posterior + const
        r = (h(th, e, n) - z) / sigma
        d = th - mu0
        return float(r @ r + d @ info0 @ d)

    tb, converged = _solve_bounded(h, jac, e, n, z, theta, mu0, info0, sigma, lo, hi, config.max_iter, mu0[2:], bound_m)
    bound_cost = max(post(tb) - post(theta), 0.0)
    status = CENTRE_BOUNDED if bound_cost <= chi2_1dof(config.bound_probability) else CENTRE_OUTSIDE
    J = jac(tb, e, n) / sigma
    cov = np.linalg.inv(J.T @ J + info0)
    return tb, 0.5 * (cov + cov.T), converged, status, bound_cost


def _autocorrelation_time(res: NDArray, max_lag: int = 200) -> float:
    """Integrated autocorrelation time ``1 + 2 sum rho_l`` of the residuals [samples], the sum
    stopped at the first lag where the correlation falls below 0.05 (Sokal's window)."""
    r = res - res.mean()
    v = float(r @ r)
    if r.size < 4 or v <= 0:
        return 1.0
    tau = 1.0
    for lag in range(1, min(max_lag, r.size // 2)):
        rho = float(r[:-lag] @ r[lag:]) / v
        if rho < 0.05:
            break
        tau += 2.0 * rho
    return tau


def _iterate_numpy(mdl, e, n, z, starts, mu0, info0, sigma, lo, hi, max_iter):
    """The reference iteration: fit, re-estimate the noise from the residuals, fit again;
    then the Laplace covariance (before the position error). Returns
    (theta, cov, sigma, n_eff, converged)."""
    h, jac = mdl.measure, mdl.jacobian
    theta = mu0
    n_eff = float(z.size)
    converged = False
    for _ in range(2):  # fit, re-estimate the noise from the residuals, fit again
        # from the prior's mean and from the filter's estimate; the lower cost wins
        best = min((_solve_map(h, jac, e, n, z, x0, mu0, info0, sigma, lo, hi, max_iter) for x0 in starts),
                   key=lambda r: r[1])
        theta, _, converged = best
        starts = [theta]
        res = h(theta, e, n) - z
        rms = float(np.sqrt(np.mean(res**2)))
        n_eff = z.size / _autocorrelation_time(res)
        sigma = max(rms, 0.05) * math.sqrt(z.size / max(n_eff, 1.0))
    J = jac(theta, e, n) / sigma
    cov = np.linalg.inv(J.T @ J + info0)
    cov = 0.5 * (cov + cov.T)
    return theta, cov, sigma, n_eff, converged


def _iterate(mdl, e, n, z, starts, mu0, info0, sigma, lo, hi, max_iter, backend):
    """:func:`_iterate_numpy`, or its compiled twin (:func:`.offline_kernels.map_fit`: the
    same decisions in the same order, equal to the reference within rounding; tested)."""
    if backend not in ("auto", "numpy", "compiled"):
        raise ValueError(f"backend must be auto, numpy or compiled, got {backend!r}")
    if backend != "numpy":
        from .kernel_aot import offline_kernels

        ok = offline_kernels()  # built ahead of time when it is (no numba start), else the JIT's

        code = ok.MODEL_CODES.get(mdl.name) if FILTER_MODELS.get(mdl.name) is mdl else None
        if ok.NUMBA_AVAILABLE and code is not None:
            theta = np.empty(4)
            cov = np.empty((4, 4))
            sig, n_eff, conv = ok.map_fit(code, e, n, z, np.array(starts, float), mu0, np.ascontiguousarray(info0, float),
                                          sigma, lo, hi, max_iter, _STEP_TOL, theta, cov)
            return theta, cov, float(sig), float(n_eff), bool(conv)
        if backend == "compiled":
            raise ValueError(f"no compiled fit for model {mdl.name!r} (numba available: {ok.NUMBA_AVAILABLE})")
    return _iterate_numpy(mdl, e, n, z, starts, mu0, info0, sigma, lo, hi, max_iter)


def fit_thermal(east_m: ArrayLike, north_m: ArrayLike, w_hat_mps: ArrayLike, *, seed: ArrayLike,
                circle_centre_m: tuple[float, float], circle_radius_m: float,
                model: FilterModel | str = "wharington", noise_sd_mps: float = 0.5,
                config: ThermalFitConfig = ThermalFitConfig(), backend: str = "auto") -> ThermalFit:
    """Fit one thermal to the samples of a climb (module docstring).

    Parameters
    ----------
    east_m, north_m : ``[n]`` aircraft positions in the frame drifting with the air [m]
    w_hat_mps : ``[n]`` energy rate (netto) at them [m/s]
    seed : ``[4]`` where the iteration starts: the filter's (smoothed) estimate; only its
        W and R are used as the priors' means (the centre's prior is the circles')
    circle_centre_m, circle_radius_m : the circles' centroid and radius (same frame)
    noise_sd_mps : the starting per-sample noise (the filter's sqrt(Rn))
    backend : ``"auto"`` (the compiled iteration of :mod:`.offline_kernels` for the
        Wharington and Gedeon models when numba is there, else numpy), ``"numpy"`` (the
        reference below, :func:`_iterate_numpy`) or ``"compiled"``
    """
    mdl = get_filter_model(model)
    e = np.asarray(east_m, float)
    n = np.asarray(north_m, float)
    z = np.asarray(w_hat_mps, float)
    ok = np.isfinite(e) & np.isfinite(n) & np.isfinite(z)
    if not ok.all():
        e, n, z = e[ok], n[ok], z[ok]
    if z.size < 6:
        raise ValueError(f"a thermal fit needs at least 6 samples, got {z.size}")
    s = np.asarray(seed, float)
    (wl, wh), (rl, rh) = config.strength_bounds_mps, config.radius_bounds_m
    lo = np.array([wl, rl, -np.inf, -np.inf])
    hi = np.array([wh, rh, np.inf, np.inf])
    csd = max(config.centre_sd_factor * float(circle_radius_m), config.min_centre_sd_m)
    # clipped to the bounds (np.clip's values for these finite numbers, without its call's cost)
    w0 = float(min(max(float(s[0]) if np.isfinite(s[0]) else float(np.max(z)), wl), wh))
    r0 = float(min(max(float(s[1]) if np.isfinite(s[1]) else 2.0 * circle_radius_m, rl), rh))
    mu0 = np.array([w0, r0, float(circle_centre_m[0]), float(circle_centre_m[1])])
    prior_sd = np.array([config.strength_prior_sd_mps, config.radius_prior_sd_m, csd, csd])
    info0 = np.diag(1.0 / prior_sd**2)
    starts = [mu0] + ([s] if np.isfinite(s).all() else [])
    theta, cov, sigma, n_eff, converged = _iterate(mdl, e, n, z, starts, mu0, info0, float(noise_sd_mps), lo, hi,
                                                   config.max_iter, backend)
    unbounded, status, bound_cost = theta[2:].copy(), CENTRE_FITTED, 0.0
    if config.centre_bound_factor is not None:
        bound_m = config.centre_bound_factor * float(circle_radius_m)
        if bound_m > 0.0 and math.hypot(theta[2] - mu0[2], theta[3] - mu0[3]) > bound_m:
            tb, cov_b, conv_b, status, bound_cost = _bound_to_circles(mdl, e, n, z, theta, mu0, info0, sigma, lo, hi,
                                                                      config, bound_m)
            if status == CENTRE_BOUNDED:
                theta, cov, converged = tb, cov_b, conv_b
    sd = np.sqrt(np.diag(cov))
    cov[2, 2] += config.position_sd_m**2
    cov[3, 3] += config.position_sd_m**2
    tol_w, tol_r = 1e-3 * (wh - wl), 1e-3 * (rh - rl)
    w_bound = bool(theta[0] <= wl + tol_w or theta[0] >= wh - tol_w)
    r_bound = bool(theta[1] <= rl + tol_r or theta[1] >= rh - tol_r)
    return ThermalFit(
        state=theta, covariance=cov, sigma_mps=sigma, n_samples=int(z.size), n_effective=float(n_eff),
        strength_at_bound=w_bound, radius_at_bound=r_bound,
        strength_determined=bool(sd[0] < config.determined_ratio * prior_sd[0]),
        radius_determined=bool(sd[1] < config.determined_ratio * prior_sd[1]),
        prior_mean=mu0, prior_sd=prior_sd, converged=converged, centre_status=status,
        unbounded_centre_m=unbounded, bound_cost=float(bound_cost))


def _made(cls, **fields):
    """A frozen dataclass ``cls`` with these fields (all of them), without its generated
    ``__init__``'s per-field ``object.__setattr__`` (a record a climb, built in bulk; the
    same object as ``cls(**fields)``: tests/test_offline_kernels.py)."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


def fit_thermals(east_m: NDArray, north_m: NDArray, w_hat_mps: NDArray, spans: NDArray, *, seeds: NDArray,
                 circle_centres_m: NDArray, circle_radii_m: NDArray, model: FilterModel | str = "wharington",
                 noise_sd_mps: float = 0.5, config: ThermalFitConfig = ThermalFitConfig(),
                 backend: str = "auto") -> list[ThermalFit]:
    """:func:`fit_thermal` for each climb of a flight: climb ``c`` is samples
    ``spans[c, 0]..spans[c, 1]`` (inclusive) of the flight's ``east_m``/``north_m``/``w_hat_mps``,
    with ``seeds[c]``, ``circle_centres_m[c]`` and ``circle_radii_m[c]``. The same fits as one
    call each (bit for bit, tests/test_offline_kernels.py): with the compiled kernels
    (``backend`` ``"auto"`` when numba or its build is there, the Wharington and Gedeon
    models) the priors of all the climbs in one set of array operations (each element's
    arithmetic that of fit_thermal's scalars), every climb's iteration in one call of
    :func:`.offline_kernels.fit_climbs`, the rare bound to the circles as fit_thermal's;
    else (``"numpy"``, or no compiled fit) one :func:`fit_thermal` a climb."""
    if backend not in ("auto", "numpy"):
        raise ValueError(f"backend must be auto or numpy, got {backend!r}")
    mdl = get_filter_model(model)
    spans = np.asarray(spans, np.int64).reshape(-1, 2)
    seeds = np.asarray(seeds, float).reshape(-1, 4)
    cc = np.asarray(circle_centres_m, float).reshape(-1, 2)
    cr = np.asarray(circle_radii_m, float).reshape(-1)
    ok = None
    if backend == "auto" and FILTER_MODELS.get(mdl.name) is mdl:
        from .kernel_aot import offline_kernels

        ok = offline_kernels()
        if not ok.NUMBA_AVAILABLE or mdl.name not in ok.MODEL_CODES:
            ok = None
    if ok is None or spans.shape[0] == 0:
        return [fit_thermal(east_m[a:b + 1], north_m[a:b + 1], w_hat_mps[a:b + 1], seed=s, circle_centre_m=(ce, cn),
                            circle_radius_m=r, model=mdl, noise_sd_mps=noise_sd_mps, config=config, backend=backend)
                for (a, b), s, (ce, cn), r in zip(spans.tolist(), seeds, cc.tolist(), cr.tolist())]
    e_all = np.ascontiguousarray(east_m, float)
    n_all = np.ascontiguousarray(north_m, float)
    z_all = np.ascontiguousarray(w_hat_mps, float)
    k = spans.shape[0]

    def samples(c: int) -> tuple[NDArray, NDArray, NDArray]:   # fit_thermal's masked samples of climb c
        a, b = int(spans[c, 0]), int(spans[c, 1]) + 1
        e, n, z = e_all[a:b], n_all[a:b], z_all[a:b]
        good = np.isfinite(e) & np.isfinite(n) & np.isfinite(z)
        return e[good], n[good], z[good]

    (wl, wh), (rl, rh) = config.strength_bounds_mps, config.radius_bounds_m
    lo = np.array([wl, rl, -np.inf, -np.inf])
    hi = np.array([wh, rh, np.inf, np.inf])
    mu0, prior_sd, info0 = _priors(seeds, cc, cr, samples, config)
    starts = np.stack([mu0, seeds], axis=1)
    n_starts = np.where(np.isfinite(seeds).all(axis=1), 2, 1).astype(np.int64)
    theta = np.empty((k, 4))
    cov = np.empty((k, 4, 4))
    stats = np.zeros((k, 4))
    ok.fit_climbs(ok.MODEL_CODES[mdl.name], e_all, n_all, z_all, spans, starts, n_starts, mu0, info0,
                  float(noise_sd_mps), lo, hi, int(config.max_iter), _STEP_TOL, theta, cov, stats)
    n_samples = stats[:, 0].astype(np.int64).tolist()
    for m in n_samples:
        if m < 6:
            raise ValueError(f"a thermal fit needs at least 6 samples, got {m}")
    unbounded = theta[:, 2:].copy()
    status = [CENTRE_FITTED] * k
    bound_cost = [0.0] * k
    conv = (stats[:, 3] != 0.0).tolist()
    sigma = stats[:, 1]
    if config.centre_bound_factor is not None:
        bound = (config.centre_bound_factor * cr).tolist()
        for c, (bound_m, t, m0) in enumerate(zip(bound, theta.tolist(), mu0.tolist())):
            if bound_m > 0.0 and math.hypot(t[2] - m0[2], t[3] - m0[3]) > bound_m:
                e, n, z = samples(c)
                tb, cov_b, conv_b, status[c], bound_cost[c] = _bound_to_circles(
                    mdl, e, n, z, theta[c].copy(), mu0[c], info0[c], float(sigma[c]), lo, hi, config, bound_m)
                if status[c] == CENTRE_BOUNDED:
                    theta[c], cov[c], conv[c] = tb, cov_b, conv_b
    return _fits(theta, cov, sigma.tolist(), n_samples, stats[:, 2].tolist(), conv, status, bound_cost, unbounded,
                 mu0, prior_sd, config)


def _priors(seeds: NDArray, cc: NDArray, cr: NDArray, samples, config: ThermalFitConfig) -> tuple[NDArray, NDArray,
                                                                                                     NDArray]:
    """fit_thermal's prior for every climb at once, ``(mu0 [k, 4], prior_sd [k, 4], info0
    [k, 4, 4])``: min/max and products element by element, fit_thermal's scalar arithmetic
    (``samples(c)``: climb c's masked samples, for a seed without W)."""
    (wl, wh), (rl, rh) = config.strength_bounds_mps, config.radius_bounds_m
    k = seeds.shape[0]
    w_seed = seeds[:, 0].copy()
    for c in np.flatnonzero(~np.isfinite(w_seed)).tolist():
        z = samples(c)[2]
        w_seed[c] = float(np.max(z)) if z.size else np.nan
    r_seed = np.where(np.isfinite(seeds[:, 1]), seeds[:, 1], 2.0 * cr)
    mu0 = np.column_stack([np.minimum(np.maximum(w_seed, wl), wh), np.minimum(np.maximum(r_seed, rl), rh), cc])
    csd = np.maximum(config.centre_sd_factor * cr, config.min_centre_sd_m)
    prior_sd = np.column_stack([np.full(k, config.strength_prior_sd_mps), np.full(k, config.radius_prior_sd_m), csd, csd])
    info0 = np.zeros((k, 4, 4))
    info0[:, range(4), range(4)] = 1.0 / prior_sd**2
    return mu0, prior_sd, info0


def _fits(theta: NDArray, cov: NDArray, sigma: list, n_samples: list, n_eff: list, conv: list, status: list,
          bound_cost: list, unbounded: NDArray, mu0: NDArray, prior_sd: NDArray,
          config: ThermalFitConfig) -> list[ThermalFit]:
    """fit_thermal's flags and records for every climb at once, from the optima and their
    Laplace covariances ``cov [k, 4, 4]`` (the logger's position error added here, in place)."""
    (wl, wh), (rl, rh) = config.strength_bounds_mps, config.radius_bounds_m
    sd = np.sqrt(cov[:, range(2), range(2)])
    cov[:, 2, 2] += config.position_sd_m**2
    cov[:, 3, 3] += config.position_sd_m**2
    tol_w, tol_r = 1e-3 * (wh - wl), 1e-3 * (rh - rl)
    w_bound = ((theta[:, 0] <= wl + tol_w) | (theta[:, 0] >= wh - tol_w)).tolist()
    r_bound = ((theta[:, 1] <= rl + tol_r) | (theta[:, 1] >= rh - tol_r)).tolist()
    w_det = (sd[:, 0] < config.determined_ratio * prior_sd[:, 0]).tolist()
    r_det = (sd[:, 1] < config.determined_ratio * prior_sd[:, 1]).tolist()
    return [_made(ThermalFit, state=theta[c], covariance=cov[c], sigma_mps=sigma[c], n_samples=n_samples[c],
                  n_effective=n_eff[c], strength_at_bound=w_bound[c], radius_at_bound=r_bound[c],
                  strength_determined=w_det[c], radius_determined=r_det[c], prior_mean=mu0[c], prior_sd=prior_sd[c],
                  converged=conv[c], centre_status=status[c], unbounded_centre_m=unbounded[c],
                  bound_cost=float(bound_cost[c]))
            for c in range(theta.shape[0])]
