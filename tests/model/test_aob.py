"""Active observer and force controller (thesis eqs. 3.27-3.36, with the corrected eq. 3.33)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import stiffcli.model.aob as aob
from stiffcli.model.aob import ActiveObserver, ForceController, kalman_gains, replay_active_state
from stiffcli.model.controller import design_force_loop
from stiffcli.model.params import ModelParams
from tests.reference_models import reference_plant

Q_THESIS = (1e-6, 1e-12, 1e-12, 1e-5)


def _augmented(K_sn: float, params: ModelParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open-loop augmented model [[Phi, Gamma], [0, 1]], its input column and C, from theory."""
    Phi, Gamma = reference_plant(K_sn, params.kd, params.ts, params.delay)
    n = Phi.shape[0]
    Phi_a = np.zeros((n + 1, n + 1))
    Phi_a[:n, :n] = Phi
    Phi_a[:n, n] = Gamma
    Phi_a[n, n] = 1.0
    Gamma_a = np.append(Gamma, 0.0)
    C_a = np.eye(n + 1)[0]
    return Phi_a, Gamma_a, C_a


def _steady_gain(Phi_a: np.ndarray, C_a: np.ndarray, Q: np.ndarray, R: float) -> np.ndarray:
    """Steady Kalman gain of the filtering DARE, P the a-priori covariance.

    P = A P A' - A P C' (C P C' + R)^-1 C P A' + Q is the control DARE of (A', C').
    """
    P = scipy.linalg.solve_discrete_are(Phi_a.T, C_a[:, None], Q, np.array([[R]]))
    residual = Phi_a @ P @ Phi_a.T - np.outer(Phi_a @ P @ C_a, C_a @ P @ Phi_a.T) / (C_a @ P @ C_a + R) + Q - P
    assert np.max(np.abs(residual)) < 1e-12 * max(1.0, np.max(np.abs(P)))
    return P @ C_a / (C_a @ P @ C_a + R)


@pytest.mark.parametrize(
    ("K_sn", "delay", "q_noise"),
    [
        (1000.0, 1, Q_THESIS),
        (3000.0, 1, (1e-4, 1e-12, 1e-12, 1e-4)),
        (500.0, 2, (1e-5, 1e-12, 1e-12, 1e-12, 1e-5)),
    ],
)
def test_kalman_gains_converge_to_dare_solution(K_sn, delay, q_noise):
    params = ModelParams(nominal_stiffness=K_sn, delay=delay, q_noise=q_noise)
    design = design_force_loop(params)
    Phi_a, _, C_a = _augmented(K_sn, params)
    np.testing.assert_allclose(design.Phi_a, Phi_a, rtol=1e-12, atol=1e-15)
    K_ss = _steady_gain(Phi_a, C_a, np.diag(q_noise), params.r_noise)
    gains = kalman_gains(design, params, 5000)
    assert gains.shape == (5000, 3 + delay)
    np.testing.assert_allclose(gains[-1], K_ss, rtol=1e-6, atol=1e-12)
    # The time-varying gain starts from P_1 = Q_noise (eq. 3.33 with P_0 = 0).
    Q = np.diag(q_noise)
    np.testing.assert_allclose(gains[0], Q @ C_a / (C_a @ Q @ C_a + params.r_noise), rtol=1e-12)


def test_steady_gain_for_thesis_parameters_matches_notes():
    params = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    design = design_force_loop(params)
    K_ss = _steady_gain(design.Phi_a, design.C_a, np.diag(Q_THESIS), 1.0)
    np.testing.assert_allclose(K_ss, [0.0236, 0.235, 0.0031, 0.0031], rtol=0.01)
    gains = kalman_gains(design, params, 3000)
    np.testing.assert_allclose(gains[-1], [0.0236, 0.235, 0.0031, 0.0031], rtol=0.01)
    # With the printed eq. 3.33 (closed-loop Phi_n) the active-state gain would be exactly 0.
    assert gains[-1][-1] > 1e-3


def test_observer_uses_the_time_varying_gains_in_order():
    """The AOB is linear and starts at zero: an innovation of 1 at step k returns K_k."""
    params = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    design = design_force_loop(params)
    gains = kalman_gains(design, params, 40)
    for k in (0, 1, 7, 39):
        aob = ActiveObserver(design, params)
        for _ in range(k):
            aob.step(0.0, 0.0)
        np.testing.assert_allclose(aob.step(1.0, 0.0), gains[k], rtol=1e-12, atol=0)


@pytest.mark.parametrize("delay", [1, 2])
def test_observer_update_matches_textbook_kalman_filter(delay):
    q = (1e-5, 1e-12) + (1e-12,) * delay + (1e-5,)
    params = ModelParams(nominal_stiffness=700.0, delay=delay, q_noise=q)
    design = design_force_loop(params)
    Phi_a, Gamma_a, C_a = _augmented(700.0, params)
    Q, R = np.diag(q), params.r_noise
    rng = np.random.default_rng(7)
    y = rng.normal(0.0, 1.0, 200)
    u = rng.normal(0.0, 2.0, 200)
    aob = ActiveObserver(design, params)
    x = np.zeros(3 + delay)
    P = np.zeros((3 + delay, 3 + delay))
    for k in range(200):
        x_pred = Phi_a @ x + Gamma_a * u[k]  # p_hat enters the plant with the command
        P1 = Phi_a @ P @ Phi_a.T + Q
        K = P1 @ C_a / (C_a @ P1 @ C_a + R)
        x = x_pred + K * (y[k] - C_a @ x_pred)
        P = (np.eye(3 + delay) - np.outer(K, C_a)) @ P1
        np.testing.assert_allclose(aob.step(y[k], u[k]), x, rtol=1e-9, atol=1e-12)
    assert aob.p_hat == aob.x_hat[-1]
    assert aob.p_hat == pytest.approx(x[-1], rel=1e-9)


def test_controller_matches_printed_closed_loop_form_of_eq_3_28():
    """With u = r - L_r x_hat - p_hat, the AOB prediction equals Phi_n x_hat + Gamma_n r (eq. 3.28)."""
    params = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    ctrl = ForceController(params)
    design = ctrl.design
    n = design.plant.n
    Phi_n = np.zeros((n + 1, n + 1))
    Phi_n[:n, :n] = design.plant.Phi - np.outer(design.plant.Gamma, design.L_r)  # eq. 3.30
    Phi_n[n, n] = 1.0
    Gamma_n = np.append(design.plant.Gamma, 0.0)  # eq. 3.31
    gains = kalman_gains(design, params, 300)
    rng = np.random.default_rng(11)
    y = rng.normal(-2.0, 0.5, 300)
    f = rng.normal(-3.0, 1.0, 300)
    x = np.zeros(n + 1)
    r_prev = 0.0
    for k in range(300):
        x_pred = Phi_n @ x + Gamma_n * r_prev
        x = x_pred + gains[k] * (y[k] - x_pred[0])  # eqs. 3.28, 3.29
        u = ctrl.step(y[k], f[k])
        np.testing.assert_allclose(ctrl.aob.x_hat, x, rtol=1e-9, atol=1e-12)
        r_prev = design.L_1 * f[k]
        assert u == pytest.approx(r_prev - design.L_r @ x[:n] - x[n], rel=1e-9, abs=1e-12)


def test_active_state_estimates_a_constant_input_disturbance():
    """Plant input u + p: the AOB's p_hat converges to +p and the force still tracks f."""
    params = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    ctrl = ForceController(params)
    Phi, Gamma = reference_plant(1000.0, params.kd, params.ts, 1)
    p, f = 0.7, -5.0
    x = np.zeros(3)
    for _ in range(int(3.0 / params.ts)):
        u = ctrl.step(x[0], f)
        x = Phi @ x + Gamma * (u + p)
    assert ctrl.aob.p_hat == pytest.approx(p, rel=1e-4)
    assert x[0] == pytest.approx(f, abs=1e-4)


def test_retune_changes_gains_and_keeps_state_estimate():
    params = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    ctrl = ForceController(params)
    rng = np.random.default_rng(3)
    for y in rng.normal(-1.0, 0.1, 50):
        ctrl.step(y, -2.0)
    x_before = ctrl.aob.x_hat.copy()
    P_before = ctrl.aob.P.copy()
    u_prev = ctrl.u_prev
    ctrl.retune(2500.0)
    assert ctrl.K_sn == 2500.0
    np.testing.assert_array_equal(ctrl.design.L_r, design_force_loop(params, 2500.0).L_r)
    assert not np.allclose(ctrl.design.L_r, design_force_loop(params, 1000.0).L_r)
    np.testing.assert_array_equal(ctrl.aob.x_hat, x_before)
    np.testing.assert_array_equal(ctrl.aob.P, P_before)
    assert ctrl.u_prev == u_prev
    # The next prediction uses the new nominal plant Phi_sn(2500).
    Phi_a, Gamma_a, C_a = _augmented(2500.0, params)
    P1 = Phi_a @ P_before @ Phi_a.T + np.diag(Q_THESIS)
    K = P1 @ C_a / (C_a @ P1 @ C_a + 1.0)
    x_pred = Phi_a @ x_before + Gamma_a * u_prev
    ctrl.step(-1.0, -2.0)
    np.testing.assert_allclose(ctrl.aob.x_hat, x_pred + K * (-1.0 - x_pred[0]), rtol=1e-9, atol=1e-12)


def test_reset_returns_to_rest():
    params = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    ctrl = ForceController(params)
    first = [ctrl.step(y, -1.0) for y in (0.0, 0.1, 0.3)]
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.aob.x_hat, np.zeros(4))
    np.testing.assert_array_equal(ctrl.aob.P, np.zeros((4, 4)))
    assert ctrl.u_prev == 0.0
    assert [ctrl.step(y, -1.0) for y in (0.0, 0.1, 0.3)] == first


# --- replay_active_state: the observer run over a log ------------------------------------------------


def _observer_loop(params: ModelParams, y: np.ndarray, u: np.ndarray, K_sn: np.ndarray) -> np.ndarray:
    """The AOB stepped sample by sample, retuned where K_sn changes (the definition of the replay)."""
    observer = ActiveObserver(design_force_loop(params, float(K_sn[0])), params)
    out, u_prev = np.empty(len(y)), 0.0
    for k in range(len(y)):
        if k > 0 and K_sn[k] != K_sn[k - 1]:
            observer.retune(design_force_loop(params, float(K_sn[k])))
        out[k] = observer.step(y[k], u_prev)[-1]
        u_prev = u[k]
    return out


@pytest.mark.parametrize(
    ("K_sn", "delay", "q_noise"),
    [
        (200.0, 1, Q_THESIS),
        (1000.0, 1, (1e-4, 1e-12, 1e-12, 1e-4)),
        (5000.0, 2, (1e-5, 1e-12, 1e-12, 1e-12, 1e-5)),
    ],
)
def test_replay_equals_the_observer_stepped_sample_by_sample(K_sn, delay, q_noise, monkeypatch):
    """Once the gains have settled the replay runs as a time-invariant filter: the same p_hat to round-off,
    through two retunes (the covariance carries over, the gains settle again)."""
    params = ModelParams(nominal_stiffness=K_sn, delay=delay, q_noise=q_noise)
    rng = np.random.default_rng(int(K_sn) + delay)
    N = 12_000
    y = np.cumsum(rng.normal(scale=0.05, size=N)) + rng.normal(scale=0.04, size=N)
    u = rng.normal(scale=0.1, size=N)
    nominal = np.full(N, K_sn)
    nominal[5000:] = 2.5 * K_sn
    nominal[9000:] = K_sn
    settled = []
    original = aob._replay_settled
    monkeypatch.setattr(aob, "_replay_settled", lambda *a: settled.append(a[5] - a[4]) or original(*a))
    got = replay_active_state(params, y, u, nominal)
    want = _observer_loop(params, y, u, nominal)
    assert np.max(np.abs(got - want)) <= 1e-10 * np.max(np.abs(want))
    assert len(settled) == 3 and min(settled) > 0  # every stretch ends in the settled path
    monkeypatch.setattr(aob, "_REPLAY_BLOCK", 97)  # block boundaries change nothing
    np.testing.assert_array_equal(replay_active_state(params, y, u, nominal), got)


def test_replay_of_an_empty_or_one_sample_log():
    params = ModelParams()
    assert replay_active_state(params, np.empty(0), np.empty(0)).shape == (0,)
    one = replay_active_state(params, np.array([0.7]), np.array([0.1]))
    np.testing.assert_array_equal(one, _observer_loop(params, np.array([0.7]), np.array([0.1]), np.array([1000.0])))


@pytest.mark.parametrize(
    ("K_sn", "delay", "q_noise"),
    [
        (200.0, 1, Q_THESIS),
        (1000.0, 1, (1e-4, 1e-12, 1e-12, 1e-4)),
        (5000.0, 3, (1e-5, 1e-12, 1e-12, 1e-12, 1e-12, 1e-5)),
    ],
)
def test_the_doubled_steady_gain_is_the_limit_of_the_recursion_and_solves_the_dare(K_sn, delay, q_noise):
    params = ModelParams(nominal_stiffness=K_sn, delay=delay, q_noise=q_noise)
    design = design_force_loop(params)
    K = aob.steady_kalman_gain(design, params)
    np.testing.assert_allclose(K, kalman_gains(design, params, 20_000)[-1], rtol=1e-9)
    np.testing.assert_allclose(K, _steady_gain(design.Phi_a, design.C_a, np.diag(q_noise), params.r_noise), rtol=1e-9)


def test_the_observer_holds_its_gain_once_settled_and_follows_a_retune():
    params = ModelParams(nominal_stiffness=1000.0, q_noise=(1e-4, 1e-12, 1e-12, 1e-4))
    observer = ActiveObserver(design_force_loop(params), params)
    for _ in range(3000):
        observer.step(0.0, 0.0)
    P_held = observer.P.copy()
    observer.step(0.0, 0.0)
    np.testing.assert_array_equal(observer.P, P_held)  # no covariance step once the gain is held
    observer.retune(design_force_loop(params, 3000.0))
    observer.step(0.0, 0.0)
    assert np.max(np.abs(observer.P - P_held)) > 0  # a new model: the recursion runs again


def test_the_sparse_covariance_step_equals_the_dense_one():
    params = ModelParams(nominal_stiffness=800.0, delay=7, q_noise=(1e-4, 1e-12) + (1e-12,) * 7 + (1e-4,))
    design = design_force_loop(params)
    rng = np.random.default_rng(7)
    M = rng.standard_normal((10, 10))
    P, Q = M @ M.T, np.diag(params.q_noise)
    np.testing.assert_allclose(
        design.predict_covariance(P, Q), design.Phi_a @ P @ design.Phi_a.T + Q, rtol=1e-13, atol=1e-13
    )
