"""The climbs' small statistics (``climbs._median``, ``climbs._average``) give numpy's values
bit for bit (they replace np.median and np.average per turn only to save their call overhead):
odd and even lengths, repeated values, NaN, one element, none."""
from __future__ import annotations

import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from thermaltrack.flightlog.climbs import _average, _median

_floats = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(st.lists(_floats | st.sampled_from([0.0, 1.5, 1.5, np.nan]), min_size=1, max_size=60))
def test_median_is_numpys_bit_for_bit(xs):
    x = np.array(xs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref = float(np.median(x))
    got = _median(x)
    assert (np.isnan(ref) and np.isnan(got)) or got == ref


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.tuples(_floats, st.floats(0.01, 10.0)), min_size=1, max_size=60))
def test_average_is_numpys_bit_for_bit(pairs):
    a, w = [p[0] for p in pairs], [p[1] for p in pairs]
    assert _average(a, w) == float(np.average(a, weights=w))
    ones = [1.0] * len(a)
    assert _average(a, ones) == float(np.average(a, weights=ones))


def test_empty_median_is_nan():
    assert np.isnan(_median(np.array([])))
