"""ASBA, the active-state based algorithm (thesis sec. 4.2, Algorithms 1-2, Theorem 1, sec. 6.4)."""

from __future__ import annotations

import functools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.linalg
import scipy.signal

import stiffcli.estimators.asba as asba_module
from stiffcli.config import config_from_tables
from stiffcli.errors import ConfigError
from stiffcli.estimators.asba import Asba, AsbaParams, CurveBank, active_state_step_response, default_cache_dir
from stiffcli.model.aob import ForceController, replay_active_state
from stiffcli.model.controller import design_force_loop
from stiffcli.model.params import ModelParams
from stiffcli.model.plant import discretize
from stiffcli.sim import SimConfig, StepInput, TeleopInput, simulate
from tests.cli_helpers import invoke, ok, one_line_error
from tests.reference_models import place_by_charpoly, reference_plant, rel_diff

# Table 6.1, ASBA column: T_s = T_d = 0.002 s, K_D = 15, tau_f = 0.045 s, R = 1
ASBA_MODEL = ModelParams(ts=0.002, kd=15.0, tau_f=0.045, q_noise=(1e-5, 1e-12, 1e-12, 1e-5))
CANDIDATES = tuple(float(k) for k in range(100, 6001, 100))  # S of sec. 6.4
N_CURVE = 1001  # T_I = 2 s at T_s = 0.002 s
K_STEP = 500  # the -5 N step at t = 1 s of sec. 6.4 is sample 500


@pytest.fixture(scope="module")
def cache_home(tmp_path_factory):
    return tmp_path_factory.mktemp("xdg-cache")


@pytest.fixture(autouse=True)
def _private_cache(cache_home, monkeypatch):
    """Every bank built here without an explicit cache_dir lives in a temporary cache, not the user's."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache_home))


def _model(K_sn: float) -> ModelParams:
    return replace(ASBA_MODEL, nominal_stiffness=float(K_sn))


def _sim(K_sn, K_s, *, duration=1.4, steps=((1.0, -5.0),), noise_std=0.0, seed=0, input_force=None):
    config = SimConfig(
        model=_model(K_sn),
        duration=duration,
        stiffness=((0.0, float(K_s)),),
        input_force=input_force if input_force is not None else StepInput(steps=steps),
        noise_std=noise_std,
        seed=seed,
    )
    return simulate(config).signals


def _step_loop(est: Asba, signals) -> np.ndarray:
    est.reset()
    names = [n for n in ("reference", "active_state", "nominal_stiffness") if n in signals]
    return np.array([est.step({n: float(signals[n][k]) for n in names}) for k in range(len(signals["reference"]))])


# --- Theorem 1: p_hat = I^{K_sn,K_s} * dr ------------------------------------------------------


@pytest.mark.parametrize(
    ("K_sn", "K_s"), [(5000, 500), (3000, 6000), (1000, 2000), (1000, 300), (500, 700), (200, 1300)]
)
def test_theorem_1_active_state_is_the_step_response_convolved_with_the_reference_differences(K_sn, K_s):
    # Two steps late enough for the time-varying Kalman gains to be steady to 1e-12 (K_sn = 200 is the
    # slowest: 2168 samples); the log ends 1.8 s after the first step, inside T_I = 2 s.
    s = _sim(K_sn, K_s, duration=6.2, steps=((4.4, -5.0), (4.8, -10.0)))
    curve = CurveBank(_model(K_sn), CANDIDATES, N_CURVE).row(K_sn)[CANDIDATES.index(float(K_s))]
    r = design_force_loop(_model(K_sn)).L_1 * s["reference"]  # r_k = L_1 f_k
    dr = np.diff(r, prepend=0.0)
    expected = np.convolve(dr, curve)[: dr.shape[0]]
    p_hat = s["active_state"]
    assert np.max(np.abs(p_hat)) > 0.05  # the mismatch drives the active state
    # measured: max |p_hat - I * dr| <= 1.9e-11 max |p_hat| over these pairs
    assert np.max(np.abs(p_hat - expected)) <= 1e-10 * np.max(np.abs(p_hat))


def test_theorem_1_assumes_steady_gains():
    """At t = 1 s (the sec. 6.4 step) the gains for K_sn = 200 are still 1.5 % off steady, and the bank
    curve, computed with steady gains, is 0.7 % off the logged active state."""
    s = _sim(200, 1300)
    curve = CurveBank(_model(200), CANDIDATES, N_CURVE).row(200)[CANDIDATES.index(1300.0)]
    dr = np.diff(design_force_loop(_model(200)).L_1 * s["reference"], prepend=0.0)
    rel = rel_diff(s["active_state"], np.convolve(dr, curve)[: dr.shape[0]])
    assert 1e-3 < rel < 2e-2  # measured 6.7e-3


@pytest.mark.parametrize("K_sn", [200.0, 1000.0, 3900.0, 6000.0])
def test_matched_candidate_curve_is_zero_to_round_off(K_sn):
    curves = active_state_step_response(ASBA_MODEL, K_sn, np.array([K_sn, K_sn + 100.0]), N_CURVE)
    # measured over all of S: max |I^{K,K}| = 3.0e-15, the neighbour K + 100 reaches at least 3.9e-3
    assert np.max(np.abs(curves[0])) <= 1e-14
    assert np.max(np.abs(curves[1])) > 1e-3


def test_matched_candidate_curve_is_exactly_zero():
    curves = active_state_step_response(ASBA_MODEL, 1000.0, np.array([1000.0]), N_CURVE)
    assert np.all(curves == 0.0)


def _reference_step_response(model: ModelParams, K_sn: float, K_sc: float, n: int) -> np.ndarray:
    """p_hat after a unit step of r from the 7-state closed loop, built from the theory.

    State [x (true plant with K_sc), z = (x_hat, p_hat) (AOB)]; with u_{k-1} = r_{k-1} - [L_r, 1] z_{k-1}:
    x_k = Phi_t x_{k-1} + Gamma u_{k-1},  z_k = (I - K C_a)(Phi_a z_{k-1} + Gamma_a u_{k-1}) + K C x_k,
    K the steady gain of the filtering DARE of the augmented model, L_r placed by the characteristic polynomial.
    """
    Phi_sn, Gamma = reference_plant(K_sn, model.kd, model.ts, model.delay)
    Phi_t, _ = reference_plant(K_sc, model.kd, model.ts, model.delay)
    pole = math.exp(-model.ts / model.tau_f)
    L_r = place_by_charpoly(Phi_sn, Gamma, np.array([pole, pole] + [0.0] * model.delay))
    n_x = Phi_sn.shape[0]
    Phi_a = np.zeros((n_x + 1, n_x + 1))
    Phi_a[:n_x, :n_x] = Phi_sn
    Phi_a[:n_x, n_x] = Gamma
    Phi_a[n_x, n_x] = 1.0
    Gamma_a = np.append(Gamma, 0.0)
    C = np.eye(n_x)[0]
    C_a = np.eye(n_x + 1)[0]
    P = scipy.linalg.solve_discrete_are(Phi_a.T, C_a[:, None], np.diag(model.q_noise), np.array([[model.r_noise]]))
    K = P @ C_a / (C_a @ P @ C_a + model.r_noise)
    M = np.append(L_r, 1.0)
    IKC = np.eye(n_x + 1) - np.outer(K, C_a)
    A = np.block(
        [
            [Phi_t, -np.outer(Gamma, M)],
            [np.outer(K, C @ Phi_t), IKC @ (Phi_a - np.outer(Gamma_a, M)) - (C @ Gamma) * np.outer(K, M)],
        ]
    )
    B = np.concatenate([Gamma, IKC @ Gamma_a + (C @ Gamma) * K])
    out = np.eye(2 * n_x + 1)[-1][None, :]
    _, y, _ = scipy.signal.dlsim((A, B[:, None], out, np.zeros((1, 1)), model.ts), np.ones(n))
    return y[:, 0]


@pytest.mark.parametrize("K_sn", [200.0, 1000.0, 5000.0])
def test_step_response_equals_the_independent_closed_loop(K_sn):
    K_sc = np.array([100.0, K_sn + 100.0, 1300.0, 6000.0])
    got = active_state_step_response(ASBA_MODEL, K_sn, K_sc, N_CURVE)
    assert got.shape == (4, N_CURVE)
    assert np.all(got[:, 0] == 0.0)  # at rest at the step's own sample: I_0 = 0
    for curve, K in zip(got, K_sc, strict=True):
        # measured <= 6.4e-10 (K_sn = 1000 against the growing K_sc = 6000 curve), most ~1e-12
        assert rel_diff(curve, _reference_step_response(ASBA_MODEL, K_sn, K, N_CURVE)) <= 5e-9


# --- the curve bank and its disk cache ---------------------------------------------------------------


def test_a_second_asba_loads_the_bank_and_computes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    s = _sim(5000, 500)
    first = Asba(AsbaParams(), _model(5000))
    trace = first.run(s)
    assert first.bank.computed == 1
    assert first.bank.path is not None and first.bank.path.parent == tmp_path / "stiffcli"
    second = Asba(AsbaParams(), _model(5000))
    assert set(second.bank.rows) == {5000.0}
    second.bank.ensure(np.array([5000.0]))
    assert second.bank.computed == 0
    np.testing.assert_array_equal(second.bank.row(5000.0), first.bank.row(5000.0))
    np.testing.assert_array_equal(second.run(s).estimate, trace.estimate)
    assert second.bank.computed == 0


def test_the_cache_holds_one_row_per_nominal_stiffness(tmp_path):
    cand = CANDIDATES[:5]
    first = CurveBank(_model(1000), cand, 101, cache_dir=tmp_path)
    first.ensure(np.array([1000.0, 1000.0, 2000.0]))
    assert first.computed == 2
    # K_sn is not part of the key: a model designed for another K_sn shares the file and adds its row
    other = CurveBank(_model(3000), cand, 101, cache_dir=tmp_path)
    assert other.path == first.path
    other.ensure(np.array([1000.0, 2000.0, 3000.0]))
    assert other.computed == 1
    third = CurveBank(_model(1000), cand, 101, cache_dir=tmp_path)
    assert sorted(third.rows) == [1000.0, 2000.0, 3000.0]
    assert third.row(3000.0).shape == (5, 101)


@pytest.mark.parametrize(
    "change",
    [
        {"kd": 10.0},
        {"ts": 0.0012},
        {"tau_f": 0.03},
        {"r_noise": 2.0},
        {"q_noise": (1e-6, 1e-12, 1e-12, 1e-5)},
        {"delay": 2, "q_noise": (1e-5, 1e-12, 1e-12, 1e-12, 1e-5)},
        {"candidates": CANDIDATES[:4]},
        {"n": 51},
    ],
)
def test_another_model_or_bank_shape_gets_another_cache_file(tmp_path, change):
    base = CurveBank(_model(1000), CANDIDATES[:5], 101, cache_dir=tmp_path)
    model = replace(_model(1000), **{k: v for k, v in change.items() if k not in ("candidates", "n")})
    bank = CurveBank(model, change.get("candidates", CANDIDATES[:5]), change.get("n", 101), cache_dir=tmp_path)
    assert bank.path != base.path
    assert bank.path.parent == base.path.parent == tmp_path


def _corrupt(data: bytes, how: str) -> bytes:
    if how == "garbage":
        return b"not a cache"
    if how == "empty":
        return b""
    if how == "truncated":
        return data[: len(data) // 2]
    mid = len(data) // 2  # inside the curves' data: the zip member's CRC no longer matches
    return data[:mid] + bytes([data[mid] ^ 0x55]) + data[mid + 1 :]


@pytest.mark.parametrize("how", ["garbage", "empty", "truncated", "flipped byte"])
def test_a_damaged_cache_file_is_recomputed(tmp_path, how):
    cand = CANDIDATES[:5]
    good = CurveBank(_model(1000), cand, 101, cache_dir=tmp_path)
    good.ensure(np.array([1000.0]))
    assert good.path is not None
    good.path.write_bytes(_corrupt(good.path.read_bytes(), how))
    bank = CurveBank(_model(1000), cand, 101, cache_dir=tmp_path)
    bank.ensure(np.array([1000.0]))
    assert bank.computed == 1
    np.testing.assert_array_equal(bank.row(1000.0), good.row(1000.0))
    again = CurveBank(_model(1000), cand, 101, cache_dir=tmp_path)  # the file was rewritten whole
    again.ensure(np.array([1000.0]))
    assert again.computed == 0


def test_cache_false_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    est = Asba(AsbaParams(cache=False), _model(5000))
    est.run(_sim(5000, 500))
    assert est.bank.path is None
    assert list(tmp_path.iterdir()) == []


def test_default_cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "stiffcli"
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("XDG_CACHE_HOME", "")
    assert default_cache_dir() == tmp_path / ".cache" / "stiffcli"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_cache_dir() == tmp_path / ".cache" / "stiffcli"


# --- run() equals a loop over step() -------------------------------------------------------------


def _edited_nominal(signals):
    """A piecewise K_sn column: ASBA switches curve rows where it changes (one K_sn outside S)."""
    out = dict(signals)
    K_sn = signals["nominal_stiffness"].copy()
    K_sn[560:] = 1500.0
    K_sn[620:] = 1234.5
    out["nominal_stiffness"] = K_sn
    return out


_LOGS = {
    "noise-free step": lambda: (_model(5000), _sim(5000, 500), AsbaParams()),
    "noisy step": lambda: (_model(5000), _sim(5000, 500, noise_std=0.04, seed=1), AsbaParams()),
    "teleop": lambda: (
        _model(800),
        _sim(800, 1500, duration=3.0, input_force=TeleopInput(), noise_std=0.04, seed=4),
        AsbaParams(),
    ),
    "piecewise K_sn": lambda: (
        _model(1000),
        _edited_nominal(_sim(1000, 2000, noise_std=0.04, seed=2)),
        AsbaParams(),
    ),
    "non-default params": lambda: (
        _model(1000),
        _sim(1000, 400, duration=1.4, steps=((0.2, -5.0), (0.5, -8.0), (0.9, -3.0)), noise_std=0.04, seed=3),
        AsbaParams(t_i=1.0, w=120, w2=60, t_l=0.3, t_lse=5, t_u=1, t_o=3),
    ),
    "several steps, small K_sn": lambda: (
        _model(200),
        _sim(
            200, 600, duration=8.0, steps=((1.0, -5.0), (3.0, -10.0), (5.0, -5.0), (7.0, -8.0)), noise_std=0.04, seed=1
        ),
        AsbaParams(),
    ),
    "shorter than t_lse": lambda: (_model(1000), _sim(1000, 2000, duration=0.014, steps=((0.0, -5.0),)), AsbaParams()),
}


@pytest.mark.parametrize("name", list(_LOGS))
def test_run_equals_a_loop_over_step(name):
    model, signals, params = _LOGS[name]()
    before = {k: v.copy() for k, v in signals.items()}
    est = Asba(params, model)
    trace = est.run(signals)
    assert trace.estimate.shape == trace.extra["proposal"].shape == signals["reference"].shape
    np.testing.assert_array_equal(trace.estimate, _step_loop(est, signals))
    for k, v in before.items():  # run() leaves its inputs alone
        np.testing.assert_array_equal(signals[k], v)


@pytest.mark.parametrize("name", list(_LOGS))
def test_run_in_short_pieces_equals_run_in_long_ones(name, monkeypatch):
    """run() convolves the candidate curves over pieces of the proposing runs: where the pieces are cut
    changes no proposal."""
    model, signals, params = _LOGS[name]()
    whole = Asba(params, model).run(signals)
    monkeypatch.setattr(asba_module, "_PIECE", 5)
    pieces = Asba(params, model).run(signals)
    np.testing.assert_array_equal(pieces.extra["proposal"], whole.extra["proposal"])
    np.testing.assert_array_equal(pieces.estimate, whole.estimate)


def test_a_piecewise_nominal_stiffness_uses_each_row():
    model, signals, params = _LOGS["piecewise K_sn"]()
    est = Asba(replace(params, cache=False), model)
    edited = est.run(signals).extra["proposal"]
    assert sorted(est.bank.rows) == [1000.0, 1234.5, 1500.0]
    constant = est.run({k: v for k, v in signals.items() if k != "nominal_stiffness"}).extra["proposal"]
    np.testing.assert_array_equal(edited[:560], constant[:560])
    assert not np.array_equal(edited[560:], constant[560:], equal_nan=True)


@pytest.mark.parametrize("K_sn", [100.0, 200.0])
def test_matched_noise_free_log_proposes_only_the_nominal_stiffness(K_sn):
    """With K_s = K_sn and no noise p_hat is ~0, and so is only the K_sn curve: every proposal is K_sn.

    Regression: the windowed least squares once came from differences of a cumulative sum, which
    cancelled once a diverging candidate (K_sc >> K_sn) had piled up large errors, and proposed 6000.
    """
    s = _sim(K_sn, K_sn, duration=6.0, steps=((1.0, -5.0), (3.0, -10.0), (5.0, -5.0)))
    proposal = Asba(AsbaParams(), _model(K_sn)).run(s).extra["proposal"]
    valid = np.isfinite(proposal)
    assert valid.sum() > 2000
    assert np.all(proposal[valid] == K_sn)


# --- Algorithm 1, step 3: acceptance; Algorithm 2, step 1: the trigger ---------------------------------

SYN_CANDIDATES = (100.0, 200.0, 300.0, 400.0, 500.0)
SYN_K_SN = 300.0


def _synthetic(*, t_u=2, t_o=3, t_lse=1, w=60, w2=60, t_l=0.1, initial=None, max_residual=math.inf) -> Asba:
    """ASBA with a made-up bank: candidate c's curve is the constant c / 100, so after a single
    reference step dr its expected active state is (c / 100) dr for the next w samples. No residual
    gate unless ``max_residual`` is given: Algorithm 1 as the thesis has it."""
    params = AsbaParams(
        candidates=SYN_CANDIDATES,
        t_i=0.2,
        w=w,
        w2=w2,
        t_l=t_l,
        t_lse=t_lse,
        t_u=t_u,
        t_o=t_o,
        cache=False,
        initial_estimate=initial,
        max_residual=max_residual,
    )
    est = Asba(params, _model(SYN_K_SN))
    est.bank.rows[SYN_K_SN] = np.repeat(np.asarray(SYN_CANDIDATES)[:, None] / 100.0, est.n_curve, axis=1)
    return est


def _proposing(est: Asba, proposals, *, restep_at=None):
    """Signals whose least-squares proposal (t_lse = 1) is ``proposals[k]`` at every sample: f steps
    from rest to 1 N at k = 0 (and to 2 N at ``restep_at``); p_hat_k = (K / 100) dr of the latest step."""
    N = len(proposals)
    f = np.ones(N)
    if restep_at is not None:
        f[restep_at:] = 2.0
    dr = design_force_loop(_model(SYN_K_SN)).L_1 * 1.0  # r_k = L_1 f_k
    p_hat = np.array([(K if K is not None else SYN_K_SN) / 100.0 * dr for K in proposals])
    return {"reference": f, "active_state": p_hat}


def _both(est: Asba, signals) -> tuple[np.ndarray, np.ndarray]:
    trace = est.run(signals)
    loop = _step_loop(est, signals)
    np.testing.assert_array_equal(trace.estimate, loop)
    return trace.estimate, trace.extra["proposal"]


@pytest.mark.parametrize(("K", "need"), [(400.0, 2), (500.0, 2), (200.0, 3), (100.0, 3)])
def test_a_proposal_is_accepted_after_need_plus_one_equal_proposals(K, need):
    """Above K_sn after t_u + 1 equal proposals (k - t_u .. k), below after t_o + 1."""
    est = _synthetic(t_u=2, t_o=3)
    estimate, proposal = _both(est, _proposing(est, [K] * 8))
    np.testing.assert_array_equal(proposal, np.full(8, K))
    np.testing.assert_array_equal(estimate[:need], SYN_K_SN)
    np.testing.assert_array_equal(estimate[need:], K)


def test_an_interrupted_run_starts_again():
    est = _synthetic(t_u=2, t_o=3)
    estimate, _ = _both(est, _proposing(est, [400, 400, 200, 400, 400, 400, 200, 200, 200, 300, 200, 200, 200, 200]))
    assert list(estimate) == [300] * 5 + [400] * 8 + [200]


def test_a_proposal_equal_to_the_nominal_stiffness_is_never_accepted():
    est = _synthetic(t_u=2, t_o=3, initial=1000.0)
    estimate, proposal = _both(est, _proposing(est, [SYN_K_SN] * 20))
    np.testing.assert_array_equal(proposal, SYN_K_SN)
    np.testing.assert_array_equal(estimate, 1000.0)  # the initial estimate holds
    estimate, _ = _both(est, _proposing(est, [400.0] * 3 + [SYN_K_SN] * 20))
    np.testing.assert_array_equal(estimate[2:], 400.0)


def _both_with_residual(est: Asba, signals):
    trace = est.run(signals)
    est.reset()
    loop, residual, noise = [], [], []
    for k in range(len(signals["reference"])):
        loop.append(est.step({n: float(v[k]) for n, v in signals.items()}))
        residual.append(est.residual)
        noise.append(est.noise_ratio)
    np.testing.assert_array_equal(trace.estimate, loop)
    np.testing.assert_allclose(trace.extra["quality"], residual, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(trace.extra["noise_ratio"], noise)
    return trace


def test_a_poor_match_is_not_accepted_and_contradicts_the_held_estimate():
    """t_lse = 1: 400 N/m explains p_hat exactly for 3 samples (residual 0: accepted), then p_hat
    jumps to what 100 N/m predicts for the rest: over the stretch since the step 100 N/m explains
    the most, but poorly, and the held 400 worse: no estimate (NaN), and 100 is never accepted."""
    est = _synthetic(t_u=2, t_o=3, max_residual=0.1)
    trace = _both_with_residual(est, _proposing(est, [400.0] * 3 + [100.0] * 20))
    assert list(trace.estimate[:3]) == [300.0, 300.0, 400.0]
    assert trace.extra["quality"][2] == 0.0
    assert not np.any(trace.estimate == 100.0)
    gone = np.flatnonzero(np.isnan(trace.estimate))
    assert gone.size and np.all(np.isnan(trace.estimate[gone[0] :]))
    assert np.all(np.isnan(trace.extra["quality"][gone[0] :]))
    # without the gate (the thesis's Algorithm 1) 100 N/m is accepted after t_o + 1 proposals
    plain = _synthetic(t_u=2, t_o=3)
    assert _both(plain, _proposing(plain, [400.0] * 3 + [100.0] * 20))[0][-1] == 100.0


def test_t_u_and_t_o_zero_accept_the_first_proposal():
    est = _synthetic(t_u=0, t_o=0)
    estimate, _ = _both(est, _proposing(est, [400, 200, 500, 300, 100]))
    assert list(estimate) == [400, 200, 500, 500, 100]


def test_an_invalid_sample_resets_the_run():
    """w = 60: the step at k = 0 validates k = 0 .. 59; k = 60 is invalid; a new step at 61 validates
    again. Two 400s before the gap and one after it are not three in a row."""
    est = _synthetic(t_u=2, t_o=3, w=60)
    proposals = [None] * 58 + [400.0, 400.0, None] + [400.0] * 5
    estimate, proposal = _both(est, _proposing(est, proposals, restep_at=61))
    assert np.isnan(proposal[60]) and np.all(np.isfinite(proposal[:60])) and np.all(np.isfinite(proposal[61:]))
    np.testing.assert_array_equal(estimate[:63], SYN_K_SN)
    np.testing.assert_array_equal(estimate[63:], 400.0)


def test_t_lse_warm_up_after_a_trigger():
    """The first proposal comes when t_lse valid samples are in the least-squares window."""
    est = _synthetic(t_lse=4)
    _, proposal = _both(est, _proposing(est, [400.0] * 10))
    assert np.all(np.isnan(proposal[:3])) and np.all(proposal[3:] == 400.0)


def _proposals_after(est: Asba, f: np.ndarray) -> np.ndarray:
    p_hat = np.zeros_like(f)
    _, proposal = _both(est, {"reference": f, "active_state": p_hat})
    return np.isfinite(proposal)


def test_a_step_from_rest_triggers_and_a_small_variation_does_not():
    est = _synthetic(w=60, w2=60, t_l=0.1)
    f = np.zeros(400)
    f[10:] = -5.0  # from rest: the mean |r| before it is 0
    f[100:] = -5.4  # |dr| = 0.4 L_1 < T_L * 5 L_1 = 0.5 L_1
    f[200:] = -6.0  # |dr| = 0.6 L_1 > T_L * 5.4 L_1 = 0.54 L_1
    f[300:] = -6.5  # |dr| = 0.5 L_1 < 0.6 L_1
    valid = _proposals_after(est, f)
    expected = np.zeros(400, dtype=bool)
    expected[10:70] = True  # valid for w samples from the large variation
    expected[200:260] = True
    np.testing.assert_array_equal(valid, expected)


def test_the_trigger_compares_with_the_mean_of_the_previous_w2_samples():
    """-50 N for 30 samples, then -1 N: a 0.2 N variation 60 samples later exceeds T_L times the mean
    |r| of the last 20 samples (1 N) but not of the last 100 (15.6 N)."""
    f = np.zeros(200)
    f[10:40] = -50.0
    f[40:] = -1.0
    f[100:] = -1.2
    short = _proposals_after(_synthetic(w=30, w2=20, t_l=0.1), f)
    long = _proposals_after(_synthetic(w=30, w2=100, t_l=0.1), f)
    assert short[100:130].all() and not long[100:].any()
    np.testing.assert_array_equal(short[:100], long[:100])


def test_no_reference_variation_no_proposal():
    est = _synthetic()
    assert not _proposals_after(est, np.full(100, 0.0)).any()
    # a constant reference from the first sample is a step from rest at k = 0
    assert _proposals_after(est, np.full(100, -5.0))[:60].all()


# --- thesis sec. 6.4 ----------------------------------------------------------------------------------

SCENARIOS = {  # (K_sn, K_s): the acceptance parameter varied by the thesis
    "over 5000 -> 500": (5000.0, 500.0, "t_o", (5, 20)),
    "under 200 -> 1300": (200.0, 1300.0, "t_u", (2, 5)),
    "under 3000 -> 6000": (3000.0, 6000.0, "t_u", (2, 5)),
}
SEEDS = range(10)


@functools.cache
def _scenario_log(K_sn: float, K_s: float, seed: int | None):
    """The sec. 6.4 log: a -5 N step at t = 1 s, 1.4 s; seed None is noise-free, else noise std 0.04 N
    (variance 1.6e-3 N^2). ASBA does not feed back into the loop here, so one log serves every parameter."""
    if seed is None:
        return _sim(K_sn, K_s)
    return _sim(K_sn, K_s, noise_std=0.04, seed=seed)


def scenario_figures(K_sn: float, K_s: float, params: AsbaParams, seed: int | None) -> dict[str, float | None]:
    """Samples after the step (k - K_STEP) to the first accepted estimate and to the exact value,
    the first accepted estimate's error and the final estimate."""
    estimate = Asba(params, _model(K_sn)).run(_scenario_log(K_sn, K_s, seed)).estimate
    changed = np.flatnonzero(np.isfinite(estimate) & (estimate != estimate[0]))  # accepted, not NaN
    exact = np.flatnonzero(estimate == K_s)
    return {
        "first": int(changed[0]) - K_STEP if changed.size else None,
        "first_error": abs(float(estimate[changed[0]]) - K_s) if changed.size else None,
        "exact": int(exact[0]) - K_STEP if exact.size else None,
        "final": float(estimate[-1]),
    }


def _cases():
    for name, (K_sn, K_s, key, values) in SCENARIOS.items():
        for value in values:
            for t_lse in (12, 4):
                yield pytest.param(K_sn, K_s, key, value, t_lse, id=f"{name}, {key}={value}, T_LSE={t_lse}")


@pytest.mark.parametrize(("K_sn", "K_s", "key", "value", "t_lse"), list(_cases()))
def test_sec_6_4_noise_free_estimate_is_exact_at_a_known_sample(K_sn, K_s, key, value, t_lse):
    """The step at k0 triggers; the least-squares window holds t_lse valid samples at k0 + t_lse - 1,
    the first proposal, which is already K_s; need + 1 equal proposals end at k0 + t_lse - 1 + need."""
    params = AsbaParams(t_lse=t_lse, **{key: value})
    trace = Asba(params, _model(K_sn)).run(_scenario_log(K_sn, K_s, None))
    proposal, estimate = trace.extra["proposal"], trace.estimate
    first_proposal = K_STEP + t_lse - 1
    assert np.all(np.isnan(proposal[:first_proposal])) and np.all(proposal[first_proposal:] == K_s)
    accepted = first_proposal + value
    np.testing.assert_array_equal(estimate[:accepted], K_sn)
    np.testing.assert_array_equal(estimate[accepted:], K_s)


# Measured over seeds 0-9, median samples to the first accepted estimate (noise-free value in brackets):
#   5000 -> 500,  t_o = 5:  T_LSE 12: 21.5 (16), T_LSE 4: 16 (8);   t_o = 20: 45.5 (31), 48.5 (23)
#   200 -> 1300,  t_u = 2:  13 (13), 10 (5);                        t_u = 5:  16 (16), 13.5 (8)
#   3000 -> 6000, t_u = 2:  13 (13), 5 (5);                         t_u = 5:  16 (16), 8 (8)
# The noise-free value is a hard lower bound (noise only delays acceptance); the median is bounded
# loosely, by the noise-free value plus 2 (T_LSE + need).
@pytest.mark.parametrize(("K_sn", "K_s", "key", "value", "t_lse"), list(_cases()))
def test_sec_6_4_with_force_noise(K_sn, K_s, key, value, t_lse):
    params = AsbaParams(t_lse=t_lse, **{key: value})
    runs = [scenario_figures(K_sn, K_s, params, seed) for seed in SEEDS]
    first = np.array([r["first"] for r in runs], dtype=float)
    noise_free = t_lse - 1 + value
    assert np.all(np.isfinite(first)), "every seed accepts an estimate within 0.4 s"
    assert first.min() >= noise_free  # need + 1 equal proposals can come no sooner
    assert np.median(first) <= noise_free + 2 * (t_lse + value)
    assert abs(np.median([r["final"] for r in runs]) - K_s) <= 100.0
    assert max(r["first_error"] for r in runs) <= 500.0  # measured at most 400 N/m (5000 -> 500, t_o = 5)


# --- the active state replayed from force and command --------------------------------------------------


def test_replay_equals_the_simulators_active_state_with_noise():
    s = _sim(5000, 500, noise_std=0.04, seed=2)
    replayed = replay_active_state(_model(5000), s["force"], s["command"], s["nominal_stiffness"])
    np.testing.assert_allclose(replayed, s["active_state"], rtol=0, atol=1e-10 * np.max(np.abs(s["active_state"])))


def test_replay_follows_a_nominal_stiffness_change():
    """The simulator's controller retuned from K_sn = 3000 to 1000 at k = 400 (sec. 3.2.3)."""
    m = _model(3000)
    plant = discretize(1000.0, K_D=m.kd, T_s=m.ts, d=m.delay)
    controller = ForceController(m)
    rng = np.random.default_rng(7)
    N = 900
    f = np.where(np.arange(N) >= 100, -5.0, 0.0)
    f[600:] = -8.0
    y, u, p_hat, K_sn = (np.empty(N) for _ in range(4))
    x = np.zeros(plant.n)
    u_prev = 0.0
    for k in range(N):
        if k > 0:
            x = plant.Phi @ x + plant.Gamma * u_prev
        if k == 400:
            controller.retune(1000.0)
        y[k] = x[0] + 0.04 * rng.standard_normal()
        u[k] = u_prev = controller.step(y[k], f[k])
        p_hat[k], K_sn[k] = controller.aob.p_hat, controller.K_sn
    np.testing.assert_allclose(replay_active_state(m, y, u, K_sn), p_hat, rtol=0, atol=1e-10 * np.max(np.abs(p_hat)))
    assert np.max(np.abs(replay_active_state(m, y, u) - p_hat)) > 1e-3 * np.max(np.abs(p_hat))  # the change matters


def test_estimate_asba_without_active_state_matches_with_it(tmp_path, cache_home):
    (tmp_path / "model.toml").write_text(
        "[model]\nts = 0.002\nkd = 15.0\ntau_f = 0.045\nq_noise = [1e-5, 1e-12, 1e-12, 1e-5]\n"
    )
    logged = tmp_path / "logged.csv"
    args = ["--ks", "500", "--ksn", "5000", "--duration", "1.4", "--noise-std", "0.04", "--seed", "3"]
    result = invoke("simulate", str(logged), *args, "-c", str(tmp_path / "model.toml"))
    assert result.exit_code == 0, result.output
    replayed = tmp_path / "replayed.csv"
    pd.read_csv(logged).drop(columns="active_state").to_csv(replayed, index=False)
    replayed.with_suffix(".toml").write_bytes(logged.with_suffix(".toml").read_bytes())
    out = {}
    for path in (logged, replayed):
        result = invoke("estimate", str(path), "-e", "asba", "-o", str(tmp_path / path.stem), "--no-plots")
        assert result.exit_code == 0, (result.output, result.exception)
        out[path.stem] = (result.output, pd.read_csv(tmp_path / path.stem / "estimates.csv"))
    assert "recomputed by replaying the AOB" in out["replayed"][0]
    assert "recomputed" not in out["logged"][0]
    with_it, without_it = out["logged"][1], out["replayed"][1]
    np.testing.assert_array_equal(without_it["asba"].to_numpy(), with_it["asba"].to_numpy())
    np.testing.assert_array_equal(without_it["asba.proposal"].to_numpy(), with_it["asba.proposal"].to_numpy())
    assert with_it["asba"].iloc[0] == 5000.0 and with_it["asba"].iloc[-1] == 500.0
    assert any((cache_home / "stiffcli").glob("asba-bank-*.npz"))  # the bank went to the test's cache


# --- [asba] parameters -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"candidates": (100.0,)}, "candidates"),
        ({"candidates": (200.0, 100.0)}, "candidates"),
        ({"candidates": (100.0, 100.0, 200.0)}, "candidates"),
        ({"candidates": (0.0, 100.0)}, "candidates"),
        ({"candidates": (100.0, math.nan)}, "candidates"),
        ({"t_i": 0.0}, "t_i"),
        ({"t_i": math.inf}, "t_i"),
        ({"w": 0}, "w"),
        ({"w": 2.5}, "w"),
        ({"w": True}, "w"),
        ({"w2": 0}, "w2"),
        ({"t_lse": 0}, "t_lse"),
        ({"t_lse": 4.0}, "t_lse"),
        ({"t_u": -1}, "t_u"),
        ({"t_o": -1}, "t_o"),
        ({"t_o": True}, "t_o"),
        ({"t_l": 0.0}, "t_l"),
        ({"t_l": math.nan}, "t_l"),
    ],
)
def test_bad_parameters_name_the_key(kwargs, key):
    with pytest.raises(ConfigError, match=rf"^\[asba\] {key} must"):
        AsbaParams(**kwargs)


def test_asba_table_of_a_config():
    config = config_from_tables({"asba": {"candidates": [100, 200, 300], "t_lse": 4, "t_u": 2, "t_l": 0.2}})
    assert config.of("asba") == AsbaParams(candidates=(100.0, 200.0, 300.0), t_lse=4, t_u=2, t_l=0.2)
    with pytest.raises(ConfigError, match=r"^\[asba\] w must be a whole number"):
        config_from_tables({"asba": {"w": 8.5}})
    with pytest.raises(ConfigError, match=r"^\[asba\] t_lse must"):
        config_from_tables({"asba": {"t_lse": 0}})
    with pytest.raises(ConfigError, match=r"unknown key 'tlse' in \[asba\] \(did you mean 't_lse'\?\)"):
        config_from_tables({"asba": {"tlse": 4}})


@pytest.mark.parametrize("value", [-1.0, math.nan])
def test_a_bad_initial_estimate_names_the_key(value):
    with pytest.raises(ConfigError, match=r"^\[asba\] initial_estimate"):
        AsbaParams(initial_estimate=value)


def test_a_change_of_k_sn_ends_the_curves_validity_until_the_next_large_reference_change(tmp_path):
    """After a retune the active state follows another design than the curves of the step before:
    no proposal until a new large reference variation; the step and batch paths agree."""
    from stiffcli.estimators.base import replay
    from stiffcli.model.params import ModelParams
    from stiffcli.sim import SimConfig, StepInput, simulate

    model = ModelParams(nominal_stiffness=1000.0)
    run = simulate(
        SimConfig(
            model=model, duration=2.0, stiffness=((0.0, 2000.0),), input_force=StepInput(((0.2, -5.0), (1.2, -8.0)))
        )
    )
    signals = dict(run.signals)
    k_retune = int(0.23 / model.ts)  # 30 ms after the first step, inside its validity window
    signals["nominal_stiffness"] = np.where(np.arange(run.t.size) < k_retune, 1000.0, 1500.0)
    est = Asba(
        AsbaParams(candidates=(1000.0, 1500.0, 2000.0, 2500.0), t_lse=4, t_u=2, t_o=5), model, cache_dir=tmp_path
    )
    trace = est.run(signals)
    proposal = trace.extra["proposal"]
    second = int(1.2 / model.ts)
    assert np.isnan(proposal[k_retune:second]).all()
    assert np.isfinite(proposal[second : second + est.w]).any()
    np.testing.assert_array_equal(replay(est, signals), trace.estimate)


def test_a_stop_while_the_cache_is_written_leaves_no_temporary_file(tmp_path, monkeypatch):
    from stiffcli.io.atomic import Interrupted

    def half_written(file, **arrays):
        Path(file).write_bytes(b"PK half a zip")
        raise Interrupted(15)  # SIGTERM, as the command line raises it

    monkeypatch.setattr(np, "savez", half_written)
    bank = CurveBank(_model(1000), CANDIDATES[:5], 101, cache_dir=tmp_path)
    with pytest.raises(Interrupted):
        bank.ensure(np.array([1000.0]))
    assert list(tmp_path.iterdir()) == []


def _well_formed_but_wrong(row: np.ndarray, how: str) -> dict[str, np.ndarray]:
    bad = row.copy()
    if how == "nan curve":
        bad[2, 40] = np.nan
        return {"k_sn": np.array([1000.0]), "curves": bad[None]}
    if how == "infinite curve":
        bad[0, 0] = np.inf
        return {"k_sn": np.array([1000.0]), "curves": bad[None]}
    if how == "shorter curves":
        return {"k_sn": np.array([1000.0]), "curves": row[None, :, :50]}
    if how == "fewer candidates":
        return {"k_sn": np.array([1000.0]), "curves": row[None, :3]}
    if how == "nan K_sn":
        return {"k_sn": np.array([np.nan]), "curves": row[None]}
    if how == "K_sn 0":
        return {"k_sn": np.array([0.0, 1000.0]), "curves": np.stack([row, row])}
    return {"k_sn": np.array([1000.0]), "curves": np.ones((1, 5, 101), dtype=np.int8)}  # "integer curves"


@pytest.mark.parametrize(
    "how",
    ["nan curve", "infinite curve", "shorter curves", "fewer candidates", "nan K_sn", "K_sn 0", "integer curves"],
)
def test_a_cache_file_with_wrong_numbers_is_recomputed(tmp_path, how):
    cand = CANDIDATES[:5]
    good = CurveBank(_model(1000), cand, 101, cache_dir=tmp_path)
    good.ensure(np.array([1000.0]))
    assert good.path is not None
    np.savez(good.path, **_well_formed_but_wrong(good.row(1000.0), how))
    bank = CurveBank(_model(1000), cand, 101, cache_dir=tmp_path)
    assert bank.rows == {}
    bank.ensure(np.array([1000.0]))
    assert bank.computed == 1
    np.testing.assert_array_equal(bank.row(1000.0), good.row(1000.0))


def test_a_cache_that_cannot_be_written_leaves_no_partial_file(tmp_path, monkeypatch):
    def full(file, **arrays):
        with open(file, "wb") as fh:
            fh.write(b"PK\x03\x04 half a zip")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    bank = CurveBank(_model(1000), CANDIDATES[:5], 101, cache_dir=tmp_path)
    bank.ensure(np.array([1000.0]))  # only costs time
    assert bank.computed == 1 and list(tmp_path.iterdir()) == []


# --- after free space, and the match residual (issue: ASBA settled on 1900 N/m on the sponge run) ------

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _log_and_model(path: Path):
    """A log and the [model] of its sidecar."""
    from stiffcli.config import load_toml
    from stiffcli.io import read_log

    log = read_log(path)
    table = load_toml(path.with_suffix(".toml"))["model"]
    model = ModelParams(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in table.items()})
    return log, model


def _last_half_second_honest(t, estimate, residual, K_s, max_residual):
    """In the last 0.5 s every estimate is within 10 % of K_s, or NaN, or carries a poor residual."""
    last = t >= t[-1] - 0.5
    wrong = np.isfinite(estimate) & (np.abs(estimate / K_s - 1.0) > 0.10)
    flagged = ~(residual <= max_residual)  # NaN (no residual) counts as flagged
    return bool(np.all(~wrong[last] | flagged[last]))


def test_sponge_sample_gives_no_estimate_rather_than_1900():
    """Free space, then contact with 500 N/m: the only reference step (0.1008 s) comes 68 samples before
    the contact (0.1824 s), so no candidate curve (a step from rest *in contact*) describes the active
    state; the best explains half of it (residual 0.50 at 400 N/m; 500 N/m: 0.60). Before: 1900 N/m from
    0.87 s to the end, the last proposal accepted before the curves' validity ran out."""
    log, model = _log_and_model(SAMPLES / "sponge_contact_ks500.csv")
    params = AsbaParams()
    trace = Asba(params, model).run(log.signals)
    estimate = trace.estimate
    assert not np.any(estimate == 1900.0)
    in_contact = log.signals["stiffness"] > 0
    assert np.all(np.isnan(estimate[in_contact]) | (np.abs(estimate[in_contact] / 500.0 - 1.0) <= 0.10))
    assert np.isnan(estimate[-1])
    assert _last_half_second_honest(log.t, estimate, trace.extra["quality"], 500.0, params.max_residual)


@pytest.mark.parametrize("K_s", [300.0, 1500.0, 4000.0])
def test_free_space_then_contact_runs_are_right_or_say_so(tmp_path, K_s):
    """The sponge command with other stiffnesses (K_sn 800, -5 N at 0.1 s, contact at 0.1824 s, 2 s).
    Before: 2400 N/m (K_s 300), 1900 (1500) and 2400 (4000) held to the end with no word about them
    (4000 N/m under K_sn 800 bounces off the surface to the end: no candidate describes it)."""
    log_path = tmp_path / "run.csv"
    sponge = ("--scenario", "contact", "--ksn", 800, "--steps", "0.1:-5", "--duration", 2, "--noise-std", 0.04)
    ok(invoke("simulate", log_path, *sponge, "--ks", K_s, "--bias", 0.05, "--bias-after-contact", 0.12, "--seed", 4))
    log, model = _log_and_model(log_path)
    params = AsbaParams()
    trace = Asba(params, model).run(log.signals)
    assert _last_half_second_honest(log.t, trace.estimate, trace.extra["quality"], K_s, params.max_residual)


def test_matched_noisy_sample_log_does_not_drift():
    """matched_ks1000 (K_s = K_sn = 1000, -5 N at 1 s, noise 0.04 N): the curves decay into the noise
    and the least squares follows it. Before: the estimate wandered over 700-1800 N/m in the last
    0.5 s and ended at 1800; now a proposal explaining too little of the active state is not accepted."""
    log, model = _log_and_model(SAMPLES / "matched_ks1000.csv")
    estimate = Asba(AsbaParams(), model).run(log.signals).estimate
    finite = estimate[np.isfinite(estimate)]
    assert np.all(finite == 1000.0)


def test_matched_noisy_sample_log_keeps_the_nominal_stiffness():
    """matched_ks1000: with K_s = K_sn there is no mismatch and the active state after the -5 N step
    is noise (rms 1.2e-3 over the 834 samples before it, at most 2.7e-3 since it); every candidate's
    residual is ~1 because the residual is relative to that noise. Before: NaN from sample 865 (26 ms
    after the step) to the end. Now the held 1000 N/m stays while the active state since the step is
    within what the noise before it explains (rms ratio <= [asba] noise_ratio)."""
    log, model = _log_and_model(SAMPLES / "matched_ks1000.csv")
    params = AsbaParams()
    trace = Asba(params, model).run(log.signals)
    estimate = trace.estimate
    assert not np.any(np.isnan(estimate))
    assert abs(estimate[-1] / 1000.0 - 1.0) <= 0.05
    ratio = trace.extra["noise_ratio"]
    after = log.t >= 1.05
    assert np.all(ratio[after] <= params.noise_ratio)


@pytest.mark.parametrize("name", ["sponge_contact_ks500.csv", "contact_ks6000_ksn3000.csv"])
def test_free_space_step_is_not_taken_for_noise(name):
    """After a step made in free space the active state grows far beyond its level before the step
    (sponge: rms 0.0024 before, 0.043 over the first 32 samples after, 0.24 over 835): the noise test
    does not excuse it, and the estimate ends as NaN."""
    log, model = _log_and_model(SAMPLES / name)
    params = AsbaParams()
    trace = Asba(params, model).run(log.signals)
    assert np.isnan(trace.estimate[-1])
    ratio = trace.extra["noise_ratio"]
    assert np.nanmin(ratio[np.isnan(trace.estimate)]) > 3 * params.noise_ratio


@pytest.mark.parametrize("name", ["matched_ks1000.csv", "sponge_contact_ks500.csv"])
def test_noise_test_is_the_same_step_by_step(name):
    """run() and a loop over step() agree on the estimate, the residual and the noise ratio."""
    log, model = _log_and_model(SAMPLES / name)
    signals = {k: log.signals[k] for k in ("reference", "active_state", "nominal_stiffness")}
    _both_with_residual(Asba(AsbaParams(), model), signals)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("-1.0", "must be a non-negative number (0: off), got -1.0"),
        ("nan", "must be finite"),
        ("true", "must be a number"),
    ],
)
def test_a_bad_noise_ratio_is_one_line(tmp_path, value, message):
    cfg = tmp_path / "asba.toml"
    cfg.write_text(f"[asba]\nnoise_ratio = {value}\n")
    result = invoke("estimate", SAMPLES / "matched_ks1000.csv", "-e", "asba", "-c", cfg, "-o", tmp_path / "out")
    one_line_error(result, f"[asba] noise_ratio {message}")
    assert not (tmp_path / "out").exists()


def test_noise_ratio_zero_is_the_earlier_rule():
    """noise_ratio = 0 switches the noise test off: the matched log ends NaN again (as before)."""
    log, model = _log_and_model(SAMPLES / "matched_ks1000.csv")
    assert np.isnan(Asba(AsbaParams(noise_ratio=0.0), model).run(log.signals).estimate[-1])
