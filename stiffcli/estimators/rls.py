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

from stiffcli.errors import BadSamplesError, ConfigError, check_range
from stiffcli.estimators.base import MAX_MAGNITUDE, EstimatorTrace, check_magnitudes, require_signals
from stiffcli.estimators.decay import decay

__all__ = ["RlsParams", "Rls", "RlsJoint"]


# [s]: 0.995 per sample at the thesis's 1.2 ms, and within 30 % of the least-squares slope on
# 66 Hz palpation-like logs (docs/baselines.md)
DEFAULT_MEMORY_S = 0.24
ONSETS = ("anchored", "thesis")


@dataclass(frozen=True)
class RlsParams:
    """Parameters of the position-based baselines, the ``[rls]`` table (shared by rls-joint).

    Attributes:
        threshold: force threshold epsilon [N]: a sample is in contact when |F_k| > epsilon. The
            default, 0.5 N, is 12 standard deviations of the thesis's sensor noise (0.04 N), so
            noise alone does not trigger contacts; the thesis's Fig. 7.10 also shows 0 N.
        memory_s: the memory tau [s]: a sample of age a [s] weighs exp(-a / tau), so the forgetting
            of sample k is lambda_k = exp(-(t_k - t_{k-1}) / tau), from the log's own stamps: one
            memory at any rate and on irregular stamps. Default ``DEFAULT_MEMORY_S`` unless
            ``forgetting`` is given.
        forgetting: a per-sample forgetting factor lambda in (0, 1] instead of ``memory_s`` (the
            memory is then about 1/(1 - lambda) samples, whatever their period; 1 never forgets).
            Give one of ``memory_s`` and ``forgetting``, not both.
        onset: what rls fits from a contact onset s (rls-joint has none): "anchored", the line
            through the onset sample, F - F_s = K_s (X - X_s), so a late detection does not bias
            K_s; or "thesis", F = K_s (X - X_s) as in sec. 7.3.4, biased by the onset force F_s.
        initial_covariance: P_0 [1/m^2], positive and finite. The prior 1/P_0 [m^2] acts like one
            pseudo-sample at a displacement of sqrt(1/P_0) with zero force, pulling the estimate
            towards 0: the default 1e12 is a 1 um displacement, negligible against millimetre
            contact displacements while it keeps the first, tiny regressors from dominating.

    Raises:
        ConfigError: a value out of its range, an unknown ``onset``, or both ``memory_s`` and
            ``forgetting``.
    """

    TABLE: ClassVar[str] = "rls"  # the config table of these parameters
    # keys that set the same thing: a layer of the configuration that gives one drops the other
    ALTERNATIVE_KEYS: ClassVar[tuple[tuple[str, str], ...]] = (("memory_s", "forgetting"),)

    threshold: float = 0.5
    memory_s: float | None = None
    forgetting: float | None = None
    onset: str = "anchored"
    initial_covariance: float = 1e12

    def __post_init__(self) -> None:
        if not (math.isfinite(self.threshold) and self.threshold >= 0):
            raise ConfigError(f"[rls] threshold must be a non-negative force [N], got {self.threshold!r}")
        if self.memory_s is not None and self.forgetting is not None:
            raise ConfigError(
                f"[rls] memory_s ({self.memory_s!r} s) and forgetting ({self.forgetting!r} per sample) set the same "
                "memory: give one, memory_s in seconds (any rate) or forgetting per sample"
            )
        if self.forgetting is not None:
            if not (math.isfinite(self.forgetting) and 0 < self.forgetting <= 1):
                raise ConfigError(f"[rls] forgetting must be in (0, 1], got {self.forgetting!r}")
            check_range("[rls] forgetting", self.forgetting, 1e-6, 1.0)
            object.__setattr__(self, "forgetting", float(self.forgetting))
        else:
            memory = DEFAULT_MEMORY_S if self.memory_s is None else self.memory_s
            check_range("[rls] memory_s", memory, 1e-6, 1e6, "s")
            object.__setattr__(self, "memory_s", float(memory))
        if self.onset not in ONSETS:
            raise ConfigError(f"[rls] onset must be {' or '.join(ONSETS)}, got {self.onset!r}")
        if not (math.isfinite(self.initial_covariance) and self.initial_covariance > 0):
            raise ConfigError(
                f"[rls] initial_covariance must be a positive finite number [1/m^2], got {self.initial_covariance!r}"
            )
        check_range("[rls] threshold", self.threshold, 0.0, 1e6, "N")
        check_range("[rls] initial_covariance", self.initial_covariance, 1e-12, 1e30, "1/m^2")
        object.__setattr__(self, "threshold", float(self.threshold))
        object.__setattr__(self, "initial_covariance", float(self.initial_covariance))

    @property
    def signals(self) -> tuple[str, ...]:
        """What the baselines read: force and position, and the stamps ``t`` [s] with ``memory_s``."""
        return ("force", "position") if self.forgetting is not None else ("force", "position", "t")

    def kernel_forgetting(self) -> tuple[float, float]:
        """(lambda, tau) as the compiled paths take them: tau = 0 for a per-sample lambda."""
        return (self.forgetting, 0.0) if self.forgetting is not None else (1.0, float(self.memory_s or 0.0))


def _signals(signals: Mapping[str, np.ndarray], names: tuple[str, ...], who: str) -> tuple[np.ndarray, ...]:
    """The arrays ``names`` of ``signals`` (force, position, and t if named), checked: one shape
    (N,), magnitudes, and stamps that are finite and never go backwards."""
    require_signals(signals, names, who)
    arrays = tuple(np.ascontiguousarray(signals[name], dtype=float) for name in names)
    shape = arrays[0].shape
    for name, values in zip(names, arrays, strict=True):
        if values.ndim != 1 or values.shape != shape:
            raise ValueError(
                f"signal {name!r} has shape {values.shape}; signals must share one shape (N,), {names[0]!r} has {shape}"
            )
    check_magnitudes(dict(zip(names[:2], arrays, strict=False)), names[:2], who)
    if len(arrays) > 2:
        from stiffcli.estimators._rls_kernels import first_bad_stamp

        k = int(first_bad_stamp(arrays[2]))
        if k >= 0:
            _bad_stamp(who, k, float(arrays[2][k]))
    return arrays if len(arrays) > 2 else (*arrays, np.zeros(0))


def _bad_stamp(who: str, k: int | None, t: float) -> None:
    at = f" at sample {k}" if k is not None else ""
    raise BadSamplesError(
        f"{who}: time stamp {t!r}{at} is not finite or goes backwards; the memory [rls] memory_s "
        "is in seconds of the log's own stamps: sort the log by time, or give a per-sample [rls] forgetting"
    )


def slope_error(rss: float, dof: float, P: float) -> float:
    """The standard error [N/m] of a fitted slope, sqrt(RSS / dof * P): RSS [N^2] the weighted
    residual sum of squares (clipped at 0: rounding), dof the weighted sample count minus the
    parameters, P [1/m^2] the slope's entry of the covariance; NaN without a degree of freedom.
    (The compiled paths compute the same in ``_rls_kernels.slope_error``.)"""
    if not dof > 0.0:
        return math.nan
    return math.sqrt(max(rss, 0.0) / dof * P)


class _Forgetting:
    """The forgetting of each step: lambda_k = exp(-(t_k - t_{k-1}) / tau) from the sample's
    ``t`` [s] (1 for the first sample), or the per-sample lambda of ``[rls] forgetting``."""

    def __init__(self, params: RlsParams, who: str) -> None:
        self.lam, self.memory = params.kernel_forgetting()
        self.scale = -1.0 / self.memory if self.memory else 0.0  # as the compiled paths compute it
        self.who = who
        self.t_prev = math.nan

    def reset(self) -> None:
        self.t_prev = math.nan

    def __call__(self, sample: Mapping[str, float]) -> float:
        if self.memory == 0.0:
            return self.lam
        t = float(sample["t"])
        first = math.isnan(self.t_prev)
        if not (math.isfinite(t) and (first or t >= self.t_prev)):
            _bad_stamp(self.who, None, t)
        lam = 1.0 if first else decay((t - self.t_prev) * self.scale)  # exp(-(t_k - t_{k-1}) / tau)
        self.t_prev = t
        return lam


class Rls:
    """Scalar RLS on Hooke's law with contact detection and resets (thesis sec. 7.3.4).

    Needs ``force`` F_k [N], ``position`` X_k [m] and, with ``[rls] memory_s``, the stamps ``t``
    [s]. Sample k is in contact when |F_k| > epsilon. A contact episode starts at the first contact
    sample s after a free-space sample (or at k = 0) and ends at the next free-space sample. At the
    onset everything learnt is reset::

        X_s, F_s (= 0 with onset = "thesis"),   K_{s-1} = 0,   P_{s-1} = P_0

    and for every contact sample k = s, s+1, ... (lambda_k: the forgetting of sample k,
    exp(-(t_k - t_{k-1}) / tau) or a constant lambda)::

        x_k = X_k - X_s                                         regressor [m]
        y_k = F_k - F_s                                         force since the onset [N]
        g_k = P_{k-1} x_k / (lambda_k + x_k^2 P_{k-1})          gain [1/m]
        K_k = K_{k-1} + g_k (y_k - x_k K_{k-1})                 estimate [N/m]
        P_k = (1 - g_k x_k) P_{k-1} / lambda_k                  covariance [1/m^2]

    (x_k = 0, as at the onset, carries no information: K is kept and P_k = P_{k-1}/lambda_k.) In
    free space K_k = 0 N/m. By induction 1/P_k = lambda_k/P_{k-1} + x_k^2 and
    K_k/P_k = lambda_k K_{k-1}/P_{k-1} + x_k y_k, so with w_i = prod_{j=i+1..k} lambda_j
    (= exp(-(t_k - t_i) / tau) with memory_s)::

        S_xx,k = w_{s-1} / P_0 + sum_{i=s..k} w_i x_i^2        (= 1/P_k)
        S_xy,k = sum_{i=s..k} w_i x_i y_i                      (= K_k/P_k)
        K_k = S_xy,k / S_xx,k

    the weighted least-squares fit with a ridge prior 1/P_0 towards 0. With onset = "thesis" the
    line goes through (X_s, 0): X0_hat = X_s, and a late detection (epsilon > 0, a sensor bias)
    biases the whole episode, F = K_s x + F_s, so the fit is K_s + F_s sum(w x) / sum(w x^2). The
    default, "anchored", fits the line through the onset sample (X_s, F_s), which removes that
    bias: X0_hat = X_s - F_s / K_k. ``run`` runs the same recursion compiled. After ``step``,
    ``contact`` (bool) and ``x0`` (X0_hat [m], NaN in free space and where K_k = 0 when anchored)
    describe the last sample.
    """

    name = "rls"
    required_signals: tuple[str, ...] = ("force", "position", "t")

    def __init__(self, params: RlsParams | None = None) -> None:
        self.params = params if params is not None else RlsParams()
        self.required_signals = self.params.signals
        self._forgetting = _Forgetting(self.params, self.name)
        self.reset()

    def reset(self) -> None:
        self.contact = False
        self.x0 = math.nan
        self._K = 0.0
        self._X_s = math.nan
        self._F_s = 0.0
        self._S = 1.0 / self.params.initial_covariance  # information 1/P_k [m^2]
        self._Syy = 0.0  # weighted sum of y_k^2 [N^2]
        self._n = 0.0  # weighted sample count of the episode
        self.quality = math.nan
        self._forgetting.reset()

    def step(self, sample: Mapping[str, float]) -> float:
        """Take one sample (``force`` F_k [N], ``position`` X_k [m], ``t`` [s]); return K_k [N/m]
        (its standard error [N/m] is left in ``self.quality``)."""
        F = float(sample["force"])
        X = float(sample["position"])
        if abs(F) > MAX_MAGNITUDE or abs(X) > MAX_MAGNITUDE:
            check_magnitudes(sample, ("force", "position"), self.name)
        lam = self._forgetting(sample)
        if not abs(F) > self.params.threshold:  # free space (also a NaN force)
            self.contact = False
            self.x0 = math.nan
            self._K = 0.0
            self.quality = math.nan
            return 0.0
        anchored = self.params.onset == "anchored"
        if not self.contact:  # contact onset: forget the past, new origin (X_s, F_s)
            self.contact = True
            self._X_s = X
            self._F_s = F if anchored else 0.0
            self._K = 0.0
            self._S = 1.0 / self.params.initial_covariance
            self._Syy = 0.0
            self._n = 0.0
        x = X - self._X_s
        y = F - self._F_s  # y_k = F_k - F_s
        # In information form 1/P_k = lambda_k/P_{k-1} + x_k^2 (no reciprocal of a reciprocal), and
        # g_k = P_{k-1} x_k / (lambda_k + x_k^2 P_{k-1}) = x_k P_k.
        self._S = lam * self._S + x * x  # x_k = 0 carries no information: only the forgetting acts
        self._Syy = lam * self._Syy + y * y
        self._n = lam * self._n + 1.0
        if x != 0.0:
            self._K = self._K + (x / self._S) * (y - x * self._K)  # K_k = K_{k-1} + g_k (y_k - x_k K_{k-1})
        # the fit's residual is S_yy - K^2 S_xx (S_xy = K S_xx); one parameter
        self.quality = slope_error(self._Syy - self._K * self._K * self._S, self._n - 1.0, 1.0 / self._S)
        if not anchored:
            self.x0 = self._X_s
        else:
            x0 = self._X_s - self._F_s / self._K if self._K != 0.0 else math.nan
            self.x0 = x0 if math.isfinite(x0) else math.nan
        return self._K

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals (arrays of shape (N,)); equals a loop over ``step``.

        Returns the trace with extra columns ``quality`` (the standard error of K_k [N/m],
        sqrt(RSS_k / (n_k - 1) * P_k) with the episode's weighted residual RSS_k = S_yy,k - K_k^2 S_xx,k
        and weighted sample count n_k; NaN in free space and at the onset), ``contact`` (1.0 in
        contact, 0.0 in free space) and ``x0`` (X0_hat [m] of the current episode, NaN in free space).

        Raises:
            MissingSignalError: if ``force``, ``position`` or (with memory_s) ``t`` is missing.
            BadSamplesError: stamps that are not finite or go backwards.
            ValueError: if the signals do not all have shape (N,).
        """
        from stiffcli.estimators._rls_kernels import rls_kernel

        F, X, t = _signals(signals, self.required_signals, self.name)
        p = self.params
        lam, memory = p.kernel_forgetting()
        anchored = p.onset == "anchored"
        estimate, x0, quality = rls_kernel(F, X, t, p.threshold, lam, memory, p.initial_covariance, anchored)
        contact = (np.abs(F) > p.threshold).astype(float)
        return EstimatorTrace(
            name=self.name,
            estimate=estimate,
            extra={"quality": quality, "contact": contact, "x0": x0},
            quality_unit="N/m",
        )


class RlsJoint:
    """Two-parameter RLS on F = a X + b, so K_s = a and X_0 = -b/a, without contact detection.

    Needs ``force`` F_k [N], ``position`` X_k [m] and, with ``[rls] memory_s``, the stamps ``t``
    [s]. Only samples with |F_k| > epsilon are fitted; the others are skipped (no update, no
    forgetting, the estimate is held): the memory runs over the time in contact. The regressor is
    centred at X_r, the position of the first fitted sample, for conditioning:
    phi_k = (X_k - X_r, 1), theta = (a, c) with F = a (X - X_r) + c, b = c - a X_r. With the prior
    theta_0 = 0 and P_0 I, the RLS over the fitted samples j = 1..n, each with its forgetting
    lambda_j (exp(-(t_j - t_{j-1}) / tau), t_{j-1} the log's sample before j, or a constant
    lambda), is, in information form (R = P^-1, r = P^-1 theta)::

        R_0 = I / P_0,                    r_0 = 0
        R_j = lambda_j R_{j-1} + phi_j phi_j^T,   r_j = lambda_j r_{j-1} + phi_j F_j
        theta_j = solve(R_j, r_j),        K_j = a_j,   X0_j = X_r - c_j / a_j

    algebraically the covariance form g = P phi/(lambda + phi^T P phi), theta += g (F - phi^T theta),
    P = (P - g phi^T P)/lambda, which with a large P_0 loses about seven digits in the P update
    (it subtracts numbers of order P_0). The estimate is 0 N/m before the first fit and X0 is NaN
    where a = 0 or where X_r - c/a is beyond the float range (a slope within rounding of 0, such as
    a subnormal one). ``run`` runs the same recursion compiled. After ``step``, ``x0`` holds
    the current X_0 estimate [m].
    """

    name = "rls-joint"
    required_signals: tuple[str, ...] = ("force", "position", "t")

    def __init__(self, params: RlsParams | None = None) -> None:
        self.params = params if params is not None else RlsParams()
        self.required_signals = self.params.signals
        self._forgetting = _Forgetting(self.params, self.name)
        self.reset()

    def reset(self) -> None:
        self.x0 = math.nan
        self._K = 0.0
        self._X_r: float | None = None
        prior = 1.0 / self.params.initial_covariance
        self._R = (prior, 0.0, 0.0, prior)  # R_0 = I / P_0, row-major
        self._r = (0.0, 0.0)
        self._Sff = 0.0  # weighted sum of F_j^2 [N^2]
        self.quality = math.nan
        self._forgetting.reset()

    def step(self, sample: Mapping[str, float]) -> float:
        """Take one sample (``force`` F_k [N], ``position`` X_k [m], ``t`` [s]); return K_k [N/m]."""
        F = float(sample["force"])
        X = float(sample["position"])
        if abs(F) > MAX_MAGNITUDE or abs(X) > MAX_MAGNITUDE:
            check_magnitudes(sample, ("force", "position"), self.name)
        lam = self._forgetting(sample)
        if not abs(F) > self.params.threshold:
            return self._K  # skipped: estimate held
        if self._X_r is None:
            self._X_r = X
        phi0 = X - self._X_r
        R00, R01, R10, R11 = self._R
        r0, r1 = self._r
        R00 = lam * R00 + phi0 * phi0  # R_j = lambda_j R_{j-1} + phi_j phi_j^T, phi_j = (x_j, 1)
        R01 = lam * R01 + phi0
        R10 = lam * R10 + phi0
        R11 = lam * R11 + 1.0
        r0 = lam * r0 + phi0 * F  # r_j = lambda_j r_{j-1} + phi_j F_j
        r1 = lam * r1 + F
        self._R, self._r = (R00, R01, R10, R11), (r0, r1)
        self._Sff = lam * self._Sff + F * F
        det = R00 * R11 - R01 * R10
        if det > 0.0:  # not singular (only once the prior underflows)
            a = (R11 * r0 - R01 * r1) / det  # theta_j = solve(R_j, r_j), by Cramer's rule
            c = (R00 * r1 - R10 * r0) / det
            self._K = a
            # X_0 = X_r - c/a; NaN where a = 0 or where c/a overflows (a within rounding of 0,
            # e.g. a subnormal slope: the intercept lies beyond the float range)
            x0 = self._X_r - c / a if a != 0.0 else math.nan
            self.x0 = x0 if math.isfinite(x0) else math.nan
            # residual S_FF - theta^T r; R11 is the weighted sample count (and the negligible prior)
            self.quality = slope_error(self._Sff - (a * r0 + c * r1), R11 - 2.0, R11 / det)
        return self._K

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals (arrays of shape (N,)); equals a loop over ``step``.

        Returns the trace with the extra columns ``quality`` (the standard error of a_j [N/m],
        sqrt(RSS_j / (n_j - 2) * P_aa,j) with RSS_j = S_FF,j - theta_j^T r_j, n_j = R_11,j the weighted
        count of fitted samples and P_aa,j = R_11,j / det R_j; NaN before the third fitted sample,
        held over skipped samples) and ``x0`` (X_0 estimate [m], NaN before the first fit,
        where a = 0 and where X_0 is beyond the float range; never infinite).

        Raises:
            MissingSignalError: if ``force``, ``position`` or (with memory_s) ``t`` is missing.
            BadSamplesError: stamps that are not finite or go backwards.
            ValueError: if the signals do not all have shape (N,).
        """
        from stiffcli.estimators._rls_kernels import rls_joint_kernel

        F, X, t = _signals(signals, self.required_signals, self.name)
        p = self.params
        lam, memory = p.kernel_forgetting()
        estimate, x0, quality = rls_joint_kernel(F, X, t, p.threshold, lam, memory, p.initial_covariance)
        return EstimatorTrace(
            name=self.name, estimate=estimate, extra={"quality": quality, "x0": x0}, quality_unit="N/m"
        )
