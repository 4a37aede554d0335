"""The recursions COBA and coba-window share: the second-order linear filter of their observers,
run as first-order passes, the held estimate of a gated estimator, and the model plant's
displacement under the command (their regressor).
"""

from __future__ import annotations

import numpy as np

__all__ = ["fill_held", "hold_last", "linear_recursion", "unit_displacement"]


def linear_recursion(M: np.ndarray, x: np.ndarray, b: np.ndarray, z0: np.ndarray) -> np.ndarray:
    """First state of the linear recursion driven by ``x``, for k = 0..N-1::

        z_k = M z_{k-1} + b x_k,   z_{-1} = z0,   returns (z_k)_0

    with M of shape (2, 2) and b, z0 of shape (2,). COBA uses it for its two force observers
    (the force error e = y - h and the command response g) and coba-window for the model plant's
    displacement X under the command.

    With M upper-triangular (the FOB gain on the force derivative is 0, as in the thesis) the
    recursion is one or two cascaded first-order ``lfilter`` passes as it stands; otherwise M is
    brought to triangular (real or complex Schur) form first. First-order passes are far better
    conditioned than one second-order section when both poles are close to 1, and stay valid for
    repeated poles.
    """
    from scipy.linalg import schur
    from scipy.signal import lfilter

    if M[1, 0] == 0.0:
        T, U = M, None
        bw, w0 = b, z0
    else:
        T, U = schur(M, output="real")
        if T[1, 0] != 0.0:  # complex pair: triangular only in complex arithmetic
            T, U = schur(M.astype(complex), output="complex")
        bw, w0 = U.conj().T @ b, U.conj().T @ z0
    t11, t12, t22 = T[0, 0], T[0, 1], T[1, 1]
    if bw[1] == 0.0 and w0[1] == 0.0:
        w2 = None
        w1, _ = lfilter([bw[0]], [1.0, -t11], x, zi=[t11 * w0[0]])
    else:
        w2, _ = lfilter([bw[1]], [1.0, -t22], x, zi=[t22 * w0[1]])
        w2_prev = np.concatenate([[w0[1]], w2[:-1]])
        w1, _ = lfilter([1.0], [1.0, -t11], bw[0] * x + t12 * w2_prev, zi=[t11 * w0[0]])
    if U is None:
        return w1
    return np.real(U[0, 0] * w1 + (U[0, 1] * w2 if w2 is not None else 0.0))


def hold_last(values: np.ndarray, accept: np.ndarray, initial: float) -> np.ndarray:
    """Forward-fill ``values`` where ``accept`` is False, starting from ``initial`` (a new array)::

        out_k = values_k             if accept_k
        out_k = out_{k-1}            otherwise (k > 0),   out_0 = initial if not accept_0

    an estimator's held estimate under its gate (COBA's eq. 4.15, coba-window's standard error).
    """
    out = np.array(values, dtype=np.float64)
    fill_held(out, np.asarray(accept, dtype=bool), initial)
    return out


def fill_held(out: np.ndarray, accept: np.ndarray, initial: float) -> None:
    """In place: where ``accept`` is False, ``out`` takes its value at the last accepted index before,
    or ``initial`` if there is none.

    Works on runs of rejected samples, so accepted samples are not touched: a few runs (the usual
    case: |G_k| crosses G_min slowly) are filled slice by slice, many short ones in one indexed write.
    """
    N = out.shape[0]
    if N == 0:
        return
    reject = ~accept
    starts = np.flatnonzero(reject[1:] & accept[:-1]) + 1
    stops = np.flatnonzero(accept[1:] & reject[:-1]) + 1
    if reject[0]:
        starts = np.concatenate([[0], starts])
    if reject[-1]:
        stops = np.append(stops, N)
    if starts.size <= max(64, N >> 8):
        for start, stop in zip(starts.tolist(), stops.tolist(), strict=True):
            out[start:stop] = out[start - 1] if start else initial
        return
    held = out[np.maximum(starts - 1, 0)]  # starts - 1 is accepted, or the run starts at 0
    if starts[0] == 0:
        held[0] = initial
    out[reject] = np.repeat(held, stops - starts)


def unit_displacement(u: np.ndarray, *, head: int, a: float, c: float, g0: float, g1: float) -> np.ndarray:
    """The displacement X [m] of the force block [[1, a], [0, c]] on (X, V) with input column
    (g0, g1), from rest, driven by v_k = u_{k - head} (0 before ``head``; shape (N,): the command
    as the plant sees it, delayed)::

        V_k = c V_{k-1} + g1 v_k,    X_k = X_{k-1} + a V_{k-1} + g0 v_k

    V by a doubling scan (V_k += c^s V_{k-s}, s = 1, 2, 4, ... while c^s matters: every term
    decays, so rounding does not grow), then X by a cumulative sum. The compiled kernel (built with
    COBA's, ``_coba_c.c``) runs the same passes a block of the log at a time in cache; without it,
    numpy runs them over the whole log: the same products and sums, so the same bits.
    """
    u = np.ascontiguousarray(u, dtype=np.float64)
    N = u.shape[0]
    powers = []
    s, power = 1, c
    while s < N and abs(power) > 1e-18:
        powers.append(power)
        s, power = 2 * s, power * power
    kernel = _compiled_displacement()
    if kernel is not None:
        X = np.empty(N)  # holds V until X takes its place, sample by sample
        kernel(u, head, np.array(powers, dtype=np.float64), a, g0, g1, X)
        return X
    v = np.zeros(N)
    if N > head:
        v[head:] = u[: N - head]
    V = g1 * v
    scaled = np.empty(N)  # power * V[:-s], taken before V[s:] changes (the two overlap)
    for p, power in enumerate(powers):
        s = 1 << p
        np.multiply(V[:-s], power, out=scaled[: N - s])
        V[s:] += scaled[: N - s]
    del scaled
    step = g0 * v
    step[1:] += a * V[:-1]
    return np.cumsum(step)


def _compiled_displacement():  # type: ignore[no-untyped-def]
    """The C kernel of ``unit_displacement`` where the install built it, else None."""
    try:
        from stiffcli.estimators._coba_c import unit_displacement as kernel
    except ImportError:
        return None
    return kernel
