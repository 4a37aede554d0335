"""The recursions COBA and coba-window share, against their defining loops."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.estimators.recursions import hold_last, linear_recursion


def _loop(M, x, b, z0):
    z, out = np.array(z0, dtype=float), []
    for xk in x:
        z = M @ z + b * xk
        out.append(z[0])
    return np.array(out)


@pytest.mark.parametrize(
    "M",
    [
        np.array([[0.9, 0.3], [0.0, 0.8]]),  # upper-triangular: plain first-order passes
        np.array([[0.9, 0.3], [-0.05, 0.8]]),  # real poles: real Schur form
        np.array([[0.9, 0.3], [-0.5, 0.8]]),  # a complex pair: complex Schur form
        np.array([[0.95, 0.0], [0.0, 0.95]]),  # a repeated pole
    ],
)
@pytest.mark.parametrize("z0", [(0.0, 0.0), (1.5, -0.25)])
def test_linear_recursion_is_the_first_state_of_z_k_equals_M_z_k_minus_1_plus_b_x_k(M, z0):
    x = np.random.default_rng(0).normal(size=200)
    b = np.array([0.4, -1.2])
    np.testing.assert_allclose(linear_recursion(M, x, b, np.array(z0)), _loop(M, x, b, z0), rtol=1e-10, atol=1e-12)


def test_hold_last_keeps_the_last_accepted_value_from_the_initial_one():
    values = np.array([9.0, 1.0, 9.0, 9.0, 2.0, 9.0])
    accept = np.array([False, True, False, False, True, False])
    np.testing.assert_array_equal(hold_last(values, accept, 5.0), [5.0, 1.0, 1.0, 1.0, 2.0, 2.0])
    assert values[0] == 9.0  # a new array


def test_the_compiled_displacement_refuses_what_it_cannot_scan():
    """Arrays of another type or length, a negative delay, a pass whose shift reaches past the
    log, or the output over the command, are refused before the loop runs (it would read or write
    outside them, or read what it wrote)."""
    _coba_c = pytest.importorskip("stiffcli.estimators._coba_c", reason="the C kernel was not built")
    u, X = np.ones(8), np.empty(8)
    powers = np.array([0.9, 0.81, 0.6561])  # shifts 1, 2, 4 < 8
    _coba_c.unit_displacement(u, 2, powers, 0.1, 0.2, 0.3, X)
    with pytest.raises(TypeError):
        _coba_c.unit_displacement(u.astype(np.float32), 2, powers, 0.1, 0.2, 0.3, X)
    with pytest.raises(ValueError):
        _coba_c.unit_displacement(u, 2, powers, 0.1, 0.2, 0.3, X[:7])
    with pytest.raises(ValueError):
        _coba_c.unit_displacement(u, -1, powers, 0.1, 0.2, 0.3, X)
    with pytest.raises(ValueError):
        _coba_c.unit_displacement(u, 2, np.append(powers, 0.43), 0.1, 0.2, 0.3, X)  # shift 8
    with pytest.raises(ValueError):
        _coba_c.unit_displacement(u, 2, powers, 0.1, 0.2, 0.3, u)
    frozen = np.empty(8)
    frozen.flags.writeable = False
    with pytest.raises((ValueError, BufferError)):
        _coba_c.unit_displacement(u, 2, powers, 0.1, 0.2, 0.3, frozen)
