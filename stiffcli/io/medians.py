"""Medians of long arrays, equal to ``np.median``'s to the bit, without its extra work.

``np.median`` partitions at the middle element(s) and at the last one (where a NaN would be) and
then checks and averages through the general machinery of ``np.mean``; on an axis it partitions
row by row. Here the middle element(s) come from one partition, a NaN anywhere gives NaN (as in
``np.median``), the two middle ones of an even size are averaged by ``np.mean`` as ``np.median``
does (so -0.0 and the rounding of the mean come out the same), and rows are sorted at once.
Arrays of another type than float64 go to ``np.median`` itself (it averages in their own type).

Which partition is cheaper depends on the values: numpy's vectorised select (one position; the
SIMD select of numpy 2 where the CPU has one) is about three times faster on values spread out,
such as the periods of time stamps or noise, and up to twice slower where one value repeats
across the middle, such as an estimate held for long; by default the partition is np.median's
own (introselect at the middle and the last positions), as fast whatever the values, and only
np.median's overhead is saved. The percentile is np.percentile's, also without numpy.ma.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["median", "percentile", "row_medians"]


def median(values: np.ndarray, *, overwrite_input: bool = False, vectorised: bool = False) -> float:
    """``float(np.median(values))`` of a 1-D array; NaN if any value is NaN or it is empty.

    ``overwrite_input``: the array may be reordered in place (as ``np.median``'s option).
    ``vectorised``: partition with numpy's vectorised select (for spread-out values, see above).
    """
    a = np.asarray(values)
    if a.dtype != np.float64:
        return float(np.median(a, overwrite_input=overwrite_input))
    n = a.shape[0]
    if n == 0:
        return math.nan
    h = n // 2
    if vectorised:
        kth = [h]
    else:  # np.median's own positions: its partition's speed, whatever the values
        kth = [h, n - 1] if n % 2 else [h - 1, h, n - 1]
    if overwrite_input and a.flags.writeable:
        a.partition(kth)
        part = a
    else:
        part = np.partition(a, kth)
    # NaN sorts last: without the last position, any NaN is at the middle or above it
    if math.isnan(part[h:].max() if vectorised else part[-1]):
        return math.nan
    if n % 2:
        return float(np.mean(part[h : h + 1]))
    lower = part[:h].max() if vectorised else part[h - 1]
    return float(np.mean(np.array([lower, part[h]])))


def percentile(values: np.ndarray, q: float) -> float:
    """``float(np.percentile(values, q))`` of a 1-D float64 array, by its default (linear) method:
    the order statistics either side of (n - 1) q / 100, from the same partition, and numpy's
    interpolation between them, from the nearer one (the formula of numpy's ``_lerp``; the tests
    hold it to the installed np.percentile's bits); NaN if any value is NaN. Without
    np.percentile's way through np.unique, which loads numpy.ma on the first call of a process
    (15-40 ms)."""
    a = np.asarray(values)
    if a.dtype != np.float64 or a.ndim != 1 or a.shape[0] == 0:
        return float(np.percentile(a, q))
    n = a.shape[0]
    virtual = (n - 1) * (q / 100)
    if virtual >= n - 1:  # np.percentile's indexes beyond the last: both the last element
        below = above = -1
    elif virtual < 0:
        below = above = 0
    else:
        below = math.floor(virtual)
        above = below + 1
    gamma = virtual - below
    part = np.partition(a, sorted({0, n - 1, below % n, above % n}))
    if math.isnan(part[-1]):  # NaN sorts last
        return math.nan
    lo, hi = float(part[below]), float(part[above])
    diff = hi - lo
    return hi - diff * (1 - gamma) if gamma >= 0.5 else lo + diff * gamma


def row_medians(rows: np.ndarray) -> np.ndarray:
    """``np.median(rows, axis=1)`` of a 2-D array with at least one column, shape (rows,)."""
    rows = np.asarray(rows)
    if rows.dtype != np.float64:
        return np.asarray(np.median(rows, axis=1))
    ordered = np.sort(rows, axis=1)
    n = ordered.shape[1]
    h = n // 2
    out = np.mean(ordered[:, h : h + 1] if n % 2 else ordered[:, h - 1 : h + 1], axis=1)
    nan = np.isnan(ordered[:, -1])  # NaN sorts last
    if nan.any():
        out[nan] = np.nan
    return out
