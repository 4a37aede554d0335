"""Independent reference implementations used by the tests (built from the theory, not the code).

Nothing here imports stiffcli: these are the textbook constructions the package is checked against.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm


def reference_plant(K_s: float, K_D: float, T_s: float, d: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of y'' + K_D y' = K_s u(t - d T_s) under a zero-order hold.

    State x_k = [y_k, y'_k, u_{k-d}, ..., u_{k-1}]: the force block and the input column come from
    expm([[A, B], [0, 0]] T_s); the delayed inputs form a shift register fed by Gamma = e_n.
    """
    A = np.array([[0.0, 1.0], [0.0, -K_D]])
    B = np.array([0.0, K_s])
    aug = np.zeros((3, 3))
    aug[:2, :2] = A
    aug[:2, 2] = B
    E = expm(aug * T_s)
    n = 2 + d
    Phi = np.zeros((n, n))
    Phi[:2, :2] = E[:2, :2]
    Phi[:2, 2] = E[:2, 2]  # the oldest stored input u_{k-d} acts over the next interval
    for i in range(2, n - 1):
        Phi[i, i + 1] = 1.0
    Gamma = np.zeros(n)
    Gamma[-1] = 1.0
    return Phi, Gamma


def place_by_charpoly(Phi: np.ndarray, Gamma: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Single-input pole placement without Ackermann's formula.

    det(zI - Phi + Gamma L) is affine in L (a rank-one update), so its coefficients are
    c(0) + sum_i L_i (c(e_i) - c(0)); solve that linear system for the desired coefficients.
    """
    n = Phi.shape[0]
    c0 = np.poly(Phi)[1:]
    M = np.empty((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        M[:, i] = np.poly(Phi - np.outer(Gamma, e))[1:] - c0
    target = np.real(np.poly(poles))[1:]
    return np.linalg.solve(M, target - c0)


def closed_loop_response(Phi: np.ndarray, Gamma: np.ndarray, L_r: np.ndarray, f: np.ndarray):
    """Nominal loop x_{k+1} = (Phi - Gamma L_r) x_k + Gamma L_1 f_k from rest.

    Returns (y_k, u_k) with u_k = L_1 f_k - L_r x_k, the command applied at sample k.
    """
    n = Phi.shape[0]
    x = np.zeros(n)
    y = np.empty(f.shape[0])
    u = np.empty(f.shape[0])
    for k, f_k in enumerate(f):
        y[k] = x[0]
        u[k] = L_r[0] * f_k - L_r @ x
        x = Phi @ x + Gamma * u[k]
    return y, u


def rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max(max |a|, max |b|): a scale-aware distance between two traces."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    scale = max(np.max(np.abs(a)), np.max(np.abs(b)))
    return float(np.max(np.abs(a - b)) / scale) if scale > 0 else 0.0
