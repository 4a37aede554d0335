"""COBA with finite memory: the force observers fitted over a sliding window (``coba-window``).

The faithful COBA (``coba``, thesis sec. 4.3) runs two force observers (FOBs) from the start of
the log and takes, at each sample, the stiffness at which their a-posteriori force errors cross
zero. With the thesis's small gain on the force state, each FOB error is a sum over the whole
past, so after free space or an earlier stiffness the estimate is a weighted mix of the old and
the new phase (the history bias; docs/theory.md, sec. 7).

This variant keeps COBA's observers and drops their memory. A FOB with candidate K_sc and no
correction gain predicts the force y_k = y_ref + K_sc X_k, where X_k is its response to the
logged command with K_sc = 1 (eq. 4.9: the third column of Phi is the only one that depends on
K_sc, so the force state is affine in it): X is the displacement [m] the model plant, started at
rest at the first sample, makes under the command. The two FOBs' errors y_k - y_ref - K_sc X_k
lie on a line in K_sc for every sample, exactly as in eq. 4.11. Instead of reading the zero of
that line at one sample with a y_ref fixed at the start of the log, ``coba-window`` re-synchronises
the observers to the measured force over each window (y_ref free) and takes the candidate
stiffness whose observer fits the last W samples best in least squares:

    K_k = C_xy / C_xx,   C_xx = sum (X_j - mean X)^2,   C_xy = sum (X_j - mean X)(y_j - mean y)

over j = k-W+1 .. k. Its standard error follows from the residual of the fit,
se_k = sqrt(RSS_k / ((n - 2) C_xx)); an estimate is accepted when se_k <= rel_error |K_k| +
abs_error and the previous one is held otherwise (the analogue of COBA's gate, eq. 4.15, but in
N/m and scaled by the noise the window actually shows).

Memory ends W samples back: after a change of stiffness the estimate is exact again once the
window lies wholly after the change, and windows that straddle the change fit badly and are not
accepted. In ideal conditions (no noise, the model plant, the log starting at rest) the fit is
exact as soon as the force moves: with flat samples before the step and one moving sample in the
window, y_j - y_0 = K_s X_j holds for every j in it, so the residual is zero and K_k = K_s at the
first moving sample, COBA's one-sample exactness (sec. 6.5.1).

The vectorised path computes every window's centred sums from cumulative sums over blocks of W
samples, each block referred to its own first sample, so that positions far from the start of
the log do not cost precision.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from stiffcli.errors import ConfigError, check_range
from stiffcli.estimators.base import MAX_MAGNITUDE, EstimatorTrace, check_magnitudes, require_signals
from stiffcli.estimators.recursions import hold_last, linear_recursion
from stiffcli.model.params import MAX_STIFFNESS, ModelParams
from stiffcli.model.plant import discretize

__all__ = ["CobaWindowParams", "CobaWindow"]


@dataclass(frozen=True)
class CobaWindowParams:
    """Parameters of the finite-memory COBA.

    Attributes:
        window: length of the fitting window [s]; rounded to whole samples, at least 3.
        rel_error: accept an estimate when its standard error is at most this fraction of it...
        abs_error: ...plus this many N/m. With 0 (the default) an estimate near 0 N/m, e.g. in
            free space, is never accepted and the previous value is held.
        initial_estimate: value held until the first accepted estimate [N/m]; None means the
            model's nominal stiffness, as for ``coba``.
    """

    TABLE: ClassVar[str] = "coba-window"  # the config table of these parameters

    window: float = 0.1
    rel_error: float = 0.01
    abs_error: float = 0.0
    initial_estimate: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.window) and self.window > 0):
            raise ConfigError(f"[coba-window] window must be a positive duration in seconds, got {self.window!r}")
        if not (math.isfinite(self.rel_error) and self.rel_error >= 0):
            raise ConfigError(f"[coba-window] rel_error must be a non-negative fraction, got {self.rel_error!r}")
        if not (math.isfinite(self.abs_error) and self.abs_error >= 0):
            raise ConfigError(f"[coba-window] abs_error must be a non-negative stiffness, got {self.abs_error!r}")
        if self.rel_error == 0 and self.abs_error == 0:
            raise ConfigError("[coba-window] rel_error and abs_error are both 0: no noisy estimate would be accepted")
        if self.initial_estimate is not None and not (
            math.isfinite(self.initial_estimate) and self.initial_estimate >= 0
        ):
            raise ConfigError(
                f"[coba-window] initial_estimate must be a non-negative stiffness, got {self.initial_estimate!r}"
            )
        check_range("[coba-window] window", self.window, 0.0, MAX_WINDOW, "s", open_low=True)
        check_range("[coba-window] rel_error", self.rel_error, 0.0, 1e6)
        check_range("[coba-window] abs_error", self.abs_error, 0.0, MAX_STIFFNESS, "N/m")
        if self.initial_estimate is not None:
            check_range("[coba-window] initial_estimate", self.initial_estimate, 0.0, MAX_STIFFNESS, "N/m")


# The smallest spread of the displacement over a window, relative to the displacement itself, that
# a fit may use: below it the spread is made of rounding errors of X (relative 1e-16) and the slope
# of noise; at 1e-6 the slope keeps ~10 significant digits.
_RESOLUTION = 1e-6


MAX_WINDOW = 3600.0  # [s]: an hour of memory...
MAX_WINDOW_SAMPLES = 10_000_000  # ...and at most 1e7 samples (two 80 MB buffers)


def window_samples(window: float, T_s: float) -> int:
    """The window length in samples: ``window`` [s] over the sample time, at least 3.

    Raises:
        ConfigError: beyond MAX_WINDOW_SAMPLES.
    """
    samples = window / T_s
    if not samples <= MAX_WINDOW_SAMPLES:
        raise ConfigError(
            f"[coba-window] window = {window!r} s is {samples:.3g} samples at ts = {T_s:g} s, more than the "
            f"{MAX_WINDOW_SAMPLES:.0e} allowed; use a shorter window"
        )
    return max(3, int(round(samples)))


class CobaWindow:
    """Finite-memory COBA over one task axis; needs ``force`` [N] and ``command``."""

    name = "coba-window"
    required_signals: tuple[str, ...] = ("force", "command")

    def __init__(self, params: CobaWindowParams, model: ModelParams) -> None:
        self.params = params
        self.model = model
        self.W = window_samples(params.window, model.ts)
        unit = discretize(1.0, K_D=model.kd, T_s=model.ts, d=model.delay).Phi
        self._A = unit[:2, :2].copy()  # force block of Phi with K_sc = 1: [[1, a], [0, c]]
        self._g = unit[:2, 2].copy()  # its column on the delayed command
        self._initial_estimate = (
            model.nominal_stiffness if params.initial_estimate is None else float(params.initial_estimate)
        )
        self.reset()

    def reset(self) -> None:
        self._state = np.zeros(2)  # unit-stiffness FOB: displacement X [m] and its rate
        self._commands = [0.0] * (self.model.delay + 1)  # u_{k-1-d} .. u_{k-1}
        self._X = np.zeros(self.W)
        self._y = np.zeros(self.W)
        self._k = 0
        self._estimate = self._initial_estimate
        self.std_error = math.inf
        self.quality = math.inf  # the standard error of the estimate returned (inf before the first)

    def step(self, sample: Mapping[str, float]) -> float:
        """Take one sample (``force`` y_k [N], ``command`` u_k) and return the estimate [N/m];
        the standard error of the window's fit [N/m] is left in ``self.std_error``, that of the
        estimate returned (accepted now or held) in ``self.quality``."""
        y = float(sample["force"])
        if any(abs(float(sample[name])) > MAX_MAGNITUDE for name in self.required_signals):
            check_magnitudes(sample, self.required_signals, self.name)
        if self._k > 0:
            v = self._commands[0]  # the delayed command acting between k-1 and k
            self._state = self._A @ self._state + self._g * v  # eq. 4.2 with K_sc = 1, K_c = 0
        self._commands = self._commands[1:] + [float(sample["command"])]
        i = self._k % self.W
        self._X[i] = self._state[0]
        self._y[i] = y
        self._k += 1
        n = min(self._k, self.W)
        X, Y = self._X[:n], self._y[:n]
        xc = X - X.mean()
        yc = Y - Y.mean()
        C_xx = float(xc @ xc)
        C_xy = float(xc @ yc)
        C_yy = float(yc @ yc)
        K, se = _fit(n, C_xx, C_xy, C_yy, float(self._state[0]))
        self.std_error = se
        if _accepted(K, se, self.params):
            self._estimate = K
            self.quality = se
        return self._estimate

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals (arrays of shape (N,)); equals a loop over ``step``.

        The trace's extras are ``quality``, the standard error [N/m] of the estimate in each row
        (of the accepted fit it holds; inf before the first), ``std_error`` [N/m], that of each
        window's own fit (inf where the window has no fit), and ``excitation``, the RMS deviation
        of the model displacement over the window [m].
        """
        require_signals(signals, self.required_signals, self.name)
        check_magnitudes(signals, self.required_signals, self.name)
        y = np.asarray(signals["force"], dtype=float)
        N = y.shape[0]
        u = np.asarray(signals["command"], dtype=float)
        for name in self.required_signals:
            if np.shape(signals[name]) != (N,):
                raise ValueError(f"signal {name!r} has shape {np.shape(signals[name])}, force has ({N},)")
        d = self.model.delay
        v = np.zeros(N)
        if N > d + 1:
            v[d + 1 :] = u[: N - d - 1]
        X = linear_recursion(self._A, v, self._g, np.zeros(2))
        n, C_xx, C_xy, C_yy = _window_moments(X, y, self.W)
        with np.errstate(divide="ignore", invalid="ignore"):
            K = C_xy / C_xx
            rss = np.maximum(C_yy - K * C_xy, 0.0)
            se = np.sqrt(rss / ((n - 2) * C_xx))
        fitted = (n >= 3) & (C_xx > n * (_RESOLUTION * X) ** 2) & np.isfinite(K) & np.isfinite(se)
        se = np.where(fitted, se, np.inf)
        accept = fitted & (se <= self.params.rel_error * np.abs(K) + self.params.abs_error)
        estimate = hold_last(np.where(accept, K, np.nan), accept, self._initial_estimate)
        quality = hold_last(se, accept, math.inf)
        with np.errstate(invalid="ignore"):
            excitation = np.sqrt(np.maximum(C_xx, 0.0) / n)
        extra = {"quality": quality, "std_error": se, "excitation": excitation}
        return EstimatorTrace(name=self.name, estimate=estimate, extra=extra, quality_unit="N/m")


def _fit(n: int, C_xx: float, C_xy: float, C_yy: float, X_k: float) -> tuple[float, float]:
    """Least-squares slope and its standard error from a window's centred moments."""
    if n < 3 or not C_xx > n * (_RESOLUTION * X_k) ** 2:
        return math.nan, math.inf
    K = C_xy / C_xx
    rss = max(C_yy - K * C_xy, 0.0)
    se = math.sqrt(rss / ((n - 2) * C_xx))
    if not (math.isfinite(K) and math.isfinite(se)):
        return math.nan, math.inf
    return K, se


def _accepted(K: float, se: float, params: CobaWindowParams) -> bool:
    return math.isfinite(K) and se <= params.rel_error * abs(K) + params.abs_error


def _window_moments(X: np.ndarray, y: np.ndarray, W: int) -> tuple[np.ndarray, ...]:
    """Sample count and centred second moments of (X, y) over the windows ending at each k.

    Returns n_k = min(k + 1, W) and C_xx, C_xy, C_yy over j = max(0, k-W+1) .. k, each of shape
    (N,). The log is cut into blocks of W samples; the windows ending in block b lie in blocks
    b-1 and b, whose samples are referred to the first sample of block b-1 before cumulative
    sums are taken, so the sums see displacements over 2W samples, not over the whole log.
    """
    N = X.shape[0]
    n = np.minimum(np.arange(1, N + 1), W).astype(float)
    if N == 0:
        return n, np.zeros(0), np.zeros(0), np.zeros(0)
    nb = -(-N // W)
    out = [np.empty(nb * W) for _ in range(3)]
    # Segments of 2W samples: block b-1 then block b (block -1 is padding equal to the reference).
    for lo in range(0, nb, 4096):  # a bounded number of blocks at a time keeps memory O(W * 4096)
        hi = min(nb, lo + 4096)
        seg_x = _segments(X, W, lo, hi)
        seg_y = _segments(y, W, lo, hi)
        seg_x -= seg_x[:, :1]
        seg_y -= seg_y[:, :1]
        cols = [seg_x, seg_y, seg_x * seg_x, seg_x * seg_y, seg_y * seg_y]
        sums = []
        for c in cols:
            cs = np.cumsum(c, axis=1)
            # window ending at segment position W + i (i = 0..W-1) covers positions i+1 .. W+i
            sums.append(cs[:, W:] - cs[:, :W])
        Sx, Sy, Sxx, Sxy, Syy = sums
        m = n[lo * W : min(hi * W, N)]
        m = np.concatenate([m, np.full((hi - lo) * W - m.shape[0], float(W))]).reshape(hi - lo, W)
        out[0][lo * W : hi * W] = (Sxx - Sx * Sx / m).ravel()
        out[1][lo * W : hi * W] = (Sxy - Sx * Sy / m).ravel()
        out[2][lo * W : hi * W] = (Syy - Sy * Sy / m).ravel()
    C_xx, C_xy, C_yy = (o[:N] for o in out)
    return n, np.maximum(C_xx, 0.0), C_xy, np.maximum(C_yy, 0.0)


def _segments(x: np.ndarray, W: int, lo: int, hi: int) -> np.ndarray:
    """Rows b = lo..hi-1 of [block b-1, block b] of ``x`` (shape (hi-lo, 2W)), padded at both ends
    with the nearest sample so padding adds nothing once rows are referred to their first sample."""
    N = x.shape[0]
    start = lo * W - W
    stop = hi * W
    idx = np.clip(np.arange(start, stop), 0, N - 1)
    flat = x[idx]
    if start < 0:
        flat[:-start] = x[0]
    rows = np.lib.stride_tricks.sliding_window_view(flat, 2 * W)[::W]
    return rows.copy()
