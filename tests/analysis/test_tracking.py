"""The designed force response and the tracking error against it."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.analysis.tracking import designed_response, tracking_metrics
from stiffcli.errors import MissingSignalError
from stiffcli.model.controller import design_force_loop
from stiffcli.model.params import ModelParams
from stiffcli.sim import SimConfig, SineInput, StepInput, simulate


@pytest.mark.parametrize("K", [300.0, 1000.0, 4000.0])
def test_a_matched_noise_free_loop_follows_the_designed_response(K):
    model = ModelParams(nominal_stiffness=K)
    run = simulate(SimConfig(model=model, duration=2.0, stiffness=((0.0, K),), input_force=SineInput(2.0, 1.3, -3.0)))
    designed = designed_response(run.signals["reference"], model)
    assert np.max(np.abs(run.signals["force"] - designed)) < 1e-9
    metrics = tracking_metrics(run.signals, model)
    assert metrics.rms_error < 1e-9 and not metrics.adapted and metrics.n_retunes == 0


def test_the_designed_response_does_not_depend_on_k_sn():
    f = np.r_[np.zeros(50), -5.0 * np.ones(800)]
    a = designed_response(f, ModelParams(nominal_stiffness=200.0))
    b = designed_response(f, ModelParams(nominal_stiffness=5000.0))
    np.testing.assert_allclose(a, b, atol=1e-10)


def test_the_designed_response_is_critically_damped_with_unit_dc_gain():
    model = ModelParams()
    f = np.r_[0.0, -np.ones(3000)]
    F = designed_response(f, model)
    assert abs(F[-1] + 1.0) < 1e-9  # DC gain 1 (r_k = L_1 f_k)
    assert np.all(np.diff(F) <= 1e-15) and F.min() >= -1.0 - 1e-12  # monotone, no overshoot
    poles = np.linalg.eigvals(design_force_loop(model).Phi_n)
    p = np.exp(-model.ts / model.tau_f)
    assert np.sort(np.abs(poles))[-2:] == pytest.approx([p, p], rel=1e-6)


def test_a_log_starting_in_equilibrium_keeps_its_offset():
    f = np.r_[-4.0 * np.ones(10), -6.0 * np.ones(2000)]
    F = designed_response(f, ModelParams())
    np.testing.assert_array_equal(F[:10], -4.0)
    assert abs(F[-1] + 6.0) < 1e-6


def test_a_mismatched_loop_tracks_worse():
    model = ModelParams(nominal_stiffness=1000.0)
    run = simulate(SimConfig(model=model, stiffness=((0.0, 3500.0),), input_force=StepInput(((0.5, -5.0),))))
    assert tracking_metrics(run.signals, model).max_error > 0.5


def test_the_input_force_is_needed():
    with pytest.raises(MissingSignalError, match="reference"):
        tracking_metrics({"force": np.zeros(3)}, ModelParams())
