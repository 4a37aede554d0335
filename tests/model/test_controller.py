"""State feedback for the critically damped force loop (thesis sec. 3.2.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stiffcli.errors import ModelError
from stiffcli.model.controller import ackermann, design_force_loop, desired_poles
from stiffcli.model.params import ModelParams
from stiffcli.model.plant import discretize
from tests.reference_models import place_by_charpoly, reference_plant


def _params(K_sn: float = 1000.0, delay: int = 1) -> ModelParams:
    return ModelParams(nominal_stiffness=K_sn, delay=delay, q_noise=(1e-6, 1e-12) + (1e-12,) * delay + (1e-5,))


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_desired_poles_are_critically_damped_pair_and_deadbeat_delays(delay):
    params = ModelParams(delay=delay, q_noise=(1e-4, 1e-12) + (1e-12,) * delay + (1e-4,), tau_f=0.03)
    poles = desired_poles(params)
    p = math.exp(-params.ts / params.tau_f)
    assert poles.shape == (2 + delay,)
    assert poles[0] == pytest.approx(p, rel=1e-15) and poles[1] == pytest.approx(p, rel=1e-15)
    np.testing.assert_array_equal(poles[2:], np.zeros(delay))


@pytest.mark.parametrize("delay", [1, 2])
@pytest.mark.parametrize("K_sn", [200.0, 1000.0, 5000.0])
def test_closed_loop_eigenvalues_are_the_desired_poles(K_sn, delay):
    params = _params(K_sn, delay)
    design = design_force_loop(params)
    Phi, Gamma = design.plant.Phi, design.plant.Gamma
    Phi_cl = Phi - np.outer(Gamma, design.L_r)
    np.testing.assert_allclose(design.Phi_n, Phi_cl, rtol=1e-14, atol=1e-15)
    poles = desired_poles(params)
    # Characteristic polynomial: well conditioned even for the double pole.
    np.testing.assert_allclose(np.poly(Phi_cl), np.poly(poles), rtol=0, atol=1e-12)
    # Eigenvalues of a defective double pole are only accurate to ~sqrt(eps).
    eig = np.sort_complex(np.linalg.eigvals(Phi_cl))
    np.testing.assert_allclose(eig, np.sort_complex(poles.astype(complex)), atol=1e-6)
    # Critically damped: the double pole is not split into a complex pair by much.
    assert np.max(np.abs(eig.imag)) < 1e-6


@pytest.mark.parametrize("delay", [1, 2])
@pytest.mark.parametrize("K_sn", [300.0, 1000.0, 6000.0])
def test_L_r_equals_independent_pole_placement(K_sn, delay):
    params = _params(K_sn, delay)
    Phi, Gamma = reference_plant(K_sn, params.kd, params.ts, delay)
    L_ref = place_by_charpoly(Phi, Gamma, desired_poles(params))
    design = design_force_loop(params)
    np.testing.assert_allclose(design.L_r, L_ref, rtol=1e-8, atol=1e-12)


def test_L_r_for_K_sn_1000_matches_thesis_notes():
    design = design_force_loop(_params(1000.0))
    np.testing.assert_allclose(design.L_r, [0.4838, 0.0340, 0.0407], rtol=0, atol=1e-4)
    assert design.L_1 == design.L_r[0]
    assert design.K_sn == 1000.0


@pytest.mark.parametrize("delay", [1, 2])
@pytest.mark.parametrize("K_sn", [200.0, 1000.0, 5000.0])
def test_dc_gain_from_f_to_y_is_one(K_sn, delay):
    design = design_force_loop(_params(K_sn, delay))
    n = design.plant.n
    Phi_cl = design.plant.Phi - np.outer(design.plant.Gamma, design.L_r)
    x_ss = np.linalg.solve(np.eye(n) - Phi_cl, design.plant.Gamma * design.L_1)
    assert design.plant.C @ x_ss == pytest.approx(1.0, abs=1e-12)
    # At rest the force rate and the stored commands are zero: the plant integrates its input.
    np.testing.assert_allclose(x_ss[1:], np.zeros(n - 1), atol=1e-12)


def test_step_response_tracks_without_steady_state_error():
    params = _params(1000.0)
    design = design_force_loop(params)
    Phi_cl = design.Phi_n
    x = np.zeros(3)
    f = -5.0
    for _ in range(int(2.0 / params.ts)):  # 2 s is ~44 time constants
        x = Phi_cl @ x + design.plant.Gamma * design.L_1 * f
    assert x[0] == pytest.approx(f, abs=1e-9)


def test_ackermann_places_poles_of_a_random_controllable_system():
    rng = np.random.default_rng(42)
    Phi = rng.standard_normal((4, 4))
    Gamma = rng.standard_normal(4)
    poles = np.array([0.5, -0.2, 0.1 + 0.3j, 0.1 - 0.3j])
    L = ackermann(Phi, Gamma, poles)
    assert L.shape == (4,)
    assert np.isrealobj(L)
    eig = np.linalg.eigvals(Phi - np.outer(Gamma, L))
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(poles), atol=1e-9)


@pytest.mark.parametrize(
    ("Phi", "Gamma"),
    [
        (np.diag([0.5, 0.9]), np.array([1.0, 0.0])),
        (np.eye(3), np.array([1.0, 1.0, 0.0])),
        # K_s = 0: the command reaches only the delay line, never the force.
        (discretize(0.0, K_D=10.0, T_s=0.0012).Phi, discretize(0.0, K_D=10.0, T_s=0.0012).Gamma),
    ],
)
def test_ackermann_rejects_uncontrollable_pair(Phi, Gamma):
    n = Phi.shape[0]
    with pytest.raises(ModelError, match="not controllable"):
        ackermann(Phi, Gamma, np.full(n, 0.5))


@pytest.mark.parametrize("K_sn", [0.0, -100.0, float("nan"), float("inf")])
def test_design_rejects_bad_nominal_stiffness(K_sn):
    with pytest.raises(ModelError, match="nominal stiffness must be positive"):
        design_force_loop(_params(), K_sn)


@pytest.mark.parametrize("delay", [1, 2])
def test_augmented_model_is_open_loop_plant_plus_constant_disturbance(delay):
    params = _params(800.0, delay)
    design = design_force_loop(params)
    n = 2 + delay
    Phi, Gamma = reference_plant(800.0, params.kd, params.ts, delay)
    expected = np.zeros((n + 1, n + 1))
    expected[:n, :n] = Phi
    expected[:n, n] = Gamma  # p_k enters where the command does
    expected[n, n] = 1.0  # and is modelled as constant
    np.testing.assert_allclose(design.Phi_a, expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(design.C_a, np.eye(n + 1)[0])


def test_design_defaults_to_params_nominal_stiffness():
    params = _params(2500.0)
    assert design_force_loop(params).K_sn == 2500.0
    np.testing.assert_array_equal(design_force_loop(params).L_r, design_force_loop(params, 2500.0).L_r)
    # A stiffer nominal environment needs less feedback gain on the force.
    assert design_force_loop(params, 5000.0).L_r[0] < design_force_loop(params, 500.0).L_r[0]


@pytest.mark.parametrize("delay", [1, 4, 8])
def test_ackermann_on_a_long_delay_line_equals_the_characteristic_polynomial_placement(delay):
    """The row-vector Horner with sparse products is the textbook formula: the same L as placing
    by the characteristic polynomial (tests/reference_models) to round-off."""
    params = _params(800.0, delay)
    plant = discretize(800.0, K_D=params.kd, T_s=params.ts, d=delay)
    L = ackermann(plant.Phi, plant.Gamma, desired_poles(params))
    want = place_by_charpoly(plant.Phi, plant.Gamma, desired_poles(params))
    np.testing.assert_allclose(L, want, rtol=1e-9, atol=1e-12 * np.max(np.abs(want)))


def test_ackermann_at_the_longest_delay_makes_the_delay_states_deadbeat():
    """At d = MAX_DELAY the eigenvalues of a 200-fold zero pole cannot be computed, but Cayley-Hamilton
    can be checked: phi_d(Phi - Gamma L) = (A_cl - p)^2 A_cl^d is zero, applied to every unit vector."""
    from stiffcli.model.params import MAX_DELAY

    params = _params(800.0, MAX_DELAY)
    design = design_force_loop(params)
    A_cl = design.Phi_n
    p = desired_poles(params)[0]
    v = np.eye(A_cl.shape[0])
    for _ in range(MAX_DELAY):
        v = A_cl @ v
    v = (A_cl - p * np.eye(A_cl.shape[0])) @ ((A_cl - p * np.eye(A_cl.shape[0])) @ v)
    assert np.max(np.abs(v)) <= 1e-9
    # and (A_cl - p)^2 alone is far from zero: the check can fail
    assert np.max(np.abs((A_cl - p * np.eye(A_cl.shape[0])) @ (A_cl - p * np.eye(A_cl.shape[0])))) > 0.1


def test_the_delay_is_bounded_where_every_command_stays_fast():
    from stiffcli.model.params import MAX_DELAY

    with pytest.raises(ModelError, match=r"delay"):
        _params(800.0, MAX_DELAY + 1)
