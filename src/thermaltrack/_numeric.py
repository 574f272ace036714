"""numpy's median of a 1-D array without ``numpy.ma``: ``np.median``, ``np.nanmedian`` and
``np.unique`` import ``numpy.ma`` at their first call (numpy 2: ``_median_nancheck``,
``_unique1d``), 8 ms of ``thermaltrack track``'s 0.2-0.3 s (docs/flights.md, "Speed")."""
from __future__ import annotations

import numpy as np

__all__ = ["median", "nanmedian"]


def median(x) -> float:
    """``float(np.median(x))`` of a 1-D array, the same value: the middle one, or the mean
    of the two middle ones (``(a + b) / 2``, as ``np.mean`` of the two); NaN when there is
    a NaN or nothing."""
    s = np.sort(np.asarray(x, dtype=float).ravel())
    n = s.size
    if n == 0 or np.isnan(s[-1]):  # NaNs sort last
        return float("nan")
    m = n // 2
    return float(s[m]) if n % 2 else float((s[m - 1] + s[m]) / 2.0)


def nanmedian(x) -> float:
    """``float(np.nanmedian(x))`` of a 1-D array: the median of its values that are not NaN
    (NaN when there are none, without numpy's warning)."""
    a = np.asarray(x, dtype=float).ravel()
    return median(a[~np.isnan(a)])
