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

Both ``run`` paths are the step recursions compiled over the whole log (numba, see
``_rls_kernels``): an RLS update costs a few scalar operations per sample, fewer than the passes
over the log any numpy formulation of its resets and skipped samples needs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from stiffcli.errors import ConfigError, check_range
from stiffcli.estimators.base import MAX_MAGNITUDE, EstimatorTrace, check_magnitudes, require_signals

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

    TABLE: ClassVar[str] = "rls"  # the config table of these parameters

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
        check_range("[rls] threshold", self.threshold, 0.0, 1e6, "N")
        check_range("[rls] forgetting", self.forgetting, 1e-6, 1.0)
        check_range("[rls] initial_covariance", self.initial_covariance, 1e-12, 1e30, "1/m^2")
        object.__setattr__(self, "threshold", float(self.threshold))
        object.__setattr__(self, "forgetting", float(self.forgetting))
        object.__setattr__(self, "initial_covariance", float(self.initial_covariance))


def _signals(signals: Mapping[str, np.ndarray], names: tuple[str, ...], who: str) -> tuple[np.ndarray, ...]:
    require_signals(signals, names, who)
    arrays = tuple(np.ascontiguousarray(signals[name], dtype=float) for name in names)
    shape = arrays[0].shape
    for name, values in zip(names, arrays, strict=True):
        if values.ndim != 1 or values.shape != shape:
            raise ValueError(
                f"signal {name!r} has shape {values.shape}; signals must share one shape (N,), {names[0]!r} has {shape}"
            )
    check_magnitudes(dict(zip(names, arrays, strict=True)), names, who)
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

    the weighted least-squares fit with a ridge prior 1/P_0 towards 0. ``run`` runs the same
    recursion compiled. After ``step``, ``contact`` (bool) and ``x0`` (X0_hat [m], NaN in free space) describe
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
        self._S = 1.0 / self.params.initial_covariance  # information 1/P_k [m^2]

    def step(self, sample: Mapping[str, float]) -> float:
        """Take one sample (``force`` F_k [N], ``position`` X_k [m]); return K_k [N/m]."""
        F = float(sample["force"])
        X = float(sample["position"])
        if abs(F) > MAX_MAGNITUDE or abs(X) > MAX_MAGNITUDE:
            check_magnitudes(sample, self.required_signals, self.name)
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
            self._S = 1.0 / self.params.initial_covariance
        x = X - self.x0
        # In information form 1/P_k = lambda/P_{k-1} + x_k^2 (no reciprocal of a reciprocal), and
        # g_k = P_{k-1} x_k / (lambda + x_k^2 P_{k-1}) = x_k P_k.
        self._S = lam * self._S + x * x  # x_k = 0 carries no information: only the forgetting acts
        if x != 0.0:
            self._K = self._K + (x / self._S) * (F - x * self._K)  # K_k = K_{k-1} + g_k (F_k - x_k K_{k-1})
        return self._K

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals (arrays of shape (N,)); equals a loop over ``step``.

        Returns the trace with extra columns ``contact`` (1.0 in contact, 0.0 in free space) and
        ``x0`` (X0_hat [m] of the current episode, NaN in free space).

        Raises:
            MissingSignalError: if ``force`` or ``position`` is missing.
            ValueError: if the signals do not all have shape (N,).
        """
        from stiffcli.estimators._rls_kernels import rls_kernel

        F, X = _signals(signals, self.required_signals, self.name)
        p = self.params
        estimate, x0 = rls_kernel(F, X, p.threshold, p.forgetting, p.initial_covariance)
        contact = (np.abs(F) > p.threshold).astype(float)
        return EstimatorTrace(name=self.name, estimate=estimate, extra={"contact": contact, "x0": x0})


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
    where a = 0 or where X_r - c/a is beyond the float range (a slope within rounding of 0, such as
    a subnormal one). ``run`` runs the same recursion compiled. After ``step``, ``x0`` holds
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
        prior = 1.0 / self.params.initial_covariance
        self._R = (prior, 0.0, 0.0, prior)  # R_0 = I / P_0, row-major
        self._r = (0.0, 0.0)

    def step(self, sample: Mapping[str, float]) -> float:
        """Take one sample (``force`` F_k [N], ``position`` X_k [m]); return K_k [N/m]."""
        F = float(sample["force"])
        X = float(sample["position"])
        if abs(F) > MAX_MAGNITUDE or abs(X) > MAX_MAGNITUDE:
            check_magnitudes(sample, self.required_signals, self.name)
        if not abs(F) > self.params.threshold:
            return self._K  # skipped: estimate held
        if self._X_r is None:
            self._X_r = X
        lam = self.params.forgetting
        phi0 = X - self._X_r
        R00, R01, R10, R11 = self._R
        r0, r1 = self._r
        R00 = lam * R00 + phi0 * phi0  # R_j = lambda R_{j-1} + phi_j phi_j^T, phi_j = (x_j, 1)
        R01 = lam * R01 + phi0
        R10 = lam * R10 + phi0
        R11 = lam * R11 + 1.0
        r0 = lam * r0 + phi0 * F  # r_j = lambda r_{j-1} + phi_j F_j
        r1 = lam * r1 + F
        self._R, self._r = (R00, R01, R10, R11), (r0, r1)
        det = R00 * R11 - R01 * R10
        if det > 0.0:  # not singular (only once the prior underflows)
            a = (R11 * r0 - R01 * r1) / det  # theta_j = solve(R_j, r_j), by Cramer's rule
            c = (R00 * r1 - R10 * r0) / det
            self._K = a
            # X_0 = X_r - c/a; NaN where a = 0 or where c/a overflows (a within rounding of 0,
            # e.g. a subnormal slope: the intercept lies beyond the float range)
            x0 = self._X_r - c / a if a != 0.0 else math.nan
            self.x0 = x0 if math.isfinite(x0) else math.nan
        return self._K

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals (arrays of shape (N,)); equals a loop over ``step``.

        Returns the trace with the extra column ``x0`` (X_0 estimate [m], NaN before the first fit,
        where a = 0 and where X_0 is beyond the float range; never infinite).

        Raises:
            MissingSignalError: if ``force`` or ``position`` is missing.
            ValueError: if the signals do not all have shape (N,).
        """
        from stiffcli.estimators._rls_kernels import rls_joint_kernel

        F, X = _signals(signals, self.required_signals, self.name)
        p = self.params
        estimate, x0 = rls_joint_kernel(F, X, p.threshold, p.forgetting, p.initial_covariance)
        return EstimatorTrace(name=self.name, estimate=estimate, extra={"x0": x0})
