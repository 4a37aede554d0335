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

__all__ = [
    "ActiveObserver",
    "ForceController",
    "gain_settled",
    "kalman_gains",
    "replay_active_state",
    "steady_kalman_gain",
]


_SETTLED = 1e-15  # relative change of the Kalman gain below which it is taken as constant


def gain_settled(K: np.ndarray, K_prev: np.ndarray) -> bool:
    """Whether the Kalman gain has stopped changing: max |K - K_prev| <= 1e-15 max |K|."""
    return bool(np.max(np.abs(K - K_prev)) <= _SETTLED * np.max(np.abs(K)))


class ActiveObserver:
    """The AOB of one task axis, with a time-varying Kalman gain started from P_1 = Q_noise, held
    once it has settled to round-off (``gain_settled``), as ``replay_active_state`` holds it.

    State: x_hat = [force, force derivative, delayed inputs..., p_hat], shape (n + 1,).
    """

    def __init__(self, design: ForceLoopDesign, params: ModelParams) -> None:
        self._design = design
        self.Q = np.diag(params.q_noise)
        self.R = float(params.r_noise)
        self.reset()

    def reset(self) -> None:
        n = self.design.plant.n
        self.x_hat = np.zeros(n + 1)
        self.P = np.zeros((n + 1, n + 1))
        self._K_prev: np.ndarray | None = None
        self._K_settled: np.ndarray | None = None

    @property
    def design(self) -> ForceLoopDesign:
        return self._design

    def retune(self, design: ForceLoopDesign) -> None:
        """Use ``design`` from the next step on; x_hat and P are kept, the gains follow the new model."""
        self._design = design
        self._K_prev = self._K_settled = None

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
        K = self._K_settled
        if K is None:  # the gains still change; once settled to round-off they are held (O(n^3) a step saved)
            P1 = d.predict_covariance(self.P, self.Q)  # eq. 3.33 (augmented open-loop model)
            PC = P1 @ d.C_a
            K = PC / (d.C_a @ PC + self.R)  # eq. 3.32
            self.P = P1 - np.outer(K, PC)  # eq. 3.34
            if self._K_prev is not None and gain_settled(K, self._K_prev):
                self._K_settled = K
            self._K_prev = K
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
        P1 = design.predict_covariance(P, Q)
        PC = P1 @ C
        out[k] = PC / (C @ PC + R)
        P = P1 - np.outer(out[k], PC)
    return out


def steady_kalman_gain(design: ForceLoopDesign, params: ModelParams, *, doublings: int = 64) -> np.ndarray:
    """The limit of ``kalman_gains``: K = P C'/(C P C' + R), shape (n + 1,).

    P is the limit of the a-priori covariance of eqs. 3.32-3.34 from P = 0, the stabilising solution of
    P = Phi P Phi' - Phi P C'(C P C' + R)^-1 C P Phi' + Q, found by the structure-preserving doubling
    algorithm (Chu, Fan and Lin, 2005): with A_0 = Phi', G_0 = C'C/R, H_0 = Q,

        W = I + G_k H_k,  A_{k+1} = A_k W^-1 A_k,  G_{k+1} = G_k + A_k W^-1 G_k A_k',
        H_{k+1} = H_k + A_k' H_k W^-1 A_k,

    H_k is the covariance after 2^k steps of the recursion. About a dozen doublings replace the
    recursion's 1200 steps at the thesis parameters, each O(n^3), so a delay of hundreds of samples
    stays cheap. Stops when H no longer changes, at most after ``doublings`` (2^64 steps).
    """
    import scipy.linalg

    A = design.Phi_a.T.copy()
    C = design.C_a
    R = float(params.r_noise)
    G = np.outer(C, C) / R
    H = np.diag(np.asarray(params.q_noise, dtype=float))
    eye = np.eye(A.shape[0])
    for _ in range(doublings):
        W = scipy.linalg.lu_factor(eye + G @ H)
        WA, WG = scipy.linalg.lu_solve(W, A), scipy.linalg.lu_solve(W, G)
        H_next = H + A.T @ H @ WA
        G = G + A @ WG @ A.T
        A = A @ WA
        H_next = 0.5 * (H_next + H_next.T)  # symmetric in exact arithmetic; keep it so
        settled = np.max(np.abs(H_next - H)) <= 1e-15 * np.max(np.abs(H_next))
        H = H_next
        if settled:
            break
    PC = H @ C
    return PC / (C @ PC + R)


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
        self.aob.retune(self.design)


def replay_active_state(
    params: ModelParams, force: np.ndarray, command: np.ndarray, nominal_stiffness: np.ndarray | None = None
) -> np.ndarray:
    """The AOB active state p_hat_k recomputed from a log's force y_k and command u_k, shape (N,).

    The observer starts at rest with P_1 = Q_noise and is retuned wherever ``nominal_stiffness``
    changes; it equals the controller's own p_hat (to round-off) when the model is the controller's.

    The AOB is linear with gains that do not depend on the data: x_hat_k = A_k x_hat_{k-1} +
    B_k u_{k-1} + K_k y_k with A_k = (I - K_k C_a) Phi_a and B_k = (I - K_k C_a) [Gamma; 0]. While
    the gains still change (eqs. 3.32-3.34) the observer is stepped sample by sample, exactly as
    ``ActiveObserver.step``; once they have settled to round-off the rest of the stretch of constant
    K_sn is a time-invariant recursion, run as first-order ``lfilter`` passes on the Schur form of A.
    """
    y = np.asarray(force, dtype=np.float64)
    u = np.asarray(command, dtype=np.float64)
    n = y.shape[0]
    K_sn = np.full(n, params.nominal_stiffness) if nominal_stiffness is None else np.asarray(nominal_stiffness, float)
    out = np.empty(n)
    if n == 0:
        return out
    Q = np.diag(params.q_noise)
    R = float(params.r_noise)
    design = design_force_loop(params, float(K_sn[0]))
    x_hat = np.zeros(design.plant.n + 1)
    P = np.zeros_like(Q)
    edges = np.flatnonzero(K_sn[1:] != K_sn[:-1]) + 1
    for start, stop in zip([0, *edges.tolist()], [*edges.tolist(), n], strict=True):
        if start > 0:
            design = design_force_loop(params, float(K_sn[start]))
        x_hat, P = _replay_stretch(design, Q, R, y, u, start, stop, x_hat, P, out)
    return out


def _replay_stretch(
    design: ForceLoopDesign,
    Q: np.ndarray,
    R: float,
    y: np.ndarray,
    u: np.ndarray,
    start: int,
    stop: int,
    x_hat: np.ndarray,
    P: np.ndarray,
    out: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Replay samples start..stop-1 with one design into ``out``; return the final x_hat and P."""
    nx = design.plant.n
    Phi, Gamma, C_a = design.plant.Phi, design.plant.Gamma, design.C_a
    K_prev = None
    k = start
    while k < stop:  # the same operations as ActiveObserver.step
        u_prev = u[k - 1] if k > 0 else 0.0
        x_pred = np.empty(nx + 1)
        x_pred[:nx] = Phi @ x_hat[:nx] + Gamma * (u_prev + x_hat[nx])  # eq. 3.28
        x_pred[nx] = x_hat[nx]
        P1 = design.predict_covariance(P, Q)  # eq. 3.33
        PC = P1 @ C_a
        K = PC / (C_a @ PC + R)  # eq. 3.32
        P = P1 - np.outer(K, PC)  # eq. 3.34
        x_hat = x_pred + K * (y[k] - x_pred[0])
        out[k] = x_hat[nx]
        k += 1
        if K_prev is not None and gain_settled(K, K_prev):
            break
        K_prev = K
    if k < stop:
        x_hat = _replay_settled(design, K, y, u, k, stop, x_hat, out)
    return x_hat, P


def _replay_settled(
    design: ForceLoopDesign,
    K: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    start: int,
    stop: int,
    x_hat: np.ndarray,
    out: np.ndarray,
) -> np.ndarray:
    """x_hat_k = A x_hat_{k-1} + B u_{k-1} + K y_k for k = start..stop-1 (start >= 1) with a constant
    gain K; p_hat into ``out``, the last x_hat returned.

    With A = U T U^H (complex Schur, T upper-triangular) the states xi = U^H x_hat follow
    xi_i,k = T_ii xi_i,k-1 + sum_{j>i} T_ij xi_j,k-1 + beta_i u_{k-1} + kappa_i y_k: one first-order
    pass per state, from the last up, over blocks of samples with the filter states carried over.
    """
    from scipy.linalg import schur  # imported here: scipy.signal takes most of a second
    from scipy.signal import lfilter

    m = K.shape[0]
    IKC = np.eye(m) - np.outer(K, design.C_a)
    A = IKC @ design.Phi_a
    B = IKC @ np.append(design.plant.Gamma, 0.0)
    T, U = schur(A.astype(complex), output="complex")
    UH = U.conj().T
    beta, kappa = UH @ B, UH @ K
    xi_last = UH @ x_hat  # xi_{k-1} at the start of each block
    z = [np.array([T[i, i] * xi_last[i]]) for i in range(m)]  # lfilter states
    for b0 in range(start, stop, _REPLAY_BLOCK):
        b1 = min(b0 + _REPLAY_BLOCK, stop)
        u_prev, y_blk = u[b0 - 1 : b1 - 1], y[b0:b1]
        xi: list[np.ndarray | None] = [None] * m
        for i in range(m - 1, -1, -1):
            q = beta[i] * u_prev + kappa[i] * y_blk
            for j in range(i + 1, m):
                if T[i, j] != 0.0:
                    prev = np.empty(b1 - b0, dtype=complex)
                    prev[0] = xi_last[j]
                    prev[1:] = xi[j][:-1]  # type: ignore[index]
                    q += T[i, j] * prev
            xi[i], z[i] = lfilter([1.0], [1.0, -T[i, i]], q, zi=z[i])
        xi_last = np.array([row[-1] for row in xi])  # type: ignore[index]
        p_hat = U[m - 1, 0] * xi[0]
        for i in range(1, m):
            p_hat += U[m - 1, i] * xi[i]
        out[b0:b1] = p_hat.real
    return np.real(U @ xi_last)


_REPLAY_BLOCK = 1 << 15
