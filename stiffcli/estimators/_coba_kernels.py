"""Compiled batch path of COBA with the thesis's gain on the force derivative, 2K_c = 0.

``Coba.run`` reduces both force observers to three first-order recursions (the force error
e = y - h, and the unit-stiffness response g through its two poles; see ``Coba.run``). Run as three
``lfilter`` passes they cost three passes over the log plus the element-wise work; here they run
fused in one loop with the gate and the held estimate, each recursion written as ``lfilter``'s
transposed direct form II computes it, so the numbers are those of the three passes.

The install compiles the same loop in C (``_coba_c.c``), which starts without numba's ~0.3 s; this
kernel is what COBA runs where no C compiler was there. Imported only then.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["coba_fused"]


@njit(cache=True, nogil=True, error_model="numpy")
def coba_fused(
    y: np.ndarray,
    v: np.ndarray,
    head: int,
    p: float,
    b_s0: float,
    b_s1: float,
    c: float,
    z_e: float,
    g_min: float,
    initial: float,
    estimate: np.ndarray,
    quality: np.ndarray,
) -> None:
    """Fill ``estimate`` and ``quality`` (shape (N,)); ``z_e`` is the force error filter's initial
    state (-p h_{-1}), and the samples before ``head`` have g = 0 (the command has not yet passed
    the delay).

    e_k = p (y_k - y_{k-1}) + p e_{k-1}        (b = [p, -p], a = [1, -p])
    s_k = b_s0 v_j + b_s1 v_{j-1} + c s_{k-1}   (a = [1, -c]), j = k - head
    g_k = s_k + p g_{k-1}                      (a = [1, -p])
    accepted when |g_k| >= g_min (> 0 when g_min = 0); then K_k = e_k / g_k, else K_{k-1}.
    """
    N = y.shape[0]
    held = initial
    for k in range(min(head, N)):
        x = y[k]
        e = z_e + p * x
        z_e = -p * x - (-p) * e
        quality[k] = 0.0
        estimate[k] = held
    z_s = 0.0
    z_g = 0.0
    for k in range(head, N):
        x = y[k]
        e = z_e + p * x  # lfilter: y_n = z_0 + b_0 x_n, z_0 = b_1 x_n - a_1 y_n
        z_e = -p * x - (-p) * e
        u = v[k - head]
        s = z_s + b_s0 * u
        z_s = b_s1 * u - (-c) * s
        g = z_g + 1.0 * s
        z_g = 0.0 * s - (-p) * g
        q = abs(g)
        quality[k] = q
        if (q >= g_min) if g_min > 0.0 else (q > 0.0):
            held = e / g
        estimate[k] = held
