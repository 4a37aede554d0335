"""COBA, the candidate-observer based algorithm (thesis sec. 4.3, sec. 6.5.1)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from stiffcli.errors import ConfigError, MissingSignalError, ModelError
from stiffcli.estimators.coba import Coba, CobaParams, fob_eigenvalues
from stiffcli.estimators.recursions import hold_last
from stiffcli.model.params import ModelParams
from stiffcli.model.plant import discretize, force_block
from stiffcli.sim import Disturbance, SimConfig, SineInput, StepInput, TeleopInput, simulate
from tests.reference_models import reference_plant, rel_diff

T_S = 0.0012
K_D = 10.0
Q_THESIS = (1e-6, 1e-12, 1e-12, 1e-5)


def _signals_at(signals: dict[str, np.ndarray], k: int) -> dict[str, float]:
    return {name: float(values[k]) for name, values in signals.items()}


def _step_trace(coba: Coba, signals: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    coba.reset()
    N = len(signals["force"])
    est = np.empty(N)
    quality = np.empty(N)
    for k in range(N):
        est[k] = coba.step(_signals_at(signals, k))
        quality[k] = coba.quality
    return est, quality


def _direct_force_block_eigs(gains, *, d: int = 1) -> np.ndarray:
    """Eigenvalues of the force block of (I - K_c C) Phi, formed from the matrices."""
    Phi, _ = reference_plant(1000.0, K_D, T_S, d)
    n = Phi.shape[0]
    K_c = np.zeros(n)
    K_c[:2] = gains
    C = np.eye(n)[0]
    E = (np.eye(n) - np.outer(K_c, C)) @ Phi
    return np.linalg.eigvals(E[:2, :2])


def _reference_coba(y, u_c, *, candidates, gains, g_min, K_D, T_s, d, initial, first_sample=True):
    """COBA from the thesis equations: two FOBs (eq. 4.2), a-posteriori errors, their line."""
    FOBs = [reference_plant(K, K_D, T_s, d)[0] for K in candidates]
    n = 2 + d
    Gamma = np.eye(n)[-1]
    K_c = np.zeros(n)
    K_c[:2] = gains
    x = [np.zeros(n), np.zeros(n)]
    if first_sample:
        x[0][0] = x[1][0] = y[0]
    u_prev, est = 0.0, initial
    out = np.empty(len(y))
    for k in range(len(y)):
        errors = []
        for i, Phi_c in enumerate(FOBs):
            x_pred = Phi_c @ x[i] + Gamma * u_prev
            x[i] = x_pred + K_c * (y[k] - x_pred[0])
            errors.append(y[k] - x[i][0])
        (K1, K2), (e1, e2) = candidates, errors
        slope = (e2 - e1) / (K2 - K1)  # d(error)/dK_sc = -G_k
        if slope != 0.0 and abs(slope) >= g_min:
            est = K1 - e1 / slope
        out[k] = est
        u_prev = u_c[k]
    return out


# --- FOB error dynamics (Theorem 4, corrected) --------------------------------------------------


@pytest.mark.parametrize(
    "gains", [(0.001, 0.0), (0.05, 0.0), (0.5, 1.0), (1.5, 0.0), (0.1, 20.0), (0.0, -1.0), (2.5, 0.0)]
)
def test_fob_eigenvalues_equal_direct_eigenvalues(gains):
    got = np.sort_complex(fob_eigenvalues(gains, K_D=K_D, T_s=T_S).astype(complex))
    want = np.sort_complex(_direct_force_block_eigs(gains))
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("d", [1, 2])
def test_fob_eigenvalues_are_the_nonzero_eigenvalues_of_the_full_error_matrix(d):
    gains = (0.5, 1.0)
    Phi, _ = reference_plant(2000.0, K_D, T_S, d)
    n = Phi.shape[0]
    K_c = np.zeros(n)
    K_c[:2] = gains
    eig = np.linalg.eigvals((np.eye(n) - np.outer(K_c, np.eye(n)[0])) @ Phi)
    nonzero = np.sort_complex(eig[np.abs(eig) > 1e-9])
    got = np.sort_complex(fob_eigenvalues(gains, K_D=K_D, T_s=T_S).astype(complex))
    np.testing.assert_allclose(nonzero, got, rtol=1e-10)


def test_fob_eigenvalues_match_thesis_notes_values():
    np.testing.assert_allclose(sorted(fob_eigenvalues((0.5, 1.0), K_D=K_D, T_s=T_S)), [0.501, 0.986], atol=1e-3)
    np.testing.assert_allclose(sorted(fob_eigenvalues((1.5, 0.0), K_D=K_D, T_s=T_S)), [-0.5, 0.988], atol=1e-3)


@pytest.mark.parametrize(
    "gains",
    [
        (0.001, 0.0),
        (0.05, 0.0),
        (0.5, 1.0),
        (1.5, 0.0),
        (1.99, 0.0),
        (2.5, 0.0),
        (-0.1, 0.0),
        (0.0, -1.0),
        (0.0, 5000.0),
    ],
)
def test_coba_rejects_exactly_the_unstable_gains(gains):
    unstable = np.max(np.abs(_direct_force_block_eigs(gains))) >= 1.0
    model = ModelParams(ts=T_S, kd=K_D)
    if unstable:
        with pytest.raises(ModelError, match="unstable"):
            Coba(CobaParams(gains=gains), model)
    else:
        assert Coba(CobaParams(gains=gains), model).params.gains == gains


def test_stability_examples_cover_both_branches():
    assert np.max(np.abs(_direct_force_block_eigs((2.5, 0.0)))) > 1.0
    assert np.max(np.abs(_direct_force_block_eigs((1.5, 0.0)))) < 1.0  # stable, despite the printed formula
    assert np.max(np.abs(_direct_force_block_eigs((0.001, 0.0)))) < 1.0


# --- Thesis sec. 6.5.1: exact in ideal conditions -----------------------------------------------


@pytest.fixture(scope="module")
def ideal_logs() -> dict[float, dict[str, np.ndarray]]:
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    logs = {}
    for K_s in (250.0, 500.0, 1000.0, 2000.0, 4000.0):
        cfg = SimConfig(model=model, duration=2.0, stiffness=((0.0, K_s),), input_force=StepInput(((1.0, -5.0),)))
        logs[K_s] = simulate(cfg).signals
    return logs


@pytest.mark.parametrize("K_s", [250.0, 500.0, 1000.0, 2000.0, 4000.0])
def test_sec_6_5_1_estimate_is_exact_one_sample_after_the_force_moves(ideal_logs, K_s):
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    signals = ideal_logs[K_s]
    est = Coba(CobaParams(gains=(0.001, 0.0), g_min=0.0), model).run(signals).estimate
    k0 = int(np.flatnonzero(signals["command"] != 0.0)[0])
    assert 0.99 <= k0 * T_S <= 1.01  # the step at t = 1 s
    # Force still at rest until the delayed command has acted: nothing to learn, K_sn is held.
    assert np.all(signals["force"][: k0 + 2] == 0.0) and signals["force"][k0 + 2] != 0.0
    np.testing.assert_array_equal(est[: k0 + 2], np.full(k0 + 2, 1000.0))
    np.testing.assert_allclose(est[k0 + 2 :], K_s, rtol=1e-6)


@pytest.mark.parametrize("K_s", [400.0, 3000.0])
def test_exact_in_ideal_conditions_with_two_samples_of_delay(K_s):
    q = (1e-6, 1e-12, 1e-12, 1e-12, 1e-5)
    model = ModelParams(nominal_stiffness=1000.0, q_noise=q, delay=2)
    cfg = SimConfig(model=model, duration=1.0, stiffness=((0.0, K_s),), input_force=StepInput(((0.2, -5.0),)))
    signals = simulate(cfg).signals
    est = Coba(CobaParams(g_min=0.0), model).run(signals).estimate
    k0 = int(np.flatnonzero(signals["command"] != 0.0)[0])
    assert signals["force"][k0 + 2] == 0.0 and signals["force"][k0 + 3] != 0.0
    np.testing.assert_allclose(est[k0 + 3 :], K_s, rtol=1e-6)


def test_estimate_does_not_depend_on_the_candidates(ideal_logs):
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    signals = ideal_logs[2000.0]
    a = Coba(CobaParams(candidates=(100.0, 6000.0), g_min=0.0), model).run(signals)
    b = Coba(CobaParams(candidates=(50.0, 20000.0), g_min=0.0), model).run(signals)
    assert rel_diff(a.estimate, b.estimate) < 1e-8
    # The slope G_k is a property of the data, not of the candidates either.
    assert rel_diff(a.extra["quality"], b.extra["quality"]) < 1e-8


def test_large_gate_keeps_the_initial_estimate(ideal_logs):
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    signals = ideal_logs[2000.0]
    trace = Coba(CobaParams(g_min=1.0), model).run(signals)
    assert np.max(trace.extra["quality"]) < 1.0  # |G_k| is a displacement-like quantity [m]
    np.testing.assert_array_equal(trace.estimate, np.full(len(signals["force"]), 1000.0))
    held = Coba(CobaParams(g_min=1.0, initial_estimate=1234.0), model).run(signals).estimate
    np.testing.assert_array_equal(held, np.full(len(signals["force"]), 1234.0))


def test_quality_is_the_slope_of_the_force_error_line(ideal_logs):
    """|G_k| = |e_2 - e_1| / (K_2 - K_1), from two independent FOBs (eq. 4.12)."""
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    signals = ideal_logs[500.0]
    coba = Coba(CobaParams(g_min=0.0), model)
    _, quality_step = _step_trace(coba, signals)
    trace = coba.run(signals)
    np.testing.assert_allclose(trace.extra["quality"], quality_step, rtol=1e-9, atol=1e-15)
    assert np.max(quality_step) > 0.0


# --- Agreement with an independent implementation and between run() and step() -------------------


def _sim(model: ModelParams, **kwargs) -> dict[str, np.ndarray]:
    return simulate(SimConfig(model=model, **kwargs)).signals


@pytest.fixture(scope="module")
def varied_logs():
    m1000 = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    m500 = ModelParams(nominal_stiffness=500.0)
    m3000 = ModelParams(nominal_stiffness=3000.0)
    m_d2 = ModelParams(nominal_stiffness=800.0, delay=2, q_noise=(1e-4, 1e-12, 1e-12, 1e-12, 1e-4))
    return {
        "ideal_step": (m1000, _sim(m1000, duration=1.5, stiffness=((0.0, 2000.0),)), CobaParams()),
        "noisy_step": (
            m500,
            _sim(
                m500,
                duration=1.5,
                stiffness=((0.0, 3000.0),),
                input_force=StepInput(((0.2, -5.0),)),
                noise_std=0.04,
                seed=5,
            ),
            CobaParams(),
        ),
        "sine": (
            m1000,
            _sim(m1000, duration=2.0, stiffness=((0.0, 700.0),), input_force=SineInput(), noise_std=0.04, seed=2),
            CobaParams(g_min=0.002),
        ),
        "teleop": (
            m500,
            _sim(m500, duration=1.5, stiffness=((0.0, 1020.0),), input_force=TeleopInput(), noise_std=0.04, seed=9),
            CobaParams(),
        ),
        "surface": (
            m3000,
            _sim(
                m3000,
                duration=1.0,
                stiffness=((0.0, 6000.0),),
                environment="surface",
                start_position=0.01,
                input_force=StepInput(((0.05, -10.0),)),
            ),
            CobaParams(g_min=0.0),
        ),
        "compensated_two_level": (
            m1000,
            _sim(
                m1000,
                duration=1.5,
                stiffness=((0.0, 1000.0),),
                input_force=SineInput(),
                disturbance=Disturbance("two_level", 0.2),
            ),
            CobaParams(compensate=True),
        ),
        "zero_initial_state_with_bias": (
            m1000,
            _sim(m1000, duration=1.0, stiffness=((0.0, 1500.0),), input_force=StepInput(((0.2, -5.0),)), bias=0.7),
            CobaParams(initial_state="zero"),
        ),
        "first_sample_initial_state_with_bias": (
            m1000,
            _sim(m1000, duration=1.0, stiffness=((0.0, 1500.0),), input_force=StepInput(((0.2, -5.0),)), bias=0.7),
            CobaParams(initial_state="first_sample"),
        ),
        "delay_2": (
            m_d2,
            _sim(
                m_d2,
                duration=1.0,
                stiffness=((0.0, 2500.0),),
                input_force=StepInput(((0.1, -8.0),)),
                noise_std=0.02,
                seed=4,
            ),
            CobaParams(g_min=0.001),
        ),
    }


@pytest.mark.parametrize(
    "case",
    [
        "ideal_step",
        "noisy_step",
        "sine",
        "teleop",
        "surface",
        "compensated_two_level",
        "zero_initial_state_with_bias",
        "first_sample_initial_state_with_bias",
        "delay_2",
    ],
)
def test_run_equals_loop_over_step(varied_logs, case):
    model, signals, params = varied_logs[case]
    coba = Coba(params, model)
    est_step, quality_step = _step_trace(coba, signals)
    trace = coba.run(signals)
    assert trace.name == "coba"
    assert trace.estimate.shape == (len(signals["force"]),)
    assert rel_diff(trace.estimate, est_step) < 1e-9
    assert rel_diff(trace.extra["quality"], quality_step) < 1e-9
    # Not a trivially constant trace: the estimator did accept estimates.
    assert np.ptp(est_step) > 0.0


@pytest.mark.parametrize(
    "case",
    [
        "noisy_step",
        "sine",
        "teleop",
        "surface",
        "zero_initial_state_with_bias",
        "first_sample_initial_state_with_bias",
        "delay_2",
    ],
)
def test_matches_independent_reference_implementation(varied_logs, case):
    model, signals, params = varied_logs[case]
    est = Coba(params, model).run(signals).estimate
    ref = _reference_coba(
        signals["force"],
        signals["command"],
        candidates=params.candidates,
        gains=params.gains,
        g_min=params.g_min,
        K_D=model.kd,
        T_s=model.ts,
        d=model.delay,
        initial=model.nominal_stiffness,
        first_sample=params.initial_state == "first_sample",
    )
    assert rel_diff(est, ref) < 1e-8


def test_initial_state_matters_when_the_first_sample_is_biased(varied_logs):
    _, signals, _ = varied_logs["zero_initial_state_with_bias"]
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    zero = Coba(CobaParams(initial_state="zero", g_min=0.0), model).run(signals).estimate
    first = Coba(CobaParams(initial_state="first_sample", g_min=0.0), model).run(signals).estimate
    k0 = int(np.flatnonzero(signals["command"] != 0.0)[0])
    # Started at the biased first sample the FOBs are at rest and the estimate is exact ...
    np.testing.assert_allclose(first[k0 + 2 :], 1500.0, rtol=1e-5)
    # ... started at zero they first have to absorb the 0.7 N offset.
    assert abs(zero[k0 + 2] / 1500.0 - 1.0) > 1e-3


def test_compensation_with_the_true_disturbance_restores_ideal_conditions():
    """u_c = u + p(o) (eq. 4.26) is the plant input again, so Theorem 2 applies."""
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    level, K_s = 0.3, 1800.0
    signals = dict(
        _sim(
            model,
            duration=1.0,
            stiffness=((0.0, K_s),),
            input_force=StepInput(((0.2, -5.0),)),
            disturbance=Disturbance("constant", level),
        )
    )
    signals["active_state"] = np.full(len(signals["force"]), level)  # a perfect p_hat(o)
    compensated = Coba(CobaParams(g_min=0.0, compensate=True), model).run(signals).estimate
    plain = Coba(CobaParams(g_min=0.0), model).run(signals).estimate
    late = slice(len(plain) // 2, None)
    np.testing.assert_allclose(compensated[late], K_s, rtol=1e-6)
    assert np.median(np.abs(plain[late] / K_s - 1.0)) > 0.01  # Theorem 3: biased without it


# --- Accuracy with noise, history bias -----------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_step_median_error_below_three_percent(seed):
    model = ModelParams(nominal_stiffness=500.0)
    cfg = SimConfig(
        model=model,
        duration=1.5,
        stiffness=((0.0, 3000.0),),
        input_force=StepInput(((0.2, -5.0),)),
        noise_std=0.04,
        seed=seed,
    )
    result = simulate(cfg)
    assert np.var(result.signals["force"][result.t < 0.2]) == pytest.approx(1.6e-3, rel=0.3)
    est = Coba(CobaParams(), model).run(result.signals).estimate
    after = result.t > 0.3
    assert np.median(np.abs(est[after] / 3000.0 - 1.0)) < 0.03


def test_history_bias_after_free_space_and_faster_forgetting_with_larger_gain():
    """Free space (K = 0) then contact: the estimate mixes both phases, K_s B/(A + B) < K_s."""
    model = ModelParams(nominal_stiffness=3000.0)
    signals = _sim(
        model,
        duration=2.0,
        stiffness=((0.0, 6000.0),),
        environment="surface",
        start_position=0.002,
        input_force=StepInput(((0.05, -10.0),)),
    )
    slow = Coba(CobaParams(gains=(0.001, 0.0), g_min=0.0), model).run(signals).estimate[-1]
    fast = Coba(CobaParams(gains=(0.01, 0.0), g_min=0.0), model).run(signals).estimate[-1]
    assert 0.0 < slow < 0.7 * 6000.0
    assert abs(fast - 6000.0) < abs(slow - 6000.0)


# --- Inputs and parameters -----------------------------------------------------------------------


def test_run_requires_the_command_signal():
    coba = Coba(CobaParams(), ModelParams())
    with pytest.raises(MissingSignalError, match="'command'"):
        coba.run({"force": np.zeros(10)})


def test_compensation_requires_the_active_state():
    coba = Coba(CobaParams(compensate=True), ModelParams())
    assert "active_state" in coba.required_signals
    with pytest.raises(MissingSignalError, match="'active_state'"):
        coba.run({"force": np.zeros(10), "command": np.zeros(10)})


def test_run_does_not_modify_its_inputs(varied_logs):
    model, signals, params = varied_logs["compensated_two_level"]
    frozen = {}
    for name, values in signals.items():
        values = values.copy()
        values.flags.writeable = False  # an in-place write would raise
        frozen[name] = values
    before = {name: values.copy() for name, values in frozen.items()}
    Coba(params, model).run(frozen)
    for name in before:
        np.testing.assert_array_equal(frozen[name], before[name])


def test_run_ignores_and_keeps_the_step_state(ideal_logs):
    model = ModelParams(nominal_stiffness=1000.0, q_noise=Q_THESIS)
    signals = ideal_logs[2000.0]
    coba = Coba(CobaParams(g_min=0.0), model)
    fresh = coba.run(signals).estimate
    k0 = int(np.flatnonzero(signals["command"] != 0.0)[0])
    for k in range(k0 + 10):
        coba.step(_signals_at(signals, k))
    np.testing.assert_array_equal(coba.run(signals).estimate, fresh)
    assert coba.step(_signals_at(signals, k0 + 10)) == pytest.approx(fresh[k0 + 10], rel=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"candidates": (1000.0, 1000.0)}, "candidates must differ"),
        ({"candidates": (-1.0, 1000.0)}, "candidates must be two non-negative"),
        ({"candidates": (100.0, float("nan"))}, "candidates must be two non-negative"),
        ({"gains": (0.001, float("inf"))}, "gains must be two numbers"),
        ({"g_min": -0.1}, "g_min must be a non-negative"),
        ({"compensation_tau": 0.0}, "compensation_tau must be positive"),
        ({"initial_state": "rest"}, "initial_state must be"),
    ],
)
def test_coba_params_reject_bad_values(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        CobaParams(**kwargs)


def test_fob_model_uses_the_plant_discretisation():
    """The FOBs run the same exact plant as the control design, for each candidate."""
    coba = Coba(CobaParams(candidates=(200.0, 5000.0)), ModelParams())
    for K, Phi in zip((200.0, 5000.0), coba._Phi, strict=True):
        np.testing.assert_array_equal(Phi, discretize(K, K_D=K_D, T_s=T_S).Phi)


# --- The batch path's pieces ---------------------------------------------------------------------


def _hold_last_loop(values, accept, initial):
    out, held = np.empty(len(values)), initial
    for k, (v, a) in enumerate(zip(values, accept, strict=True)):
        held = v if a else held
        out[k] = held
    return out


@pytest.mark.parametrize("share", [0.0, 0.02, 0.5, 0.98, 1.0])
@pytest.mark.parametrize("runs", [False, True])
def test_hold_last_equals_the_forward_fill_loop(share, runs):
    """Both ways of filling (slice per run, one indexed write for many runs) against the loop."""
    rng = np.random.default_rng(int(share * 100) + runs)
    values = rng.normal(size=3000)
    accept = rng.random(3000) < share
    if runs:
        accept = np.repeat(rng.random(30) < share, 100)
    before = values.copy()
    got = hold_last(values, accept, 7.5)
    np.testing.assert_array_equal(got, _hold_last_loop(values, accept, 7.5))
    np.testing.assert_array_equal(values, before)
    assert hold_last(np.empty(0), np.empty(0, dtype=bool), 1.0).shape == (0,)


def _three_passes(coba: Coba, signals) -> tuple[np.ndarray, np.ndarray]:
    """COBA with 2K_c = 0 as three lfilter passes (e = y - h, then g through its two poles), the
    gate and the held estimate in numpy: what the compiled fused loop of run() must equal."""
    model, params = coba.model, coba.params
    y = np.asarray(signals["force"], float)
    u = np.asarray(signals["command"], float)
    if params.compensate:
        p_act = np.asarray(signals["active_state"], float)
        a = coba._alpha
        u = u + lfilter([a], [1.0, -(1.0 - a)], p_act, zi=[(1.0 - a) * p_act[0]])[0]
    d = model.delay
    N = y.size
    head = min(N, d + 1)
    k1 = params.gains[0]
    a_, c_ = force_block(model.kd, model.ts)
    g_unit = discretize(1.0, K_D=model.kd, T_s=model.ts, d=d).Phi[:2, 2]
    p = 1.0 - k1
    b0, b1 = p * g_unit[0], p * a_ * g_unit[1] - p * g_unit[0] * c_
    h0 = y[0] if params.initial_state == "first_sample" else 0.0
    e = lfilter([p, -p], [1.0, -p], y, zi=[-p * h0])[0]
    s = lfilter([b0, b1], [1.0, -c_], u[: N - head])
    g = np.concatenate([np.zeros(head), lfilter([1.0], [1.0, -p], s)])
    quality = np.abs(g)
    accept = quality >= params.g_min if params.g_min > 0 else quality > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        raw = e / g
    return _hold_last_loop(raw, accept, coba._initial_estimate), quality


@pytest.mark.parametrize("case", ["noisy_step", "teleop", "compensated_two_level", "delay_2"])
def test_the_fused_loop_equals_three_lfilter_passes(varied_logs, case):
    """run() runs COBA's three first-order recursions fused in one compiled loop, in lfilter's own
    arithmetic: the same numbers as the three passes."""
    model, signals, params = varied_logs[case]
    coba = Coba(params, model)
    trace = coba.run(signals)
    estimate, quality = _three_passes(coba, signals)
    np.testing.assert_allclose(trace.extra["quality"], quality, rtol=1e-15, atol=0)
    np.testing.assert_allclose(trace.estimate, estimate, rtol=1e-13, atol=0)


def test_run_equals_step_when_the_gate_flips_at_random():
    """White-noise force and command through fast FOBs (K_D = 500 1/s, 1K_c = 0.9): |G_k| crosses
    G_min at random, many short held runs."""
    rng = np.random.default_rng(11)
    model = ModelParams(nominal_stiffness=1000.0, kd=500.0)
    signals = {"force": rng.normal(size=4000), "command": rng.normal(size=4000)}
    coba = Coba(CobaParams(gains=(0.9, 0.0), g_min=9e-8), model)
    trace = coba.run(signals)
    accepted = trace.extra["quality"] >= 9e-8
    assert 0.2 < accepted.mean() < 0.8 and np.count_nonzero(np.diff(accepted)) > 500
    est_step, quality_step = _step_trace(coba, signals)
    assert rel_diff(trace.estimate, est_step) < 1e-12
    assert rel_diff(trace.extra["quality"], quality_step) < 1e-12


@pytest.mark.parametrize("N", [0, 1, 2, 3])
@pytest.mark.parametrize("delay", [1, 2])
def test_run_equals_step_on_logs_shorter_than_the_delay(N, delay):
    rng = np.random.default_rng(N + 10 * delay)
    q = (1e-4,) + (1e-12,) * (delay + 1) + (1e-4,)
    model = ModelParams(nominal_stiffness=800.0, delay=delay, q_noise=q)
    signals = {name: rng.normal(size=N) for name in ("force", "command", "active_state")}
    for params in (CobaParams(g_min=0.0), CobaParams(g_min=0.0, compensate=True), CobaParams(gains=(0.01, 0.5))):
        coba = Coba(params, model)
        est_step, _ = _step_trace(coba, signals)
        np.testing.assert_allclose(coba.run(signals).estimate, est_step, rtol=1e-12)


def _kernels():
    from stiffcli.estimators import _coba_kernels

    kernels = [pytest.param(_coba_kernels.coba_fused, id="numba")]
    try:
        from stiffcli.estimators import _coba_c
    except ImportError:
        kernels.append(pytest.param(None, id="c", marks=pytest.mark.skip(reason="the C kernel was not built")))
    else:
        kernels.append(pytest.param(_coba_c.coba_fused, id="c"))
    return kernels


@pytest.mark.parametrize("kernel", _kernels())
@pytest.mark.parametrize("g_min", [0.0, 9e-8])
@pytest.mark.parametrize("N, head", [(0, 2), (1, 2), (3, 3), (5000, 2), (5000, 4)])
def test_each_fused_kernel_gives_the_bits_of_the_three_passes(kernel, g_min, N, head):
    """The C and the numba kernels run the same arithmetic: bit for bit the three lfilter passes,
    the gate and the held estimate, on white noise that flips the gate at random (and NaN samples)."""
    rng = np.random.default_rng(N + head)
    y, v = rng.normal(size=N), rng.normal(size=N)
    if N > 100:
        y[100] = np.nan
    p, b0, b1, c_, h0, initial = 0.1, 3e-7, -1e-7, 0.6, 0.25, 800.0
    estimate, quality = np.full(N, -1.0), np.full(N, -1.0)
    kernel(y, v, head, p, b0, b1, c_, -p * h0, g_min, initial, estimate, quality)
    e = lfilter([p, -p], [1.0, -p], y, zi=[-p * h0])[0]
    g = np.concatenate(
        [np.zeros(min(head, N)), lfilter([1.0], [1.0, -p], lfilter([b0, b1], [1.0, -c_], v[: N - head]))]
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        accept = np.abs(g) >= g_min if g_min > 0 else np.abs(g) > 0
        want = _hold_last_loop(e / g, accept, initial)
    np.testing.assert_array_equal(quality, np.abs(g))
    np.testing.assert_array_equal(estimate, want)
    if N == 5000 and g_min > 0:
        assert 0 < np.count_nonzero(accept) < N - head  # the gate both accepts and rejects


def test_the_c_kernel_checks_its_arrays():
    _coba_c = pytest.importorskip("stiffcli.estimators._coba_c", reason="the C kernel was not built")
    y, out = np.zeros(10), np.zeros(10)
    args = (2, 0.5, 1.0, 1.0, 0.5, 0.0, 0.0, 1.0)
    with pytest.raises(TypeError, match="float64"):
        _coba_c.coba_fused(y.astype(np.float32), y, *args, out, out.copy())
    with pytest.raises(TypeError, match="one-dimensional"):
        _coba_c.coba_fused(y.reshape(2, 5), y, *args, out, out.copy())
    with pytest.raises(ValueError, match="len"):
        _coba_c.coba_fused(y, y[:3], *args, out, out.copy())
    with pytest.raises(ValueError, match="len"):
        _coba_c.coba_fused(y, y, *args, out[:5], out.copy())
    with pytest.raises((BufferError, ValueError), match="contiguous"):
        _coba_c.coba_fused(y, y, *args, np.zeros(20)[::2], out.copy())
    frozen = out.copy()
    frozen.flags.writeable = False
    with pytest.raises((BufferError, ValueError)):
        _coba_c.coba_fused(y, y, *args, frozen, out.copy())


def test_coba_runs_the_compiled_kernel_when_it_is_built():
    from stiffcli.estimators.coba import _fused_kernel

    _coba_c = pytest.importorskip("stiffcli.estimators._coba_c", reason="the C kernel was not built")
    assert _fused_kernel() is _coba_c.coba_fused
