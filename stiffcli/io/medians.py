"""Medians of long arrays, equal to ``np.median``'s to the bit and cheaper.

``np.median`` partitions at the middle element(s) and at the last one (where a NaN would be), and
on an axis partitions row by row; here one partition at the upper middle element gives the same
element, the lower middle one of an even size is the largest below it, and the two are averaged
by ``np.mean`` as ``np.median`` does (so -0.0 and the rounding of the mean come out the same). A
NaN anywhere gives NaN, as in ``np.median``. Rows are sorted at once, not partitioned one by one.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["median", "row_medians"]


def median(values: np.ndarray, *, overwrite_input: bool = False) -> float:
    """``float(np.median(values))`` of a 1-D float array; NaN if any value is NaN or it is empty.
    With ``overwrite_input`` the array may be reordered in place (as ``np.median``'s option)."""
    a = np.asarray(values, dtype=np.float64)
    n = a.shape[0]
    if n == 0:
        return math.nan
    h = n // 2
    if overwrite_input and a.flags.writeable:
        a.partition(h)
        part = a
    else:
        part = np.partition(a, h)
    # NaN sorts last: any NaN is at the middle or above it
    if math.isnan(part[h:].max()):
        return math.nan
    middle = part[h : h + 1] if n % 2 else np.array([part[:h].max(), part[h]])
    return float(np.mean(middle))


def row_medians(rows: np.ndarray) -> np.ndarray:
    """``np.median(rows, axis=1)`` of a 2-D float array with at least one column, shape (rows,)."""
    ordered = np.sort(np.asarray(rows, dtype=np.float64), axis=1)
    n = ordered.shape[1]
    h = n // 2
    out = np.mean(ordered[:, h : h + 1] if n % 2 else ordered[:, h - 1 : h + 1], axis=1)
    nan = np.isnan(ordered[:, -1])  # NaN sorts last
    if nan.any():
        out[nan] = np.nan
    return out
