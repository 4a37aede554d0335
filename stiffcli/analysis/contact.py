"""Contact episodes from the measured force, with hysteresis around a free-space level taken from
the log itself (for reporting only: no estimator uses them).

The free-space level is not the start of the log, which may begin pressed: the force is cut into
stretches of about 50 ms, the quiet ones (spread at most twice the sensor's noise floor, the 10th
percentile of the stretches' spreads) and the first 50 ms are the candidates, and the level is the
median of the candidates' medians that are within ``tolerance`` of the lowest in magnitude. A
constant sensor bias is thus free space, a held press is not (its force is larger), and a press
that starts the log is contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stiffcli.io.medians import median, percentile, row_medians

__all__ = ["CONTACT_ENTER", "CONTACT_EXIT", "MIN_EPISODE", "Contact", "Episode", "detect_contact", "free_space_force"]

CONTACT_ENTER = 0.5  # |force - free-space level| [N] above which a contact episode starts
CONTACT_EXIT = 0.25  # ... below which it ends
MIN_EPISODE = 0.05  # [s]; shorter episodes are ignored
STRETCH = 0.05  # [s], the stretches the free-space level is looked for in
MIN_STRETCH_SAMPLES = 8


@dataclass(frozen=True)
class Episode:
    """Samples start..stop-1 of a contact episode."""

    start: int
    stop: int


@dataclass(frozen=True)
class Contact:
    """The contact episodes of a log and the rule that found them.

    Attributes:
        episodes: in time order.
        free_space_force: the force level [N] taken as no contact.
        enter, exit: |force - free_space_force| [N] above which an episode starts, below which it ends.
        min_duration: shorter episodes [s] are dropped.
    """

    episodes: list[Episode]
    free_space_force: float
    enter: float
    exit: float
    min_duration: float

    @property
    def rule(self) -> str:
        """The rule in words, as summary.json states it."""
        return (
            f"contact from |force - {self.free_space_force:.3g} N| above {self.enter:g} N until it falls below "
            f"{self.exit:g} N, episodes of {self.min_duration:g} s or more; {self.free_space_force:.3g} N is "
            "the free-space force, the median of the quietest low-force stretches of the log"
        )

    @property
    def legend(self) -> str:
        """The rule in a few words, for a picture."""
        return f"|force - {self.free_space_force:.2g} N| above {self.enter:g} N, until below {self.exit:g} N"


_ROWS = 1 << 11  # stretches per block of free_space_force
_SLICE = 1 << 16  # samples per slice of the distance from the free-space level


def free_space_force(t: np.ndarray, force: np.ndarray, *, tolerance: float, period: float | None = None) -> float:
    """The free-space force level [N] of a log (see the module's docstring); 0 for an empty one.
    ``period``: the median of ``np.diff(t)`` [s] where the caller has it already."""
    n = force.shape[0]
    if n == 0:
        return 0.0
    if period is None:
        period = median(np.diff(t), vectorised=True) if n > 1 else 0.0
    width = max(MIN_STRETCH_SAMPLES, int(round(STRETCH / period)) if period > 0 else 1)
    width = min(width, n)
    stretches = force[: n - n % width].reshape(-1, width)
    # a block of stretches at a time: their temporaries stay in cache (each row's numbers alone)
    blocks = [stretches[lo : lo + _ROWS] for lo in range(0, stretches.shape[0], _ROWS)]
    spread = np.concatenate([b.std(axis=1) for b in blocks])
    level = np.concatenate([row_medians(b) for b in blocks])
    floor = percentile(spread, 10)
    # the first 50 ms are a candidate too: a noise-free log may leave free space within a stretch
    head = median(force[t <= t[0] + STRETCH])
    candidates = np.append(level[spread <= 2.0 * floor + 1e-12], head)
    low = np.abs(candidates)
    return median(candidates[low <= low.min() + tolerance])


def detect_contact(
    t: np.ndarray,
    force: np.ndarray,
    *,
    enter: float = CONTACT_ENTER,
    exit: float = CONTACT_EXIT,
    min_duration: float = MIN_EPISODE,
    period: float | None = None,
) -> Contact:
    """Contact episodes with hysteresis: an episode starts where |force - free-space level| rises
    above ``enter`` [N] and ends at the first sample below ``exit`` [N]; episodes shorter than
    ``min_duration`` [s] are dropped. ``period``: the median period of ``t`` [s], if known."""
    f0 = free_space_force(t, force, tolerance=exit / 2, period=period)
    above, below = _past_thresholds(force, f0, enter, exit)
    return Contact(_episodes(t, above, below, min_duration), f0, enter, exit, min_duration)


def _past_thresholds(force: np.ndarray, f0: float, enter: float, exit: float) -> tuple[np.ndarray, np.ndarray]:
    """Where |force - f0| is above ``enter`` and below ``exit``, a slice at a time (no full-length
    |force - f0|)."""
    n = force.shape[0]
    above, below = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    for lo in range(0, n, _SLICE):
        distance = np.subtract(force[lo : lo + _SLICE], f0)
        np.abs(distance, out=distance)
        np.greater(distance, enter, out=above[lo : lo + _SLICE])
        np.less(distance, exit, out=below[lo : lo + _SLICE])
    return above, below


def _hysteresis(t: np.ndarray, f: np.ndarray, enter: float, exit: float, min_duration: float) -> list[Episode]:
    """The episodes of ``f`` = |force - free-space level| by the hysteresis rule."""
    return _episodes(t, f > enter, f < exit, min_duration)


def _episodes(t: np.ndarray, above: np.ndarray, below: np.ndarray, min_duration: float) -> list[Episode]:
    """The episodes from where the distance is above enter and below exit (``below`` is changed)."""
    n = above.shape[0]
    below &= ~above  # with exit above enter, a sample past both thresholds counts as above
    # the state is the last threshold crossed: found from the runs of samples past each, not sample by sample
    up, up_end = _runs(above)
    if up.size == 0:
        return []
    down, down_end = _runs(below)
    # a run above enter starts an episode unless nothing but samples between the thresholds lie
    # between it and the run before it (the first run above always starts one)
    after = np.searchsorted(down_end, up_end[:-1], side="right")  # the first run below ending past it
    crossed = np.append(down, n)[after] < up[1:]
    starts = up[np.concatenate([[True], crossed])]
    # ... and it ends at the first sample below exit after its start
    stops = np.append(down, n)[np.searchsorted(down, starts, side="right")]
    episodes = [Episode(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]
    return [e for e in episodes if t[e.stop - 1] - t[e.start] >= min_duration]


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The first sample of every run of True in ``mask`` and the sample after its last."""
    edges = np.diff(mask.view(np.int8), prepend=np.int8(0), append=np.int8(0))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
