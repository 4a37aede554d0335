"""Aggregates per estimator across logs: one row per estimator from the per-log metric rows.

The input is the flat rows of ``metrics.csv`` (one per log and estimator, with ``log``,
``estimator``, ``role``, ``available`` and the metric columns of
:func:`stiffcli.analysis.metrics.estimator_metrics`), as ``compare`` builds them or as they are read
back from one or several saved ``metrics.csv`` files: values may be numbers, None, or the strings
of a CSV file ("" for none, "True"/"False"). Rows of several comparisons can be concatenated: the
aggregates of the merged rows are those of one comparison over all their logs.

The per-log error is the relative error in contact, ``median_relative_error_pct`` (100 |K_hat - K| / K,
median over the contact samples with K > 0). A log is *judged* when the truth is known there, that
is when some estimator's error on it is defined; on a judged log an estimator without an error
(no estimate in contact) has *missed*. Keys of each row (None where undefined, never NaN):

- ``estimator``, ``role`` (``estimator``, or ``reference`` for the baseline), ``rank`` (1 best; None
  for the reference), ``best`` (the columns in which this estimator is the best of the ranked ones);
- ``n_logs``: logs the estimator ran on; ``n_judged``: of them, those with the truth;
  ``n_missed``: judged logs without an error;
- ``rel_error_rmse_pct``, ``_mean_pct``, ``_median_pct``, ``_std_pct`` (population, as evo),
  ``_min_pct``, ``_max_pct`` [%]: statistics of the per-log error over the logs where it is defined;
- ``within_5pct_logs_pct`` [%]: share of the judged logs whose error is at most 5 % (a miss is not);
- ``time_to_band_median_s`` [s]: median over the judged logs of ``time_to_band_from_contact_s``, a log
  that never stays in the band (or a miss) counting as infinitely late: None when that is most of them;
- ``free_space_false_pct`` [%]: mean over the logs of their ``free_space_false_pct``, the share of
  free-space samples with an estimate of the estimator's own above the free-space threshold.

Rank: by the median error over the judged logs, a miss counting as the largest error, then by the
larger ``within_5pct_logs_pct``; estimators without any judged log come last, in their order of
first appearance (so do ties).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["AGGREGATE_COLUMNS", "BEST_DIRECTION", "WITHIN", "aggregate_rows"]

WITHIN = 0.05  # the band of "within 5 %"

# the per-log metric each aggregate is taken from (a ``_pct`` variant is read as a percentage)
_ERROR, _TIME, _FREE = "median_relative_error", "time_to_band_from_contact_s", "free_space_false"

AGGREGATE_COLUMNS = (
    "estimator",
    "role",
    "rank",
    "n_logs",
    "n_judged",
    "n_missed",
    "rel_error_rmse_pct",
    "rel_error_mean_pct",
    "rel_error_median_pct",
    "rel_error_std_pct",
    "rel_error_min_pct",
    "rel_error_max_pct",
    "within_5pct_logs_pct",
    "time_to_band_median_s",
    "free_space_false_pct",
    "best",
)
# which way is better for each column that has a best value: -1 smaller, +1 larger
BEST_DIRECTION = {
    "rel_error_rmse_pct": -1,
    "rel_error_mean_pct": -1,
    "rel_error_median_pct": -1,
    "rel_error_std_pct": -1,
    "rel_error_min_pct": -1,
    "rel_error_max_pct": -1,
    "within_5pct_logs_pct": 1,
    "time_to_band_median_s": -1,
    "free_space_false_pct": -1,
}


def _number(value: Any) -> float | None:
    """A finite float from a number or the text of a CSV cell; None for "", None, NaN or text."""
    if value is None or isinstance(value, bool):
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _metric(row: Mapping[str, Any], name: str) -> float | None:
    if name in row:
        return _number(row[name])
    x = _number(row.get(f"{name}_pct"))
    return None if x is None else x / 100.0


def _available(row: Mapping[str, Any]) -> bool:
    value = row.get("available", True)
    return value if isinstance(value, bool) else str(value).strip().lower() in ("true", "1", "yes")


def _log_key(row: Mapping[str, Any]) -> tuple[str, str]:
    """A log of the rows: its label and path (labels of separate comparisons may repeat)."""
    return str(row["log"]), str(row.get("path", ""))


def _float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _error_stats(errors: Sequence[float]) -> dict[str, float | None]:
    names = ("rmse", "mean", "median", "std", "min", "max")
    if not errors:
        return {f"rel_error_{n}_pct": None for n in names}
    e = np.asarray(errors, dtype=float)
    values = (np.sqrt(np.mean(e**2)), e.mean(), np.median(e), e.std(), e.min(), e.max())
    return {f"rel_error_{n}_pct": _float(100.0 * float(v)) for n, v in zip(names, values, strict=True)}


def _median_or_none(values: Sequence[float]) -> float | None:
    if not values:
        return None
    return _float(float(np.median(np.asarray(values, dtype=float))))


def _one_estimator(
    name: str, role: str, rows: Sequence[Mapping[str, Any]], judged: set[tuple[str, str]]
) -> dict[str, Any]:
    ran = [r for r in rows if _available(r)]
    on_judged = [r for r in ran if _log_key(r) in judged]
    errors = [e for e in (_metric(r, _ERROR) for r in ran) if e is not None]
    judged_errors = [_metric(r, _ERROR) for r in on_judged]
    times = [_metric(r, _TIME) for r in on_judged]
    free = [f for f in (_metric(r, _FREE) for r in ran) if f is not None]
    within = sum(1 for e in judged_errors if e is not None and e <= WITHIN)
    out: dict[str, Any] = {
        "estimator": name,
        "role": "reference" if role == "baseline" else "estimator",
        "rank": None,
        "n_logs": len(ran),
        "n_judged": len(on_judged),
        "n_missed": sum(1 for e in judged_errors if e is None),
        **_error_stats(errors),
        "within_5pct_logs_pct": 100.0 * within / len(on_judged) if on_judged else None,
        "time_to_band_median_s": _median_or_none([math.inf if t is None else t for t in times]),
        "free_space_false_pct": _float(100.0 * float(np.mean(free))) if free else None,
        "best": [],
    }
    out["_judged_errors"] = judged_errors
    return out


def _rank(ranked: list[dict[str, Any]]) -> None:
    """Set ``rank`` (1 best) by the median error with misses as the largest, then the share within."""

    def key(item: tuple[int, dict[str, Any]]) -> tuple[int, float, float, int]:
        i, row = item
        errors = row["_judged_errors"]
        if not errors:
            return (1, 0.0, 0.0, i)
        median = float(np.median([math.inf if e is None else e for e in errors]))
        return (0, median, -(row["within_5pct_logs_pct"] or 0.0), i)

    for rank, (_, row) in enumerate(sorted(enumerate(ranked), key=key), start=1):
        row["rank"] = rank


def _mark_best(ranked: list[dict[str, Any]]) -> None:
    """Add each column's name to ``best`` of the estimators with its best value (ties share it)."""
    for column, direction in BEST_DIRECTION.items():
        values = [row[column] for row in ranked if row[column] is not None]
        if not values:
            continue
        best = max(values) if direction > 0 else min(values)
        for row in ranked:
            if row[column] is not None and row[column] == best:
                row["best"].append(column)


def aggregate_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per estimator (by rank, the reference last) from the per-log
    metric rows; see the module docstring for every key. The rows are not modified.

    Raises:
        KeyError: for a row without ``log`` or ``estimator``.
    """
    rows = list(rows)
    by_name: dict[str, list[Mapping[str, Any]]] = {}
    roles: dict[str, str] = {}
    for r in rows:
        name = str(r["estimator"])
        by_name.setdefault(name, []).append(r)
        roles.setdefault(name, str(r.get("role", "estimator")))
    judged = {_log_key(r) for r in rows if _available(r) and _metric(r, _ERROR) is not None}
    out = [_one_estimator(name, roles[name], by_name[name], judged) for name in by_name]
    ranked = [row for row in out if row["role"] != "reference"]
    _rank(ranked)
    _mark_best(ranked)
    for row in out:
        del row["_judged_errors"]
    return sorted(ranked, key=lambda row: row["rank"]) + [row for row in out if row["role"] == "reference"]
