"""Metrics of one estimator on one log, the numbers behind ``stiffcli compare``.

Inputs are per-sample arrays of shape (N,): time stamps ``t`` [s], the estimate K_hat [N/m], the
measured force and, where the log has it, the true stiffness K [N/m] (0 in free space). The
contact episodes come from :func:`stiffcli.analysis.summary.contact_episodes`; "contact samples" are
the samples inside an episode, "free-space samples" all others. A NaN (or infinite) estimate is
no estimate: it is outside every band and left out of medians, spreads and errors.

Each key names its unit (``_s``, ``_pct``, ``_ratio``) and, for a time, its zero; docs/baselines.md
defines each with a worked example (anchors ``metric-...``). Keys of the result (JSON-ready: Python
floats, ints, lists and None, never NaN):

- ``time_to_band_from_contact_s`` [s]: from the start of the first episode until the estimate
  enters +-band of the truth for good (``summary.time_to_band_from_contact``, the number ``stiffcli
  estimate`` gives too). None without the truth, without episodes, or if never.
- ``episode_errors_pct`` [%]: per episode, 100 (median(K_hat) / K - 1) over its last 20 % of
  samples (at least one), K the median truth over the same samples: the error the estimate has
  settled to in that contact, signed (None where the truth there is not positive or there is no
  finite estimate).
- ``steady_state_error_pct`` [%]: the mean of |episode error| over the episodes where it is defined.
- ``rmse`` [N/m]: root mean square of K_hat - K over contact samples with K > 0.
- ``median_relative_error_pct`` [%]: median of 100 |K_hat - K| / K over the same samples.
- ``episode_medians`` [N/m]: median of K_hat in each episode (None for an episode without a finite
  estimate).
- ``episode_spread`` [N/m]: interquartile range (75th - 25th percentile, linear interpolation) of
  K_hat in each episode, likewise.
- ``consistency_ratio`` [1]: max / min of the episode medians, 1 when all episodes agree (the
  measure without the truth: it assumes one object). None with fewer than two episodes, or when a
  median is None or not positive.
- ``consistency_vs_truth_ratio`` [1]: max / min over the episodes of median(K_hat) / K on their
  settled tails (1 + episode error / 100): 1 when every contact is off the truth by the same factor,
  whatever the object did between contacts. None without the truth, with fewer than two episodes or
  where an episode's error is None or the factor not positive.
- ``free_space_false_pct`` [%]: share of free-space samples where the estimator gives a value of
  its own above ``free_space_threshold`` in magnitude; a value held from before the free-space
  stretch (the log's first value at its start, the last contact's estimate after a contact) is
  not one. None without free-space samples.
- ``free_space_held_pct`` [%]: share of free-space samples where it holds such a value above the
  threshold (a number a reader must not take as a free-space estimate). None likewise.
- ``episodes``: number of episodes; ``samples``: N.
"""

from __future__ import annotations

import math

import numpy as np

from stiffcli.analysis.percent import pct
from stiffcli.analysis.summary import Episode, time_to_band_from_contact

__all__ = ["METRIC_ANCHORS", "STEADY_STATE_FRACTION", "estimator_metrics"]

STEADY_STATE_FRACTION = 0.2  # the last 20 % of an episode

# each key's definition in docs/baselines.md, for links from the report (``baselines.md#<anchor>``)
METRIC_ANCHORS = {
    "time_to_band_from_contact_s": "metric-time-to-band",
    "episode_errors_pct": "metric-episode-errors",
    "steady_state_error_pct": "metric-steady-state-error",
    "rmse": "metric-rmse",
    "median_relative_error_pct": "metric-median-relative-error",
    "episode_medians": "metric-episode-medians",
    "episode_spread": "metric-episode-spread",
    "consistency_ratio": "metric-consistency",
    "consistency_vs_truth_ratio": "metric-consistency-vs-truth",
    "free_space_false_pct": "metric-free-space-false",
    "free_space_held_pct": "metric-free-space-held",
    "episodes": "metric-episodes",
    "samples": "metric-samples",
}


def _float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _median(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else None


def _iqr(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    if not finite.size:
        return None
    q25, q75 = np.percentile(finite, [25.0, 75.0])
    return float(q75 - q25)


def _max_over_min(values: list[float | None]) -> float | None:
    """max / min of two or more positive values; None with fewer, or with a None or non-positive one."""
    if len(values) < 2 or not all(v is not None and v > 0 for v in values):
        return None
    positive = [v for v in values if v is not None]
    return _float(max(positive) / min(positive))


def estimator_metrics(
    t: np.ndarray,
    estimate: np.ndarray,
    *,
    force: np.ndarray,
    truth: np.ndarray | None,
    episodes: list[Episode],
    band: float = 0.05,
    free_space_threshold: float = 50.0,
) -> dict[str, float | int | None | list]:
    """Metrics of ``estimate`` on one log (see the module docstring for each key).

    Args:
        t: time stamps [s], shape (N,).
        estimate: K_hat per sample [N/m], shape (N,); not modified.
        force: measured force [N], shape (N,); only checked for alignment (the episodes carry
            what the metrics need from it).
        truth: true stiffness per sample [N/m], shape (N,), 0 in free space; None if unknown.
        episodes: contact episodes, samples start..stop-1 within 0..N-1, in order.
        band: relative half-width of the band for ``time_to_band_from_contact_s`` (0.05: +-5 %),
            positive.
        free_space_threshold: |K_hat| [N/m] above which a free-space estimate is false, >= 0.

    Raises:
        ValueError: for arrays of different shapes, episodes outside the log or out of order,
            a band that is not positive or a negative threshold.
    """
    estimate = np.asarray(estimate, dtype=float)
    _check_inputs(t, estimate, force, truth, episodes, band, free_space_threshold)
    N = estimate.shape[0]
    in_contact = _inside(episodes, N)
    medians = [_median(estimate[e.start : e.stop]) for e in episodes]
    out: dict[str, float | int | None | list] = {
        "time_to_band_from_contact_s": None,
        "episode_errors_pct": [None] * len(episodes),
        "steady_state_error_pct": None,
        "rmse": None,
        "median_relative_error_pct": None,
        "episode_medians": medians,
        "episode_spread": [_iqr(estimate[e.start : e.stop]) for e in episodes],
        "consistency_ratio": _max_over_min(medians),
        "consistency_vs_truth_ratio": None,
        **_free_space(estimate, ~in_contact, free_space_threshold),
        "episodes": len(episodes),
        "samples": int(N),
    }
    if truth is None:
        return out
    K = np.asarray(truth, dtype=float)
    out.update(_truth_metrics(np.asarray(t, dtype=float), estimate, K, episodes, band))
    judged = in_contact & (K > 0) & np.isfinite(estimate)
    if judged.any():
        err = estimate[judged] - K[judged]
        out["rmse"] = _float(float(np.sqrt(np.mean(err**2))))
        out["median_relative_error_pct"] = pct(float(np.median(np.abs(err) / K[judged])))
    return out


def _inside(episodes: list[Episode], n: int) -> np.ndarray:
    """True for the samples inside an episode, shape (n,)."""
    inside = np.zeros(n, dtype=bool)
    for e in episodes:
        inside[e.start : e.stop] = True
    return inside


def _free_space(estimate: np.ndarray, free: np.ndarray, threshold: float) -> dict[str, float | None]:
    """free_space_false_pct and free_space_held_pct over the free-space samples ``free`` (shape (N,)).

    Each stretch of free space carries in the estimate of the sample before it (the log's first
    value for a stretch that starts the log); a free-space sample whose estimate equals it is held.
    """
    if not free.any():
        return {"free_space_false_pct": None, "free_space_held_pct": None}
    starts = np.flatnonzero(free & ~np.concatenate(([False], free[:-1])))
    carried = np.full(estimate.shape[0], np.nan)
    carried[starts] = estimate[np.maximum(starts - 1, 0)]
    # forward-fill each stretch's carried-in value over the stretch
    latest_start = np.zeros(estimate.shape[0], dtype=int)
    latest_start[starts] = starts
    carried = carried[np.maximum.accumulate(latest_start)]
    with np.errstate(invalid="ignore"):
        above = free & (np.abs(estimate) > threshold)
    held = above & (estimate == carried)
    n_free = int(free.sum())
    return {
        "free_space_false_pct": 100.0 * int((above & ~held).sum()) / n_free,
        "free_space_held_pct": 100.0 * int(held.sum()) / n_free,
    }


def _check_inputs(
    t: np.ndarray,
    estimate: np.ndarray,
    force: np.ndarray,
    truth: np.ndarray | None,
    episodes: list[Episode],
    band: float,
    free_space_threshold: float,
) -> None:
    if estimate.ndim != 1:
        raise ValueError(f"estimate must have shape (N,), got {estimate.shape}")
    N = estimate.shape[0]
    arrays = {"t": t, "force": force} | ({} if truth is None else {"truth": truth})
    for name, values in arrays.items():
        if np.shape(values) != (N,):
            raise ValueError(f"{name} has shape {np.shape(values)}, expected ({N},) like estimate")
    if not (math.isfinite(band) and band > 0):
        raise ValueError(f"band must be a positive fraction, got {band!r}")
    if not (math.isfinite(free_space_threshold) and free_space_threshold >= 0):
        raise ValueError(f"free_space_threshold must be a non-negative stiffness, got {free_space_threshold!r}")
    previous_stop = 0
    for e in episodes:
        if not (previous_stop <= e.start < e.stop <= N):
            raise ValueError(f"episode {e} is outside the log of {N} samples or overlaps the previous one")
        previous_stop = e.stop


def _settled_factor(estimate: np.ndarray, K: np.ndarray, e: Episode) -> float | None:
    """median(K_hat) / median(K) over the last 20 % of episode ``e``; None where undefined."""
    n_tail = max(1, math.ceil(STEADY_STATE_FRACTION * (e.stop - e.start)))
    tail = slice(e.stop - n_tail, e.stop)
    K_tail, K_hat = float(np.median(K[tail])), _median(estimate[tail])
    if not (K_tail > 0) or K_hat is None:
        return None
    return _float(K_hat / K_tail)


def _truth_metrics(
    t: np.ndarray, estimate: np.ndarray, K: np.ndarray, episodes: list[Episode], band: float
) -> dict[str, float | None | list]:
    """The metrics that need the true stiffness K: the time to the band and the per-episode errors."""
    factors = [_settled_factor(estimate, K, e) for e in episodes]
    errors = [None if f is None else 100.0 * (f - 1.0) for f in factors]
    defined = [abs(e) for e in errors if e is not None]
    return {
        "time_to_band_from_contact_s": time_to_band_from_contact(t, estimate, K, episodes, band),
        "episode_errors_pct": errors,
        "steady_state_error_pct": _float(float(np.mean(defined))) if defined else None,
        "consistency_vs_truth_ratio": _max_over_min(factors),
    }
