"""The first-order low-pass, written once: the energy-rate sensor, the automatic rule's copies
of w_hat and the no-airspeed netto of recorded flights all use it.

It is the discretisation of ``tau dy/dt = x - y`` with the input held over each step (zero-
order hold), ``y_k = y_{k-1} + alpha_k (x_k - y_{k-1})`` with

* ``form="exact"``: ``alpha = 1 - exp(-dt / tau)`` (computed as ``-expm1(-dt / tau)``, which
  keeps its digits when dt << tau): the step response is exactly ``1 - exp(-t / tau)`` at the
  sample times whatever the sample rate, so a gap or a changed rate does not change the
  filter;
* ``form="thesis"``: ``alpha = min(dt / tau, 1)``: Appendix A.1's
  ``w_hat = last + (w_hat - last) dt`` (tau = 1 s), the forward-Euler step.

A non-finite input leaves the state as it was; a state that is not yet finite (the first
sample) starts at the input. One sample (floats) is stepped with ``math.expm1``, arrays with
``numpy.expm1``; the two may differ in the last bit. :func:`lowpass_series` is the same recurrence in closed form
over a whole series (vectorised, the recorded flights' path).
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LowPassForm", "LOWPASS_FORMS", "BLOCK_TAUS", "lowpass_gain", "lowpass_step", "lowpass_series"]

LowPassForm = Literal["exact", "thesis"]
LOWPASS_FORMS: tuple[str, ...] = ("exact", "thesis")


def lowpass_gain(dt_s: ArrayLike, tau_s: float, form: LowPassForm = "exact") -> NDArray | float:
    """``alpha`` of one step of ``dt_s`` [s] with time constant ``tau_s`` [s] (module docstring)."""
    if isinstance(dt_s, (float, int)):  # one sample (the sensor's step): math, 3x faster than numpy on a scalar
        z = float(dt_s) / tau_s
        return -math.expm1(-z) if form == "exact" else min(z, 1.0)
    z = np.asarray(dt_s, dtype=float) / tau_s
    return -np.expm1(-z) if form == "exact" else np.minimum(z, 1.0)


def lowpass_step(y: ArrayLike, x: ArrayLike, dt_s: ArrayLike, tau_s: float,
                 form: LowPassForm = "exact") -> NDArray | float:
    """The state after one step: ``y + alpha (x - y)``; a non-finite ``x`` holds ``y``, a non-finite
    ``y`` starts at ``x``. Scalars give a float, arrays (``[M]``, broadcast) an array."""
    if isinstance(y, float) and isinstance(x, float):
        if not math.isfinite(x):
            return y
        if not math.isfinite(y):
            return x
        return y + lowpass_gain(dt_s, tau_s, form) * (x - y)
    a = lowpass_gain(dt_s, tau_s, form)
    y = np.where(np.isfinite(y), y, x)
    return np.where(np.isfinite(x), y + a * (x - y), y)


#: the blocks of :func:`lowpass_series` in time constants: its exponentials stay within e^+-200
BLOCK_TAUS = 200.0


def lowpass_series(t_s: ArrayLike, x: ArrayLike, tau_s: float) -> NDArray:
    """The exact-form low-pass over the finite samples of a whole series ``x`` at times ``t_s``
    [s] (NaN where ``x`` is not finite), as :func:`lowpass_step` over them, in closed form.

    With ``a_j`` the gain of step j and ``A_k = -(t_k - t_0) / tau``, the recurrence is
    ``y_k = e^{A_k} (y_0 + sum_j e^{-A_j} a_j x_j)``, ``y_0 = x_0``. The exponentials are kept
    below e^200 by restarting the sum every 200 tau of time (a loop over those blocks, not
    over samples); the result agrees with the step-by-step recursion to a few ulps of ``y``.
    A single step longer than that (a logger's gap) has its ``A`` held at -200 (``e^-200 y``
    of the old state is kept instead of ``e^(-dt/tau) y``: both far below an ulp of ``x``);
    unheld, ``e^-A`` overflowed past ~709 tau and every value after the gap was NaN.
    """
    t = np.asarray(t_s, float)
    x = np.asarray(x, float)
    out = np.full(x.size, np.nan)
    good = np.flatnonzero(np.isfinite(x))
    if good.size == 0:
        return out
    tg, xg = t[good], x[good]
    y = np.empty(good.size)
    y[0] = xg[0]
    span = BLOCK_TAUS * tau_s
    a = 1
    while a < good.size:
        b = int(np.searchsorted(tg, tg[a - 1] + span, side="right"))
        b = min(max(b, a + 1), good.size)
        gain = lowpass_gain(np.diff(tg[a - 1:b]), tau_s)   # a_j
        big_a = np.maximum(-(tg[a:b] - tg[a - 1]) / tau_s, -BLOCK_TAUS)   # A_j from the block's anchor (the last finished sample)
        s = np.cumsum(np.exp(-big_a) * gain * xg[a:b])
        y[a:b] = np.exp(big_a) * (y[a - 1] + s)
        a = b
    out[good] = y
    return out
