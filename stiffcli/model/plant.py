"""Exact discretisation of the per-axis plant G(s) = K_s e^(-s T_d) / (s (s + K_D)).

The plant (thesis eqs. 3.12-3.17) is the damped double integrator of one feedback-linearised task
axis in contact with a spring of stiffness K_s:

    y'' + K_D y' = K_s u(t - T_d)

with a zero-order hold on u and an input delay T_d = d T_s (d >= 1, the thesis platform has d = 1).
The discrete state is x_k = [y_k, y'_k, u_{k-d}, ..., u_{k-1}] and

    x_k = Phi x_{k-1} + Gamma u_{k-1},    y_k = C x_k.

The printed eq. 3.25 has two wrong entries; the entries here follow from the definitions
(eqs. 3.20-3.23) and are checked in the tests against ``scipy.linalg.expm`` of the augmented matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stiffcli.errors import ModelError

__all__ = ["Plant", "advance", "discretize", "stiffness_sensitivity", "force_block"]


@dataclass(frozen=True)
class Plant:
    """Discrete state-space model of one task axis.

    Attributes:
        Phi: state transition matrix, shape (2 + d, 2 + d).
        Gamma: command matrix, shape (2 + d,).
        C: output matrix, shape (2 + d,).
        K_s: stiffness used in the model [N/m].
        K_D: damping loop gain [1/s].
        T_s: sampling time [s].
        d: input delay in samples (T_d = d T_s).
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    K_s: float
    K_D: float
    T_s: float
    d: int

    @property
    def n(self) -> int:
        """Number of states, 2 + d."""
        return 2 + self.d


def force_block(K_D: float, T_s: float) -> tuple[float, float]:
    """Return (a, c): the entries of Phi_1 = e^(A T_s) = [[1, a], [0, c]] (eq. 3.23).

    a = (1 - e^(-K_D T_s)) / K_D  [s],  c = e^(-K_D T_s)  [-].
    """
    c = math.exp(-K_D * T_s)
    a = -math.expm1(-K_D * T_s) / K_D if K_D != 0 else T_s
    return a, c


def _input_column(K_D: float, T_s: float) -> tuple[float, float]:
    """Return Gamma_1 / K_s = integral_0^T_s phi(lambda) d(lambda) [0, 1]^T.

    First entry (K_D T_s + e^(-K_D T_s) - 1) / K_D^2, second (1 - e^(-K_D T_s)) / K_D.
    A series keeps the first entry accurate when K_D T_s is small.
    """
    if K_D == 0:
        return T_s**2 / 2.0, T_s
    x = K_D * T_s
    if x < 1e-3:  # x + e^(-x) - 1 = x^2/2 - x^3/6 + ...: the series avoids the cancellation
        first = T_s**2 * (0.5 - x / 6.0 + x**2 / 24.0 - x**3 / 120.0)
    else:
        first = (x + math.expm1(-x)) / K_D**2
    return first, -math.expm1(-x) / K_D


def _check(name: str, value: float, *, positive: bool = True, allow_zero: bool = False) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ModelError(f"{name} must be a finite number, got {value!r}")
    if positive and (value < 0 or (value == 0 and not allow_zero)):
        bound = "non-negative" if allow_zero else "positive"
        raise ModelError(f"{name} must be {bound}, got {value!r}")
    return value


def discretize(K_s: float, *, K_D: float, T_s: float, d: int = 1) -> Plant:
    """Discretise G(s) exactly for stiffness K_s [N/m], damping K_D [1/s], sampling T_s [s].

    Raises:
        ModelError: for a non-positive T_s, a negative K_D or K_s, or d < 1.
    """
    T_s = _check("ts", T_s)
    K_D = _check("kd", K_D, allow_zero=True)
    K_s = _check("stiffness", K_s, allow_zero=True)
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or int(d) != d or d < 1:
        raise ModelError(f"the input delay must be a whole number of samples >= 1, got {d!r}")
    d = int(d)
    n = 2 + d
    a, c = force_block(K_D, T_s)
    g1, g2 = _input_column(K_D, T_s)
    Phi = np.zeros((n, n))
    Phi[0, 0], Phi[0, 1], Phi[1, 1] = 1.0, a, c
    Phi[0, 2], Phi[1, 2] = K_s * g1, K_s * g2
    for i in range(2, n - 1):  # the delay line shifts u_{k-d} ... u_{k-1}
        Phi[i, i + 1] = 1.0
    Gamma = np.zeros(n)
    Gamma[-1] = 1.0
    C = np.zeros(n)
    C[0] = 1.0
    return Plant(Phi=Phi, Gamma=Gamma, C=C, K_s=K_s, K_D=K_D, T_s=T_s, d=d)


def advance(x: np.ndarray, u: np.ndarray, K_s: np.ndarray | float, *, K_D: float, T_s: float) -> np.ndarray:
    """Phi x + Gamma u for a batch of states, each row with its own stiffness, in O(m n).

    Args:
        x: states x_k, shape (m, 2 + d), d >= 1.
        u: commands u_k, shape (m,).
        K_s: stiffness of each row's plant [N/m], shape (m,) or a scalar.

    Equal to ``discretize(K_s, ...).Phi @ x + Gamma u`` row by row; only the force block and the
    delay line's shift are computed, so a long delay (d in the hundreds) costs O(d), not O(d^2).
    """
    a, c = force_block(K_D, T_s)
    g1, g2 = _input_column(K_D, T_s)
    K_s = np.asarray(K_s, dtype=float)
    out = np.empty_like(x)
    out[:, 0] = x[:, 0] + a * x[:, 1] + (K_s * g1) * x[:, 2]
    out[:, 1] = c * x[:, 1] + (K_s * g2) * x[:, 2]
    out[:, 2:-1] = x[:, 3:]  # u_{k-d+1} ... u_{k-1} move one place up the delay line
    out[:, -1] = u
    return out


def stiffness_sensitivity(*, K_D: float, T_s: float, d: int = 1) -> np.ndarray:
    """Return T = dPhi/dK_s (eq. 4.10, corrected): only the third column is non-zero."""
    unit = discretize(1.0, K_D=K_D, T_s=T_s, d=d).Phi
    zero = discretize(0.0, K_D=K_D, T_s=T_s, d=d).Phi
    return unit - zero
