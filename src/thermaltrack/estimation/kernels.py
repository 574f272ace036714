"""Compiled fast paths of the thermal filter (numba), equal to :func:`thermal_step_reference`.

Three entry points, all implementing exactly the reference step (soft-reset test on the
reported state before the update, reset and then predict + update the same sample,
clamps in ``"state"`` or ``"output"`` mode, NaN samples skipped, process noise
``"per_step"``, ``"sqrt_dt"`` or ``"per_second"``, Wharington or Gedeon):

- :func:`stream_update` one filter, one sample, callable from Python with one numba
  dispatch (about half a microsecond of call overhead on the benchmark machine);
- :func:`run_filters` a whole flight ``[T]`` or many independent filters ``[T, M]``,
  returning the per-step history;
- :func:`batch_update` one sample for each of ``M`` filters (the streaming batch).

Speed. The batched driver lays filters across SIMD lanes: a chunk of ``LANES`` filters
is held as a structure of arrays for the whole run, and the plain update (no first
placement, no NaN, clearly no soft reset, P- positive definite) is straight-line code in
a loop over lanes that LLVM vectorises; the exp is the module's own (:func:`_exp`,
within 1.5 ulp of the exact value, 2 ulp of numpy's) because a libm call per value blocks vectorisation. Filters
whose step is anything else go through the full one-filter step :func:`_step` right
after, so the rules are written once. Chunks run in parallel threads. Both paths share
:func:`_core`, so one filter gets the same bits whichever way it is run (tested).
One filter over a whole flight (:func:`run_filters` with ``M == 1``) is a serial chain
instead, each step waiting for the previous covariance: its loop (compiled per model
by :func:`_make_run_one`) keeps the state in registers, and :func:`_core8` evaluates
the eight sigma points in a loop that LLVM vectorises across them; the same operations
in the same order as :func:`_core`, so the same bits again (tested).

Formulation. The same closed form in sigma-point differences as the generic UKF
(:mod:`thermaltrack.estimation.ukf`): with D_j = h(X_j) - h(X_0) (j = 1..2N) and equal
non-central weights w,

    z_hat = h(X_0) + delta,  delta = w sum_j D_j
    Pz    = w sum_j D_j^2 - 2 delta^2 + c delta^2 + Rn          (c = sum of Wc)
    Pxz   = w sum_j E_j D_j - 2 eps delta + c eps delta        (E_j = X_j - X_0, eps = w sum_j E_j)

the same formulation as the reference, so the two agree to rounding (the kernels sum
the differences unweighted and scale by w once, and multiply by 1/Pz: ulp-level changes).
The 4x4 Cholesky factor is written out in closed form, from the LDL^T factorisation
(two chained reciprocals, the four square roots alongside: a shorter chain for one
filter, whose steps cannot overlap; a 2x2 block form with the reciprocals side by side
was tried and dropped: it lost backward stability on ill-conditioned matrices); when a
predicted covariance is not numerically positive definite the factor falls back, for
that filter, to the clipped
eigendecomposition of :func:`~thermaltrack.estimation.sigma_points.matrix_sqrt`, which
falls back per matrix too.

State layout. A filter is a row of ``WIDTH`` float64 (``new_state``): mean, covariance,
an initialised flag, counters, what the last update did, the reported (clamped) state,
and scratch space, so that one row is all a kernel touches. The preset becomes a
parameter vector (``pack_params``).

Drift (:mod:`thermaltrack.estimation.contract`). Each driver also takes the air mass's
velocity: the centre moves by wind x dt first in every step (:func:`_drift`; in the
lanes driver before the plain update, in the one-filter loop on the register copy), a
refused wind (non-finite, faster than ``MAX_WIND_MPS``) is no drift and counted in the
row's ``N_BAD_WIND``. Without a wind (``None`` or all zero) the drivers run the
calm-air code unchanged, so calm air keeps its bits; the streaming entry has a twin,
:func:`stream_update_wind`, so the calm call keeps its cost.

Compilation is lazy: this module is imported by :class:`ThermalUKF` on first use, not by
``import thermaltrack``, and the kernels compile on first call (``cache=True`` keeps
the machine code between sessions). Without numba the same functions run as plain
Python (correct, slow); :class:`ThermalUKF` then uses the numpy reference instead
(``NUMBA_UNAVAILABLE_REASON`` says why).

Why this module is long: the compiled paths are one unit that must give the same bits
(tested): they share the state row's layout, the parameter vector and the inlined helpers
(the exp, the closed-form factor, the guard's decision), which numba freezes as this
module's globals when it compiles; split, every piece would import the others' private layout.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..constants import MAX_WIND_MPS, MIN_PIVOT_RATIO, MIN_VARIANCE_RATIO
from ..models.filter_models import FilterModel, gedeon_from_d2, wharington_from_d2
from ..presets import NOISE_SCALINGS, ThermalFilterPreset
from .contract import REASON_GATED, REASON_NOT_FINITE, REASON_NOT_PD
from .sigma_points import MerweScaledSigmaPoints
from .thermal_step import pivots_above

try:
    import numba as _numba

    NUMBA_AVAILABLE = True
    NUMBA_UNAVAILABLE_REASON = ""
except ImportError as _exc:  # pragma: no cover - exercised only without the extra
    _numba = None
    NUMBA_AVAILABLE = False
    NUMBA_UNAVAILABLE_REASON = (
        f"numba is not installed ({_exc}); the compiled kernels need the 'fast' extra "
        "(from a clone: pip install -e \".[fast]\"). Falling back to the numpy reference."
    )

__all__ = [
    "NUMBA_AVAILABLE",
    "NUMBA_UNAVAILABLE_REASON",
    "WIDTH",
    "supports_model",
    "pack_params",
    "new_state",
    "stream_update",
    "stream_update_at",
    "stream_update_wind",
    "stream_update_wind_at",
    "batch_update",
    "run_filters",
    "STATUS_UPDATED",
    "STATUS_RESET",
    "STATUS_SKIPPED",
    "STATUS_GATED",
    "STATUS_GUARDED",
    "STATUS_BAD_DT",
]

from .kernel_layout import (  # noqa: F401  the layouts and the packing, numba-free (kernel_layout.py)
    _Q, _SCALING, _RN, _W0, _R0, _P0, _WLO, _WHI, _RLO, _RHI, _CLAMP_STATE, _HAS_RESET, _RESET_FACTOR, _RESET_MIN,
    _GAMMA, _WI, _CSUM, _MODEL, _GATE, _PIVOT, _VRATIO, N_PARAMS, X0, P0, INIT, N_UPDATES, N_SKIPPED, N_RESETS,
    PRED, INNOV, INNOV_VAR, SOFT_RESET, SKIPPED, REP, _PP, _L, N_BAD_WIND, N_GATED, N_GUARDED, REASON, WIDTH,
    USE_UPDATE, STATUS_UPDATED, STATUS_RESET, STATUS_SKIPPED, STATUS_GATED, STATUS_GUARDED, STATUS_BAD_DT,
    supports_model, pack_params, new_state, _EMPTY_STATE, _EMPTY_COV, _EMPTY_1, _EMPTY_B, _wind_inputs,
)

#: above this many filters a streaming batch update runs in parallel threads
PARALLEL_MIN_FILTERS = 2048


def _jit(*args, **kwargs):
    """``numba.njit(cache=True)`` when numba is there, else the plain Python function."""
    if _numba is None:  # pragma: no cover
        return lambda f: f
    kwargs.setdefault("cache", True)
    return _numba.njit(*args, **kwargs)


def _prange(n):  # pragma: no cover - replaced by numba.prange when compiled
    return range(n)


if _numba is not None:
    _prange = _numba.prange  # noqa: F811


# -- exp ----------------------------------------------------------------------------------
# A vectorisable exp: numba calls libm's exp one value at a time, which keeps LLVM from
# laying filters across SIMD lanes. Cody-Waite reduction x = k ln2 + r, |r| <= ln2 / 2,
# then Taylor to degree 13 (truncation below 6e-18 relative) and the 2^k scale put
# together from its bits. Fused multiply-adds (each rounded once) and Estrin's scheme
# keep its latency short: one filter's step waits for it. Within 1.5 ulp of the exact
# value (1.19 measured at worst) and 2 ulp of numpy's (tests/test_kernels.py); the same
# arithmetic in every lane, so a filter gets the same bits on every path.
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # 0x3fe62e42fee00000: k * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_SHIFTER = 6755399441055744.0  # 1.5 * 2^52: (v + S) - S rounds v to an integer
_C = tuple(1.0 / math.factorial(k) for k in range(14))
_C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9, _C10, _C11, _C12, _C13 = _C[2:]

# Two LLVM instructions numba does not expose, each an intrinsic (here _bits_as_f64 and _fma,
# below _as_pointer for the streaming entry): what they share is numba's protocol of an
# intrinsic (a typer that checks the argument types and returns the signature and a codegen),
# not a computation; one instruction each, nothing to share between them.
if _numba is not None:
    from llvmlite import ir as _ir
    from numba.core import types as _nbtypes
    from numba.extending import intrinsic as _intrinsic

    @_intrinsic
    def _bits_as_f64(typingctx, bits):
        """The float64 whose IEEE bits are the int64 ``bits`` (an LLVM bitcast: free)."""
        if not isinstance(bits, _nbtypes.Integer):
            return None

        def codegen(context, builder, signature, args):
            return builder.bitcast(builder.sext(args[0], _ir.IntType(64)) if bits.bitwidth < 64 else args[0],
                                   _ir.DoubleType())

        return _nbtypes.float64(bits), codegen

    @_intrinsic
    def _fma(typingctx, a, b, c):
        """a * b + c rounded once (llvm.fma: one instruction where the CPU has FMA)."""
        if not all(isinstance(t, _nbtypes.Float) for t in (a, b, c)):
            return None

        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return _nbtypes.float64(_nbtypes.float64, _nbtypes.float64, _nbtypes.float64), codegen

else:  # pragma: no cover
    import struct

    def _fma(a, b, c):  # rounded twice: the plain-Python fallback is correct, not bit-equal
        return a * b + c

    def _bits_as_f64(bits):
        return struct.unpack("<d", struct.pack("<q", int(bits)))[0]


@_jit(inline="always")
def _exp(x):
    """exp(x) for float64 ``x``, branch-free; NaN in, NaN out; 0 below -745.2, inf above 709.8.

    Why not ``math.exp``: numba calls libm one value at a time, which blocks the lanes
    loop's vectorisation; this one (Cody-Waite reduction, degree-13 polynomial by Estrin's
    scheme in fused multiply-adds) is within 1.5 ulp of the exact value and 2 of numpy's
    (tested). Measured (docs/performance.md, "One filter over a flight"): one filter's
    step 0.25 -> ~0.20 us with the fused, Estrin form, and the batched run 23.7 -> 32.6 M
    updates/s in the same minutes.
    """
    # the range is decided at the end (two selects on a comparison made early), not by
    # clamping x first: a clamp would sit on the step's chain between the division and
    # the reduction. Inside [-746, 710] every operation is as it would be after a clamp.
    kf = _fma(x, _LOG2E, _SHIFTER) - _SHIFTER
    r = _fma(-kf, _LN2_LO, _fma(-kf, _LN2_HI, x))
    # exp(r) = 1 + r P(r), P = 1 + r/2! + ... + r^12/13! by Estrin's scheme (depth 4
    # instead of 12), then one fused multiply-add: P's rounding is scaled by |r| <= 0.35
    r2 = r * r
    r4 = r2 * r2
    r8 = r4 * r4
    a0 = _fma(_C2, r, 1.0)
    a1 = _fma(_C4, r, _C3)
    a2 = _fma(_C6, r, _C5)
    a3 = _fma(_C8, r, _C7)
    a4 = _fma(_C10, r, _C9)
    a5 = _fma(_C12, r, _C11)
    b0 = _fma(a1, r2, a0)
    b1 = _fma(a3, r2, a2)
    b2 = _fma(a5, r2, a4)
    q = _fma(_fma(_C13, r4, b2), r8, _fma(b1, r4, b0))
    q = _fma(q, r, 1.0)
    # k within the exponent's range whatever x is (NaN, +-inf, huge), off the chain: two
    # selects, NaN taking the lower bound (the result is NaN already)
    kf = kf if kf > -1080.0 else -1080.0
    kf = kf if kf < 1030.0 else 1030.0
    ki = np.int64(kf)
    k1 = ki >> 1
    k2 = ki - k1  # two normal powers of two, so a subnormal result is rounded once
    v = q * _bits_as_f64((k1 + 1023) << 52) * _bits_as_f64((k2 + 1023) << 52)
    if x < -746.0:  # exp(-746) rounds to 0 already
        v = 0.0
    if x > 710.0:  # overflows to inf already
        v = math.inf
    return v


# -- the step -----------------------------------------------------------------------------
@_jit(inline="always")
def _finite(v):
    """Whether ``v`` is finite, as one subtraction and one comparison: ``v - v`` is 0.0 for
    every finite ``v`` and NaN for a NaN or an infinity (inf - inf), and NaN == 0.0 is False.
    Branch-free arithmetic, combined with ``&`` (no short circuit), so the lanes driver's
    plain update stays straight-line code; inlined, it compiles to what the kernels wrote
    out in place before (``x - x == 0.0``)."""
    return v - v == 0.0


@_jit(inline="always")
def _h(gedeon, W, R, x, y, e, n):
    """Measurement at the aircraft (e, n) for one sigma point, as the reference evaluates it."""
    dx = e - x
    dy = n - y
    d2 = _fma(dy, dy, dx * dx)  # fused: dx^2 is ready first (a sigma point's y comes last)
    u = d2 / (R * R)  # eq. 3.34-3.35; -d2 / R^2 == -(d2 / R^2) exactly
    hw = W * _exp(-u)
    return hw * (1.0 - u) if gedeon else hw


@_jit(inline="always")
def _clip(v, lo, hi):
    # np.clip semantics: NaN stays NaN
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@_jit(inline="always")
def _place(p, s, e, n):
    """Reset the filter to [W0, R0, e, n] with P0 (preset.initial_state / initial_covariance)."""
    s[X0] = p[_W0]
    s[X0 + 1] = p[_R0]
    s[X0 + 2] = e
    s[X0 + 3] = n
    for k in range(16):
        s[P0 + k] = 0.0
    for i in range(4):
        s[P0 + 5 * i] = p[_P0 + i]


@_jit
def _eigen_factor(s):
    """Clipped eigen factor V sqrt(max(lambda, 0)) of the scratch covariance into the scratch factor."""
    A = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            A[i, j] = s[_PP + 4 * i + j]
    lam, V = np.linalg.eigh(A)
    for i in range(4):
        for j in range(4):
            s[_L + 4 * i + j] = V[i, j] * math.sqrt(max(lam[j], 0.0))


@_jit(inline="always")
def _noise_scale(mode, dt):
    """1, sqrt(dt) or dt (presets.NOISE_SCALINGS order)."""
    return dt if mode == 2.0 else (math.sqrt(dt) if mode == 1.0 else 1.0)


@_jit(inline="always")
def _factor(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33):
    """The lower Cholesky factor of a 4x4 (lower triangle given), written out; returns
    (ok, l00, l10, l20, l30, l11, l21, l31, l22, l32, l33). ``ok`` is False when the
    matrix is not numerically positive definite (a pivot <= 0 or NaN, as LAPACK's potrf
    decides)."""
    # The Cholesky factor from the LDL^T factorisation: the pivots d_j (the squared
    # diagonal of the factor) and the unit-triangular columns, with column j of the factor
    # the unit column scaled by sqrt(d_j) (equal up to rounding); the four square roots run
    # alongside. One filter's step waits for the last pivot, so the chain is cut short:
    # 1/d1 = p00 / det2 (det2 = p00 p11 - p10^2, as accurate as d1 itself) starts with
    # 1/p00 instead of after it, and d3 = det(S) / d2 from the trailing 2x2 Schur
    # complement S (as accurate as S11 - t32^2 / d2): two reciprocals on the chain, not three.
    i0 = 1.0 / p00
    det2 = _fma(p00, p11, -(p10 * p10))  # fused: the last operation of each is on the chain
    u10 = p10 * i0
    u20 = p20 * i0
    u30 = p30 * i0
    d1 = p11 - u10 * p10
    t21 = p21 - u20 * p10
    t31 = p31 - u30 * p10
    i1 = p00 * (1.0 / det2)
    u21 = t21 * i1
    u31 = t31 * i1
    d2 = _fma(-u21, t21, p22 - u20 * p20)
    t32 = _fma(-u31, t21, p32 - u30 * p20)
    s33 = _fma(-u31, t31, p33 - u30 * p30)
    i2 = 1.0 / d2
    u32 = t32 * i2
    d3 = _fma(d2, s33, -(t32 * t32)) * i2
    l00 = math.sqrt(p00)
    l10 = u10 * l00
    l20 = u20 * l00
    l30 = u30 * l00
    l11 = math.sqrt(d1)
    l21 = u21 * l11
    l31 = u31 * l11
    l22 = math.sqrt(d2)
    l32 = u32 * l22
    l33 = math.sqrt(d3)
    # an infinite d3 (d2 rounded to a tiny pivot) is not a pivot either
    ok = (p00 > 0.0) & (d1 > 0.0) & (d2 > 0.0) & (d3 > 0.0) & (d3 < math.inf)
    return ok, l00, l10, l20, l30, l11, l21, l31, l22, l32, l33


# -- the guard and the innovation gate (issue 12) -----------------------------------------
# After every update, before anything is written: a sample whose normalized innovation
# squared nu^2 / Pz is above the preset's gate is not used (the filter predicts over the
# step, its mean kept); an update whose state, covariance, nu or Pz is not finite, or whose
# covariance is not positive definite with every pivot above MIN_PIVOT_RATIO of its
# diagonal entry (leading principal minors: no division), is undone.
# thermal_step.update_decision is the same rule in numpy, the same operations in the same
# order (no fused operations here), so both backends decide alike. Branch-free: the lanes
# driver runs it in every lane.
@_jit(inline="always")
def _finite10(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33):
    """All ten entries of a covariance's lower triangle finite."""
    return (_finite(p00) & _finite(p10) & _finite(p11) & _finite(p20)
            & _finite(p21) & _finite(p22) & _finite(p30) & _finite(p31)
            & _finite(p32) & _finite(p33))  # fmt: skip


#: thermal_step.pivots_above, the one test of the pivots, compiled and inlined here
_pivots_above = _jit(inline="always")(pivots_above)


@_jit(inline="always")
def _cov_ok(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, rel):
    """A covariance (lower triangle) finite and positive definite with margin: every LDL^T
    pivot d_k > rel P_kk (:func:`~thermaltrack.estimation.thermal_step.pivots_above`, no
    division: the lanes are bound by their divisions). A NaN or infinite entry fails the
    finite test."""
    return (_finite10(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33)
            & _pivots_above(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, rel))


@_jit(inline="always")
def _decide(gate, rel, vrel, W, R, x, y, q00, q10, q11, q20, q21, q22, q30, q31, q32, q33, nu, Pz,
            pp00, pp11, pp22, pp33):  # fmt: skip
    """USE_UPDATE, REASON_GATED, REASON_NOT_FINITE or REASON_NOT_PD, for the
    update's (clamped) state, covariance, innovation and its variance; ``pp..`` the
    predicted variances (a variance below ``vrel`` of its prediction is not resolved: not PD)."""
    gated = nu * nu > gate * Pz  # False for a NaN: then it is not finite
    fin = (_finite(W) & _finite(R) & _finite(x) & _finite(y)
           & _finite(nu) & _finite(Pz))  # fmt: skip
    pd = _cov_ok(q00, q10, q11, q20, q21, q22, q30, q31, q32, q33, rel)
    pd = pd & (q00 > vrel * pp00) & (q11 > vrel * pp11) & (q22 > vrel * pp22) & (q33 > vrel * pp33)
    qfin = _finite10(q00, q10, q11, q20, q21, q22, q30, q31, q32, q33)
    # int64, not the literals: numba's ahead-of-time compiler (kernel_aot.py) does not
    # unify the four literal types as the JIT does
    out = np.int64(USE_UPDATE)
    if not pd:
        out = np.int64(REASON_NOT_PD)
    if not (fin & qfin):
        out = np.int64(REASON_NOT_FINITE)
    if gated:
        out = np.int64(REASON_GATED)
    return out


@_jit(inline="always")
def _finish(ok, W, R, x, y, p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, z, w, c, rn, h0,
            SD, SDD, SE0, SE1, SE2, SE3, SED0, SED1, SED2, SED3):  # fmt: skip
    """The update from the sums over the sigma points (see :func:`_core`)."""
    # unscented transform in differences (eq. 3.23-3.25), equal non-central weights w;
    # -2 delta^2 + c delta^2 as one (c - 2) delta^2, with (c - 2) w a constant so that cd
    # and delta are one multiply each from SD (the step waits for Pz)
    delta = w * SD
    cd = ((c - 2.0) * w) * SD
    Pz = _fma(cd, delta, _fma(w, SDD, rn))
    iPz = 1.0 / Pz
    X0_ = _fma(cd, w * SE0, w * SED0)  # Pxz (eq. 3.25)
    X1_ = _fma(cd, w * SE1, w * SED1)
    X2_ = _fma(cd, w * SE2, w * SED2)
    X3_ = _fma(cd, w * SE3, w * SED3)
    K0, K1, K2, K3 = X0_ * iPz, X1_ * iPz, X2_ * iPz, X3_ * iPz  # eq. 3.26
    z_hat = h0 + delta
    nu = z - z_hat
    # P+ = P- - K Pz K^T = P- - K Pxz^T (eq. 3.28), the lower triangle only (so P+ is
    # symmetric by construction). K_i Pxz_j and not Pxz_i Pxz_j / Pz: the reference's
    # K S K^T does not square Pxz either, so both overflow alike on a poisoned state and
    # the guard (_decide) takes the same decision on both backends
    q00 = _fma(-K0, X0_, p00)
    q10 = _fma(-K1, X0_, p10)
    q11 = _fma(-K1, X1_, p11)
    q20 = _fma(-K2, X0_, p20)
    q21 = _fma(-K2, X1_, p21)
    q22 = _fma(-K2, X2_, p22)
    q30 = _fma(-K3, X0_, p30)
    q31 = _fma(-K3, X1_, p31)
    q32 = _fma(-K3, X2_, p32)
    q33 = _fma(-K3, X3_, p33)
    return (ok, W + K0 * nu, R + K1 * nu, x + K2 * nu, y + K3 * nu,
            q00, q10, q11, q20, q21, q22, q30, q31, q32, q33, z_hat, nu, Pz)  # fmt: skip


@_jit(inline="always")
def _core(W, R, x, y, p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, e, n, z, gedeon, g, w, c, rn):
    """Sigma points, unscented transform in differences and the update, for a predicted
    (x-, P-) whose lower triangle is given; the 4x4 Cholesky factor written out.

    Returns (ok, W, R, x, y, the 10 lower entries of P+, z_hat, nu, Pz). ``ok`` is False
    when P- is not numerically positive definite (a pivot <= 0 or NaN, as LAPACK's
    potrf decides); the other values are then meaningless. Straight-line code, no calls:
    the batched driver runs it across SIMD lanes.
    """
    ok, l00, l10, l20, l30, l11, l21, l31, l22, l32, l33 = _factor(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33)

    # sigma points x +- gamma L[:, j] (eq. 3.20-3.22), E = X_j - X_0, D = h(X_j) - h(X_0);
    # each column's pair summed, then the columns in a balanced tree ((0 + 1) + (2 + 3)):
    # the sums of D and D^2 are on the step's chain
    h0 = _h(gedeon, W, R, x, y, e, n)
    # column 0
    a0, a1, a2, a3 = _fma(g, l00, W), _fma(g, l10, R), _fma(g, l20, x), _fma(g, l30, y)
    b0, b1, b2, b3 = _fma(-g, l00, W), _fma(-g, l10, R), _fma(-g, l20, x), _fma(-g, l30, y)
    Da = _h(gedeon, a0, a1, a2, a3, e, n) - h0
    Db = _h(gedeon, b0, b1, b2, b3, e, n) - h0
    Ea0, Ea1, Ea2, Ea3 = a0 - W, a1 - R, a2 - x, a3 - y
    Eb0, Eb1, Eb2, Eb3 = b0 - W, b1 - R, b2 - x, b3 - y
    D0 = Da + Db
    DD0 = Da * Da + Db * Db
    SE0 = Ea0 + Eb0
    E10 = Ea1 + Eb1
    E20 = Ea2 + Eb2
    E30 = Ea3 + Eb3
    SED0 = Ea0 * Da + Eb0 * Db
    ED10 = Ea1 * Da + Eb1 * Db
    ED20 = Ea2 * Da + Eb2 * Db
    ED30 = Ea3 * Da + Eb3 * Db
    # column 1 (its W entry is zero: those points keep W, E_W = 0)
    a1, a2, a3 = _fma(g, l11, R), _fma(g, l21, x), _fma(g, l31, y)
    b1, b2, b3 = _fma(-g, l11, R), _fma(-g, l21, x), _fma(-g, l31, y)
    Da = _h(gedeon, W, a1, a2, a3, e, n) - h0
    Db = _h(gedeon, W, b1, b2, b3, e, n) - h0
    Ea1, Ea2, Ea3 = a1 - R, a2 - x, a3 - y
    Eb1, Eb2, Eb3 = b1 - R, b2 - x, b3 - y
    D1 = Da + Db
    DD1 = Da * Da + Db * Db
    E11 = Ea1 + Eb1
    E21 = Ea2 + Eb2
    E31 = Ea3 + Eb3
    ED11 = Ea1 * Da + Eb1 * Db
    ED21 = Ea2 * Da + Eb2 * Db
    ED31 = Ea3 * Da + Eb3 * Db
    # column 2
    a2, a3 = _fma(g, l22, x), _fma(g, l32, y)
    b2, b3 = _fma(-g, l22, x), _fma(-g, l32, y)
    Da = _h(gedeon, W, R, a2, a3, e, n) - h0
    Db = _h(gedeon, W, R, b2, b3, e, n) - h0
    Ea2, Ea3 = a2 - x, a3 - y
    Eb2, Eb3 = b2 - x, b3 - y
    D2 = Da + Db
    DD2 = Da * Da + Db * Db
    E22 = Ea2 + Eb2
    E32 = Ea3 + Eb3
    ED22 = Ea2 * Da + Eb2 * Db
    ED32 = Ea3 * Da + Eb3 * Db
    # column 3
    a3 = _fma(g, l33, y)
    b3 = _fma(-g, l33, y)
    Da = _h(gedeon, W, R, x, a3, e, n) - h0
    Db = _h(gedeon, W, R, x, b3, e, n) - h0
    Ea3 = a3 - y
    Eb3 = b3 - y
    D3 = Da + Db
    DD3 = Da * Da + Db * Db
    E33 = Ea3 + Eb3
    ED33 = Ea3 * Da + Eb3 * Db

    SD = (D0 + D1) + (D2 + D3)
    SDD = (DD0 + DD1) + (DD2 + DD3)
    SE1 = E10 + E11
    SE2 = (E20 + E21) + E22
    SE3 = (E30 + E31) + (E32 + E33)
    SED1 = ED10 + ED11
    SED2 = (ED20 + ED21) + ED22
    SED3 = (ED30 + ED31) + (ED32 + ED33)

    return _finish(ok, W, R, x, y, p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, z, w, c, rn, h0,
                   SD, SDD, SE0, SE1, SE2, SE3, SED0, SED1, SED2, SED3)  # fmt: skip


@_jit(inline="always")
def _core8(W, R, x, y, p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, e, n, z, gedeon, g, w, c, rn, B):
    """:func:`_core` with the eight sigma points in a loop that LLVM vectorises across
    them, for one filter (the lanes need _core's straight-line code); ``B`` is scratch of
    80 floats. The same operations in the same order: the same bits as _core (tested).

    Why a second form of the update: one filter's steps form a chain (each needs the last
    covariance), so only the work within a step can run side by side. Measured
    (docs/performance.md, "One filter over a flight"): 0.19 -> 0.13 us a step (5.3 -> 7.5-7.9 M
    updates/s), T = 200 000, TABLE_4_1."""
    ok, l00, l10, l20, l30, l11, l21, l31, l22, l32, l33 = _factor(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33)

    # the eight sigma points as one loop (vectorised across them: one filter's step is
    # otherwise bound by the scalar work of eight measurements); the same arithmetic as
    # _core's straight-line code (W + (-o) is W - o exactly, a zero offset leaves the
    # coordinate as it is), and the sums below in _core's order
    h0 = _h(gedeon, W, R, x, y, e, n)
    gW0, gR0, gx0, gy0 = l00, l10, l20, l30
    gR1, gx1, gy1 = l11, l21, l31
    gx2, gy2 = l22, l32
    gy3 = l33
    for j in range(8):
        col = j >> 1
        sg = g if (j & 1) == 0 else -g
        oW = gW0 if col == 0 else 0.0
        oR = gR0 if col == 0 else (gR1 if col == 1 else 0.0)
        ox = gx0 if col == 0 else (gx1 if col == 1 else (gx2 if col == 2 else 0.0))
        oy = gy0 if col == 0 else (gy1 if col == 1 else (gy2 if col == 2 else gy3))
        aW = _fma(sg, oW, W)
        aR = _fma(sg, oR, R)
        ax = _fma(sg, ox, x)
        ay = _fma(sg, oy, y)
        D = _h(gedeon, aW, aR, ax, ay, e, n) - h0
        EW = aW - W
        ER = aR - R
        Ex = ax - x
        Ey = ay - y
        B[j] = D
        B[8 + j] = D * D
        B[16 + j] = EW
        B[24 + j] = ER
        B[32 + j] = Ex
        B[40 + j] = Ey
        B[48 + j] = EW * D
        B[56 + j] = ER * D
        B[64 + j] = Ex * D
        B[72 + j] = Ey * D
    SD = ((B[0] + B[1]) + (B[2] + B[3])) + ((B[4] + B[5]) + (B[6] + B[7]))
    SDD = ((B[8] + B[9]) + (B[10] + B[11])) + ((B[12] + B[13]) + (B[14] + B[15]))
    SE0 = B[16] + B[17]
    SE1 = (B[24] + B[25]) + (B[26] + B[27])
    SE2 = ((B[32] + B[33]) + (B[34] + B[35])) + (B[36] + B[37])
    SE3 = ((B[40] + B[41]) + (B[42] + B[43])) + ((B[44] + B[45]) + (B[46] + B[47]))
    SED0 = B[48] + B[49]
    SED1 = (B[56] + B[57]) + (B[58] + B[59])
    SED2 = ((B[64] + B[65]) + (B[66] + B[67])) + (B[68] + B[69])
    SED3 = ((B[72] + B[73]) + (B[74] + B[75])) + ((B[76] + B[77]) + (B[78] + B[79]))

    return _finish(ok, W, R, x, y, p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, z, w, c, rn, h0,
                   SD, SDD, SE0, SE1, SE2, SE3, SED0, SED1, SED2, SED3)  # fmt: skip



@_jit
def _update_general(p, s, e, n, z):
    """The measurement update from the scratch factor ``s[_L]`` (any 4x4 factor, e.g. the
    eigen fallback's); the same formulation as :func:`_core`. Writes P+ over the scratch
    factor (the guard decides whether it is used); returns (W, R, x, y, z_hat, nu, Pz)."""
    gedeon = p[_MODEL] != 0.0
    g = p[_GAMMA]
    w = p[_WI]
    c = p[_CSUM]
    W = s[X0]
    R = s[X0 + 1]
    x = s[X0 + 2]
    y = s[X0 + 3]
    h0 = _h(gedeon, W, R, x, y, e, n)
    SD = 0.0
    SDD = 0.0
    SE = np.zeros(4)
    SED = np.zeros(4)
    for col in range(4):
        for sign in (1.0, -1.0):
            a0 = W + sign * (g * s[_L + col])
            a1 = R + sign * (g * s[_L + 4 + col])
            a2 = x + sign * (g * s[_L + 8 + col])
            a3 = y + sign * (g * s[_L + 12 + col])
            D = _h(gedeon, a0, a1, a2, a3, e, n) - h0
            E = (a0 - W, a1 - R, a2 - x, a3 - y)
            SD += D
            SDD += D * D
            for k in range(4):
                SE[k] += E[k]
                SED[k] += E[k] * D
    delta = w * SD
    Pz = w * SDD - delta * delta - delta * delta + c * delta * delta + p[_RN]
    iPz = 1.0 / Pz
    K = np.empty(4)
    for k in range(4):
        ek = w * SE[k]
        K[k] = (w * SED[k] - ek * delta - ek * delta + c * ek * delta) * iPz
    z_hat = h0 + delta
    nu = z - z_hat
    for i in range(4):
        for j in range(i, 4):
            v = 0.5 * ((s[_PP + 4 * i + j] - (K[i] * Pz) * K[j]) + (s[_PP + 4 * j + i] - (K[j] * Pz) * K[i]))
            s[_L + 4 * i + j] = v
            s[_L + 4 * j + i] = v
    return W + K[0] * nu, R + K[1] * nu, x + K[2] * nu, y + K[3] * nu, z_hat, nu, Pz


@_jit(inline="always")
def _report(p, s):
    s[REP] = _clip(s[X0], p[_WLO], p[_WHI])
    s[REP + 1] = _clip(s[X0 + 1], p[_RLO], p[_RHI])
    s[REP + 2] = s[X0 + 2]
    s[REP + 3] = s[X0 + 3]


_MAX_WIND2 = MAX_WIND_MPS * MAX_WIND_MPS


@_jit(inline="always")
def _wind_ok(we, wn):
    """Whether a wind is usable as a drift: finite and no faster than MAX_WIND_MPS (the
    rule of contract.sanitize_wind, compared squared as there)."""
    return _finite(we) & _finite(wn) & (we * we + wn * wn <= _MAX_WIND2)


@_jit(inline="always")
def _drift(s, we, wn, dt):
    """The predict step's drift on row ``s`` (contract.py): the centre moves with the air
    mass, x += u_east dt, y += u_north dt, before everything else of the step; a refused
    wind is no drift, counted. A NaN (unplaced) centre stays NaN."""
    if _wind_ok(we, wn):
        s[X0 + 2] = s[X0 + 2] + we * dt
        s[X0 + 3] = s[X0 + 3] + wn * dt
    else:
        s[N_BAD_WIND] += 1.0


@_jit(error_model="numpy")
def _step(p, s, e, n, z, dt):
    """One step of :func:`thermal_step_reference` on one filter row ``s``; returns a status.

    Every rule (first placement, NaN skip, soft reset, eigen fallback); the batched
    driver hands this function the filters whose step is not the plain update. ``dt``
    must already be valid (finite, > 0).
    """
    pos_ok = math.isfinite(e) and math.isfinite(n)
    if s[INIT] == 0.0 and pos_ok:  # ThermalUKF: a fresh filter starts at the aircraft
        _place(p, s, e, n)
        s[INIT] = 1.0
    if not (pos_ok and math.isfinite(z)):
        s[SKIPPED] = 1.0
        s[REASON] = 0.0
        s[SOFT_RESET] = 0.0
        s[PRED] = np.nan
        s[INNOV] = np.nan
        s[INNOV_VAR] = np.nan
        s[N_SKIPPED] += 1.0
        _report(p, s)
        return STATUS_SKIPPED

    # soft reset (section 4.3, Appendix A.1), tested on the reported state before the update
    status = STATUS_UPDATED
    if p[_HAS_RESET] != 0.0:
        r_rep = _clip(s[X0 + 1], p[_RLO], p[_RHI])
        limit = p[_RESET_FACTOR] * r_rep
        if limit < p[_RESET_MIN]:  # np.maximum; a NaN limit stays NaN and never resets
            limit = p[_RESET_MIN]
        if math.hypot(e - s[X0 + 2], n - s[X0 + 3]) > limit:
            _place(p, s, e, n)
            status = STATUS_RESET

    # predict: zero dynamics, P- = P + Rv (eq. 3.30-3.32), symmetrised
    sq = _noise_scale(p[_SCALING], dt)
    P = s[P0 : P0 + 16]
    p00 = P[0] + p[_Q] * sq
    p11 = P[5] + p[_Q + 1] * sq
    p22 = P[10] + p[_Q + 2] * sq
    p33 = P[15] + p[_Q + 3] * sq
    p10 = 0.5 * (P[4] + P[1])
    p20 = 0.5 * (P[8] + P[2])
    p21 = 0.5 * (P[9] + P[6])
    p30 = 0.5 * (P[12] + P[3])
    p31 = 0.5 * (P[13] + P[7])
    p32 = 0.5 * (P[14] + P[11])
    r = _core(s[X0], s[X0 + 1], s[X0 + 2], s[X0 + 3], p00, p10, p11, p20, p21, p22, p30, p31, p32, p33,
              e, n, z, p[_MODEL] != 0.0, p[_GAMMA], p[_WI], p[_CSUM], p[_RN])  # fmt: skip
    if r[0]:
        Wn, Rn, xn, yn = r[1], r[2], r[3], r[4]
        q00, q10, q11, q20, q21, q22, q30, q31, q32, q33 = r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12], r[13], r[14]
        z_hat, nu, Pz = r[15], r[16], r[17]
    elif _finite10(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33):
        # not numerically positive definite: the clipped eigen factor (matrix_sqrt)
        _store_lower_to(s, _PP, p00, p10, p11, p20, p21, p22, p30, p31, p32, p33)
        _eigen_factor(s)
        Wn, Rn, xn, yn, z_hat, nu, Pz = _update_general(p, s, e, n, z)
        q00, q10, q11, q20, q21 = s[_L], s[_L + 4], s[_L + 5], s[_L + 8], s[_L + 9]
        q22, q30, q31, q32, q33 = s[_L + 10], s[_L + 12], s[_L + 13], s[_L + 14], s[_L + 15]
    else:  # a covariance that is not finite (set by hand): no factor at all (LAPACK would
        # raise); the update is "not finite", undone below
        Wn = Rn = xn = yn = z_hat = nu = Pz = math.nan
        q00 = q10 = q11 = q20 = q21 = q22 = q30 = q31 = q32 = q33 = math.nan
    if p[_CLAMP_STATE] != 0.0:
        Wn = _clip(Wn, p[_WLO], p[_WHI])
        Rn = _clip(Rn, p[_RLO], p[_RHI])
    # the gate and the guard, before anything is written (see _decide)
    reason = _decide(p[_GATE], p[_PIVOT], p[_VRATIO], Wn, Rn, xn, yn, q00, q10, q11, q20, q21, q22, q30, q31, q32, q33,
                     nu, Pz, p00, p11, p22, p33)  # fmt: skip
    if reason == USE_UPDATE:
        s[X0], s[X0 + 1], s[X0 + 2], s[X0 + 3] = Wn, Rn, xn, yn
        _store_lower(s, q00, q10, q11, q20, q21, q22, q30, q31, q32, q33)
    elif reason == REASON_GATED and _cov_ok(p00, p10, p11, p20, p21, p22, p30, p31, p32, p33, p[_PIVOT]):
        _store_lower(s, p00, p10, p11, p20, p21, p22, p30, p31, p32, p33)  # predicted over the step
    s[PRED] = z_hat
    s[INNOV] = nu
    s[INNOV_VAR] = Pz
    s[SOFT_RESET] = 1.0 if status == STATUS_RESET else 0.0
    s[SKIPPED] = 0.0
    s[REASON] = float(reason)
    s[N_UPDATES] += 1.0 if reason == USE_UPDATE else 0.0
    s[N_GATED] += 1.0 if reason == REASON_GATED else 0.0
    s[N_GUARDED] += 1.0 if reason > REASON_GATED else 0.0
    s[N_RESETS] += 1.0 if status == STATUS_RESET else 0.0
    _report(p, s)
    if reason == REASON_GATED:
        return STATUS_GATED
    if reason != USE_UPDATE:
        return STATUS_GUARDED
    return status


@_jit(inline="always")
def _store_lower_to(s, at, q00, q10, q11, q20, q21, q22, q30, q31, q32, q33):
    """A symmetric 4x4 from its lower triangle into ``s[at:at+16]`` (row-major)."""
    s[at + 0] = q00
    s[at + 1] = q10
    s[at + 2] = q20
    s[at + 3] = q30
    s[at + 4] = q10
    s[at + 5] = q11
    s[at + 6] = q21
    s[at + 7] = q31
    s[at + 8] = q20
    s[at + 9] = q21
    s[at + 10] = q22
    s[at + 11] = q32
    s[at + 12] = q30
    s[at + 13] = q31
    s[at + 14] = q32
    s[at + 15] = q33


@_jit(inline="always")
def _store_lower(s, q00, q10, q11, q20, q21, q22, q30, q31, q32, q33):
    _store_lower_to(s, P0, q00, q10, q11, q20, q21, q22, q30, q31, q32, q33)


# -- the batched driver -------------------------------------------------------------------
# Filters are laid out across SIMD lanes: a chunk of LANES filters lives in one buffer as
# a structure of arrays, B[field * LANES + lane], for the whole run; the plain update of
# every filter in the chunk is one loop over lanes that LLVM vectorises (straight-line
# code, one base pointer, no calls). A filter whose step is anything else (first
# placement, NaN sample, a possible soft reset, an indefinite P-) keeps its old values
# there and goes through :func:`_step` afterwards, one by one.
LANES = 128
_FW = 0  # 0..3 mean
_FP = 4  # 4..13 covariance, lower triangle row by row: 00 10 11 20 21 22 30 31 32 33
_FINIT, _FNUP, _FNSK, _FNRS = 14, 15, 16, 17
_FPRED, _FINNOV, _FIVAR, _FSOFT, _FSKIP = 18, 19, 20, 21, 22
_FSLOW = 23  # 1.0: this step went through _step
_FE, _FN, _FZ, _FDT = 24, 25, 26, 27  # this step's inputs
_FREASON, _FNGT, _FNGD = 28, 29, 30  # REASON, N_GATED, N_GUARDED
_NF = 31
_LOW = ((0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2), (3, 0), (3, 1), (3, 2), (3, 3))


@_jit(inline="always")
def _plain_params(p):
    """What the plain update reads from the parameter vector: the process noise, its
    scaling, Rn, the sigma constants, the clamps and the reset rule (see pack_params)."""
    return (p[_Q], p[_Q + 1], p[_Q + 2], p[_Q + 3], p[_SCALING], p[_RN], p[_GAMMA], p[_WI], p[_CSUM],
            p[_WLO], p[_WHI], p[_RLO], p[_RHI], p[_CLAMP_STATE] != 0.0, p[_HAS_RESET] == 0.0,
            p[_RESET_FACTOR], p[_RESET_MIN], p[_GATE], p[_PIVOT], p[_VRATIO])  # fmt: skip


@_jit(error_model="numpy")
def _lanes(p, B, nl):
    """The plain update for lanes 0..nl-1 of the chunk buffer ``B`` (vectorised).

    Why: independent filters laid across SIMD lanes (a structure of arrays of ``LANES``
    filters), the plain update straight-line code LLVM vectorises 4 doubles wide here; every
    other step goes through :func:`_step`. Measured by ``make bench``: M = 10 000 filters x
    T = 200 at 0.0205 us an update (48.7 M/s) against 0.082 us for one filter's chain
    (benchmarks/results.json, load 1.6)."""
    q0, q1, q2, q3, mode, rn, g, w, c, wlo, whi, rlo, rhi, clamp, no_reset, rfac, rmin, gate, piv, vrel = _plain_params(p)
    gedeon = p[_MODEL] != 0.0
    # a soft reset is decided exactly (math.hypot) in _step; here only filters clearly
    # inside the limit (by far more than sqrt's and hypot's rounding) take the plain update
    margin = 1.0 - 1e-12
    L = LANES
    for i in range(nl):
        W = B[_FW * L + i]
        R = B[(_FW + 1) * L + i]
        x = B[(_FW + 2) * L + i]
        y = B[(_FW + 3) * L + i]
        e = B[_FE * L + i]
        n = B[_FN * L + i]
        z = B[_FZ * L + i]
        dt = B[_FDT * L + i]
        dx = e - x
        dy = n - y
        lim = rfac * _clip(R, rlo, rhi)
        lim = rmin if lim < rmin else lim
        inside = math.sqrt(dx * dx + dy * dy) < lim * margin
        plain = (B[_FINIT * L + i] != 0.0) & _finite(e) & _finite(n) & _finite(z) & (no_reset | inside)
        sq = _noise_scale(mode, dt)
        P00 = B[_FP * L + i]
        P10 = B[(_FP + 1) * L + i]
        P11 = B[(_FP + 2) * L + i]
        P20 = B[(_FP + 3) * L + i]
        P21 = B[(_FP + 4) * L + i]
        P22 = B[(_FP + 5) * L + i]
        P30 = B[(_FP + 6) * L + i]
        P31 = B[(_FP + 7) * L + i]
        P32 = B[(_FP + 8) * L + i]
        P33 = B[(_FP + 9) * L + i]
        pp00, pp11, pp22, pp33 = P00 + q0 * sq, P11 + q1 * sq, P22 + q2 * sq, P33 + q3 * sq
        r = _core(W, R, x, y, pp00, P10, pp11, P20, P21, pp22, P30, P31, P32, pp33, e, n, z, gedeon, g, w, c, rn)
        Wn = r[1]
        Rn = r[2]
        if clamp:
            Wn = _clip(Wn, wlo, whi)
            Rn = _clip(Rn, rlo, rhi)
        # the gate and the guard (_decide): anything but "use it" goes to _step
        use = _decide(gate, piv, vrel, Wn, Rn, r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12], r[13],
                      r[14], r[16], r[17], pp00, pp11, pp22, pp33) == USE_UPDATE  # fmt: skip
        plain = plain & r[0] & use
        B[_FW * L + i] = Wn if plain else W
        B[(_FW + 1) * L + i] = Rn if plain else R
        B[(_FW + 2) * L + i] = r[3] if plain else x
        B[(_FW + 3) * L + i] = r[4] if plain else y
        B[_FP * L + i] = r[5] if plain else P00
        B[(_FP + 1) * L + i] = r[6] if plain else P10
        B[(_FP + 2) * L + i] = r[7] if plain else P11
        B[(_FP + 3) * L + i] = r[8] if plain else P20
        B[(_FP + 4) * L + i] = r[9] if plain else P21
        B[(_FP + 5) * L + i] = r[10] if plain else P22
        B[(_FP + 6) * L + i] = r[11] if plain else P30
        B[(_FP + 7) * L + i] = r[12] if plain else P31
        B[(_FP + 8) * L + i] = r[13] if plain else P32
        B[(_FP + 9) * L + i] = r[14] if plain else P33
        B[_FPRED * L + i] = r[15]
        B[_FINNOV * L + i] = r[16]
        B[_FIVAR * L + i] = r[17]
        B[_FSOFT * L + i] = 0.0
        B[_FSKIP * L + i] = 0.0
        B[_FREASON * L + i] = 0.0
        B[_FNUP * L + i] += 1.0 if plain else 0.0
        B[_FSLOW * L + i] = 0.0 if plain else 1.0


@_jit(inline="always")
def _row_to_lane(S, r, B, i):
    L = LANES
    for k in range(4):
        B[(_FW + k) * L + i] = S[r, X0 + k]
    for m in range(10):
        a, b = _LOW[m]
        B[(_FP + m) * L + i] = 0.5 * (S[r, P0 + 4 * a + b] + S[r, P0 + 4 * b + a])  # symmetric: exact
    B[_FINIT * L + i] = S[r, INIT]
    B[_FNUP * L + i] = S[r, N_UPDATES]
    B[_FNSK * L + i] = S[r, N_SKIPPED]
    B[_FNRS * L + i] = S[r, N_RESETS]
    B[_FPRED * L + i] = S[r, PRED]
    B[_FINNOV * L + i] = S[r, INNOV]
    B[_FIVAR * L + i] = S[r, INNOV_VAR]
    B[_FSOFT * L + i] = S[r, SOFT_RESET]
    B[_FSKIP * L + i] = S[r, SKIPPED]
    B[_FREASON * L + i] = S[r, REASON]
    B[_FNGT * L + i] = S[r, N_GATED]
    B[_FNGD * L + i] = S[r, N_GUARDED]


@_jit(inline="always")
def _lane_to_row(p, B, i, S, r):
    L = LANES
    for k in range(4):
        S[r, X0 + k] = B[(_FW + k) * L + i]
    for m in range(10):
        a, b = _LOW[m]
        v = B[(_FP + m) * L + i]
        S[r, P0 + 4 * a + b] = v
        S[r, P0 + 4 * b + a] = v
    S[r, INIT] = B[_FINIT * L + i]
    S[r, N_UPDATES] = B[_FNUP * L + i]
    S[r, N_SKIPPED] = B[_FNSK * L + i]
    S[r, N_RESETS] = B[_FNRS * L + i]
    S[r, PRED] = B[_FPRED * L + i]
    S[r, INNOV] = B[_FINNOV * L + i]
    S[r, INNOV_VAR] = B[_FIVAR * L + i]
    S[r, SOFT_RESET] = B[_FSOFT * L + i]
    S[r, SKIPPED] = B[_FSKIP * L + i]
    S[r, REASON] = B[_FREASON * L + i]
    S[r, N_GATED] = B[_FNGT * L + i]
    S[r, N_GUARDED] = B[_FNGD * L + i]
    S[r, REP] = _clip(S[r, X0], p[_WLO], p[_WHI])
    S[r, REP + 1] = _clip(S[r, X0 + 1], p[_RLO], p[_RHI])
    S[r, REP + 2] = S[r, X0 + 2]
    S[r, REP + 3] = S[r, X0 + 3]


@_jit(error_model="numpy")
def _chunk(p, S, lo, nl, e, n, z, dt, we, wn, windy, keep, out_state, out_cov, out_innov, out_reset, out_skip):
    """Run filters ``S[lo:lo+nl]`` over all T samples through one chunk buffer; with
    ``windy`` the centres drift by ``we, wn [T, M]`` first (:func:`_drift`)."""
    L = LANES
    B = np.empty(_NF * L)
    row = np.zeros((1, WIDTH))
    for i in range(nl):
        _row_to_lane(S, lo + i, B, i)
    wlo, whi, rlo, rhi = p[_WLO], p[_WHI], p[_RLO], p[_RHI]
    for k in range(e.shape[0]):
        for i in range(nl):
            B[_FE * L + i] = e[k, lo + i]
            B[_FN * L + i] = n[k, lo + i]
            B[_FZ * L + i] = z[k, lo + i]
            B[_FDT * L + i] = dt[k, lo + i]
        if windy:  # the drift, before the step (contract.py); the rest of the step as in calm air
            for i in range(nl):
                wek = we[k, lo + i]
                wnk = wn[k, lo + i]
                if _wind_ok(wek, wnk):
                    dtk = B[_FDT * L + i]
                    B[(_FW + 2) * L + i] = B[(_FW + 2) * L + i] + wek * dtk
                    B[(_FW + 3) * L + i] = B[(_FW + 3) * L + i] + wnk * dtk
                else:
                    S[lo + i, N_BAD_WIND] += 1.0  # the lanes do not carry it: straight to the row
        _lanes(p, B, nl)
        for i in range(nl):
            if B[_FSLOW * L + i] != 0.0:  # everything but the plain update, exactly
                _lane_to_row(p, B, i, row, 0)
                _step(p, row[0], B[_FE * L + i], B[_FN * L + i], B[_FZ * L + i], B[_FDT * L + i])
                _row_to_lane(row, 0, B, i)
        if keep >= 1:
            for i in range(nl):
                out_state[k, lo + i, 0] = _clip(B[_FW * L + i], wlo, whi)
                out_state[k, lo + i, 1] = _clip(B[(_FW + 1) * L + i], rlo, rhi)
                out_state[k, lo + i, 2] = B[(_FW + 2) * L + i]
                out_state[k, lo + i, 3] = B[(_FW + 3) * L + i]
                out_innov[k, lo + i] = B[_FINNOV * L + i]
                out_reset[k, lo + i] = B[_FSOFT * L + i] != 0.0
                out_skip[k, lo + i] = B[_FSKIP * L + i] != 0.0
        if keep >= 2:
            for i in range(nl):
                for m in range(10):
                    a, b = _LOW[m]
                    v = B[(_FP + m) * L + i]
                    out_cov[k, lo + i, a, b] = v
                    out_cov[k, lo + i, b, a] = v
    for i in range(nl):
        _lane_to_row(p, B, i, S, lo + i)


@_jit(error_model="numpy")
def _run_serial(p, S, e, n, z, dt, we, wn, windy, keep, out_state, out_cov, out_innov, out_reset, out_skip):
    """The chunks of ``LANES`` filters one after the other (:func:`_chunk`).

    Why two drivers of four lines (this and :func:`_run_parallel`, which differ in
    ``parallel=True`` and ``prange``) rather than one function compiled twice: numba's
    on-disk cache keys a compiled function by its signature, bytecode and closure values,
    not by its compile options, so one Python function compiled with and without
    ``parallel=True`` would share cache entries (and a closure factory would need a dummy
    value to tell them apart)."""
    M = S.shape[0]
    for c in range((M + LANES - 1) // LANES):
        lo = c * LANES
        _chunk(p, S, lo, min(LANES, M - lo), e, n, z, dt, we, wn, windy, keep,
               out_state, out_cov, out_innov, out_reset, out_skip)  # fmt: skip


@_jit(parallel=True, error_model="numpy")
def _run_parallel(p, S, e, n, z, dt, we, wn, windy, keep, out_state, out_cov, out_innov, out_reset, out_skip):
    """:func:`_run_serial` with the chunks in parallel threads (``prange``; each chunk owns
    its rows, so the threads share nothing they write)."""
    M = S.shape[0]
    for c in _prange((M + LANES - 1) // LANES):
        lo = c * LANES
        _chunk(p, S, lo, min(LANES, M - lo), e, n, z, dt, we, wn, windy, keep,
               out_state, out_cov, out_innov, out_reset, out_skip)  # fmt: skip


# -- one filter over a whole flight -------------------------------------------------------
# One filter is a serial chain (each step needs the previous P), so lanes do not help; the
# loop keeps mean and covariance in local variables (registers) across steps instead of
# a row in memory, writes history only when asked and the counters and last-step fields
# once at the end. Any step but the plain update goes through _step on the row (written
# back first, read again after), and the plain update is the same _core with the same
# inputs as _step's, so the result is _step's to the bit (tested).
@_jit(inline="always")
def _sym(s, i, j):
    """P[i, j] as _step reads it: 0.5 (P[i, j] + P[j, i])."""
    return 0.5 * (s[P0 + 4 * i + j] + s[P0 + 4 * j + i])


def _make_run_one(gedeon_model: bool):
    """:func:`_run_one` for one model: the model a constant in the compiled loop, so the
    sigma-point loop is compiled for that model alone instead of for both behind a
    branch. numba's cache keys a closure by its values. Measured (docs/performance.md,
    second session): paired time ratios 0.88-0.94 over four presets."""

    @_jit(error_model="numpy")
    def _run_one(p, s, e, n, z, dt, we, wn, windy, keep, out_state, out_cov, out_innov, out_reset, out_skip):
        """Filter row ``s`` over columns 0 of ``e, n, z, dt [T, 1]`` (see :func:`run_filters`);
        with ``windy`` the centre drifts by ``we, wn [T, 1]`` first in each step.

        Why its own loop, not one lane of :func:`_lanes`: the state stays in local scalars
        (registers) from step to step and the row is written once at the end. Measured
        (docs/performance.md): 0.31 -> 0.25 us a step when it was introduced."""
        q0, q1, q2, q3, mode, rn, g, w, c, wlo, whi, rlo, rhi, clamp, no_reset, rfac, rmin, gate, piv, vrel = _plain_params(p)
        gedeon = gedeon_model
        # the soft reset is "hypot(dx, dy) > limit" (_step); here only a distance clearly
        # inside the limit takes the plain update: squared, with a relative margin far above
        # the rounding of d2 and limit^2 (a few ulp), and limit^2 well inside the normal range
        lo_margin = 1.0 - 1e-12
        B = np.empty(80)  # _core8's scratch
        W, R, x, y = s[X0], s[X0 + 1], s[X0 + 2], s[X0 + 3]
        P00, P11, P22, P33 = s[P0], s[P0 + 5], s[P0 + 10], s[P0 + 15]
        P10, P20, P21 = _sym(s, 1, 0), _sym(s, 2, 0), _sym(s, 2, 1)
        P30, P31, P32 = _sym(s, 3, 0), _sym(s, 3, 1), _sym(s, 3, 2)
        init = s[INIT] != 0.0
        dirty = False  # the locals hold plain updates not yet written to the row
        last_plain = False
        n_plain = 0.0
        n_bad_wind = 0.0
        z_hat = nu = Pz = 0.0
        Wc = Rc = 0.0
        for k in range(e.shape[0]):
            ek = e[k, 0]
            nk = n[k, 0]
            zk = z[k, 0]
            dtk = dt[k, 0]
            if windy:  # the drift, before the step (contract.py), on the locals
                wek = we[k, 0]
                wnk = wn[k, 0]
                if _wind_ok(wek, wnk):
                    x = x + wek * dtk
                    y = y + wnk * dtk
                    dirty = True  # the row's centre is behind the locals now
                else:
                    n_bad_wind += 1.0
            plain = init & _finite(ek) & _finite(nk) & _finite(zk)
            if plain and not no_reset:
                lim = rfac * _clip(R, rlo, rhi)
                lim = rmin if lim < rmin else lim
                L2 = lim * lim
                dx = ek - x
                dy = nk - y
                plain = (dx * dx + dy * dy < L2 * lo_margin) & (L2 > 1e-280) & (L2 < 1e280)
            if plain:
                sq = _noise_scale(mode, dtk)
                pp00, pp11, pp22, pp33 = P00 + q0 * sq, P11 + q1 * sq, P22 + q2 * sq, P33 + q3 * sq
                r = _core8(W, R, x, y, pp00, P10, pp11, P20, P21, pp22, P30, P31, P32, pp33, ek, nk, zk, gedeon, g, w,
                           c, rn, B)  # fmt: skip
                Wc, Rc = r[1], r[2]
                if clamp:
                    Wc = _clip(Wc, wlo, whi)
                    Rc = _clip(Rc, rlo, rhi)
                # the gate and the guard (_decide): anything but "use it" goes to _step
                plain = r[0] and _decide(gate, piv, vrel, Wc, Rc, r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10],
                                         r[11], r[12], r[13], r[14], r[16], r[17], pp00, pp11, pp22, pp33) == USE_UPDATE  # fmt: skip
            if plain:
                W, R, x, y = Wc, Rc, r[3], r[4]
                P00, P10, P11, P20, P21, P22, P30, P31, P32, P33 = r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12], r[13], r[14]
                z_hat, nu, Pz = r[15], r[16], r[17]
                n_plain += 1.0
                dirty = True
                last_plain = True
                if keep >= 1:
                    out_innov[k, 0] = nu
                    out_reset[k, 0] = False
                    out_skip[k, 0] = False
            else:  # every other rule, exactly: _step on the row
                if dirty:
                    s[X0], s[X0 + 1], s[X0 + 2], s[X0 + 3] = W, R, x, y
                    _store_lower(s, P00, P10, P11, P20, P21, P22, P30, P31, P32, P33)
                    dirty = False
                _step(p, s, ek, nk, zk, dtk)
                W, R, x, y = s[X0], s[X0 + 1], s[X0 + 2], s[X0 + 3]
                P00, P11, P22, P33 = s[P0], s[P0 + 5], s[P0 + 10], s[P0 + 15]
                P10, P20, P21 = _sym(s, 1, 0), _sym(s, 2, 0), _sym(s, 2, 1)
                P30, P31, P32 = _sym(s, 3, 0), _sym(s, 3, 1), _sym(s, 3, 2)
                init = s[INIT] != 0.0
                last_plain = False
                if keep >= 1:
                    out_innov[k, 0] = s[INNOV]
                    out_reset[k, 0] = s[SOFT_RESET] != 0.0
                    out_skip[k, 0] = s[SKIPPED] != 0.0
            if keep >= 1:
                out_state[k, 0, 0] = _clip(W, wlo, whi)
                out_state[k, 0, 1] = _clip(R, rlo, rhi)
                out_state[k, 0, 2] = x
                out_state[k, 0, 3] = y
            if keep >= 2:
                _store_cov(out_cov, k, P00, P10, P11, P20, P21, P22, P30, P31, P32, P33)
        if dirty:
            s[X0], s[X0 + 1], s[X0 + 2], s[X0 + 3] = W, R, x, y
            _store_lower(s, P00, P10, P11, P20, P21, P22, P30, P31, P32, P33)
        if last_plain:
            s[PRED] = z_hat
            s[INNOV] = nu
            s[INNOV_VAR] = Pz
            s[SOFT_RESET] = 0.0
            s[SKIPPED] = 0.0
            s[REASON] = 0.0
        s[N_UPDATES] += n_plain
        s[N_BAD_WIND] += n_bad_wind
        _report(p, s)

    return _run_one


#: the one-filter loop by model (Wharington, Gedeon)
_RUN_ONE = (_make_run_one(False), _make_run_one(True))


@_jit(inline="always")
def _store_cov(out, k, q00, q10, q11, q20, q21, q22, q30, q31, q32, q33):
    out[k, 0, 0, 0] = q00
    out[k, 0, 0, 1] = q10
    out[k, 0, 0, 2] = q20
    out[k, 0, 0, 3] = q30
    out[k, 0, 1, 0] = q10
    out[k, 0, 1, 1] = q11
    out[k, 0, 1, 2] = q21
    out[k, 0, 1, 3] = q31
    out[k, 0, 2, 0] = q20
    out[k, 0, 2, 1] = q21
    out[k, 0, 2, 2] = q22
    out[k, 0, 2, 3] = q32
    out[k, 0, 3, 0] = q30
    out[k, 0, 3, 1] = q31
    out[k, 0, 3, 2] = q32
    out[k, 0, 3, 3] = q33


# -- entry points -------------------------------------------------------------------------
@_jit(error_model="numpy")
def stream_update(p, s, east_m, north_m, w_hat_mps, dt_s):
    """One sample for one filter row ``s`` (``new_state(1, p)[0]``); returns a ``STATUS_*``.

    Meant to be called straight from Python: scalars in, an int out, the results in the
    row (``s[REP:REP+4]`` the reported state, ``s[X0:X0+4]``, ``s[P0:P0+16]``). A bad
    ``dt_s`` returns ``STATUS_BAD_DT`` and changes nothing.
    """
    if not (dt_s > 0.0 and dt_s < np.inf):
        return STATUS_BAD_DT
    return _step(p, s, east_m, north_m, w_hat_mps, dt_s)


@_jit(error_model="numpy")
def stream_update_wind(p, s, east_m, north_m, w_hat_mps, dt_s, wind_east_mps, wind_north_mps):
    """:func:`stream_update` in a moving air mass: the centre drifts by the wind (ENU
    [m/s]) x ``dt_s`` first (:func:`_drift`; a refused wind is no drift, counted in
    ``s[N_BAD_WIND]``). A separate entry so that the calm-air call stays as it was."""
    if not (dt_s > 0.0 and dt_s < np.inf):
        return STATUS_BAD_DT
    _drift(s, wind_east_mps, wind_north_mps, dt_s)
    return _step(p, s, east_m, north_m, w_hat_mps, dt_s)


if _numba is not None:

    @_intrinsic
    def _as_pointer(typingctx, address):
        """The int64 ``address`` as a void pointer (an LLVM inttoptr: free)."""
        if not isinstance(address, _nbtypes.Integer):
            return None

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], _ir.IntType(8).as_pointer())

        return _nbtypes.voidptr(address), codegen

    @_jit(inline="always")
    def _buffer_at(address):
        return _numba.carray(_as_pointer(address), (N_PARAMS + WIDTH,), np.float64)

else:  # pragma: no cover
    import ctypes

    def _buffer_at(address):
        return np.ctypeslib.as_array(ctypes.cast(address, ctypes.POINTER(ctypes.c_double)), (N_PARAMS + WIDTH,))


@_jit(error_model="numpy")
def stream_update_at(address, east_m, north_m, w_hat_mps, dt_s):
    """:func:`stream_update` on one buffer ``[params (N_PARAMS), row (WIDTH)]`` of
    contiguous float64 given by its address (``buf.ctypes.data``), which the caller owns
    and keeps alive: what :meth:`ThermalUKF.update` calls. An int unboxes in a fraction
    of the time numba takes to unbox an array (about 0.15 us of a call)."""
    buf = _buffer_at(address)
    return stream_update(buf[:N_PARAMS], buf[N_PARAMS:], east_m, north_m, w_hat_mps, dt_s)


@_jit(error_model="numpy")
def stream_update_wind_at(address, east_m, north_m, w_hat_mps, dt_s, wind_east_mps, wind_north_mps):
    """:func:`stream_update_wind` on one buffer given by its address (as :func:`stream_update_at`)."""
    buf = _buffer_at(address)
    return stream_update_wind(buf[:N_PARAMS], buf[N_PARAMS:], east_m, north_m, w_hat_mps, dt_s,
                              wind_east_mps, wind_north_mps)  # fmt: skip


def stream_entry(wind: bool = False):
    """The compiled :func:`stream_update_at` as a directly callable entry point (what
    :meth:`ThermalUKF.update` calls); ``wind=True``: that of :func:`stream_update_wind_at`
    (two more floats, the wind). It raises ``TypeError`` for an argument that is not a float.

    Why: calling a numba dispatcher resolves the argument types on every call; the compiled
    overload's own entry point unboxes them as its signature says and skips that. Measured
    paired A/B, the same buffer, 40 alternating windows of 4,000 calls
    (``benchmarks/ab_stream_entry.py`` -> ``ab_stream_entry.json``): 0.225 us a call through
    the entry point against 0.321 us through the dispatcher (window medians; paired
    difference 0.097 us, quartiles 0.096-0.131) at a load average of 11.4 on 2 cores (an
    earlier run at load 8.6: 0.49 against 0.65 us); ``make bench`` has both rows. A third of
    the streaming call, so it stays, behind :func:`_entry_point`, the one place that uses
    numba's private API.
    """
    fn = stream_update_wind_at if wind else stream_update_at
    if _numba is None:  # pragma: no cover
        return fn
    return _entry_point(fn, (_numba.types.int64,) + (_numba.types.float64,) * (6 if wind else 4))


def _entry_point(dispatcher, signature):
    """The machine-code entry of ``dispatcher`` compiled for ``signature``, or the
    dispatcher itself where that is not available.

    numba's private API: ``Dispatcher.overloads`` maps a signature to its compile result,
    whose ``entry_point`` is the compiled function wrapped for Python calls (numba 0.5x to
    0.68 at least; not documented). Used only here; if a numba release moves it the
    dispatcher is returned instead: the same results (tests/test_kernels.py checks the two
    bit for bit), about 0.1 us a call slower.
    """
    try:
        dispatcher.compile(signature)
        return dispatcher.overloads[signature].entry_point
    except Exception:  # pragma: no cover - numba's internals moved: keep the dispatcher
        return dispatcher


def batch_update(p: NDArray, S: NDArray, east_m: NDArray, north_m: NDArray, w_hat_mps: NDArray, dt_s: NDArray,
                 wind_east_mps: NDArray | None = None, wind_north_mps: NDArray | None = None) -> None:  # fmt: skip
    """One sample for each of ``M`` filter rows ``S [M, WIDTH]``; inputs are ``[M]`` float64.

    ``dt_s`` must be valid (see :func:`thermaltrack.estimation.thermal_ukf.validate_dt`).
    Results land in the rows. Large batches run in parallel threads. The same driver as
    :func:`run_filters`, so a step gives the same bits either way. The wind ``[M]``
    (ENU [m/s], ``None``: calm) drifts the centres first (:func:`_drift`).
    """
    fn = _run_parallel if S.shape[0] >= PARALLEL_MIN_FILTERS else _run_serial
    we, wn, windy = _wind_inputs(wind_east_mps, wind_north_mps, (1, S.shape[0]))
    fn(p, S, east_m[None], north_m[None], w_hat_mps[None], dt_s[None], we, wn, windy, 0,
       _EMPTY_STATE, _EMPTY_COV, _EMPTY_1, _EMPTY_B, _EMPTY_B)  # fmt: skip


def _batch_update_serial(p, S, east_m, north_m, w_hat_mps, dt_s, wind_east_mps=None, wind_north_mps=None) -> None:
    """:func:`batch_update` on one thread (for tests)."""
    we, wn, windy = _wind_inputs(wind_east_mps, wind_north_mps, (1, S.shape[0]))
    _run_serial(p, S, east_m[None], north_m[None], w_hat_mps[None], dt_s[None], we, wn, windy, 0,
                _EMPTY_STATE, _EMPTY_COV, _EMPTY_1, _EMPTY_B, _EMPTY_B)  # fmt: skip


def run_filters(
    p: NDArray,
    S: NDArray,
    east_m: NDArray,
    north_m: NDArray,
    w_hat_mps: NDArray,
    dt_s: NDArray,
    keep: str = "all",
    wind_east_mps: NDArray | None = None,
    wind_north_mps: NDArray | None = None,
) -> dict[str, NDArray]:
    """Run ``M`` filter rows ``S [M, WIDTH]`` over ``T`` samples each, inputs ``[T, M]``.

    ``wind_east_mps, wind_north_mps`` (``[T, M]``, ENU [m/s], ``None``: calm air) drift
    the centres in each step's predict (:func:`_drift`).

    ``keep``: ``"all"`` returns the per-step reported state ``[T, M, 4]``, covariance
    ``[T, M, 4, 4]``, innovation, soft-reset and skip flags ``[T, M]``; ``"state"`` all but
    the covariance history; ``"none"`` nothing (the final state is in ``S``). Filters are
    independent: they run ``LANES`` at a time across SIMD lanes, and the chunks in
    parallel threads when there is more than one. ``dt_s`` must be valid.
    """
    level = {"none": 0, "state": 1, "all": 2}[keep]
    T, M = east_m.shape
    shape = (T, M) if level >= 1 else (0, M)
    out = {
        "state": np.empty(shape + (4,)),
        "covariance": np.empty(((T, M) if level >= 2 else (0, M)) + (4, 4)),
        "innovation_mps": np.empty(shape),
        "soft_reset": np.empty(shape, dtype=np.bool_),
        "skipped": np.empty(shape, dtype=np.bool_),
    }
    if M == 1:  # one filter: the serial chain, kept in registers
        fn, first = _RUN_ONE[int(p[_MODEL] != 0.0)], S[0]
    else:
        fn, first = (_run_parallel if M > LANES else _run_serial), S
    we, wn, windy = _wind_inputs(wind_east_mps, wind_north_mps, (T, M))
    fn(
        p, first, east_m, north_m, w_hat_mps, dt_s, we, wn, windy, level,
        out["state"], out["covariance"], out["innovation_mps"], out["soft_reset"], out["skipped"],
    )  # fmt: skip
    return out
