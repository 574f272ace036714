"""_numeric's medians are numpy's, value for value (they stand in for np.median and
np.nanmedian on track's path, which would import numpy.ma)."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from thermaltrack._numeric import median, nanmedian


@pytest.mark.parametrize("seed", range(4))
def test_the_same_values_as_numpy(seed):
    rng = np.random.default_rng(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy's empty and all-NaN slices
        for n in range(0, 40):
            for trial in range(12):
                x = rng.normal(size=n) * 10.0 ** rng.uniform(-5, 5)
                if trial % 3 == 0 and n:
                    x[rng.integers(n)] = np.nan
                if trial % 4 == 0 and n:
                    x[rng.integers(n)] = np.inf
                if trial % 5 == 0:
                    x = np.round(x)  # ties
                for ours, theirs in ((median, np.median), (nanmedian, np.nanmedian)):
                    a, b = float(theirs(x)), ours(x)
                    assert (np.isnan(a) and np.isnan(b)) or a == b, (n, trial, x)


def test_lists_and_the_two_middle_values():
    assert median([3.0, 1.0, 2.0, 10.0]) == 2.5
    assert median([1]) == 1.0 and np.isnan(median([])) and np.isnan(median([1.0, np.nan]))
    assert nanmedian([np.nan, 4.0, 1.0]) == 2.5 and np.isnan(nanmedian([np.nan]))
