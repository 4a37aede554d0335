"""The finite-memory COBA (coba-window): exact like COBA, without its memory of earlier phases."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stiffcli.config import load_toml
from stiffcli.errors import ConfigError, MissingSignalError
from stiffcli.estimators.coba import Coba, CobaParams
from stiffcli.estimators.coba_window import CobaWindow, CobaWindowParams, _window_moments, window_samples
from stiffcli.io import read_log
from stiffcli.model.params import ModelParams
from stiffcli.sim import SimConfig, StepInput, TeleopInput, simulate

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _step_loop(est: CobaWindow, signals: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    est.reset()
    N = signals["force"].shape[0]
    out, se = np.empty(N), np.empty(N)
    for k in range(N):
        out[k] = est.step({name: float(v[k]) for name, v in signals.items()})
        se[k] = est.std_error
    return out, se


def _brute_moments(X: np.ndarray, y: np.ndarray, W: int) -> np.ndarray:
    rows = []
    for k in range(X.shape[0]):
        a = max(0, k - W + 1)
        xc = X[a : k + 1] - X[a : k + 1].mean()
        yc = y[a : k + 1] - y[a : k + 1].mean()
        rows.append((k + 1 - a, xc @ xc, xc @ yc, yc @ yc))
    return np.array(rows).reshape(-1, 4)


@pytest.mark.parametrize("N, W", [(0, 5), (1, 5), (4, 5), (5, 5), (23, 5), (100, 7), (64, 64), (300, 3)])
def test_window_moments_equal_the_two_pass_definition(N, W):
    rng = np.random.default_rng(N * 31 + W)
    # A large common offset and a drift: the blocked sums must not lose the small in-window spread.
    X = 0.5 + np.cumsum(rng.standard_normal(N)) * 1e-4
    y = -20.0 + rng.standard_normal(N)
    n, C_xx, C_xy, C_yy = _window_moments(X, y, W)
    ref = _brute_moments(X, y, W)
    assert n.shape == (N,)
    if N:
        np.testing.assert_array_equal(n, ref[:, 0])
        np.testing.assert_allclose(C_xx, ref[:, 1], rtol=1e-9, atol=1e-20)
        np.testing.assert_allclose(C_xy, ref[:, 2], rtol=1e-9, atol=1e-16)
        np.testing.assert_allclose(C_yy, ref[:, 3], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("K_s", [250.0, 500.0, 1000.0, 2000.0, 4000.0])
def test_exact_from_the_first_moving_sample_in_ideal_conditions(K_s):
    """Thesis sec. 6.5.1, kept: no noise, K_sn = 1000, -5 N step: exact once the force moves."""
    model = ModelParams(nominal_stiffness=1000.0)
    sim = simulate(SimConfig(model=model, duration=1.5, stiffness=((0.0, K_s),), input_force=StepInput(((0.5, -5.0),))))
    est = CobaWindow(CobaWindowParams(), model).run(sim.signals).estimate
    first_command = int(np.flatnonzero(sim.signals["command"] != 0)[0])
    moving = first_command + 1 + model.delay  # the first sample at which the force differs from its start
    assert sim.signals["force"][moving] != sim.signals["force"][moving - 1]
    assert np.all(sim.signals["force"][:moving] == sim.signals["force"][0])
    np.testing.assert_array_equal(est[:moving], model.nominal_stiffness)
    assert np.max(np.abs(est[moving:] / K_s - 1.0)) < 1e-9


def test_run_equals_the_step_loop_on_a_noisy_closed_loop_log():
    model = ModelParams(nominal_stiffness=800.0)
    sim = simulate(
        SimConfig(
            model=model, duration=1.5, stiffness=((0.0, 1500.0),), input_force=TeleopInput(), noise_std=0.04, seed=7
        )
    )
    est = CobaWindow(CobaWindowParams(window=0.05, rel_error=0.05), model)
    trace = est.run(sim.signals)
    loop, se = _step_loop(est, sim.signals)
    np.testing.assert_allclose(trace.estimate, loop, rtol=1e-9)
    finite = np.isfinite(se)
    np.testing.assert_array_equal(np.isfinite(trace.extra["std_error"]), finite)
    np.testing.assert_allclose(trace.extra["std_error"][finite], se[finite], rtol=1e-6)
    assert np.unique(trace.estimate).size > 50  # the gate accepted many different estimates


def test_memory_ends_one_window_after_a_change_of_stiffness():
    """Ideal spring whose stiffness drops 3000 -> 300 N/m under a new step: once the window lies
    wholly after the change and the force moves, the estimate is exact; faithful COBA is not."""
    model = ModelParams(nominal_stiffness=1500.0)
    sim = simulate(
        SimConfig(
            model=model,
            duration=3.0,
            stiffness=((0.0, 3000.0), (1.5, 300.0)),
            input_force=StepInput(((0.2, -10.0), (1.5, -15.0))),
        )
    )
    params = CobaWindowParams()
    W = window_samples(params.window, model.ts)
    est = CobaWindow(params, model).run(sim.signals).estimate
    change = int(np.flatnonzero(sim.signals["stiffness"] == 300.0)[0])
    assert np.max(np.abs(est[change + W : change + 2 * W] / 300.0 - 1.0)) < 1e-9
    coba = Coba(CobaParams(), model).run(sim.signals).estimate
    assert abs(coba[-1] / 300.0 - 1.0) > 0.2  # the history bias this variant removes


def test_free_space_does_not_bias_the_contact_estimate():
    """Ideal free space -> contact (thesis notes: faithful COBA settles ~2760 N/m for K_s = 6000)."""
    model = ModelParams(nominal_stiffness=3000.0)
    sim = simulate(
        SimConfig(
            model=model,
            duration=1.5,
            stiffness=((0.0, 6000.0),),
            environment="surface",
            start_position=0.004,
            input_force=StepInput(((0.1, -10.0),)),
        )
    )
    W = window_samples(CobaWindowParams().window, model.ts)
    est = CobaWindow(CobaWindowParams(), model).run(sim.signals).estimate
    contact = int(np.flatnonzero(sim.signals["stiffness"] > 0)[0])
    settled = contact + W + 1
    assert sim.t[settled] - sim.t[contact] < 0.2
    assert np.max(np.abs(est[settled:] / 6000.0 - 1.0)) < 1e-6
    coba = Coba(CobaParams(), model).run(sim.signals).estimate
    assert coba[-1] < 0.6 * 6000.0


def _sample(name: str) -> tuple[dict[str, np.ndarray], np.ndarray, ModelParams]:
    log = read_log(SAMPLES / f"{name}.csv")
    table = load_toml(SAMPLES / f"{name}.toml")["model"]
    model = ModelParams(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in table.items()})
    return log.signals, log.t, model


@pytest.mark.parametrize("name", ["sponge_contact_ks500", "hetero_ks3000_to_300"])
def test_sample_logs_within_five_percent_within_0p2_s_of_each_change(name):
    """The issue's bar on the shipped noisy logs: +-5 % within 0.2 s of every change, and staying."""
    signals, t, model = _sample(name)
    est = CobaWindow(CobaWindowParams(), model).run(signals).estimate
    K = signals["stiffness"]
    changes = np.flatnonzero(np.diff(K) != 0) + 1
    assert changes.size >= 1
    bounds = list(changes[1:]) + [K.shape[0]]
    for start, stop in zip(changes, bounds, strict=True):
        if K[start] == 0:
            continue  # leaving contact: no stiffness to find
        after = (t >= t[start] + 0.2) & (np.arange(K.shape[0]) < stop)
        err = np.abs(est[after] / K[start] - 1.0)
        assert np.max(err) <= 0.05, f"{name}: change at {t[start]:.3f} s, worst {np.max(err):.3f}"


def test_a_force_offset_changes_nothing():
    """The observers are re-synchronised to the measured force over each window, so a sensor bias
    (constant force offset) does not move the estimate."""
    model = ModelParams(nominal_stiffness=800.0)
    sim = simulate(
        SimConfig(
            model=model, duration=1.0, stiffness=((0.0, 1200.0),), input_force=TeleopInput(), noise_std=0.02, seed=3
        )
    )
    est = CobaWindow(CobaWindowParams(), model)
    base = est.run(sim.signals).estimate
    shifted = est.run({**sim.signals, "force": sim.signals["force"] + 3.0}).estimate
    np.testing.assert_allclose(shifted, base, rtol=1e-7)


def test_needs_force_and_command():
    est = CobaWindow(CobaWindowParams(), ModelParams())
    with pytest.raises(MissingSignalError, match="command"):
        est.run({"force": np.zeros(10)})


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"window": 0.0}, "window"),
        ({"window": float("nan")}, "window"),
        ({"rel_error": -0.1}, "rel_error"),
        ({"abs_error": float("inf")}, "abs_error"),
        ({"rel_error": 0.0, "abs_error": 0.0}, "rel_error"),
        ({"initial_estimate": -1.0}, "initial_estimate"),
    ],
)
def test_bad_parameters_are_named(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        CobaWindowParams(**kwargs)
