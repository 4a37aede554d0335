"""Simulator of the thesis force-control loop (thesis ch. 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete, dlsim

from stiffcli.errors import ConfigError
from stiffcli.model.controller import desired_poles
from stiffcli.model.params import ModelParams
from stiffcli.sim import SIGNALS, Disturbance, SimConfig, SineInput, StepInput, TeleopInput, simulate
from tests.reference_models import closed_loop_response, place_by_charpoly, reference_plant

Q_THESIS = (1e-6, 1e-12, 1e-12, 1e-5)


def _position_from_commands(u_tilde: np.ndarray, model: ModelParams, X_start: float) -> np.ndarray:
    """X'' + K_D X' = u~(t - d T_s) under a ZOH, from rest at X_start (independent of stiffcli)."""
    A = np.array([[0.0, 1.0], [0.0, -model.kd]])
    B = np.array([[0.0], [1.0]])
    Ad, Bd, _, _, _ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), model.ts, method="zoh")
    N = len(u_tilde)
    acting = np.zeros(N)  # the input acting over (t_{k-1}, t_k] is u~_{k-1-d}
    acting[model.delay + 1 :] = u_tilde[: N - model.delay - 1]
    # dlsim's x_{k+1} = Ad x_k + Bd w_k; w_k = acting_{k+1} gives X at t_{k+1}.
    w = np.append(acting[1:], 0.0)
    _, _, x = dlsim((Ad, Bd, np.eye(2), np.zeros((2, 1)), model.ts), w, x0=np.array([X_start, 0.0]))
    return x[:, 0]


# --- Determinism, shapes ---------------------------------------------------------------------------


def test_result_has_all_signals_on_a_uniform_time_grid():
    model = ModelParams(nominal_stiffness=700.0)
    result = simulate(SimConfig(model=model, duration=1.5))  # the default step comes at 1 s
    N = int(math.floor(1.5 / model.ts + 1e-9)) + 1
    np.testing.assert_allclose(result.t, np.arange(N) * model.ts, rtol=1e-15)
    assert set(result.signals) == set(SIGNALS)
    for name in SIGNALS:
        assert result.signals[name].shape == (N,)
    np.testing.assert_array_equal(result.signals["nominal_stiffness"], np.full(N, 700.0))
    reference = result.signals["reference"]
    np.testing.assert_array_equal(reference, np.where(result.t >= 1.0 - 1e-12, -5.0, 0.0))


def test_deterministic_under_seed():
    cfg = SimConfig(duration=0.5, noise_std=0.04, input_force=TeleopInput(), seed=123)
    a, b = simulate(cfg), simulate(cfg)
    for name in SIGNALS:
        np.testing.assert_array_equal(a.signals[name], b.signals[name])
    c = simulate(SimConfig(duration=0.5, noise_std=0.04, input_force=TeleopInput(), seed=124))
    assert not np.allclose(a.signals["force"], c.signals["force"])
    assert not np.allclose(a.signals["reference"], c.signals["reference"])


def test_seed_matters_only_through_noise_and_random_inputs():
    step = StepInput(((0.1, -5.0),))
    noisy = [simulate(SimConfig(duration=0.4, input_force=step, noise_std=0.04, seed=s)).signals for s in (1, 2)]
    assert not np.allclose(noisy[0]["force"], noisy[1]["force"])
    clean = [simulate(SimConfig(duration=0.4, input_force=step, seed=s)).signals for s in (1, 2)]
    for name in SIGNALS:
        np.testing.assert_array_equal(clean[0][name], clean[1][name])


def test_measured_force_is_contact_force_plus_bias_plus_noise_of_the_given_std():
    K_s, bias, sigma = 1200.0, 0.25, 0.04
    cfg = SimConfig(duration=2.0, stiffness=((0.0, K_s),), noise_std=sigma, bias=bias, seed=8)
    s = simulate(cfg).signals
    residual = s["force"] - K_s * (s["position"] - cfg.surface_position)
    assert np.mean(residual) == pytest.approx(bias, abs=4 * sigma / math.sqrt(len(residual)))
    assert np.std(residual) == pytest.approx(sigma, rel=0.06)
    # White: neighbouring samples uncorrelated.
    r = residual - residual.mean()
    assert abs(np.dot(r[1:], r[:-1]) / np.dot(r, r)) < 0.08


# --- The designed loop ----------------------------------------------------------------------------


@pytest.mark.parametrize(("K_s", "delay"), [(1000.0, 1), (300.0, 1), (4000.0, 1), (1500.0, 2)])
def test_matched_stiffness_gives_the_designed_closed_loop_response(K_s, delay):
    q = (1e-6, 1e-12) + (1e-12,) * delay + (1e-5,)
    model = ModelParams(nominal_stiffness=K_s, delay=delay, q_noise=q)
    cfg = SimConfig(
        model=model, duration=1.0, stiffness=((0.0, K_s),), input_force=StepInput(((0.1, -5.0), (0.5, -2.0)))
    )
    result = simulate(cfg)
    s = result.signals
    Phi, Gamma = reference_plant(K_s, model.kd, model.ts, delay)
    L_r = place_by_charpoly(Phi, Gamma, desired_poles(model))
    y_ref, u_ref = closed_loop_response(Phi, Gamma, L_r, s["reference"])
    np.testing.assert_allclose(s["force"], y_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s["command"], u_ref, rtol=0, atol=1e-9)
    # The AOB prediction is exact when K_sn = K_s: no innovation, no active state.
    assert np.max(np.abs(s["active_state"])) < 1e-12
    # And the designed loop tracks the steps.
    assert s["force"][int(0.49 / model.ts)] == pytest.approx(-5.0, abs=0.02)
    assert s["force"][-1] == pytest.approx(-2.0, abs=1e-3)


@pytest.mark.parametrize("K_s", [300.0, 3000.0])
def test_mismatched_stiffness_excites_the_active_state(K_s):
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    cfg = SimConfig(model=model, duration=6.0, stiffness=((0.0, K_s),), input_force=StepInput(((0.1, -5.0),)))
    result = simulate(cfg)
    s = result.signals
    assert np.max(np.abs(s["active_state"])) > 0.05
    # The response is not the designed one ...
    Phi, Gamma = reference_plant(1000.0, model.kd, model.ts, 1)
    y_designed, _ = closed_loop_response(
        Phi, Gamma, place_by_charpoly(Phi, Gamma, desired_poles(model)), s["reference"]
    )
    assert np.max(np.abs(s["force"] - y_designed)) > 0.1
    # ... but the active state acts as integral action: at rest the plant input is zero, so
    # p_hat -> 0 and the force error -> 0.
    assert s["force"][-1] == pytest.approx(-5.0, abs=1e-3)
    assert abs(s["active_state"][-1]) < 1e-3


@pytest.mark.parametrize("delay", [1, 2])
def test_position_follows_the_zoh_solution_of_the_plant_with_delay(delay):
    q = (1e-4, 1e-12) + (1e-12,) * delay + (1e-4,)
    model = ModelParams(nominal_stiffness=800.0, delay=delay, q_noise=q)
    level = 0.15
    cfg = SimConfig(
        model=model,
        duration=0.8,
        stiffness=((0.0, 2000.0),),
        input_force=SineInput(start=0.05),
        disturbance=Disturbance("constant", level),
        start_position=0.003,
        surface_position=0.003,
    )
    s = simulate(cfg).signals
    X_ref = _position_from_commands(s["command"] + level, model, 0.003)  # plant input u + p(o)
    np.testing.assert_allclose(s["position"], X_ref, rtol=0, atol=1e-12)
    # Spring environment with constant K: F = K_s (X - X0).
    np.testing.assert_allclose(s["force"], 2000.0 * (s["position"] - 0.003), rtol=0, atol=1e-10)


@pytest.mark.parametrize("level", [0.5, -0.3])
def test_constant_disturbance_is_estimated_by_the_active_state(level):
    """Plant input u + p(o): the AOB's p_hat estimates that additive input disturbance, p_hat -> +level."""
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    cfg = SimConfig(
        model=model,
        duration=3.0,
        stiffness=((0.0, 1000.0),),
        input_force=StepInput(((0.1, -5.0),)),
        disturbance=Disturbance("constant", level),
    )
    s = simulate(cfg).signals
    assert s["active_state"][-1] == pytest.approx(level, rel=1e-3)
    # Compensated: the force tracks and the applied input u + p(o) is back to zero at rest.
    assert s["force"][-1] == pytest.approx(-5.0, abs=1e-3)
    assert s["command"][-1] + level == pytest.approx(0.0, abs=1e-3)


def test_two_level_disturbance_opposes_the_motion_sign_pattern():
    """p = -level while X' < 0, +level otherwise: reconstruct X' from the position and check X."""
    model = ModelParams(nominal_stiffness=1000.0)
    level = 0.2
    cfg = SimConfig(
        model=model,
        duration=1.0,
        stiffness=((0.0, 1000.0),),
        input_force=SineInput(frequency=2.0),
        disturbance=Disturbance("two_level", level),
    )
    s = simulate(cfg).signals
    # Propagate X and X' with the independent ZOH model; the disturbance at k uses X'_k.
    A = np.array([[0.0, 1.0], [0.0, -model.kd]])
    Ad, Bd, *_ = cont2discrete((A, np.array([[0.0], [1.0]]), np.eye(2), np.zeros((2, 1))), model.ts, method="zoh")
    z = np.zeros(2)
    line = [0.0]
    X = np.empty(len(s["command"]))
    for k in range(len(X)):
        if k > 0:
            z = Ad @ z + Bd[:, 0] * line.pop(0)
        X[k] = z[0]
        line.append(s["command"][k] + (-level if z[1] < 0 else level))
    np.testing.assert_allclose(s["position"], X, rtol=0, atol=1e-12)
    without = simulate(
        SimConfig(model=model, duration=1.0, stiffness=((0.0, 1000.0),), input_force=SineInput(frequency=2.0))
    ).signals
    assert np.max(np.abs(s["position"] - without["position"])) > 1e-6


# --- Environments -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def surface_run():
    model = ModelParams(nominal_stiffness=3000.0)
    cfg = SimConfig(
        model=model,
        duration=1.0,
        stiffness=((0.0, 6000.0),),
        environment="surface",
        surface_position=0.0,
        start_position=0.01,
        input_force=StepInput(((0.05, -10.0),)),
    )
    return simulate(cfg)


def test_surface_free_space_then_contact(surface_run):
    s = surface_run.signals
    X, F = s["position"], s["force"]
    below = X < 0.0
    assert X[0] == 0.01 and below.any()
    kc = int(np.flatnonzero(below)[0])
    assert X[kc - 1] >= 0.0 > X[kc]  # crosses X0 downward
    np.testing.assert_array_equal(F[:kc], np.zeros(kc))  # exactly no force in free space
    np.testing.assert_array_equal(s["stiffness"][~below], 0.0)
    np.testing.assert_array_equal(s["stiffness"][below], 6000.0)
    np.testing.assert_allclose(F[below], 6000.0 * X[below], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(F[~below], 0.0)
    # The command drives the end effector towards the surface while nothing resists it.
    assert np.all(np.diff(X[int(0.06 / surface_run.config.model.ts) : kc]) < 0.0)
    assert F[-1] == pytest.approx(-10.0, abs=0.5)


def test_surface_bias_and_bias_after_contact():
    model = ModelParams(nominal_stiffness=3000.0)
    base = dict(
        model=model,
        duration=0.6,
        stiffness=((0.0, 6000.0),),
        environment="surface",
        surface_position=0.0,
        start_position=0.01,
        input_force=StepInput(((0.05, -10.0),)),
    )
    s = simulate(SimConfig(bias=0.3, bias_after_contact=-0.2, **base)).signals
    X, y = s["position"], s["force"]
    contact = np.minimum(6000.0 * X, 0.0)
    touched = np.maximum.accumulate(contact != 0.0)
    kc = int(np.flatnonzero(touched)[0])
    assert 0 < kc < len(X) - 1
    np.testing.assert_array_equal(y[:kc], np.full(kc, 0.3))  # free space: the bias only
    np.testing.assert_allclose(y[touched] + 0.2, contact[touched], rtol=1e-12, atol=1e-15)
    # A bias alone applies everywhere.
    s2 = simulate(SimConfig(bias=0.3, **base)).signals
    X2 = s2["position"]
    np.testing.assert_allclose(s2["force"] - 0.3, np.minimum(6000.0 * X2, 0.0), rtol=1e-12, atol=1e-15)


def test_piecewise_stiffness_schedule_sets_force_increments():
    model = ModelParams(nominal_stiffness=1000.0)
    steps = StepInput(((0.1, -5.0), (0.5, -2.0), (1.1, -5.0), (1.5, -2.0)))
    cfg = SimConfig(model=model, duration=2.0, stiffness=((0.0, 3000.0), (1.0, 300.0)), input_force=steps)
    result = simulate(cfg)
    t, s = result.t, result.signals
    K = np.where(t >= 1.0 - 1e-12, 300.0, 3000.0)
    np.testing.assert_array_equal(s["stiffness"], K)
    dF, dX = np.diff(s["force"]), np.diff(s["position"])
    np.testing.assert_allclose(dF, K[1:] * dX, rtol=0, atol=1e-12)
    before, after = t[1:] < 1.0, t[1:] >= 1.0
    assert np.max(np.abs(dX[before])) > 1e-6 and np.max(np.abs(dX[after])) > 1e-6  # both sides excited
    # The spring keeps its force when the stiffness changes: no jump at t = 1 s.
    k1 = int(np.flatnonzero(after)[0])
    assert abs(dF[k1]) < 10 * np.max(np.abs(dF[k1 - 5 : k1]))


# --- Configuration errors ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": -1.0}, "duration must be positive"),
        ({"duration": 0.0}, "duration must be positive"),
        ({"duration": float("nan")}, "duration must be positive"),
        ({"environment": "wall"}, "environment must be"),
        ({"stiffness": ()}, "stiffness schedule is empty"),
        ({"stiffness": ((1.0, 100.0), (0.5, 200.0))}, "must be increasing"),
        ({"stiffness": ((0.0, -100.0),)}, "must be non-negative"),
        ({"noise_std": -0.1}, "noise std must be non-negative"),
    ],
)
def test_sim_config_rejects_bad_values(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        SimConfig(**kwargs)


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: Disturbance("friction", 0.1), "disturbance kind"),
        (lambda: Disturbance("constant", float("inf")), "level must be finite"),
        (lambda: StepInput(((1.0, -5.0), (0.5, -2.0))), "increasing"),
        (lambda: StepInput(()), "finite TIME:FORCE"),
        (lambda: SineInput(frequency=0.0), "frequency must be positive"),
        (lambda: TeleopInput(bandwidth=-1.0), "bandwidth must be positive"),
        (lambda: TeleopInput(std=-1.0), "std must be non-negative"),
    ],
)
def test_input_and_disturbance_reject_bad_values(factory, match):
    with pytest.raises(ConfigError, match=match):
        factory()


# --- Input forces ------------------------------------------------------------------------------


def test_step_and_sine_inputs_follow_their_definitions():
    rng = np.random.default_rng(0)
    t = np.arange(0, 2.0, 0.002)
    f = StepInput(((0.5, -5.0), (1.0, -1.0))).sample(t, rng)
    np.testing.assert_array_equal(f, np.select([t >= 1.0 - 1e-12, t >= 0.5 - 1e-12], [-1.0, -5.0], 0.0))
    sine = SineInput(amplitude=2.0, frequency=1.5, offset=-3.0, start=0.2).sample(t, rng)
    expected = np.where(t >= 0.2 - 1e-12, -3.0 + 2.0 * np.sin(2 * np.pi * 1.5 * (t - 0.2)), 0.0)
    np.testing.assert_allclose(sine, expected, rtol=1e-14, atol=1e-14)


def test_teleop_input_is_band_limited_with_given_mean_and_std():
    t = np.arange(0, 40.0, 0.002)
    inp = TeleopInput(mean=-4.0, std=1.5, bandwidth=2.0, start=0.2)
    f = inp.sample(t, np.random.default_rng(1))
    np.testing.assert_array_equal(f, inp.sample(t, np.random.default_rng(1)))
    assert f[0] == 0.0  # ramped in from zero
    steady = f[t >= 0.2]
    assert np.mean(steady) == pytest.approx(-4.0, abs=0.3)
    assert np.std(steady) == pytest.approx(1.5, rel=0.1)
    spectrum = np.abs(np.fft.rfft(steady - steady.mean())) ** 2
    freq = np.fft.rfftfreq(len(steady), 0.002)
    assert spectrum[freq > 10.0].sum() < 1e-3 * spectrum.sum()  # little content above a few Hz


def test_teleop_input_has_its_mean_and_std_over_a_short_run():
    # Over 1 s a 2 Hz band-limited noise drifts far from zero; the input is centred and scaled over
    # the run itself, so that a short run still pushes with the asked-for mean force.
    t = np.arange(834) * 0.0012
    inp = TeleopInput(mean=-4.0, std=1.5, bandwidth=2.0, start=0.0)
    for seed in range(20):
        f = inp.sample(t, np.random.default_rng(seed))
        assert np.mean(f) == pytest.approx(-4.0, abs=1e-12)
        assert np.std(f) == pytest.approx(1.5, rel=1e-12)
