"""Checks of a log's time stamps against the model's sampling time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stiffcli.errors import TimeStampError
from stiffcli.io.medians import median as _median_of

__all__ = [
    "Periods",
    "StampStats",
    "TimeInfo",
    "periods_of",
    "stamp_statistics",
    "check_timebase",
    "resample_uniform",
    "JITTER_TOLERANCE",
    "RATE_TOLERANCE",
    "RESAMPLE_FACTOR",
    "RESAMPLE_FLOOR",
    "RESAMPLE_MAX",
]

JITTER_TOLERANCE = 0.25  # a period may differ from T_s by this fraction and still count as regular
RATE_TOLERANCE = 0.01  # the median period may differ from T_s by this fraction
# A resampled grid holds at most RESAMPLE_FACTOR times the log's own samples (but may always hold
# RESAMPLE_FLOOR, 20 minutes at 1.2 ms), and never more than RESAMPLE_MAX (800 MB per signal).
RESAMPLE_FACTOR = 100
RESAMPLE_FLOOR = 1_000_000
RESAMPLE_MAX = 100_000_000


GAP_FACTOR = 1.5  # a period longer than this many median periods is a gap


@dataclass(frozen=True)
class Periods:
    """The periods between a log's stamps, all finite, taken once for every look at them
    (``stamp_statistics``, ``check_timebase``, the log's own stamps): a full-length difference
    and median each, not one per look.

    Attributes:
        dt: ``np.diff(t)`` [s], in the order of the stamps; shape (N - 1,).
        median, min, max: of ``dt`` [s] (``np.median``'s value).
    """

    dt: np.ndarray
    median: float
    min: float
    max: float


def periods_of(t: np.ndarray) -> Periods | None:
    """The periods of the stamps ``t`` [s], or None with fewer than two or a stamp not finite
    (each look then finds its own problem)."""
    if t.shape[0] < 2 or not np.isfinite(t).all():
        return None
    return _periods(np.diff(t))


def _periods(dt: np.ndarray) -> Periods:
    return Periods(dt, _median_of(dt, vectorised=True), float(dt.min()), float(dt.max()))


@dataclass(frozen=True)
class StampStats:
    """The periods of a log's own stamps, as recorded (before any resampling).

    Attributes:
        samples: number of finite stamps.
        period_min_s, period_median_s, period_max_s: of the periods between them [s] (None with
            fewer than two stamps); a negative minimum is a stamp going backwards.
        gaps: periods longer than ``GAP_FACTOR`` times the median.
        largest_gap_s: the longest of them [s], None without gaps.
    """

    samples: int
    period_min_s: float | None
    period_median_s: float | None
    period_max_s: float | None
    gaps: int
    largest_gap_s: float | None


def stamp_statistics(t: np.ndarray, *, unit: float = 1.0, periods: Periods | None = None) -> StampStats:
    """Min, median and max period and the gaps of the stamps ``t``, in the order given, in seconds;
    ``unit``: seconds per unit of ``t`` (1e-9 for integer nanoseconds, differenced exactly);
    ``periods``: ``periods_of(t)`` where the caller has it (stamps in seconds)."""
    t = np.asarray(t)
    if periods is None:
        if t.dtype.kind == "f" and not np.isfinite(t).all():
            t = t[np.isfinite(t)]
        if t.shape[0] < 2:
            return StampStats(int(t.shape[0]), None, None, None, 0, None)
        periods = _periods(np.diff(t) * unit)
    median = periods.median
    long = periods.dt[periods.dt > GAP_FACTOR * median] if median > 0 else periods.dt[:0]
    return StampStats(
        samples=int(t.shape[0]),
        period_min_s=periods.min,
        period_median_s=median,
        period_max_s=periods.max,
        gaps=int(long.shape[0]),
        largest_gap_s=float(long.max()) if long.shape[0] else None,
    )


@dataclass(frozen=True)
class TimeInfo:
    """What the time stamps look like.

    Attributes:
        rate_hz: 1 / median period [Hz].
        median_period: [s].
        max_jitter: largest |period - T_s| [s].
        jittered: number of periods that differ from T_s by more than 1 %.
        stamps: the log's own stamps before any resampling (set by the caller that resamples).
    """

    rate_hz: float
    median_period: float
    max_jitter: float
    jittered: int
    stamps: StampStats | None = None


def _at(t: np.ndarray, i: int, rows: bool, first_row: int = 2) -> str:
    if rows:
        return f"row {i + first_row} (t = {t[i]:.6g} s)"
    return f"force sample {i} (t = {t[i]:.6g} s)"


def check_timebase(
    t: np.ndarray, ts: float, *, rows: bool = True, first_row: int = 2, periods: Periods | None = None
) -> TimeInfo:
    """Check that ``t`` [s] increases uniformly at ``ts`` [s]; tolerate and count small jitter.

    ``rows``: name places as CSV rows, sample 0 being file line ``first_row`` (2 below a header
    line; lines counted from 1), else as force samples of a message log. ``periods``:
    ``periods_of(t)`` where the caller has it.

    Raises:
        TimeStampError: non-finite stamps, stamps that repeat or go backwards, gaps, a rate that
            disagrees with ``ts``, or irregular stamps; the message says where and what to do.
    """
    if periods is None:
        if t.shape[0] < 2:
            raise TimeStampError(f"the log has {t.shape[0]} sample(s); at least 2 are needed")
        if not np.isfinite(t).all():
            i = int(np.argmax(~np.isfinite(t)))
            where = f"row {i + first_row}" if rows else f"force sample {i}"
            raise TimeStampError(f"time stamp at {where} is {t[i]}; every time stamp must be a finite number")
        periods = _periods(np.diff(t))
    dt, median = periods.dt, periods.median
    if periods.min >= (1 - JITTER_TOLERANCE) * ts and periods.max <= (1 + JITTER_TOLERANCE) * ts:
        # every period is regular (the common case): only the rate check and the jitter count remain
        return _info(dt, ts, median)
    back = dt < 0
    if back.any():
        i = int(np.argmax(back)) + 1
        raise TimeStampError(
            f"time goes backwards at {_at(t, i, rows, first_row)}: {t[i - 1]:.6g} s before it; "
            "sort the log by time, or pass --resample"
        )
    same = dt == 0
    if same.any():
        i = int(np.argmax(same)) + 1
        raise TimeStampError(
            f"duplicate time stamp at {_at(t, i, rows, first_row)} ({int(same.sum())} in all); "
            "remove repeated samples, or pass --resample"
        )
    _info(dt, ts, median)  # a wrong rate is named before the irregular periods it causes
    irregular = (dt < (1 - JITTER_TOLERANCE) * ts) | ((dt > (1 + JITTER_TOLERANCE) * ts) & (dt < 1.5 * ts))
    if irregular.any():
        i = int(np.argmax(irregular)) + 1
        raise TimeStampError(
            f"irregular time stamps: a period of {dt[i - 1]:.6g} s before {_at(t, i, rows, first_row)} "
            f"where {ts:.6g} s is expected; pass --resample to interpolate onto a uniform grid"
        )
    gaps = dt >= 1.5 * ts
    if gaps.any():
        i = int(np.argmax(gaps)) + 1
        missing = round(dt[i - 1] / ts) - 1
        raise TimeStampError(
            f"gap of {dt[i - 1]:.6g} s (about {missing} missing sample(s)) before {_at(t, i, rows, first_row)}; "
            f"the estimators need a sample every {ts:.6g} s (--resample interpolates across it)"
        )
    return _info(dt, ts, median)


def _info(dt: np.ndarray, ts: float, median: float) -> TimeInfo:
    """TimeInfo of regular periods ``dt``; raises TimeStampError if the median is not ``ts``."""
    if abs(median - ts) > RATE_TOLERANCE * ts:
        raise TimeStampError(
            f"the log is sampled every {median:.6g} s ({1 / median:.4g} Hz) but the model's ts is {ts:.6g} s "
            f"({1 / ts:.4g} Hz); set [model] ts = {median:.6g} in the config if that is the controller's period, "
            "or pass --resample"
        )
    # |dt - ts| in slices: a long log then needs no second full-length temporary
    max_jitter, jittered = 0.0, 0
    dev = np.empty(min(dt.shape[0], _SLICE))
    for i in range(0, dt.shape[0], _SLICE):
        part = dev[: min(_SLICE, dt.shape[0] - i)]
        np.subtract(dt[i : i + _SLICE], ts, out=part)
        np.abs(part, out=part)
        max_jitter = max(max_jitter, float(part.max()))
        jittered += int(np.count_nonzero(part > 0.01 * ts))
    return TimeInfo(rate_hz=1.0 / median, median_period=median, max_jitter=max_jitter, jittered=jittered)


_SLICE = 1 << 16


def resample_uniform(
    t: np.ndarray, signals: dict[str, np.ndarray], ts: float
) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
    """Resample onto t[0] + k ts by linear interpolation, after sorting and dropping repeated stamps.

    Returns the new time base, the signals and a note saying what was done.

    Raises:
        TimeStampError: if fewer than two distinct finite stamps remain, or the grid would be far
            larger than the log (see ``RESAMPLE_FACTOR``): stamps not in seconds.
    """
    ok = np.isfinite(t)
    order = np.argsort(t[ok], kind="stable")
    t_sorted = t[ok][order]
    keep = np.concatenate([np.diff(t_sorted) > 0, [True]])  # of repeated stamps keep the last
    t_sorted = t_sorted[keep]
    if t_sorted.shape[0] < 2:
        raise TimeStampError("fewer than two distinct time stamps; nothing to resample")
    n = _grid_size(float(t_sorted[0]), float(t_sorted[-1]), ts, t.shape[0])
    t_new = t_sorted[0] + np.arange(n) * ts
    out = {name: np.interp(t_new, t_sorted, v[ok][order][keep]) for name, v in signals.items()}
    note = f"resampled {t.shape[0]} samples onto {n} at {1 / ts:.6g} Hz (linear interpolation)"
    return t_new, out, note


def _grid_size(first: float, last: float, ts: float, samples: int) -> int:
    """The number of grid points from ``first`` to ``last`` at ``ts``, refused beyond the bound."""
    limit = min(RESAMPLE_MAX, max(RESAMPLE_FACTOR * samples, RESAMPLE_FLOOR))
    span = (last - first) / ts  # inf when the stamps span more than the float range
    if not np.isfinite(span) or span + 1 > limit:
        raise TimeStampError(
            f"resampling would put {samples} samples onto a grid of {span + 1:.3g} at ts = {ts:g} s "
            f"(stamps from {first:.6g} to {last:.6g}), more than the {limit:.3g} allowed "
            f"({RESAMPLE_FACTOR} times the log's samples, at least {RESAMPLE_FLOOR:.0e}, at most {RESAMPLE_MAX:.0e}); "
            "the time stamps are probably not "
            "in seconds (ns or ms?) or one is far off: fix the time column or the log's units"
        )
    return int(np.floor(span + 1e-9)) + 1
