"""The RLS baselines on a log's own, irregular stamps: the memory in seconds ([rls] memory_s), the
onset-anchored fit of rls, and the defaults on a palpation-like log at 66 Hz and at 1 kHz."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stiffcli.errors import BadSamplesError
from stiffcli.estimators import Rls, RlsJoint, RlsParams
from tests.palpation_like import irregular_stamps, least_squares_slope, palpation_log

# (seed, traits) of palpation-like logs: starting pressed or not, slow and fast pressing, a surface
# that drifts under the sliding tool, more noise
PALPATIONS = [
    (1, {}),
    (2, {"mean_depth": 1.5e-3, "amplitude": 2.5e-3}),
    (3, {"press_hz": 0.3}),
    (4, {"mean_depth": 1.5e-3, "amplitude": 2.5e-3, "press_hz": 2.0}),
    (5, {"drift": 0.0}),
    (7, {"force_noise": 0.1}),
]


def _in_contact_median(estimate: np.ndarray, force: np.ndarray) -> float:
    return float(np.median(estimate[np.abs(force) > 0.5]))


def _step(est, signals: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    est.reset()
    out, x0 = [], []
    for F, X, t in zip(signals["force"].tolist(), signals["position"].tolist(), signals["t"].tolist(), strict=True):
        out.append(est.step({"force": F, "position": X, "t": t}))
        x0.append(est.x0)
    return np.array(out), np.array(x0)


@pytest.mark.parametrize(("seed", "traits"), PALPATIONS)
@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_defaults_follow_the_least_squares_slope_on_a_66_hz_palpation_log(cls, seed, traits):
    """Issue: on real 66 Hz palpation runs rls-joint gave 33-355 N/m and rls 1.4-3.2 times too much
    against 440-520 N/m by hand. Per-sample forgetting 0.995 is a 3 s memory at 66 Hz (the surface
    moves under it: rls-joint 0.2-0.3 of the slope here) and the onset found at 0.5 N biased rls
    (1.5-1.7 times). The defaults now come within 30 %, and within 30 % of the truth."""
    log = palpation_log(seed, **traits)
    assert 60 < 1 / np.median(np.diff(log.t)) < 70 and np.diff(log.t).max() > 0.06
    slope = least_squares_slope(log)
    assert slope == pytest.approx(log.stiffness, rel=0.05)  # the hand measurement is sound here
    median = _in_contact_median(cls().run(log.signals()).estimate, log.force)
    assert median == pytest.approx(slope, rel=0.3)
    assert median == pytest.approx(log.stiffness, rel=0.3)


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_one_default_memory_holds_from_60_hz_to_1_khz(cls):
    """The same recording at about 66 Hz and at 1 kHz gives the same estimate within 10 %:
    the memory is in seconds, not samples (per-sample 0.995 is 3 s at 66 Hz, 0.2 s at 1 kHz)."""
    slow, fast = palpation_log(11), palpation_log(11, period=1e-3)
    assert 900 < 1 / np.median(np.diff(fast.t)) < 1100
    a = _in_contact_median(cls().run(slow.signals()).estimate, slow.force)
    b = _in_contact_median(cls().run(fast.signals()).estimate, fast.force)
    assert a == pytest.approx(b, rel=0.1)
    assert b == pytest.approx(fast.stiffness, rel=0.1)


def test_rls_forgets_by_age_in_seconds_on_irregular_stamps():
    """K_k = sum w_i x_i y_i / (w_{s-1}/P_0 + sum w_i x_i^2) with w_i = exp(-(t_k - t_i)/tau),
    x = X - X_s and y = F - F_s from the onset s (the first sample here): the weights follow the
    stamps, gaps included."""
    rng = np.random.default_rng(21)
    t = irregular_stamps(rng, 3.0)
    X = -2e-3 - 1e-3 * np.sin(2 * np.pi * 1.3 * t) + rng.standard_normal(t.size) * 1e-5
    F = 500.0 * X - 0.3 + rng.standard_normal(t.size) * 0.05
    tau, P0 = 0.4, 1e6
    trace = Rls(RlsParams(memory_s=tau, initial_covariance=P0)).run({"force": F, "position": X, "t": t})
    assert (np.abs(F) > 0.5).all()  # one episode, from sample 0
    x, y = X - X[0], F - F[0]
    for k in (1, 7, 50, t.size // 2, t.size - 1):
        w = np.exp(-(t[k] - t[: k + 1]) / tau)
        want = np.sum(w * x[: k + 1] * y[: k + 1]) / (np.exp(-(t[k] - t[0]) / tau) / P0 + np.sum(w * x[: k + 1] ** 2))
        assert trace.estimate[k] == pytest.approx(want, rel=1e-9)


def test_rls_joint_forgets_by_age_in_contact():
    """rls-joint: weighted least squares of F = a (X - X_r) + c with w_j = the product of the
    forgetting of the fitted samples after j, exp(-(t_k - t_{k-1})/tau) each; skipped samples
    (|F| <= epsilon) neither fit nor forget."""
    rng = np.random.default_rng(22)
    t = irregular_stamps(rng, 4.0)
    X = -1e-3 - 2e-3 * np.sin(2 * np.pi * 0.9 * t)
    F = np.minimum(400.0 * X, 0.0) + rng.standard_normal(t.size) * 0.05
    tau, P0 = 0.3, 1e8
    trace = RlsJoint(RlsParams(memory_s=tau, initial_covariance=P0)).run({"force": F, "position": X, "t": t})
    fitted = np.flatnonzero(np.abs(F) > 0.5)
    assert 0.3 * t.size < fitted.size < 0.9 * t.size
    lam = np.exp(-np.diff(t, prepend=t[0]) / tau)
    X_r = X[fitted[0]]
    for n in (5, fitted.size // 3, fitted.size - 1):
        j = fitted[: n + 1]
        w = np.array([np.prod(lam[j[i + 1 :]]) for i in range(j.size)])
        A = np.column_stack([X[j] - X_r, np.ones(j.size)])
        R = (A.T * w) @ A + np.prod(lam[j]) * np.eye(2) / P0
        a, _ = np.linalg.solve(R, (A.T * w) @ F[j])
        assert trace.estimate[j[-1]] == pytest.approx(a, rel=1e-7)


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_memory_in_seconds_is_per_sample_forgetting_on_uniform_stamps(cls):
    """exp(-T_s / tau) = lambda: memory_s = -T_s / ln(lambda) on uniform stamps equals forgetting = lambda."""
    rng = np.random.default_rng(23)
    n, ts, lam = 3000, 1.2e-3, 0.99
    t = np.arange(n) * ts
    X = -3e-3 - 2e-3 * np.sin(2 * np.pi * 2.0 * t)
    F = np.minimum(800.0 * X + 1.0, 0.0) + rng.standard_normal(n) * 0.04
    F[:5] = 0.0  # the first sample has no period before it: its forgetting is 1, not lambda
    signals = {"force": F, "position": X, "t": t}
    by_time = cls(RlsParams(memory_s=-ts / math.log(lam))).run(signals).estimate
    by_sample = cls(RlsParams(forgetting=lam)).run({"force": F, "position": X}).estimate
    assert np.ptp(by_time) > 100.0
    np.testing.assert_allclose(by_time, by_sample, rtol=1e-9, atol=1e-9)


def test_a_pause_is_forgotten_by_its_length():
    """The stiffness changes from 300 to 900 N/m across a 2 s gap in the stamps, in contact all
    along: 20 samples after it the memory of 0.24 s has forgotten the 300 N/m (exp(-2/0.24) ~ 2e-4),
    where a per-sample factor of 0.995 would still remember it."""
    rng = np.random.default_rng(24)
    t = np.concatenate([irregular_stamps(rng, 3.0), 5.0 + irregular_stamps(rng, 3.0)])
    X = -3e-3 - 2e-3 * np.sin(2 * np.pi * 1.1 * t)
    F = np.where(t < 4.0, 300.0, 900.0) * X + rng.standard_normal(t.size) * 0.05
    after = int(np.searchsorted(t, 5.0)) + 20
    signals = {"force": F, "position": X, "t": t}
    assert RlsJoint().run(signals).estimate[after] == pytest.approx(900.0, rel=0.05)
    old = RlsJoint(RlsParams(forgetting=0.995)).run(signals).estimate[after]
    assert old < 700.0


def test_anchored_onset_removes_the_late_detection_bias():
    """Noise-free F = K min(X - X0, 0), detected only at |F| > 2 N: the line through the onset
    sample has slope K; the thesis's X0_hat = X_s gives K + F_s sum(w x)/sum(w x^2), far above."""
    n = 1500
    t = np.arange(n) * 0.015
    X = 2e-3 - 10e-3 * np.sin(np.pi * np.arange(n) / n)
    F = 480.0 * np.minimum(X, 0.0)
    signals = {"force": F, "position": X, "t": t}
    contact = np.abs(F) > 2.0
    assert contact.sum() > 500
    anchored = Rls(RlsParams(threshold=2.0, initial_covariance=1e30)).run(signals)
    thesis = Rls(RlsParams(threshold=2.0, onset="thesis")).run(signals)
    s = int(np.argmax(contact))
    np.testing.assert_allclose(anchored.estimate[contact][1:], 480.0, rtol=1e-6)
    np.testing.assert_allclose(anchored.extra["x0"][contact][1:], 0.0, atol=1e-9)  # X_s - F_s/K: the surface
    assert np.median(thesis.estimate[contact]) > 1.2 * 480.0
    assert thesis.extra["x0"][s] == X[s] < 0.0


CASES = [
    (RlsParams(), 31),
    (RlsParams(onset="thesis"), 32),
    (RlsParams(memory_s=0.05, threshold=0.05), 33),
    (RlsParams(memory_s=5.0, threshold=0.0), 34),
]


@pytest.mark.parametrize(("params", "seed"), CASES)
@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_run_equals_loop_over_step_on_irregular_stamps(cls, params, seed):
    log = palpation_log(seed, duration=20.0, mean_depth=1.0e-3, amplitude=2.5e-3, press_hz=1.7)
    signals = log.signals()
    est = cls(params)
    stepped, x0 = _step(est, signals)
    trace = est.run(signals)
    assert np.ptp(stepped) > 100.0
    np.testing.assert_allclose(trace.estimate, stepped, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(trace.extra["x0"], x0, rtol=1e-12, atol=0.0)
    assert np.isnan(x0).any() and np.isfinite(x0).any()


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
@pytest.mark.parametrize("bad", [math.nan, -1.0])
def test_stamps_that_go_backwards_are_refused(cls, bad):
    t = np.arange(10) * 0.015
    t[6] = bad
    signals = {"force": np.full(10, -2.0), "position": -np.arange(10) * 1e-3, "t": t}
    with pytest.raises(BadSamplesError, match=r"^(rls|rls-joint): time stamp .* at sample 6 .* memory_s"):
        cls().run(signals)
    est = cls()
    with pytest.raises(BadSamplesError, match="goes backwards"):
        _step(est, signals)
    # a per-sample forgetting needs no stamps at all
    cls(RlsParams(forgetting=0.99)).run({"force": signals["force"], "position": signals["position"]})


def test_decay_is_exp_to_an_ulp_inside_its_series_and_exp_beyond():
    """The forgetting exp(-dt / tau) by its series: within one ulp of math.exp on [-1/8, 0], and
    math.exp itself beyond, where a truncated series would be off."""
    from stiffcli.estimators.decay import DECAY_SERIES_BOUND, decay, decay_series

    x = -np.random.default_rng(35).uniform(0.0, DECAY_SERIES_BOUND, 20000)
    ulps = [abs(decay(v) - math.exp(v)) / math.ulp(math.exp(v)) for v in x.tolist()]
    assert max(ulps) <= 1.0
    assert decay(-0.0) == 1.0
    for v in (-0.126, -0.5, -3.0, -800.0):
        assert decay(v) == math.exp(v)
    assert abs(decay_series(-3.0) - math.exp(-3.0)) > 1e-6  # why the series stops at 1/8


def test_compiled_forgetting_is_the_step_forgetting_bit_for_bit():
    """The batch path's forgetting of every sample equals the step path's ``decay`` exactly, on
    stamps with periods inside the series and gaps beyond it."""
    from stiffcli.estimators._rls_kernels import forgetting
    from stiffcli.estimators.decay import DECAY_SERIES_BOUND, decay

    rng = np.random.default_rng(36)
    n = 4000
    t = np.cumsum(np.where(rng.random(n) < 0.05, rng.uniform(0.03, 0.08, n), rng.uniform(0.014, 0.02, n)))
    memory = 0.24
    scale = -1.0 / memory
    x = np.diff(t) * scale
    assert (x < -DECAY_SERIES_BOUND).sum() > 50 and (x >= -DECAY_SERIES_BOUND).sum() > 3000
    expected = np.array([1.0] + [decay(v) for v in ((t[1:] - t[:-1]) * scale).tolist()])
    got = forgetting(t, n, 1.0, memory)
    assert np.array_equal(got, expected)
