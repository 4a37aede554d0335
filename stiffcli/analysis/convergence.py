"""Whether an estimate has converged, judged without the truth (a user's log has none).

An estimate is **converged** when, over the last ``JUDGED_S`` seconds of the log's last contact
episode (the whole episode if it is shorter):

1. it is a number at every sample (an estimator that cannot estimate says NaN);
2. it drifts little: the medians of the first and the second half of that stretch differ by at
   most ``MAX_DRIFT`` of the median of the whole (a trend, not the noise of single samples);
3. its own quality, where that is a standard error in N/m (coba-window, rls, rls-joint), is
   small: median(quality / |estimate|) <= ``MAX_RELATIVE_ERROR`` over the samples that have one;
4. it explains the force of that contact: its median is within ``MAX_DISAGREEMENT`` of the
   stiffness a memory-free least-squares fit of the contact's force gives,
   force = f_0 + K_fit * regressor, with the regressor the estimator's own view of the motion
   (the end-effector position for the position-based estimators, the model plant's displacement
   under the logged command for the model-based ones, as coba-window computes it). The fit is
   taken over the last ``JUDGED_S`` of the episode, then twice, four times... that, up to the
   whole episode, the first whose standard error is within ``FIT_PRECISION`` of K_fit; where none
   is (a contact that never moves), this point is not judged.

Point 4 is what catches a confident wrong number: COBA's memory of free space (history bias), or
an estimate resting on the edge of a bank of candidates, neither drifts nor looks uncertain.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from stiffcli.analysis.contact import Episode
from stiffcli.estimators.recursions import unit_displacement
from stiffcli.io.medians import median as median_of
from stiffcli.model.params import ModelParams
from stiffcli.model.plant import discretize

__all__ = [
    "FIT_PRECISION",
    "JUDGED_S",
    "MAX_DISAGREEMENT",
    "MAX_DRIFT",
    "MAX_RELATIVE_ERROR",
    "Convergence",
    "contact_fit",
    "judge_convergence",
    "model_displacement",
]

JUDGED_S = 0.5  # [s]: the last half second of the last contact
MAX_DRIFT = 0.05  # (max - min) / |median| over it
MAX_RELATIVE_ERROR = 0.05  # standard error / |estimate|
MAX_DISAGREEMENT = 0.05  # |median - K_fit| / K_fit
FIT_PRECISION = 0.01  # the fit's standard error / K_fit for it to count


@dataclass(frozen=True)
class Convergence:
    """The verdict on one estimate (module docstring for the rule).

    Attributes:
        converged: every point of the rule holds.
        reasons: why not, one short phrase each (empty when converged).
        judged_from_s, judged_to_s: the stretch judged [s] (None without contact).
        drift: |median of its second half - median of its first half| / |median| of the estimate.
        relative_error: median standard error / |estimate| over it (None without one in N/m).
        contact_fit: K_fit [N/m] of the last contact (None where the contact does not determine it).
        contact_fit_error: its standard error [N/m].
        disagreement: (median estimate - K_fit) / K_fit.
    """

    converged: bool
    reasons: tuple[str, ...]
    judged_from_s: float | None = None
    judged_to_s: float | None = None
    drift: float | None = None
    relative_error: float | None = None
    contact_fit: float | None = None
    contact_fit_error: float | None = None
    disagreement: float | None = None


def model_displacement(command: np.ndarray, model: ModelParams) -> np.ndarray:
    """The model plant's displacement [m] under the logged command with unit stiffness, from rest
    (the regressor of COBA's observers, eq. 4.9, and of coba-window's fit); shape (N,).

    The force block of Phi with K_s = 1 is [[1, a], [0, c]] (a = (1 - c)/K_D, c = e^(-K_D T_s)) on
    (X, V) with input column (g0, g1), driven by the command delayed by d + 1 samples
    (``stiffcli.estimators.recursions.unit_displacement``: a doubling scan and a cumulative sum).
    """
    d = model.delay
    Phi = discretize(1.0, K_D=model.kd, T_s=model.ts, d=d).Phi
    a, c = float(Phi[0, 1]), float(Phi[1, 1])
    g0, g1 = float(Phi[0, 2]), float(Phi[1, 2])
    return unit_displacement(np.asarray(command, dtype=float), head=d + 1, a=a, c=c, g0=g0, g1=g1)


_CHUNK = 1 << 16  # samples per pass of the centred sums: bounded temporaries on long contacts


def _slope(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of y on x with an intercept, and its standard error (NaN, inf if none),
    from the centred sums C_xx, C_xy, C_yy taken a chunk at a time."""
    n = x.size
    if n < 3:
        return math.nan, math.inf
    mx, my = float(x.mean()), float(y.mean())
    C_xx = C_xy = C_yy = 0.0
    for lo in range(0, n, _CHUNK):
        xc, yc = x[lo : lo + _CHUNK] - mx, y[lo : lo + _CHUNK] - my
        C_xx += float(xc @ xc)
        C_xy += float(xc @ yc)
        C_yy += float(yc @ yc)
    if not C_xx > 0.0:
        return math.nan, math.inf
    K = C_xy / C_xx
    rss = max(C_yy - K * C_xy, 0.0)
    return K, math.sqrt(rss / ((n - 2) * C_xx))


def contact_fit(
    t: np.ndarray, force: np.ndarray, regressor: np.ndarray, episode: Episode
) -> tuple[float, float] | None:
    """(K_fit, its standard error) [N/m] of force = f_0 + K_fit regressor over the shortest tail of
    ``episode`` (``JUDGED_S``, doubled up to the whole episode) that determines K_fit to within
    ``FIT_PRECISION``; None where no tail does."""
    lo, hi = episode.start, episode.stop
    span = JUDGED_S
    while True:
        first = max(lo, int(np.searchsorted(t[lo:hi], t[hi - 1] - span)) + lo)
        x, y = regressor[first:hi], force[first:hi]
        if np.isfinite(x).all() and np.isfinite(y).all():
            K, se = _slope(x, y)
            if math.isfinite(K) and K != 0.0 and se <= FIT_PRECISION * abs(K):
                return K, se
        if first == lo:
            return None
        span *= 2.0


def judge_convergence(
    t: np.ndarray,
    estimate: np.ndarray,
    episodes: Sequence[Episode],
    *,
    force: np.ndarray | None = None,
    regressor: np.ndarray | None = None,
    standard_error: np.ndarray | None = None,
) -> Convergence:
    """Whether ``estimate`` (shape (N,), [N/m]) has converged by the module's rule.

    ``force`` and ``regressor`` (shape (N,)) give the contact's own fit (point 4; not judged
    without them); ``standard_error`` [N/m] is the estimator's quality where it is one (point 3).
    """
    if not episodes:
        return Convergence(False, ("no contact to judge it on",))
    last = episodes[-1]
    first = max(last.start, int(np.searchsorted(t[last.start : last.stop], t[last.stop - 1] - JUDGED_S)) + last.start)
    judged = slice(first, last.stop)
    window = (float(t[first]), float(t[last.stop - 1]))
    values = estimate[judged]
    if not np.isfinite(values).all():
        share = float(np.mean(~np.isfinite(values)))
        return Convergence(False, (f"no estimate over {share:.0%} of the last {JUDGED_S:g} s of contact",), *window)
    median = median_of(values)
    reasons = []
    half = values.shape[0] // 2
    trend = median_of(values[half:]) - median_of(values[:half]) if half else 0.0
    drift = abs(trend / median) if median != 0.0 else math.inf
    if not drift <= MAX_DRIFT:
        reasons.append(f"drifts by {drift:.1%} over the last {JUDGED_S:g} s of contact")
    relative = None
    if standard_error is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = standard_error[judged] / np.abs(values)
        ratio = ratio[~np.isnan(ratio)]
        relative = median_of(ratio) if ratio.size else math.nan
        if not relative <= MAX_RELATIVE_ERROR:
            reasons.append(
                f"its standard error is {relative:.1%} of it" if math.isfinite(relative) else "no standard error"
            )
    fit = contact_fit(t, force, regressor, last) if force is not None and regressor is not None else None
    disagreement = None if fit is None else (median - fit[0]) / fit[0]
    if fit is not None and disagreement is not None and not abs(disagreement) <= MAX_DISAGREEMENT:
        reasons.append(
            f"median {median:.1f} N/m over the last {JUDGED_S:g} s of contact, {abs(disagreement):.1%} "
            f"{'above' if disagreement > 0 else 'below'} the {fit[0]:.1f} N/m that the contact's own force fits"
        )
    return Convergence(
        not reasons,
        tuple(reasons),
        *window,
        drift=_finite(drift),
        relative_error=_finite(relative),
        contact_fit=None if fit is None else fit[0],
        contact_fit_error=None if fit is None else fit[1],
        disagreement=disagreement,
    )


def _finite(x: float | None) -> float | None:
    return x if x is not None and math.isfinite(x) else None
