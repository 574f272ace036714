"""The filter's near-the-thermal spans (``tracking._near_spans``) in one pass equal the loop
over the pieces between soft resets they replaced (kept here as the reference), on random
histories: every span, in order, cut at every reset and at every gap longer than allowed."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from thermaltrack.flightlog.tracking import _near_spans


def _near_spans_loop(t, near, reset, max_gap_s):
    """The previous implementation: one pass per piece between soft resets."""
    cuts = np.concatenate([[0], np.flatnonzero(reset), [t.size]])
    spans = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        sel = np.flatnonzero(near[a:b]) + a
        if sel.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(t[sel]) > max_gap_s)
        for lo, hi in zip(np.concatenate([[0], breaks + 1]), np.concatenate([breaks, [sel.size - 1]])):
            spans.append((int(sel[lo]), int(sel[hi])))
    return spans


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.integers(0, 400), st.integers(0, 2**32 - 1), st.floats(0.05, 0.95), st.floats(0.0, 0.3),
       st.floats(0.5, 30.0))
def test_one_pass_equals_the_loop_over_pieces(n, seed, p_near, p_reset, max_gap_s):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.exponential(4.0, n))
    near = rng.random(n) < p_near
    reset = rng.random(n) < p_reset
    assert _near_spans(t, near, reset, max_gap_s) == _near_spans_loop(t, near, reset, max_gap_s)


def test_a_reset_and_a_gap_cut_a_run():
    t = np.array([0.0, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0])
    near = np.ones(7, bool)
    reset = np.zeros(7, bool)
    reset[2] = True
    assert _near_spans(t, near, reset, 5.0) == [(0, 1), (2, 3), (4, 6)]
