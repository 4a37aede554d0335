"""The true stiffness of a log that has no ``stiffness`` signal but whose tables record it: a
simulated log (``stiffcli simulate --scenario palpation``) carries its truth in the [simulate]
table of its sidecar, not in a column, so that it looks like a recording."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from stiffcli.io import Log

__all__ = ["with_recorded_truth"]


def with_recorded_truth(log: Log) -> Log:
    """``log`` with a ``stiffness`` signal from its tables' ``[simulate] stiffness_schedule``
    (pairs [t, K]: K [N/m] from t [s] on, t on the log's clock), when it has no such signal and
    the schedule is well formed; else ``log`` unchanged."""
    if "stiffness" in log.signals or len(log) == 0:
        return log
    table = log.meta.get("simulate")
    schedule = _schedule(table.get("stiffness_schedule") if isinstance(table, dict) else None)
    if schedule is None:
        return log
    truth = _piecewise(log.t, schedule)
    return replace(
        log,
        signals={**log.signals, "stiffness": truth},
        sources={**log.sources, "stiffness": "[simulate] stiffness_schedule"},
    )


def _piecewise(t: np.ndarray, schedule: list[tuple[float, float]]) -> np.ndarray:
    """K of the last schedule entry whose time is not after t, per sample (NaN before the first;
    a NaN stamp, which sorts last, takes the last K)."""
    if len(schedule) > _SHORT:
        times = np.array([s for s, _ in schedule])
        values = np.array([k for _, k in schedule])
        idx = np.searchsorted(times, t, side="right") - 1
        return np.where(idx >= 0, values[np.clip(idx, 0, None)], np.nan)
    truth = np.full(t.shape[0], np.nan)
    for start, k in schedule:  # increasing times: a later entry overwrites an earlier one
        truth[~(t < start)] = k
    return truth


_SHORT = 16  # schedules up to this long are filled entry by entry (one pass each)


def _schedule(value: Any) -> list[tuple[float, float]] | None:
    """A list of increasing [t, K] pairs of finite numbers (K >= 0), or None."""
    if not isinstance(value, list) or not value:
        return None
    pairs = []
    for entry in value:
        if not (isinstance(entry, list) and len(entry) == 2):
            return None
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in entry):
            return None
        pairs.append((float(entry[0]), float(entry[1])))
    if any(k < 0 for _, k in pairs) or [t for t, _ in pairs] != sorted(t for t, _ in pairs):
        return None
    return pairs
