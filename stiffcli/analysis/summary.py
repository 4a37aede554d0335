"""Numbers behind a report: contact episodes and per-estimator summaries."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stiffcli.analysis.contact import CONTACT_ENTER, CONTACT_EXIT, MIN_EPISODE, Episode, detect_contact
from stiffcli.analysis.convergence import Convergence
from stiffcli.analysis.percent import pct
from stiffcli.io.medians import median

__all__ = [
    "Episode",
    "EpisodeMedian",
    "EstimateSummary",
    "TruthScore",
    "contact_episodes",
    "settling_time",
    "summarize_estimate",
    "time_to_band_from_contact",
]

SETTLING_BAND = 0.05  # +-5 %


def contact_episodes(
    t: np.ndarray,
    force: np.ndarray,
    *,
    enter: float = CONTACT_ENTER,
    exit: float = CONTACT_EXIT,
    min_duration: float = MIN_EPISODE,
) -> list[Episode]:
    """Contact episodes from the measured force with hysteresis (for reporting only), around the
    log's own free-space level (``stiffcli.analysis.contact.detect_contact``, which also gives
    the rule)."""
    return detect_contact(t, force, enter=enter, exit=exit, min_duration=min_duration).episodes


def settling_time(
    t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, band: float = SETTLING_BAND, *, start: int = 0
) -> float | None:
    """First time [s] from which the estimate stays within +-band of the truth; None if never.

    Samples before index ``start`` and samples where the truth is not positive (free space) are
    not judged.
    """
    error = np.subtract(estimate, truth)
    return _settling_time(t, _outside_band(np.abs(error, out=error), truth, band), truth > 0, start)


_SLICE = 1 << 16  # samples per slice of band * truth: no full-length temporary


def _outside_band(error: np.ndarray, truth: np.ndarray, band: float) -> np.ndarray:
    """Where ``error`` = |estimate - truth| is not within band * truth (a NaN is outside)."""
    inside = np.empty(error.shape[0], dtype=bool)
    with np.errstate(invalid="ignore"):
        for lo in range(0, error.shape[0], _SLICE):
            np.less_equal(error[lo : lo + _SLICE], band * truth[lo : lo + _SLICE], out=inside[lo : lo + _SLICE])
    return np.logical_not(inside, out=inside)


def _settling_time(t: np.ndarray, outside: np.ndarray, positive: np.ndarray, start: int) -> float | None:
    """``settling_time`` from where the estimate is outside the band (changed) and the truth is
    positive."""
    judged = positive.copy()
    judged[:start] = False
    if not judged.any():
        return None
    outside &= judged
    if not outside.any():
        return float(t[np.argmax(judged)])
    last_bad = outside.shape[0] - 1 - int(np.argmax(outside[::-1]))
    after = judged[last_bad + 1 :]
    return float(t[last_bad + 1 + int(np.argmax(after))]) if after.any() else None


def time_to_band_from_contact(
    t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, episodes: list[Episode], band: float = SETTLING_BAND
) -> float | None:
    """Time [s] from the start of the first contact episode until the estimate enters +-band of the
    truth for good (``settling_time`` judged from that start); None without episodes or if never.

    The one definition behind ``estimate``'s summary and ``compare``'s metrics: its zero is the
    contact onset, not the start of the log, so that logs with different approaches compare.
    """
    if not episodes:
        return None
    first = episodes[0].start
    settled = settling_time(t, estimate, truth, band, start=first)
    return None if settled is None else float(settled - t[first])


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class EpisodeMedian:
    """One contact episode of a log: its first and last sample times [s] and the median estimate
    over it [N/m] (None without a finite one)."""

    start_s: float
    end_s: float
    median: float | None


@dataclass(frozen=True)
class TruthScore:
    """How an estimate compares with the log's true stiffness.

    Attributes:
        time_to_band_from_contact_s: time [s] from the start of the first contact episode until
            the estimate stays within +-5 % of the truth (``time_to_band_from_contact``); None if
            never or without contact.
        median_relative_error_in_contact_pct: median 100 |K_hat - K| / K [%] over contact samples
            with K > 0; None where it is not finite.
        judged: whether the log has contact samples with a positive truth at all (if not, the
            median error is not defined and not reported).
    """

    time_to_band_from_contact_s: float | None
    median_relative_error_in_contact_pct: float | None
    judged: bool


@dataclass(frozen=True)
class EstimateSummary:
    """What one estimator gave on one log.

    Attributes:
        final: the last estimate [N/m] (None if not finite).
        median_in_contact: the median over every contact episode [N/m] (None without one).
        episodes: per contact episode, its median.
        truth: the comparison with the truth, where the log has it; None otherwise.
        convergence: whether the estimate has converged, judged without the truth
            (``stiffcli.analysis.convergence``); None where it was not judged.
    """

    final: float | None
    median_in_contact: float | None
    episodes: tuple[EpisodeMedian, ...]
    truth: TruthScore | None = None
    convergence: Convergence | None = None


def summarize_estimate(
    t: np.ndarray, estimate: np.ndarray, episodes: list[Episode], truth: np.ndarray | None
) -> EstimateSummary:
    """Final value, median in contact, per-episode medians and, with the truth, settling time."""
    median_in_contact = None
    if episodes:
        in_contact = np.concatenate([estimate[e.start : e.stop] for e in episodes])
        median_in_contact = _finite_or_none(median(in_contact, overwrite_input=True))
    medians = tuple(
        EpisodeMedian(
            start_s=float(t[e.start]),
            end_s=float(t[e.stop - 1]),
            median=_finite_or_none(median(estimate[e.start : e.stop])),
        )
        for e in episodes
    )
    score = None if truth is None else _truth_score(t, estimate, episodes, truth)
    return EstimateSummary(_finite_or_none(float(estimate[-1])), median_in_contact, medians, score)


def _truth_score(t: np.ndarray, estimate: np.ndarray, episodes: list[Episode], truth: np.ndarray) -> TruthScore:
    # |K_hat - K| once, for the band (time_to_band_from_contact) and the relative error
    error = np.subtract(estimate, truth)
    np.abs(error, out=error)
    positive = truth > 0
    # judged from the first contact on: before it an estimator can only hold its initial value
    within = None
    if episodes:
        first = episodes[0].start
        settled = _settling_time(t, _outside_band(error, truth, SETTLING_BAND), positive, first)
        within = None if settled is None else float(settled - t[first])
    # judged where the robot pushes; elsewhere an estimator can only hold a value
    judged = np.zeros(truth.shape[0], dtype=bool)
    for e in episodes:
        judged[e.start : e.stop] = True
    judged &= positive
    score = None
    if judged.any():
        with np.errstate(divide="ignore", invalid="ignore"):  # where K <= 0: not judged
            np.divide(error, truth, out=error)
        score = pct(median(error[judged], overwrite_input=True))
    return TruthScore(within, score, judged=bool(judged.any()))
