"""Active observer (AOB) and the state-feedback force controller (thesis eqs. 3.27-3.36).

The AOB estimates the plant state and an extra state p_k, the equivalent disturbance referred to
the plant input. With u_k = r_k - L_r x_k - p_k the disturbance is compensated, so the prediction
uses the closed-loop Phi_n of eq. 3.30, while the Kalman gains come from the open-loop augmented
model [[Phi_sn, Gamma_sn], [0, 1]] (see ForceLoopDesign.Phi_a).
"""

from __future__ import annotations

import numpy as np

from stiffcli.model.controller import ForceLoopDesign, design_force_loop
from stiffcli.model.params import ModelParams

__all__ = ["ActiveObserver", "ForceController", "kalman_gains", "replay_active_state"]


class ActiveObserver:
    """The AOB of one task axis, with a time-varying Kalman gain started from P_1 = Q_noise.

    State: x_hat = [force, force derivative, delayed inputs..., p_hat], shape (n + 1,).
    """

    def __init__(self, design: ForceLoopDesign, params: ModelParams) -> None:
        self.design = design
        self.Q = np.diag(params.q_noise)
        self.R = float(params.r_noise)
        self.reset()

    def reset(self) -> None:
        n = self.design.plant.n
        self.x_hat = np.zeros(n + 1)
        self.P = np.zeros((n + 1, n + 1))

    def step(self, y_k: float, u_prev: float) -> np.ndarray:
        """Update with the measured force y_k [N] and the applied command u_{k-1}; return x_hat_k.

        With u_{k-1} = r_{k-1} - L_r x_hat_{k-1} - p_hat_{k-1}, the prediction
        Phi_sn x_hat + Gamma_sn (u_{k-1} + p_hat_{k-1}) equals Phi_n x_hat + Gamma_n r_{k-1} of
        eq. 3.28; written with the applied command it stays right when L_r is retuned.
        """
        d = self.design
        n = d.plant.n
        x_pred = np.empty(n + 1)
        x_pred[:n] = d.plant.Phi @ self.x_hat[:n] + d.plant.Gamma * (u_prev + self.x_hat[n])  # eq. 3.28
        x_pred[n] = self.x_hat[n]
        P1 = d.Phi_a @ self.P @ d.Phi_a.T + self.Q  # eq. 3.33 (augmented open-loop model)
        PC = P1 @ d.C_a
        K = PC / (d.C_a @ PC + self.R)  # eq. 3.32
        self.P = P1 - np.outer(K, PC)  # eq. 3.34
        y_pred = x_pred[0]  # eq. 3.29
        self.x_hat = x_pred + K * (y_k - y_pred)  # eq. 3.28 (correction)
        return self.x_hat

    @property
    def p_hat(self) -> float:
        """Active state p_hat_k, the disturbance referred to the plant input."""
        return float(self.x_hat[-1])


def kalman_gains(design: ForceLoopDesign, params: ModelParams, n_steps: int) -> np.ndarray:
    """Return the AOB Kalman gains K_0 ... K_{n_steps-1}, shape (n_steps, n + 1).

    They depend only on the model, not on the data (eqs. 3.32-3.34 from P_1 = Q_noise).
    """
    Q = np.diag(params.q_noise)
    R = float(params.r_noise)
    C = design.C_a
    P = np.zeros_like(Q)
    out = np.empty((n_steps, Q.shape[0]))
    for k in range(n_steps):
        P1 = design.Phi_a @ P @ design.Phi_a.T + Q
        PC = P1 @ C
        out[k] = PC / (C @ PC + R)
        P = P1 - np.outer(out[k], PC)
    return out


class ForceController:
    """Explicit force control with state feedback from an AOB (Fig. 3.3).

    ``step(y_k, f_k)`` takes the measured force and the input force f_k [N] and returns the
    command u_k = r_k - L_r x_hat_k - p_hat_k with r_k = L_1 f_k.
    """

    def __init__(self, params: ModelParams, K_sn: float | None = None) -> None:
        self.params = params
        self.design = design_force_loop(params, K_sn)
        self.aob = ActiveObserver(self.design, params)
        self.u_prev = 0.0

    def reset(self) -> None:
        self.aob.reset()
        self.u_prev = 0.0

    def step(self, y_k: float, f_k: float) -> float:
        x_hat = self.aob.step(y_k, self.u_prev)
        n = self.design.plant.n
        r_k = self.design.L_1 * f_k
        u_k = r_k - float(self.design.L_r @ x_hat[:n]) - float(x_hat[n])
        self.u_prev = u_k
        return u_k

    @property
    def K_sn(self) -> float:
        return self.design.K_sn

    def retune(self, K_sn: float) -> None:
        """Update the nominal stiffness (sec. 3.2.3): L_r, Phi_sn, Phi_n and so the Kalman gains.

        The AOB keeps its state estimate and covariance.
        """
        self.design = design_force_loop(self.params, K_sn)
        self.aob.design = self.design


def replay_active_state(
    params: ModelParams, force: np.ndarray, command: np.ndarray, nominal_stiffness: np.ndarray | None = None
) -> np.ndarray:
    """The AOB active state p_hat_k recomputed from a log's force y_k and command u_k, shape (N,).

    The observer starts at rest with P_1 = Q_noise and is retuned wherever ``nominal_stiffness``
    changes; it equals the controller's own p_hat when the model is the controller's.
    """
    y = np.asarray(force, dtype=float)
    u = np.asarray(command, dtype=float)
    n = y.shape[0]
    K_sn = np.full(n, params.nominal_stiffness) if nominal_stiffness is None else np.asarray(nominal_stiffness, float)
    observer = ActiveObserver(design_force_loop(params, float(K_sn[0])) if n else design_force_loop(params), params)
    out = np.empty(n)
    u_prev = 0.0
    current = float(K_sn[0]) if n else params.nominal_stiffness
    for k in range(n):
        if K_sn[k] != current:
            current = float(K_sn[k])
            observer.design = design_force_loop(params, current)
        out[k] = observer.step(y[k], u_prev)[-1]
        u_prev = u[k]
    return out
