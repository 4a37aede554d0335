"""Position-based baselines: recursive least squares on Hooke's law (thesis sec. 1.2 and 7.3.4).

Both fit the contact model F = K_s (X - X_0) (eq. 1.2) to the measured force F_k [N] and the
end-effector position X_k [m], so they need the object's position relative to the robot: that is
the dependence COBA avoids. The sign of F is free: K_s is positive for a spring pushed in either
direction, because F and X - X_0 change sign together.

- :class:`Rls` ("rls") is the estimator of sec. 7.3.4: a force threshold epsilon detects contact
  transitions, X_0 is the position at the detected onset, and the past is forgotten at every
  transition. A late detection (epsilon > 0, or a sensor bias) gives a wrong X_0 that biases the
  whole episode: F = K_s x + F_s with x = X - X_0_hat and F_s = K_s (X_0_hat - X_0), so the fit
  is K_s + F_s sum(w x) / sum(w x^2) instead of K_s.
- :class:`RlsJoint` ("rls-joint") fits F = a X + b, so K_s = a and X_0 = -b/a, without contact
  detection: a constant sensor bias goes into b and does not bias K_s.

Both ``run`` paths evaluate the closed forms of the recursions: exponentially weighted sums,
computed with ``scipy.signal.lfilter``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from stiffcli.errors import ConfigError
from stiffcli.estimators.base import EstimatorTrace, require_signals

__all__ = ["RlsParams", "Rls", "RlsJoint"]


@dataclass(frozen=True)
class RlsParams:
    """Parameters of the position-based baselines, the ``[rls]`` table (shared by rls-joint).

    Attributes:
        threshold: force threshold epsilon [N]: a sample is in contact when |F_k| > epsilon. The
            default, 0.5 N, is 12 standard deviations of the thesis's sensor noise (0.04 N), so
            noise alone does not trigger contacts; the thesis's Fig. 7.10 also shows 0 N.
        forgetting: forgetting factor lambda, in (0, 1]; the memory is about 1/(1 - lambda)
            samples (200 samples, 0.24 s at T_s = 1.2 ms, for the default 0.995); 1 never forgets.
        initial_covariance: P_0 [1/m^2], positive and finite. The prior 1/P_0 [m^2] acts like one
            pseudo-sample at a displacement of sqrt(1/P_0) with zero force, pulling the estimate
            towards 0: the default 1e12 is a 1 um displacement, negligible against millimetre
            contact displacements while it keeps the first, tiny regressors from dominating.
    """

    threshold: float = 0.5
    forgetting: float = 0.995
    initial_covariance: float = 1e12

    def __post_init__(self) -> None:
        if not (math.isfinite(self.threshold) and self.threshold >= 0):
            raise ConfigError(f"[rls] threshold must be a non-negative force [N], got {self.threshold!r}")
        if not (math.isfinite(self.forgetting) and 0 < self.forgetting <= 1):
            raise ConfigError(f"[rls] forgetting must be in (0, 1], got {self.forgetting!r}")
        if not (math.isfinite(self.initial_covariance) and self.initial_covariance > 0):
            raise ConfigError(
                f"[rls] initial_covariance must be a positive finite number [1/m^2], got {self.initial_covariance!r}"
            )
        object.__setattr__(self, "threshold", float(self.threshold))
        object.__setattr__(self, "forgetting", float(self.forgetting))
        object.__setattr__(self, "initial_covariance", float(self.initial_covariance))


def _signals(signals: Mapping[str, np.ndarray], names: tuple[str, ...], who: str) -> tuple[np.ndarray, ...]:
    require_signals(signals, names, who)
    arrays = tuple(np.asarray(signals[name], dtype=float) for name in names)
    shape = arrays[0].shape
    for name, values in zip(names, arrays, strict=True):
        if values.ndim != 1 or values.shape != shape:
            raise ValueError(
                f"signal {name!r} has shape {values.shape}; signals must share one shape (N,), {names[0]!r} has {shape}"
            )
    return arrays


class Rls:
    """Scalar RLS on F = K_s (X - X_0) with contact detection and resets (thesis sec. 7.3.4).

    Needs ``force`` F_k [N] and ``position`` X_k [m]. Sample k is in contact when |F_k| > epsilon.
    A contact episode starts at the first contact sample s after a free-space sample (or at k = 0)
    and ends at the next free-space sample. At the onset everything learnt is reset::

        X0_hat = X_s,   K_{s-1} = 0,   P_{s-1} = P_0

    and for every contact sample k = s, s+1, ... (lambda: forgetting factor)::

        x_k = X_k - X0_hat                                   regressor [m]
        g_k = P_{k-1} x_k / (lambda + x_k^2 P_{k-1})         gain [1/m]
        K_k = K_{k-1} + g_k (F_k - x_k K_{k-1})               estimate [N/m]
        P_k = (1 - g_k x_k) P_{k-1} / lambda                  covariance [1/m^2]

    (x_k = 0, as at the onset, carries no information: K is kept and P_k = P_{k-1}/lambda.) In
    free space K_k = 0 N/m. By induction 1/P_k = lambda/P_{k-1} + x_k^2 and
    K_k/P_k = lambda K_{k-1}/P_{k-1} + x_k F_k, so with n = k - s + 1::

        S_xx,k = lambda^n / P_0 + sum_{i=s..k} lambda^(k-i) x_i^2        (= 1/P_k)
        S_xF,k = sum_{i=s..k} lambda^(k-i) x_i F_i                       (= K_k/P_k)
        K_k = S_xF,k / S_xx,k

    the weighted least-squares fit with a ridge prior 1/P_0 towards 0. ``run`` evaluates these
    sums. After ``step``, ``contact`` (bool) and ``x0`` (X0_hat [m], NaN in free space) describe
    the last sample.
    """

    name = "rls"
    required_signals: tuple[str, ...] = ("force", "position")

    def __init__(self, params: RlsParams | None = None) -> None:
        self.params = params if params is not None else RlsParams()
        self.reset()

    def reset(self) -> None:
        self.contact = False
        self.x0 = math.nan
        self._K = 0.0
        self._P = self.params.initial_covariance

    def step(self, sample: Mapping[str, float]) -> float:
        """Take one sample (``force`` F_k [N], ``position`` X_k [m]); return K_k [N/m]."""
        F = float(sample["force"])
        X = float(sample["position"])
        lam = self.params.forgetting
        if not abs(F) > self.params.threshold:  # free space (also a NaN force)
            self.contact = False
            self.x0 = math.nan
            self._K = 0.0
            return 0.0
        if not self.contact:  # contact onset: forget the past, new X0_hat
            self.contact = True
            self.x0 = X
            self._K = 0.0
            self._P = self.params.initial_covariance
        x = X - self.x0
        if x == 0.0:
            self._P = self._P / lam  # no information: only the forgetting acts
            return self._K
        # lambda/P + x^2 = (lambda + x^2 P)/P, so P may have overflowed to inf (no prior left).
        d = lam / self._P + x * x
        g = x / d  # g_k = P x / (lambda + x^2 P)
        self._K = self._K + g * (F - x * self._K)
        self._P = 1.0 / d  # P_k = (1 - g x) P / lambda = P / (lambda + x^2 P)
        return self._K

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals (arrays of shape (N,)); equals a loop over ``step``.

        Returns the trace with extra columns ``contact`` (1.0 in contact, 0.0 in free space) and
        ``x0`` (X0_hat [m] of the current episode, NaN in free space).

        Raises:
            MissingSignalError: if ``force`` or ``position`` is missing.
            ValueError: if the signals do not all have shape (N,).
        """
        F, X = _signals(signals, self.required_signals, self.name)
        N = F.shape[0]
        p = self.params
        contact = np.abs(F) > p.threshold
        edges = np.diff(np.concatenate([[0], contact.astype(np.int8), [0]]))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        # x0 per sample: the position at the onset of its episode
        onset = np.zeros(N, dtype=np.intp)
        onset[starts] = starts
        np.maximum.accumulate(onset, out=onset)
        x0 = np.where(contact, X[onset], np.nan)
        x = np.where(contact, X - X[onset], 0.0)
        u = np.stack([x * x, x * F], axis=1)
        S = _segment_sums(u, starts, stops, p.forgetting, np.array([1.0 / p.initial_covariance, 0.0]))
        S_xx, S_xF = S[:, 0], S[:, 1]
        estimate = np.zeros(N)
        np.divide(S_xF, S_xx, out=estimate, where=contact & (S_xx > 0))  # S_xx = 0: no information yet
        return EstimatorTrace(name=self.name, estimate=estimate, extra={"contact": contact.astype(float), "x0": x0})


class RlsJoint:
    """Two-parameter RLS on F = a X + b, so K_s = a and X_0 = -b/a, without contact detection.

    Needs ``force`` F_k [N] and ``position`` X_k [m]. Only samples with |F_k| > epsilon are fitted;
    the others are skipped (no update, no forgetting, the estimate is held). The regressor is
    centred at X_r, the position of the first fitted sample, for conditioning:
    phi_k = (X_k - X_r, 1), theta = (a, c) with F = a (X - X_r) + c, b = c - a X_r. With the prior
    theta_0 = 0 and P_0 I, the RLS with forgetting lambda over the fitted samples j = 1..n is, in
    information form (R = P^-1, r = P^-1 theta)::

        R_0 = I / P_0,                    r_0 = 0
        R_j = lambda R_{j-1} + phi_j phi_j^T,   r_j = lambda r_{j-1} + phi_j F_j
        theta_j = solve(R_j, r_j),        K_j = a_j,   X0_j = X_r - c_j / a_j

    algebraically the covariance form g = P phi/(lambda + phi^T P phi), theta += g (F - phi^T theta),
    P = (P - g phi^T P)/lambda, which with a large P_0 loses about seven digits in the P update
    (it subtracts numbers of order P_0). The estimate is 0 N/m before the first fit and X0 is NaN
    where a = 0. ``run`` evaluates the sums R_j, r_j with ``lfilter``. After ``step``, ``x0`` holds
    the current X_0 estimate [m].
    """

    name = "rls-joint"
    required_signals: tuple[str, ...] = ("force", "position")

    def __init__(self, params: RlsParams | None = None) -> None:
        self.params = params if params is not None else RlsParams()
        self.reset()

    def reset(self) -> None:
        self.x0 = math.nan
        self._K = 0.0
        self._X_r: float | None = None
        self._R = np.eye(2) / self.params.initial_covariance
        self._r = np.zeros(2)

    def step(self, sample: Mapping[str, float]) -> float:
        """Take one sample (``force`` F_k [N], ``position`` X_k [m]); return K_k [N/m]."""
        F = float(sample["force"])
        X = float(sample["position"])
        if not abs(F) > self.params.threshold:
            return self._K  # skipped: estimate held
        if self._X_r is None:
            self._X_r = X
        lam = self.params.forgetting
        phi = np.array([X - self._X_r, 1.0])
        self._R = lam * self._R + np.outer(phi, phi)
        self._r = lam * self._r + phi * F
        R, r = self._R, self._r
        if R[0, 0] * R[1, 1] - R[0, 1] * R[1, 0] > 0.0:  # not singular (only once the prior underflows)
            a, c = np.linalg.solve(R, r)
            self._K = float(a)
            self.x0 = self._X_r - float(c) / float(a) if a != 0.0 else math.nan
        return self._K

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals (arrays of shape (N,)); equals a loop over ``step``.

        Returns the trace with the extra column ``x0`` (X_0 estimate [m], NaN before the first fit
        and where a = 0).

        Raises:
            MissingSignalError: if ``force`` or ``position`` is missing.
            ValueError: if the signals do not all have shape (N,).
        """
        F, X = _signals(signals, self.required_signals, self.name)
        N = F.shape[0]
        p = self.params
        fitted = np.flatnonzero(np.abs(F) > p.threshold)
        estimate = np.zeros(N)
        x0 = np.full(N, np.nan)
        if fitted.size == 0:
            return EstimatorTrace(name=self.name, estimate=estimate, extra={"x0": x0})
        Ff = F[fitted]
        X_r = X[fitted[0]]
        x = X[fitted] - X_r
        lam = p.forgetting
        prior = 1.0 / p.initial_covariance
        # rows: R00 = sum w x^2, R01 = sum w x, R11 = sum w, r0 = sum w x F, r1 = sum w F
        u = np.stack([x * x, x, np.ones_like(x), x * Ff, Ff])
        zi = lam * np.array([[prior], [0.0], [prior], [0.0], [0.0]])
        S, _ = lfilter([1.0], [1.0, -lam], u, axis=1, zi=zi)
        R = np.empty((fitted.size, 2, 2))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1] = S[0], S[1], S[1], S[2]
        r = np.stack([S[3], S[4]], axis=1)
        ok = R[:, 0, 0] * R[:, 1, 1] - R[:, 0, 1] * R[:, 1, 0] > 0.0
        if not ok.all():  # singular only once the prior has underflowed
            fitted, R, r = fitted[ok], R[ok], r[ok]
        theta = np.linalg.solve(R, r[:, :, None])[:, :, 0]
        a, c = theta[:, 0], theta[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            x0_fit = np.where(a != 0.0, X_r - c / a, np.nan)
        # hold the last fit over skipped samples; 0 N/m and NaN before the first
        last = np.full(N, -1, dtype=np.intp)
        last[fitted] = np.arange(fitted.size)
        np.maximum.accumulate(last, out=last)
        held = last >= 0
        estimate[held] = a[last[held]]
        x0[held] = x0_fit[last[held]]
        return EstimatorTrace(name=self.name, estimate=estimate, extra={"x0": x0})


def _segment_sums(u: np.ndarray, starts: np.ndarray, stops: np.ndarray, lam: float, s0: np.ndarray) -> np.ndarray:
    """S_k = lam S_{k-1} + u_k within each segment [start, stop), S_{start-1} = s0; 0 elsewhere.

    u has shape (N, m), s0 shape (m,). Segments are padded to the next power of two and stacked as
    rows, one ``lfilter`` call per length class (at most log2(N) + 1 calls, at most 2N padded
    samples in all): the same recursion as the online update, with no carry between segments to
    cancel.
    """
    N, m = u.shape
    out = np.zeros((N, m))
    if starts.size == 0:
        return out
    lengths = stops - starts
    width = 1 << np.ceil(np.log2(lengths)).astype(np.int64)
    for W in np.unique(width):
        rows = np.flatnonzero(width == W)
        cols = np.arange(int(W))
        valid = cols[None, :] < lengths[rows, None]
        idx = np.where(valid, starts[rows, None] + cols[None, :], 0)
        block = np.where(valid[:, :, None], u[idx], 0.0)
        zi = np.broadcast_to(lam * s0, (rows.size, 1, m))
        S, _ = lfilter([1.0], [1.0, -lam], block, axis=1, zi=zi)
        out[idx[valid]] = S[valid]
    return out
