"""Exact discretisation of G(s) = K_s e^(-s T_d) / (s (s + K_D)) (thesis eqs. 3.12-3.26, 4.10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from stiffcli.errors import ModelError, StiffcliError
from stiffcli.model.params import ModelParams
from stiffcli.model.plant import discretize, force_block, stiffness_sensitivity
from tests.reference_models import reference_plant

T_S = 0.0012
K_D = 10.0


def _step_response(t: np.ndarray, K_s: float, K_D: float) -> np.ndarray:
    """Continuous unit-step response of K_s / (s (s + K_D)), zero for t < 0."""
    tp = np.maximum(t, 0.0)
    return K_s * (tp / K_D - (1.0 - np.exp(-K_D * tp)) / K_D**2)


@pytest.mark.parametrize("K_s", [250.0, 1000.0, 6000.0])
@pytest.mark.parametrize(("K_D", "T_s"), [(10.0, 0.0012), (15.0, 0.002)])
def test_phi_d1_is_expm_of_augmented_matrix(K_s, K_D, T_s):
    A = np.array([[0.0, 1.0], [0.0, -K_D]])
    B = np.array([[0.0], [K_s]])
    aug = np.block([[A, B], [np.zeros((1, 3))]])
    E = expm(aug * T_s)  # [[Phi_1, Gamma_1], [0, 1]]
    plant = discretize(K_s, K_D=K_D, T_s=T_s, d=1)
    assert plant.n == 3
    # The first two rows are the ZOH solution over one sample; the third row stores u_{k-1},
    # which is fed by Gamma and forgotten by Phi.
    np.testing.assert_allclose(plant.Phi[:2], E[:2], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(plant.Phi[2], np.zeros(3))
    np.testing.assert_array_equal(plant.Gamma, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(plant.C, [1.0, 0.0, 0.0])


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("K_s", [300.0, 4000.0])
def test_delayed_model_matches_independent_construction(d, K_s):
    Phi_ref, Gamma_ref = reference_plant(K_s, K_D, T_S, d)
    plant = discretize(K_s, K_D=K_D, T_s=T_S, d=d)
    assert plant.Phi.shape == (2 + d, 2 + d)
    assert plant.n == 2 + d
    np.testing.assert_allclose(plant.Phi, Phi_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(plant.Gamma, Gamma_ref)


@pytest.mark.parametrize("d", [1, 2, 3])
def test_pulse_response_matches_continuous_solution_with_delay(d):
    """A one-sample command pulse acts on the continuous plant over [d T_s, (d+1) T_s)."""
    K_s = 1500.0
    plant = discretize(K_s, K_D=K_D, T_s=T_S, d=d)
    N = 60
    x = np.zeros(plant.n)
    y = np.empty(N)
    for k in range(N):
        y[k] = plant.C @ x
        x = plant.Phi @ x + plant.Gamma * (1.0 if k == 0 else 0.0)
    t = np.arange(N) * T_S
    y_ref = _step_response(t - d * T_S, K_s, K_D) - _step_response(t - (d + 1) * T_S, K_s, K_D)
    np.testing.assert_allclose(y, y_ref, rtol=1e-9, atol=1e-15)
    # The force does not move before the delayed input has acted for one sample.
    assert np.all(y[: d + 1] == 0.0)
    assert y[d + 1] > 0.0


@pytest.mark.parametrize("K_s", [100.0, 1000.0, 6000.0])
def test_third_column_matches_corrected_closed_forms(K_s):
    plant = discretize(K_s, K_D=K_D, T_s=T_S)
    e = math.exp(-K_D * T_S)
    phi13 = K_s * (K_D * T_S + e - 1.0) / K_D**2
    phi23 = K_s * (1.0 - e) / K_D
    assert plant.Phi[0, 2] == pytest.approx(phi13, rel=1e-10)
    assert plant.Phi[1, 2] == pytest.approx(phi23, rel=1e-12)
    # The force block does not depend on the stiffness.
    assert plant.Phi[0, 1] == pytest.approx((1.0 - e) / K_D, rel=1e-12)
    assert plant.Phi[1, 1] == pytest.approx(e, rel=1e-14)
    assert plant.Phi[0, 0] == 1.0 and plant.Phi[1, 0] == 0.0


def test_phi13_is_positive_unlike_printed_eq_3_25():
    K_s = 1000.0
    plant = discretize(K_s, K_D=K_D, T_s=T_S)
    printed = K_s * (T_S + math.exp(-K_D * T_S) - 1.0) / K_D
    assert printed < 0.0  # the typeset formula: the force would first move against the command
    assert plant.Phi[0, 2] > 0.0
    assert plant.Phi[1, 2] > 0.0


def test_small_kd_tends_to_double_integrator():
    """K_D -> 0: y'' = K_s u gives [[1, T, K_s T^2/2], [0, 1, K_s T]]."""
    K_s = 2000.0
    expected = np.array([[1.0, T_S, K_s * T_S**2 / 2], [0.0, 1.0, K_s * T_S], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(discretize(K_s, K_D=0.0, T_s=T_S).Phi, expected, rtol=1e-14, atol=0)
    # Small K_D: the Taylor series of the exact entries (where the naive formula cancels badly).
    kd = 1e-3
    phi = discretize(K_s, K_D=kd, T_s=T_S).Phi
    phi13 = K_s * (T_S**2 / 2 - kd * T_S**3 / 6 + kd**2 * T_S**4 / 24)
    phi23 = K_s * (T_S - kd * T_S**2 / 2 + kd**2 * T_S**3 / 6)
    assert phi[0, 2] == pytest.approx(phi13, rel=1e-8)
    assert phi[1, 2] == pytest.approx(phi23, rel=1e-12)


@pytest.mark.parametrize(("K_D", "T_s"), [(10.0, 0.0012), (15.0, 0.002), (0.5, 0.01)])
def test_force_block_is_expm_of_A(K_D, T_s):
    a, c = force_block(K_D, T_s)
    E = expm(np.array([[0.0, 1.0], [0.0, -K_D]]) * T_s)
    np.testing.assert_allclose([[1.0, a], [0.0, c]], E, rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("d", [1, 2, 3])
def test_stiffness_sensitivity_is_derivative_of_phi(d):
    T = stiffness_sensitivity(K_D=K_D, T_s=T_S, d=d)
    K, h = 1000.0, 1.0
    fd = (discretize(K + h, K_D=K_D, T_s=T_S, d=d).Phi - discretize(K - h, K_D=K_D, T_s=T_S, d=d).Phi) / (2 * h)
    np.testing.assert_allclose(T, fd, rtol=1e-7, atol=1e-14)
    # Only the third column (the one multiplying the oldest delayed input) depends on K_s.
    others = np.delete(T, 2, axis=1)
    np.testing.assert_array_equal(others, np.zeros_like(others))
    assert np.all(T[:2, 2] > 0.0)
    np.testing.assert_array_equal(T[2:, 2], np.zeros(d))
    # Phi is affine in K_s with that slope (eq. 4.9).
    Phi0 = discretize(0.0, K_D=K_D, T_s=T_S, d=d).Phi
    np.testing.assert_allclose(discretize(3700.0, K_D=K_D, T_s=T_S, d=d).Phi, Phi0 + 3700.0 * T, rtol=1e-12)


def test_stiffness_sensitivity_against_expm_derivative():
    """dPhi/dK_s from the theory: the input column of expm for K_s = 1."""
    T = stiffness_sensitivity(K_D=K_D, T_s=T_S)
    Phi_unit, _ = reference_plant(1.0, K_D, T_S, 1)
    np.testing.assert_allclose(T[:2, 2], Phi_unit[:2, 2], rtol=1e-10)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"T_s": 0.0}, "ts must be positive"),
        ({"T_s": -0.001}, "ts must be positive"),
        ({"T_s": float("nan")}, "ts must be a finite number"),
        ({"T_s": float("inf")}, "ts must be a finite number"),
        ({"K_D": -1.0}, "kd must be non-negative"),
        ({"K_D": float("nan")}, "kd must be a finite number"),
        ({"K_s": -5.0}, "stiffness must be non-negative"),
        ({"K_s": float("nan")}, "stiffness must be a finite number"),
        ({"d": 0}, "input delay must be a whole number"),
        ({"d": -2}, "input delay must be a whole number"),
        ({"d": 1.5}, "input delay must be a whole number"),
    ],
)
def test_discretize_rejects_bad_parameters(kwargs, match):
    args = {"K_s": 1000.0, "K_D": K_D, "T_s": T_S, "d": 1} | kwargs
    K_s = args.pop("K_s")
    with pytest.raises(ModelError, match=match) as info:
        discretize(K_s, **args)
    assert isinstance(info.value, StiffcliError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("d", [float("nan"), float("inf")])
def test_discretize_rejects_non_finite_delay(d):
    with pytest.raises(ModelError, match="input delay"):
        discretize(1000.0, K_D=K_D, T_s=T_S, d=d)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ts": 0.0}, "ts must be a positive number"),
        ({"ts": -0.0012}, "ts must be a positive number"),
        ({"ts": float("nan")}, "ts must be a positive number"),
        ({"tau_f": 0.0}, "tau_f must be a positive number"),
        ({"nominal_stiffness": float("nan")}, "nominal_stiffness must be a positive number"),
        ({"r_noise": -1.0}, "r_noise must be a positive number"),
        ({"kd": -1.0}, "kd must be a non-negative number"),
        ({"kd": float("nan")}, "kd must be a non-negative number"),
        ({"delay": 0}, "delay must be a whole number"),
        ({"delay": 1.0}, "delay must be a whole number"),
        ({"q_noise": (1e-4, 1e-12, 1e-4)}, "q_noise needs 4 values"),
        ({"q_noise": (1e-4, float("nan"), 1e-12, 1e-4)}, "q_noise entries must be non-negative"),
        ({"q_noise": (1e-4, -1.0, 1e-12, 1e-4)}, "q_noise entries must be non-negative"),
    ],
)
def test_model_params_reject_bad_values(kwargs, match):
    with pytest.raises(ModelError, match=match):
        ModelParams(**kwargs)


def test_model_params_q_noise_length_follows_delay():
    params = ModelParams(delay=2, q_noise=[1e-4, 1e-12, 1e-12, 1e-12, 1e-4])
    assert params.q_noise == (1e-4, 1e-12, 1e-12, 1e-12, 1e-4)  # stored as a tuple of floats
    with pytest.raises(ModelError, match="q_noise needs 5 values"):
        ModelParams(delay=2)


@pytest.mark.parametrize("delay", [1, 2, 9])
def test_advance_is_phi_x_plus_gamma_u_for_each_row_stiffness(delay):
    from stiffcli.model.plant import advance

    rng = np.random.default_rng(delay)
    K = np.array([100.0, 800.0, 6000.0])
    x, u = rng.standard_normal((3, 2 + delay)), rng.standard_normal(3)
    got = advance(x, u, K, K_D=10.0, T_s=0.0012)
    for row, K_s in enumerate(K):
        plant = discretize(float(K_s), K_D=10.0, T_s=0.0012, d=delay)
        np.testing.assert_allclose(got[row], plant.Phi @ x[row] + plant.Gamma * u[row], rtol=1e-14, atol=1e-16)
