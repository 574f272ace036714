"""Compiled fast paths of the recorded-flight (offline) stage: the fit, the RTS pass, the climbs, the segments.

Each kernel is the numba twin of a numpy reference that stays in place as the oracle
(and as the path without numba):

* :func:`map_fit` is :func:`.thermal_fit.fit_thermal`'s whole iteration (both noise
  passes, every start, the Levenberg-Marquardt loop of ``_solve_map``, the residuals'
  autocorrelation time and the Laplace covariance) for the Wharington (eq. 3.34) and
  Gedeon (eq. 3.35) models, in the same order of decisions. The exponentials of the
  accepted candidate's cost are kept for the next iteration's Jacobian (the numpy path
  evaluates them twice). The 4 x 4 solves are Gaussian elimination with partial pivoting
  (LAPACK's ``gesv`` is the same algorithm; the rounding differs in the last bits).
* :func:`rts_backward` is the backward pass of :func:`.smoother.urts_smooth` for the
  estimator contract's drift dynamics (``centre += wind * dt``, linear), where the
  unscented transform is exact: ``m-_{k+1} = m_k + d_{k+1}``,
  ``P-_{k+1} = sym(P_k) + Q_{k+1}``, ``C_{k+1} = sym(P_k)`` (Särkkä 2008, eq. 12-15).
* :func:`rts_pieces_means` is :func:`rts_backward` for the smoothed means alone over all of
  a flight's pieces in one call (the trusted stage keeps no smoothed covariance): the same
  operations for the means, the same bits.
* The climbs' and the segments' passes (``climb_runs``, ``climb_pieces``, ``ground_pass``,
  ``segment_rows``, ``centred_median``) and the thermals' records' (``thermal_stats``) live
  in :mod:`.offline_passes` and are re-exported
  here, so :mod:`.kernel_aot` builds and stands in for one module.

Why: on the synthetic archive the fit and the smoother were 58 % of ``thermaltrack map``'s
per-flight time with trusted thermals (cProfile over 50 flights: the fits' small numpy calls
and the smoother's Python loop over every step), and then the climbs' per-turn loops and
their thousands of small numpy calls a flight were half of what was left (docs/maps.md,
"Where a flight's time goes"). Equality with the references is tested
(``tests/test_offline_kernels.py``, ``tests/test_offline_passes.py``).

numba compiles them on first use (``cache=True`` keeps the machine code; no kernel here is
recursive, as numba's cache cannot reload a recursive function); :mod:`.kernel_aot` builds
them ahead of time too, for ``thermaltrack track``. The module is imported only when a
recorded flight is analysed, not by ``import thermaltrack``.
"""
from __future__ import annotations

import math

import numpy as np

try:
    import numba as _numba

    NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without the 'fast' extra
    _numba = None
    NUMBA_AVAILABLE = False

__all__ = ["NUMBA_AVAILABLE", "MODEL_CODES", "map_fit", "rts_backward", "climb_pieces", "centred_median", "ground_pass",
           "segment_rows", "rts_pieces_means", "climb_runs", "fit_climbs", "rts_pieces_frame", "thermal_stats"]

#: the models the compiled fit knows (FilterModel.name -> code; numba-free, for kernel_aot.py)
from .kernel_layout import MODEL_CODES  # noqa: E402
# the climbs' and the segments' passes, one interface with the fit's and the smoother's
from .offline_passes import (_median_of, _sum, centred_median, climb_pieces, climb_runs,  # noqa: E402,F401
                             ground_pass, segment_rows, thermal_stats)


def _jit(f):
    if _numba is None:  # pragma: no cover
        return f
    return _numba.njit(cache=True, fastmath=False, nogil=True)(f)


#: the entries Python calls, built ahead of time with the one-filter loops (estimation/kernel_aot.py):
#: name -> numba signature (any array layout, as these were first built); change it with the kernel
AOT_SIGNATURES = {
    "map_fit": "Tuple((f8, f8, b1))(i8, f8[:], f8[:], f8[:], f8[:,:], f8[:], f8[:,:], f8, f8[:], f8[:], i8, f8[:], "
               "f8[:], f8[:,:])",
    "rts_backward": "f8[:,:](f8[:,:], f8[:,:,:], f8[:,:], f8[:,:], b1[:], b1[:], f8[:,:], f8[:,:,:], f8[:,:,:])",
    "rts_pieces_means": "f8[:,:](f8[:,:], f8[:,:,:], f8[:,:], f8[:,:], i8[:,:], f8[:,:])",
    # the trusted stage's fits of a flight's climbs in one call, and its smoother from the filter's history
    "fit_climbs": "i8(i8, f8[:], f8[:], f8[:], i8[:,:], f8[:,:,:], i8[:], f8[:,:], f8[:,:,:], f8, f8[:], f8[:], i8, "
                  "f8[:], f8[:,:], f8[:,:,:], f8[:,:])",
    "rts_pieces_frame": "f8[:,:](f8[:,:], f8[:,:,:], f8[:], f8[:], f8[:], f8[:], i8, i8[:,:], f8[:,:], f8[:,:])",
}


def _jit_inline(f):
    """:func:`_jit` for a small helper inlined into its callers (numba's IR inlining)."""
    if _numba is None:  # pragma: no cover
        return f
    return _numba.njit(cache=True, fastmath=False, nogil=True, inline="always")(f)


@_jit_inline
def _eliminate4(M, w):
    """Gaussian elimination with partial pivoting (LAPACK gesv's algorithm) of ``M [4, w]``'s
    left 4 x 4 block, in place, the right-hand sides ``M[:, 4:w]`` with it; False when a pivot
    is exactly 0 or not finite (where LAPACK raises LinAlgError or returns NaN). The one
    elimination of :func:`_solve4` and :func:`_rts_air_gain`."""
    for c in range(4):
        p = c
        best = abs(M[c, c])
        for i in range(c + 1, 4):
            if abs(M[i, c]) > best:
                best = abs(M[i, c])
                p = i
        if best == 0.0 or not math.isfinite(best):
            return False
        if p != c:
            for j in range(w):
                t = M[c, j]
                M[c, j] = M[p, j]
                M[p, j] = t
        piv = M[c, c]
        for i in range(c + 1, 4):
            f = M[i, c] / piv
            if f != 0.0:
                for j in range(c, w):
                    M[i, j] -= f * M[c, j]
    return True


@_jit_inline
def _back4(M, k, X):
    """The back substitution after :func:`_eliminate4`: ``X [4, k]`` from ``M [4, 4 + k]``."""
    for r in range(k):
        for i in range(3, -1, -1):
            s = M[i, 4 + r]
            for j in range(i + 1, 4):
                s -= M[i, j] * X[j, r]
            X[i, r] = s / M[i, i]


@_jit
def _solve4(A, B, X, M):
    """X = A^-1 B for a 4 x 4 ``A`` and ``B [4, k]`` (:func:`_eliminate4`, :func:`_back4`);
    False when a pivot is exactly 0 or not finite. ``M [4, 4 + k]`` is scratch space; ``A``
    and ``B`` are not changed."""
    k = B.shape[1]
    for i in range(4):
        for j in range(4):
            M[i, j] = A[i, j]
        for j in range(k):
            M[i, 4 + j] = B[i, j]
    if not _eliminate4(M, 4 + k):
        return False
    _back4(M, k, X)
    return True


@_jit
def _cost(model, th, e, n, z, inv_sigma, mu0, info0, ex):
    """The MAP cost at ``th`` (thermal_fit's ``cost``); leaves exp(-d^2/R^2) per sample in ``ex``."""
    W, R, x, y = th[0], th[1], th[2], th[3]
    R2 = R * R
    s = 0.0
    for k in range(z.size):
        dx = e[k] - x
        dy = n[k] - y
        u = (dx * dx + dy * dy) / R2
        q = math.exp(-u)
        ex[k] = q
        if model == 0:
            h = W * q
        else:
            h = W * q * (1.0 - u)
        r = (h - z[k]) * inv_sigma
        s += r * r
    p = 0.0
    for i in range(4):
        for j in range(4):
            p += (th[i] - mu0[i]) * info0[i, j] * (th[j] - mu0[j])
    return s + p


@_jit
def _normal_equations(model, th, e, n, z, inv_sigma, ex, A, g, resid):
    """A = J^T J (J = jac / sigma), g = J^T r (r = (h - z) / sigma) from the kept exponentials;
    the raw residuals h - z go to ``resid``. The sums run in scalars (registers, not the
    arrays' memory), each term and its order as before: the same bits."""
    W, R, x, y = th[0], th[1], th[2], th[3]
    R2 = R * R
    R3 = R2 * R
    g0 = g1 = g2 = g3 = 0.0
    a00 = a01 = a02 = a03 = a11 = a12 = a13 = a22 = a23 = a33 = 0.0
    for k in range(z.size):
        dx = e[k] - x
        dy = n[k] - y
        d2 = dx * dx + dy * dy
        q = ex[k]
        if model == 0:      # eq. 3.34 and wharington_jacobian
            h = W * q
            J0 = q
            J1 = 2.0 * h * d2 / R3
            J2 = 2.0 * h * dx / R2
            J3 = 2.0 * h * dy / R2
        else:               # eq. 3.35 and gedeon_jacobian
            u = d2 / R2
            h = W * q * (1.0 - u)
            dz_du = W * q * (u - 2.0)
            J0 = q * (1.0 - u)
            J1 = dz_du * (-2.0 * u / R)
            J2 = dz_du * (-2.0 * dx / R2)
            J3 = dz_du * (-2.0 * dy / R2)
        rr = h - z[k]
        resid[k] = rr
        r = rr * inv_sigma
        j0 = J0 * inv_sigma
        j1 = J1 * inv_sigma
        j2 = J2 * inv_sigma
        j3 = J3 * inv_sigma
        g0 += j0 * r
        a00 += j0 * J0 * inv_sigma
        a01 += j0 * J1 * inv_sigma
        a02 += j0 * J2 * inv_sigma
        a03 += j0 * J3 * inv_sigma
        g1 += j1 * r
        a11 += j1 * J1 * inv_sigma
        a12 += j1 * J2 * inv_sigma
        a13 += j1 * J3 * inv_sigma
        g2 += j2 * r
        a22 += j2 * J2 * inv_sigma
        a23 += j2 * J3 * inv_sigma
        g3 += j3 * r
        a33 += j3 * J3 * inv_sigma
    g[0], g[1], g[2], g[3] = g0, g1, g2, g3
    A[0, 0], A[0, 1], A[0, 2], A[0, 3] = a00, a01, a02, a03
    A[1, 0], A[1, 1], A[1, 2], A[1, 3] = a01, a11, a12, a13
    A[2, 0], A[2, 1], A[2, 2], A[2, 3] = a02, a12, a22, a23
    A[3, 0], A[3, 1], A[3, 2], A[3, 3] = a03, a13, a23, a33


@_jit
def _solve_map(model, e, n, z, start, mu0, info0, sigma, lo, hi, max_iter, step_tol, theta, ex):
    """thermal_fit._solve_map: LM from ``start``; theta (out), returns (cost, converged)."""
    inv_sigma = 1.0 / sigma
    for i in range(4):
        theta[i] = min(max(start[i], lo[i]), hi[i])
    c0 = _cost(model, theta, e, n, z, inv_sigma, mu0, info0, ex)
    ex_c = np.empty(z.size)
    resid = np.empty(z.size)
    A = np.empty((4, 4))
    Ad = np.empty((4, 4))
    g = np.empty(4)
    mg = np.empty((4, 1))
    dth = np.empty((4, 1))
    M = np.empty((4, 5))
    cand = np.empty(4)
    lam = 1e-3
    converged = False
    c1 = c0
    for _ in range(max_iter):
        _normal_equations(model, theta, e, n, z, inv_sigma, ex, A, g, resid)
        for i in range(4):
            for j in range(4):
                A[i, j] += info0[i, j]
                g[i] += info0[i, j] * (theta[j] - mu0[j])
        for i in range(4):
            mg[i, 0] = -g[i]
        step_ok = False
        for _t in range(12):
            for i in range(4):
                for j in range(4):
                    Ad[i, j] = A[i, j]
                Ad[i, i] = A[i, i] + lam * A[i, i]
            if not _solve4(Ad, mg, dth, M):
                lam *= 10.0
                continue
            for i in range(4):
                cand[i] = min(max(theta[i] + dth[i, 0], lo[i]), hi[i])
            c1 = _cost(model, cand, e, n, z, inv_sigma, mu0, info0, ex_c)
            if c1 < c0:
                step_ok = True
                break
            lam *= 10.0
        if not step_ok:
            converged = True
            break
        small = True
        for i in range(4):
            if not abs(cand[i] - theta[i]) <= step_tol[i]:
                small = False
        small = small or c0 - c1 <= 1e-6 * c0
        for i in range(4):
            theta[i] = cand[i]
        ex[:] = ex_c
        c0 = c1
        lam = max(lam / 10.0, 1e-9)
        if small:
            converged = True
            break
    return c0, converged


@_jit
def _autocorrelation_time(res, max_lag):
    """thermal_fit._autocorrelation_time (Sokal's window at rho < 0.05)."""
    m = res.size
    if m < 4:
        return 1.0
    mean = 0.0
    for k in range(m):
        mean += res[k]
    mean /= m
    r = res - mean
    v = 0.0
    for k in range(m):
        v += r[k] * r[k]
    if v <= 0:
        return 1.0
    tau = 1.0
    for lag in range(1, min(max_lag, m // 2)):
        s = 0.0
        for k in range(m - lag):
            s += r[k] * r[k + lag]
        rho = s / v
        if rho < 0.05:
            break
        tau += 2.0 * rho
    return tau


@_jit
def map_fit(model, e, n, z, starts, mu0, info0, sigma0, lo, hi, max_iter, step_tol, out_theta, out_cov):
    """fit_thermal's two passes from ``starts [k, 4]``; fills theta and the Laplace covariance
    (before the position error is added); returns (sigma, n_eff, converged)."""
    m = z.size
    ex = np.empty(m)
    ex_best = np.empty(m)
    th = np.empty(4)
    th_best = np.empty(4)
    sigma = sigma0
    n_eff = float(m)
    converged = False
    resid = np.empty(m)
    A = np.empty((4, 4))
    g = np.empty(4)
    n_starts = starts.shape[0]
    for _pass in range(2):
        best = np.inf
        first = True
        conv_best = False
        for s in range(n_starts if _pass == 0 else 1):
            x0 = starts[s] if _pass == 0 else th_best.copy()
            c, conv = _solve_map(model, e, n, z, x0, mu0, info0, sigma, lo, hi, max_iter, step_tol, th, ex)
            if first or c < best:          # Python's min(): the first of equal costs
                best = c
                conv_best = conv
                th_best[:] = th
                ex_best[:] = ex
                first = False
        converged = conv_best
        # residuals at the optimum, from its exponentials
        _normal_equations(model, th_best, e, n, z, 1.0, ex_best, A, g, resid)
        ss = 0.0
        for k in range(m):
            ss += resid[k] * resid[k]
        rms = math.sqrt(ss / m)
        n_eff = m / _autocorrelation_time(resid, 200)
        sigma = max(rms, 0.05) * math.sqrt(m / max(n_eff, 1.0))
    inv_sigma = 1.0 / sigma
    _normal_equations(model, th_best, e, n, z, inv_sigma, ex_best, A, g, resid)
    for i in range(4):
        for j in range(4):
            A[i, j] += info0[i, j]
    # the inverse (np.linalg.inv is gesv against the identity too)
    if not _solve4(A, np.eye(4), out_cov, np.empty((4, 8))):
        out_cov[:, :] = np.nan
    for i in range(4):
        for j in range(i + 1, 4):
            s = 0.5 * (out_cov[i, j] + out_cov[j, i])
            out_cov[i, j] = s
            out_cov[j, i] = s
    out_theta[:] = th_best
    return sigma, n_eff, converged


@_jit
def _rts_mean_step(m, P, qdiag, drift, ms, k, Pp, Ct, GkT, M, dm):
    """The RTS backward step ``k`` for the smoothed mean, from ``ms[k + 1]`` into ``ms[k]``;
    leaves ``Pp`` (the predicted covariance) and ``GkT`` (the gain's transpose) for
    :func:`rts_backward`'s covariance. One step for both passes, so their means are the same bits."""
    for i in range(4):
        for j in range(4):
            s = 0.5 * (P[k, i, j] + P[k, j, i])     # the sigma points' covariance: sym(P_k)
            Ct[j, i] = s
            Pp[j, i] = s
        Pp[i, i] += qdiag[k + 1, i]
    # G = C Pp^-1: G^T = solve(Pp^T, C^T) (urts_smooth's solve; Pp, C symmetric)
    if not _solve4(Pp, Ct, GkT, M):
        GkT[:, :] = np.nan
    Gk = GkT.T
    for i in range(4):
        mp = m[k, i]
        if i == 2:
            mp += drift[k + 1, 0]
        elif i == 3:
            mp += drift[k + 1, 1]
        dm[i] = ms[k + 1, i] - mp
    for i in range(4):
        s = 0.0
        for j in range(4):
            s += Gk[i, j] * dm[j]
        ms[k, i] = m[k, i] + s


@_jit
def rts_backward(m, P, qdiag, drift, link, skip, ms, Ps, G):
    """The RTS backward pass for the drift dynamics (module docstring), in place on
    ``ms``/``Ps`` (copies of ``m``/``P``) and ``G`` (zeros). ``qdiag [T, 4]`` is the
    process noise's diagonal, ``drift [T, 2]`` the centre's move into each step,
    ``link[k]``: step k+1 continues step k's piece, ``skip[k]``: step k did nothing."""
    T = m.shape[0]
    Pp = np.empty((4, 4))
    Ct = np.empty((4, 4))
    GkT = np.empty((4, 4))
    M = np.empty((4, 8))
    dm = np.empty(4)
    D = np.empty((4, 4))
    GD = np.empty((4, 4))
    for k in range(T - 2, -1, -1):
        if not link[k]:
            continue
        if skip[k + 1]:
            for i in range(4):
                for j in range(4):
                    G[k, i, j] = 1.0 if i == j else 0.0
                    Ps[k, i, j] = Ps[k + 1, i, j]
                ms[k, i] = ms[k + 1, i]
            continue
        # the mean (and Pp, G_k^T, which the covariance needs next)
        _rts_mean_step(m, P, qdiag, drift, ms, k, Pp, Ct, GkT, M, dm)
        Gk = GkT.T
        for i in range(4):
            for j in range(4):
                G[k, i, j] = Gk[i, j]
                D[i, j] = Ps[k + 1, i, j] - Pp[i, j]
        for i in range(4):
            for j in range(4):
                s = 0.0
                for l in range(4):
                    s += Gk[i, l] * D[l, j]
                GD[i, j] = s
        for i in range(4):
            for j in range(4):
                s = 0.0
                for l in range(4):
                    s += GD[i, l] * Gk[j, l]
                D[i, j] = P[k, i, j] + s
        for i in range(4):
            for j in range(4):
                Ps[k, i, j] = 0.5 * (D[i, j] + D[j, i])
    return ms


@_jit
def rts_pieces_means(m, P, qdiag, drift, pieces, ms):
    """:func:`rts_backward`'s smoothed means over each piece ``[a, b)`` of ``pieces [k, 2]``
    on its own (no reset or skipped step inside a piece: the trusted stage's pieces between
    soft resets), in one call: ``ms[a:b]`` gets ``m[a:b]`` and then the backward pass. The
    means need the gains, which need only the filtered covariances, so the smoothed
    covariances are not computed (the stage keeps none); the means are rts_backward's, the
    same operations, the same bits. Rows of ``ms`` outside the pieces are left alone."""
    Pp = np.empty((4, 4))
    Ct = np.empty((4, 4))
    GkT = np.empty((4, 4))
    M = np.empty((4, 8))
    dm = np.empty(4)
    for p in range(pieces.shape[0]):
        a = pieces[p, 0]
        b = pieces[p, 1]
        for k in range(a, b):
            for i in range(4):
                ms[k, i] = m[k, i]
        for k in range(b - 2, a - 1, -1):
            _rts_mean_step(m, P, qdiag, drift, ms, k, Pp, Ct, GkT, M, dm)
    return ms


@_jit
def fit_climbs(model, ea, na, w, spans, starts, n_starts, mu0, info0, sigma0, lo, hi, max_iter, step_tol,
               out_theta, out_cov, out_stats):
    """:func:`map_fit` for every climb of a flight in one call (the trusted stage's fits,
    :func:`.thermal_fit.fit_thermals`). Climb ``c`` takes the samples ``spans[c, 0]`` to
    ``spans[c, 1]`` (inclusive) of ``ea``/``na``/``w`` whose three values are finite
    (fit_thermal's mask, in order), starts from ``starts[c, :n_starts[c]]`` with the prior
    ``mu0[c]``, ``info0[c]``; fills ``out_theta[c]``, ``out_cov[c]`` and ``out_stats[c]`` =
    (samples, sigma, n_eff, converged). A climb with fewer than 6 such samples is not
    fitted (``out_stats[c, 0] < 6``: the caller raises fit_thermal's error)."""
    k = spans.shape[0]
    m_max = 1
    for c in range(k):
        m_max = max(m_max, spans[c, 1] - spans[c, 0] + 1)
    e = np.empty(m_max)
    n = np.empty(m_max)
    z = np.empty(m_max)
    for c in range(k):
        m = 0
        for i in range(spans[c, 0], spans[c, 1] + 1):
            if math.isfinite(ea[i]) and math.isfinite(na[i]) and math.isfinite(w[i]):
                e[m] = ea[i]
                n[m] = na[i]
                z[m] = w[i]
                m += 1
        out_stats[c, 0] = m
        if m < 6:
            continue
        sig, n_eff, conv = map_fit(model, e[:m], n[:m], z[:m], starts[c, :n_starts[c]], mu0[c], info0[c], sigma0,
                                   lo, hi, max_iter, step_tol, out_theta[c], out_cov[c])
        out_stats[c, 1] = sig
        out_stats[c, 2] = n_eff
        out_stats[c, 3] = 1.0 if conv else 0.0
    return k


@_jit_inline
def _rts_air_gain(P, q, j, M, GkT):
    """The RTS gain of step ``j`` (its transpose into ``GkT``) for the air-mass frame's drift
    dynamics: ``sym(P_j)``, its sum with the process noise and the right-hand sides written
    straight into the elimination's array ``M [4, 8]``, then :func:`_solve4`'s elimination
    and back substitution (:func:`_eliminate4`, :func:`_back4`). It needs the filter's
    covariance alone, not the smoothed mean, so a piece's gains are independent of each other."""
    for i in range(4):
        for c in range(4):
            v = 0.5 * (P[j, c, i] + P[j, i, c])    # Ct[c, i] = Pp[c, i] = sym(P_j)[i, c]
            M[i, 4 + c] = v
            M[i, c] = v
        M[i, i] += q[j + 1, i]
    if _eliminate4(M, 8):
        _back4(M, 4, GkT)
    else:
        GkT[:, :] = np.nan


@_jit
def rts_pieces_frame(state, P, t, de, dn, pn, scaling, pieces, ms_air, ms_ground):
    """The trusted stage's smoother (``offline._PieceSmoother`` on the compiled kernels)
    from the filter's own history: each piece ``[a, b)`` of ``pieces [k, 3]``, smoothed from
    its end back to its row ``pieces[p, 2]`` (``a`` for all of it; a backward pass, so the
    rows it reaches are those of the whole piece's, the same bits), moved into the frame
    drifting with the air (``state - (0, 0, de, dn)``, ``de``/``dn`` the wind's displacement
    at each step), its process noise ``pn * noise_scale(t_k - t_{k-1})`` (``scaling``: the
    index in presets.NOISE_SCALINGS: 1, sqrt(dt), dt), the zero drift of the air-mass frame,
    and then :func:`rts_pieces_means`' backward pass (the same steps, the same bits). The
    smoothed means go to ``ms_air`` and, the displacement added back, to ``ms_ground``;
    every other row of both is NaN (those of a piece below its stop row too)."""
    T = state.shape[0]
    for k in range(T):
        for i in range(4):
            ms_air[k, i] = np.nan
            ms_ground[k, i] = np.nan
    L = 1
    for p in range(pieces.shape[0]):
        L = max(L, pieces[p, 1] - pieces[p, 0])
    m = np.empty((L, 4))
    q = np.empty((L, 4))
    G = np.empty((L, 4, 4))    # a piece's gains (transposed), all of them before the means
    GkT = np.empty((4, 4))
    M = np.empty((4, 8))
    for p in range(pieces.shape[0]):
        b = pieces[p, 1]
        a = pieces[p, 2]     # the rows below it are not needed: the piece's pass from its end down to here
        for k in range(a, b):
            j = k - a
            m[j, 0] = state[k, 0]
            m[j, 1] = state[k, 1]
            m[j, 2] = state[k, 2] - de[k]
            m[j, 3] = state[k, 3] - dn[k]
            if k > 0:
                dt = t[k] - t[k - 1]
                s = 1.0 if scaling == 0 else (math.sqrt(dt) if scaling == 1 else dt)
                for i in range(4):
                    q[j, i] = pn[i] * s
        ms = ms_air[a:b]
        for j in range(b - a):
            for i in range(4):
                ms[j, i] = m[j, i]
        Pk = P[a:b]
        # the gains first (independent of each other and of the means: the CPU overlaps their
        # eliminations, about 20 % less time), then the means; the same operations, the same bits
        for j in range(b - a - 2, -1, -1):
            _rts_air_gain(Pk, q, j, M, GkT)
            for i in range(4):
                for c in range(4):
                    G[j, i, c] = GkT[i, c]
        for j in range(b - a - 2, -1, -1):
            # _rts_mean_step's update with the zero drift (+ 0.0) and the gain from G
            dm0 = ms[j + 1, 0] - m[j, 0]
            dm1 = ms[j + 1, 1] - m[j, 1]
            dm2 = ms[j + 1, 2] - (m[j, 2] + 0.0)
            dm3 = ms[j + 1, 3] - (m[j, 3] + 0.0)
            for i in range(4):
                s = 0.0
                s += G[j, 0, i] * dm0
                s += G[j, 1, i] * dm1
                s += G[j, 2, i] * dm2
                s += G[j, 3, i] * dm3
                ms[j, i] = m[j, i] + s
        for k in range(a, b):
            ms_ground[k, 0] = ms_air[k, 0]
            ms_ground[k, 1] = ms_air[k, 1]
            ms_ground[k, 2] = ms_air[k, 2] + de[k]
            ms_ground[k, 3] = ms_air[k, 3] + dn[k]
    return ms_air

