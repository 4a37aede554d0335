"""Metrics of one estimator on one log, the numbers behind ``stiffcli compare``.

Inputs are per-sample arrays of shape (N,): time stamps ``t`` [s], the estimate K_hat [N/m], the
measured force and, where the log has it, the true stiffness K [N/m] (0 in free space). The
contact episodes come from :func:`stiffcli.analysis.summary.contact_episodes`; "contact samples" are
the samples inside an episode, "free-space samples" all others. A NaN (or infinite) estimate is
no estimate: it is outside every band and left out of medians, spreads and errors.

Keys of the result (JSON-ready: Python floats, ints, lists and None, never NaN):

- ``time_to_band_s`` [s]: from the start of the first episode until the estimate enters
  +-band of the truth for good (it stays inside up to the end of the log). Judged on the samples
  with K > 0 from the first episode on. None without the truth, without episodes, or if the
  estimate is outside the band at the last judged sample.
- ``steady_state_error`` [1]: per episode |median(K_hat) - K| / K over its last 20 % of samples
  (at least one sample), with K the median truth over the same samples; averaged over the episodes
  where that is defined (positive truth, a finite estimate). None if it is nowhere defined.
- ``rmse`` [N/m]: root mean square of K_hat - K over contact samples with K > 0.
- ``median_relative_error`` [1]: median of |K_hat - K| / K over the same samples.
- ``episode_medians`` [N/m]: median of K_hat in each episode (None for an episode without a finite
  estimate).
- ``episode_spread`` [N/m]: interquartile range (75th - 25th percentile, linear interpolation) of
  K_hat in each episode, likewise.
- ``consistency_ratio`` [1]: max / min of the episode medians, 1 when all episodes agree. None
  with fewer than two episodes, or when a median is None or not positive.
- ``spurious_free_space`` [1]: share of free-space samples with |K_hat| > free_space_threshold
  (an estimator that should report nothing away from contact). None without free-space samples.
- ``episodes``: number of episodes; ``samples``: N.
"""

from __future__ import annotations

import math

import numpy as np

from stiffcli.analysis.summary import Episode, settling_time

__all__ = ["STEADY_STATE_FRACTION", "estimator_metrics"]

STEADY_STATE_FRACTION = 0.2  # the last 20 % of an episode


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
        band: relative half-width of the band for ``time_to_band_s`` (0.05: +-5 %), positive.
        free_space_threshold: |K_hat| [N/m] above which a free-space estimate is spurious, >= 0.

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
        "time_to_band_s": None,
        "steady_state_error": None,
        "rmse": None,
        "median_relative_error": None,
        "episode_medians": medians,
        "episode_spread": [_iqr(estimate[e.start : e.stop]) for e in episodes],
        "consistency_ratio": None,
        "spurious_free_space": None,
        "episodes": len(episodes),
        "samples": int(N),
    }
    if len(medians) >= 2 and all(m is not None and m > 0 for m in medians):
        positive = [m for m in medians if m is not None]
        out["consistency_ratio"] = _float(max(positive) / min(positive))
    free = ~in_contact
    if free.any():
        with np.errstate(invalid="ignore"):
            out["spurious_free_space"] = float(np.mean(np.abs(estimate[free]) > free_space_threshold))
    if truth is None:
        return out
    K = np.asarray(truth, dtype=float)
    out.update(_truth_metrics(np.asarray(t, dtype=float), estimate, K, episodes, band))
    judged = in_contact & (K > 0) & np.isfinite(estimate)
    if judged.any():
        err = estimate[judged] - K[judged]
        out["rmse"] = _float(float(np.sqrt(np.mean(err**2))))
        out["median_relative_error"] = _float(float(np.median(np.abs(err) / K[judged])))
    return out


def _inside(episodes: list[Episode], n: int) -> np.ndarray:
    """True for the samples inside an episode, shape (n,)."""
    inside = np.zeros(n, dtype=bool)
    for e in episodes:
        inside[e.start : e.stop] = True
    return inside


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


def _truth_metrics(
    t: np.ndarray, estimate: np.ndarray, K: np.ndarray, episodes: list[Episode], band: float
) -> dict[str, float | None]:
    """time_to_band_s and steady_state_error, which need the true stiffness K."""
    out: dict[str, float | None] = {}
    if episodes:
        first = episodes[0].start
        settled = settling_time(t, estimate, K, band, start=first)
        out["time_to_band_s"] = None if settled is None else float(settled - t[first])
    errors = []
    for e in episodes:
        n_tail = max(1, math.ceil(STEADY_STATE_FRACTION * (e.stop - e.start)))
        tail = slice(e.stop - n_tail, e.stop)
        K_tail, K_hat = float(np.median(K[tail])), _median(estimate[tail])
        if K_tail > 0 and K_hat is not None:
            errors.append(abs(K_hat - K_tail) / K_tail)
    out["steady_state_error"] = _float(float(np.mean(errors))) if errors else None
    return out
