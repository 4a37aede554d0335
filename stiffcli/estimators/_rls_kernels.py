"""Compiled batch paths of the RLS baselines: the very recursions of ``Rls.step`` and
``RlsJoint.step``, run over a whole log by numba.

An RLS update is a handful of scalar operations per sample, data-dependent (contact onsets reset
it, skipped samples hold it), so a numpy formulation needs more passes over the log than the
recursion has operations. Compiled, the loop does the same arithmetic in the same order as the
step path, so ``run()`` equals a loop over ``step()`` to the last bit. Imported only when an RLS
baseline runs, so the command line does not pay numba's start-up otherwise.

The forgetting of sample k is ``lam`` when ``memory`` is 0 (a per-sample factor), else
exp((t_k - t_{k-1}) * (-1 / memory)) from the log's own stamps (1 at k = 0), computed as
``decay.decay`` computes it for the step path: its series compiled, math.exp beyond the series.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from stiffcli.estimators.decay import DECAY_SERIES_BOUND, decay_series

_series = njit(inline="always")(decay_series)

__all__ = ["first_bad_stamp", "forgetting", "rls_joint_kernel", "rls_kernel", "slope_error"]


@njit(cache=True, nogil=True, error_model="numpy")
def forgetting(t: np.ndarray, N: int, lam: float, memory: float) -> np.ndarray:
    """The forgetting of every sample, shape (N,), in one pass (off the recursion's dependency chain)."""
    w = np.empty(N)
    if memory == 0.0:
        w[:] = lam
        return w
    if N > 0:
        w[0] = 1.0
    scale = -1.0 / memory
    for k in range(1, N):  # branch-free, so it vectorises: the series of ``decay`` for every period
        w[k] = _series((t[k] - t[k - 1]) * scale)
    for k in range(1, N):  # then the gaps, the few periods the series does not cover
        x = (t[k] - t[k - 1]) * scale
        if x < -DECAY_SERIES_BOUND:
            w[k] = math.exp(x)
    return w


@njit(cache=True, nogil=True, error_model="numpy")
def first_bad_stamp(t: np.ndarray) -> int:
    """The first stamp that is not finite or is smaller than the one before it; -1 if none."""
    for k in range(t.shape[0]):
        if not math.isfinite(t[k]) or (k > 0 and t[k] < t[k - 1]):
            return k
    return -1


@njit(cache=True, nogil=True, error_model="numpy")
def rls_kernel(
    F: np.ndarray, X: np.ndarray, t: np.ndarray, threshold: float, lam: float, memory: float, P0: float, anchored: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Rls.step`` over every sample: (estimate, x0, quality), each of shape (N,). (Contact is
    |F| > epsilon, one vectorised comparison; writing it here too would make the loop memory-bound.)"""
    N = F.shape[0]
    est = np.empty(N)
    x0_out = np.empty(N)
    quality = np.empty(N)
    contact = False
    Xs = math.nan
    Fs = 0.0
    K = 0.0
    S = 1.0 / P0
    Syy = 0.0
    n = 0.0
    lam_k = forgetting(t, N, lam, memory)
    for k in range(N):
        f = F[k]
        xk = X[k]
        if not abs(f) > threshold:
            contact = False
            K = 0.0
            est[k] = 0.0
            x0_out[k] = math.nan
            quality[k] = math.nan
            continue
        if not contact:
            contact = True
            Xs = xk
            Fs = f if anchored else 0.0
            K = 0.0
            S = 1.0 / P0
            Syy = 0.0
            n = 0.0
        x = xk - Xs
        y = f - Fs
        S = lam_k[k] * S + x * x
        Syy = lam_k[k] * Syy + y * y
        n = lam_k[k] * n + 1.0
        if x != 0.0:
            K = K + (x / S) * (y - x * K)
        est[k] = K
        quality[k] = slope_error(Syy - K * K * S, n - 1.0, 1.0 / S)
        if not anchored:
            x0_out[k] = Xs
        else:
            x0 = Xs - Fs / K if K != 0.0 else math.nan
            x0_out[k] = x0 if math.isfinite(x0) else math.nan
    return est, x0_out, quality


@njit(cache=True, nogil=True, error_model="numpy")
def slope_error(rss: float, dof: float, P: float) -> float:
    """The standard error [N/m] of a fitted slope: sqrt(RSS / dof * P), from the weighted residual
    sum of squares RSS [N^2] (clipped at 0: rounding), the degrees of freedom left (the weighted
    sample count minus the parameters) and the slope's entry P [1/m^2] of the covariance; NaN
    without a degree of freedom left."""
    if not dof > 0.0:
        return math.nan
    return math.sqrt(max(rss, 0.0) / dof * P)


@njit(cache=True, nogil=True, error_model="numpy")
def rls_joint_kernel(
    F: np.ndarray, X: np.ndarray, t: np.ndarray, threshold: float, lam: float, memory: float, P0: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``RlsJoint.step`` over every sample: (estimate, x0, quality), each of shape (N,)."""
    N = F.shape[0]
    est = np.empty(N)
    x0_out = np.empty(N)
    quality = np.empty(N)
    K = 0.0
    x0 = math.nan
    q = math.nan
    Sff = 0.0
    started = False
    X_r = 0.0
    R00 = 1.0 / P0
    R01 = 0.0
    R10 = 0.0
    R11 = 1.0 / P0
    r0 = 0.0
    r1 = 0.0
    lam_k = forgetting(t, N, lam, memory)
    for k in range(N):
        f = F[k]
        if abs(f) > threshold:
            if not started:
                started = True
                X_r = X[k]
            w = lam_k[k]
            phi0 = X[k] - X_r
            R00 = w * R00 + phi0 * phi0
            R01 = w * R01 + phi0
            R10 = w * R10 + phi0
            R11 = w * R11 + 1.0
            r0 = w * r0 + phi0 * f
            r1 = w * r1 + f
            Sff = w * Sff + f * f
            det = R00 * R11 - R01 * R10
            if det > 0.0:
                a = (R11 * r0 - R01 * r1) / det
                c = (R00 * r1 - R10 * r0) / det
                K = a
                x0 = X_r - c / a if a != 0.0 else math.nan
                if not math.isfinite(x0):  # c/a overflowed: a within rounding of 0
                    x0 = math.nan
                q = slope_error(Sff - (a * r0 + c * r1), R11 - 2.0, R11 / det)
        est[k] = K
        x0_out[k] = x0
        quality[k] = q
    return est, x0_out, quality
