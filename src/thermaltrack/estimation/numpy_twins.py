"""numba twins of the numpy functions the compiled kernels reproduce, bit for bit.

The kernels that replace numpy code on the archive path (:mod:`thermaltrack.flightlog.front_kernels`,
:mod:`.offline_passes`) must give the references' numbers exactly: ``np.sum``/``np.mean``
of float64 add pairwise (numpy's ``loops_utils.h``: blocks of up to 128 values, eight
accumulators in a block, the halves above), not left to right (:func:`pairwise_sum`,
:func:`add_reduce`), and ``np.unwrap`` has its own remainder and boundary rule
(:func:`unwrap`). One implementation serves both. Nothing here is recursive: numba's cache
cannot reload a recursive function (a second process aborted in LLVM loading one;
tests/test_front_kernels.py).
"""
from __future__ import annotations

import numpy as np

try:
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only without the 'fast' extra
    _numba = None

__all__ = ["pairwise_sum", "add_reduce", "unwrap"]


def _jit(f):
    if _numba is None:  # pragma: no cover
        return f
    return _numba.njit(cache=True, nogil=True)(f)


@_jit
def _pairwise_leaf(a, lo, n):
    """numpy's pairwise sum of at most 128 values: one by one below 8 (from -0.0), else eight
    accumulators over the whole blocks of 8 and the rest one by one (numpy's ``loops_utils.h``)."""
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    m = n - (n % 8)
    while i < m:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@_jit
def pairwise_sum(a, lo, n):
    """``np.add.reduce(a[lo:lo + n])`` for contiguous float64, bit for bit: numpy's pairwise
    summation, blocks of up to 128 (:func:`_pairwise_leaf`) added as the halves numpy splits
    (the first half's length a multiple of 8), which ``np.mean`` and ``np.sum`` use. The
    halving without recursion (numba's cache does not take a recursive function): a stack of
    pieces still to split, then the same tree of additions."""
    if n <= 128:
        return _pairwise_leaf(a, lo, n)
    w_lo = np.empty(128, np.int64)
    w_n = np.empty(128, np.int64)
    w_join = np.empty(128, np.bool_)
    vals = np.empty(128)
    top = 1
    nv = 0
    w_lo[0], w_n[0], w_join[0] = lo, n, False
    while top > 0:
        top -= 1
        l, m, join = w_lo[top], w_n[top], w_join[top]
        if join:            # both halves done: their sum (left + right; + is commutative)
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
        elif m <= 128:
            vals[nv] = _pairwise_leaf(a, l, m)
            nv += 1
        else:
            m2 = m // 2
            m2 -= m2 % 8
            w_lo[top], w_n[top], w_join[top] = l, m, True
            w_lo[top + 1], w_n[top + 1], w_join[top + 1] = l + m2, m - m2, False
            w_lo[top + 2], w_n[top + 2], w_join[top + 2] = l, m2, False
            top += 3
    return vals[0]


@_jit
def add_reduce(a, lo, n):
    """``a[lo:lo + n].sum()`` bit for bit: numpy starts the reduction from its identity 0.0
    (so a sum of negative zeros is 0.0)."""
    return 0.0 + pairwise_sum(a, lo, n)


@_jit
def unwrap(p):
    """``np.unwrap(p)`` (period 2 pi) of a 1-D float64 array, bit for bit: numpy's remainder
    (numba's float ``%`` is CPython's, ``fmod`` then the divisor's sign, as ``np.mod``), its
    rule at the boundary (a step of exactly -pi after a positive one), and the cumulative
    sum of the corrections in order."""
    m = p.size
    out = np.empty(m)
    if m == 0:
        return out
    pi = np.pi
    two_pi = 2.0 * np.pi
    out[0] = p[0]
    cum = 0.0
    for j in range(1, m):
        dd = p[j] - p[j - 1]
        corr = 0.0
        if not abs(dd) < pi:   # else the correction is 0.0 whatever the remainder: not worked out
            ddmod = (dd + pi) % two_pi - pi
            if ddmod == -pi and dd > 0:
                ddmod = pi
            corr = ddmod - dd
        cum = corr if j == 1 else cum + corr
        out[j] = p[j] + cum
    return out
