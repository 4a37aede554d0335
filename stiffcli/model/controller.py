"""State feedback by Ackermann's formula for a critically damped force loop (thesis sec. 3.2.2)."""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from stiffcli.errors import ModelError
from stiffcli.model.params import ModelParams
from stiffcli.model.plant import Plant, discretize

__all__ = ["ForceLoopDesign", "ackermann", "design_force_loop", "desired_poles"]


def ackermann(Phi: np.ndarray, Gamma: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Return L with eig(Phi - Gamma L) = poles for a single-input system (Ackermann's formula).

    L = e_n^T W_c^{-1} phi_d(Phi), with W_c = [Gamma, Phi Gamma, ..., Phi^{n-1} Gamma] and phi_d
    the desired characteristic polynomial. Phi is used only in products with vectors, kept sparse:
    the plant's Phi is a shift beyond its force block, so a delay line of hundreds of samples costs
    O(n^2) products and one LU factorisation, not the O(n^4) of forming phi_d(Phi).

    Raises:
        ModelError: if (Phi, Gamma) is not controllable (W_c singular to working precision).
    """
    import scipy.linalg
    import scipy.sparse

    n = Phi.shape[0]
    op = scipy.sparse.csr_array(Phi)
    op_t = op.T.tocsr()
    Wc = np.empty((n, n))
    col = Gamma.astype(float)
    for i in range(n):
        Wc[:, i] = col
        col = op @ col
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", scipy.linalg.LinAlgWarning)
            v = scipy.linalg.solve(Wc.T, e_n)  # e_n^T W_c^{-1}
    except (np.linalg.LinAlgError, scipy.linalg.LinAlgWarning) as err:
        raise ModelError("the nominal plant is not controllable (is the nominal stiffness zero?)") from err
    L = np.zeros(n)
    for c in np.real(np.poly(poles)):  # Horner on the row vector: v phi_d(Phi) = ((c_0 v Phi + c_1 v) Phi + ...)
        L = op_t @ L + c * v
    return L


def desired_poles(params: ModelParams) -> np.ndarray:
    """Closed-loop poles: e^(-T_s/tau_f) twice (critically damped force loop), 0 for each delay state."""
    p = math.exp(-params.ts / params.tau_f)
    return np.array([p, p] + [0.0] * params.delay)


@dataclass(frozen=True)
class ForceLoopDesign:
    """Everything the control law derives from one nominal stiffness K_sn.

    Attributes:
        plant: nominal plant (Phi_sn, Gamma_sn, C_sn).
        L_r: state feedback gain, shape (n,); L_1 = L_r[0] is the DC gain (r_k = L_1 f_k).
        Phi_n: closed-loop nominal transition matrix Phi_sn - Gamma_sn L_r (eq. 3.30, core block).
        Phi_a: open-loop augmented model [[Phi_sn, Gamma_sn], [0, 1]] used by the Riccati
            recursion (the printed eq. 3.33 uses Phi_n there, which decouples the active state).
        C_a: augmented output matrix [C_sn, 0].
    """

    plant: Plant
    L_r: np.ndarray
    Phi_n: np.ndarray
    Phi_a: np.ndarray
    C_a: np.ndarray

    @property
    def K_sn(self) -> float:
        return self.plant.K_s

    @property
    def L_1(self) -> float:
        return float(self.L_r[0])

    @functools.cached_property
    def _Phi_a_sparse(self):  # type: ignore[no-untyped-def]
        import scipy.sparse

        return scipy.sparse.csr_array(self.Phi_a)

    def predict_covariance(self, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Phi_a P Phi_a' + Q (eq. 3.33) for a symmetric P, as (Phi_a (Phi_a P)')' + Q with Phi_a sparse:
        beyond its force block Phi_a is the delay line's shift, so a step costs O(n^2), not O(n^3)."""
        Phi = self._Phi_a_sparse
        return (Phi @ (Phi @ P).T).T + Q


def design_force_loop(params: ModelParams, K_sn: float | None = None) -> ForceLoopDesign:
    """Design L_r and the AOB model matrices for nominal stiffness K_sn [N/m].

    Raises:
        ModelError: if K_sn is not positive and finite.
    """
    K_sn = params.nominal_stiffness if K_sn is None else float(K_sn)
    if not math.isfinite(K_sn) or K_sn <= 0:
        raise ModelError(f"the nominal stiffness must be positive, got {K_sn!r}")
    plant = discretize(K_sn, K_D=params.kd, T_s=params.ts, d=params.delay)
    L_r = ackermann(plant.Phi, plant.Gamma, desired_poles(params))
    Phi_n = plant.Phi - np.outer(plant.Gamma, L_r)
    n = plant.n
    Phi_a = np.zeros((n + 1, n + 1))
    Phi_a[:n, :n] = plant.Phi
    Phi_a[:n, n] = plant.Gamma
    Phi_a[n, n] = 1.0
    C_a = np.append(plant.C, 0.0)
    return ForceLoopDesign(plant=plant, L_r=L_r, Phi_n=Phi_n, Phi_a=Phi_a, C_a=C_a)
