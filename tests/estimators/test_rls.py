"""Position-based RLS baselines (thesis sec. 1.2 and 7.3.4), tested against their theory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stiffcli.errors import ConfigError, MissingSignalError
from stiffcli.estimators import Rls, RlsJoint, RlsParams
from stiffcli.sim import ScenarioOptions, build_scenario, simulate
from tests.reference_models import rel_diff

K_TRUE = 800.0
NO_PRIOR = 1e30  # P_0 so large that the prior 1/P_0 [m^2] is negligible against any x^2 here
TWO_PUSHES = ((0.1, -10.0), (0.7, 3.0), (1.0, -10.0))  # press, pull off into free space, press again


def _contact_log(**options) -> dict[str, np.ndarray]:
    """The simulator's contact scenario (free space, impact, contact) against K = 800 N/m at X0 = 0."""
    options = {"ks": K_TRUE, "ksn": K_TRUE, **options}
    result = simulate(build_scenario("contact", ScenarioOptions(**options)))
    return {**result.signals, "t": result.t}


def _timed(F, X, ts: float = 1.2e-3) -> dict[str, np.ndarray]:
    """Force and position with uniform stamps t_k = k ts [s]."""
    F, X = np.asarray(F, dtype=float), np.asarray(X, dtype=float)
    return {"force": F, "position": X, "t": np.arange(F.shape[0]) * ts}


def _step_trace(est, signals: dict[str, np.ndarray], extras: tuple[str, ...]):
    est.reset()
    t = signals["t"] if "t" in signals else np.arange(signals["force"].shape[0]) * 1.2e-3
    rows = zip(signals["force"].tolist(), signals["position"].tolist(), t.tolist(), strict=True)
    out, cols = [], {name: [] for name in extras}
    for F, X, tk in rows:
        out.append(est.step({"force": F, "position": X, "t": tk}))
        for name in extras:
            cols[name].append(float(getattr(est, name)))
    return np.array(out), {name: np.array(v) for name, v in cols.items()}


def _episodes(contact: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], contact.astype(int), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _weighted_fit(x: np.ndarray, F: np.ndarray, lam: float, P0: float) -> float:
    """argmin_K  lam^n/P0 K^2 + sum lam^(n-1-i) (F_i - K x_i)^2: the closed form, term by term."""
    w = lam ** np.arange(x.size - 1, -1, -1.0)
    return float(np.sum(w * x * F) / (lam**x.size / P0 + np.sum(w * x * x)))


@pytest.fixture(scope="module")
def clean_contact() -> dict[str, np.ndarray]:
    return _contact_log()


@pytest.fixture(scope="module")
def two_pushes() -> dict[str, np.ndarray]:
    return _contact_log(duration=2.0, steps=TWO_PUSHES)


# --- rls against its theory ----------------------------------------------------------------------


def test_clean_contact_log_has_one_contact_at_the_surface(clean_contact):
    """What the theory tests below rely on: one contact, F = K min(X - 0, 0) exactly."""
    F, X = clean_contact["force"], clean_contact["position"]
    assert len(_episodes(F != 0.0)) == 1
    np.testing.assert_allclose(F, K_TRUE * np.minimum(X, 0.0), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("threshold", [0.0, 0.1, 0.5, 2.0])
@pytest.mark.parametrize("forgetting", [1.0, 0.995, 0.95])
def test_estimate_is_the_late_onset_bias_formula(clean_contact, threshold, forgetting):
    """X0_hat is the position where |F| first exceeds epsilon, so F = K x + F_s with x = X - X0_hat
    and F_s the force at onset: K_k = K + F_s sum(w x)/sum(w x^2), exactly."""
    F, X = clean_contact["force"], clean_contact["position"]
    p = RlsParams(threshold=threshold, forgetting=forgetting, onset="thesis", initial_covariance=NO_PRIOR)
    trace = Rls(p).run(clean_contact)
    ((s, stop),) = _episodes(trace.extra["contact"] > 0)
    assert s == int(np.flatnonzero(np.abs(F) > threshold)[0])
    np.testing.assert_array_equal(trace.extra["x0"][s:stop], np.full(stop - s, X[s]))
    x = X[s:stop] - X[s]
    F_s = F[s]
    for k in range(1, stop - s):
        w = forgetting ** np.arange(k, -1, -1.0)
        theory = K_TRUE + F_s * np.sum(w * x[: k + 1]) / np.sum(w * x[: k + 1] ** 2)
        assert trace.estimate[s + k] == pytest.approx(theory, rel=1e-9)
    # the second contact sample is the first with x != 0: K (X - X0)/(X - X0_hat), X0 = 0
    assert trace.estimate[s + 1] == pytest.approx(K_TRUE * X[s + 1] / (X[s + 1] - X[s]), rel=1e-9)
    assert trace.estimate[s] == 0.0  # x = 0 at the onset: no information yet


def test_bias_grows_with_the_threshold_and_vanishes_as_it_goes_to_zero(clean_contact):
    """Thesis sec. 7.3.4: higher thresholds give estimation peaks at contact and a poor X0_hat."""
    final, peak = [], []
    for threshold in (2.0, 1.0, 0.5, 0.1, 0.0):
        p = RlsParams(threshold=threshold, forgetting=0.995, onset="thesis", initial_covariance=NO_PRIOR)
        est = Rls(p).run(clean_contact).estimate
        final.append(est[-1] / K_TRUE - 1.0)
        peak.append(np.max(est) / K_TRUE - 1.0)
    assert all(a > b > 0 for a, b in zip(final, final[1:], strict=False))
    assert all(a > b > 0 for a, b in zip(peak, peak[1:], strict=False))
    assert final[0] > 0.2 and peak[0] > 10.0  # epsilon = 2 N: 26 % off, 17 times K at contact
    assert final[-1] < 0.005  # epsilon = 0: X0_hat is one sample's penetration late


@pytest.mark.parametrize("P0", [NO_PRIOR, 1e6])
def test_without_forgetting_equals_batch_least_squares_over_the_contact(P0):
    """lambda = 1: K_k is the least-squares fit over the episode so far, with the prior as one
    pseudo-observation sqrt(1/P0) K = 0 (noisy log, seeded)."""
    signals = _contact_log(noise_std=0.04, seed=3)
    F, X = signals["force"], signals["position"]
    trace = Rls(RlsParams(threshold=0.5, forgetting=1.0, onset="thesis", initial_covariance=P0)).run(signals)
    episodes = _episodes(trace.extra["contact"] > 0)
    assert len(episodes) >= 1
    s, stop = max(episodes, key=lambda e: e[1] - e[0])
    assert stop - s > 500
    for k in [s + 1, s + 2, s + 10, s + 100, (s + stop) // 2, stop - 1]:
        A = np.concatenate([[math.sqrt(1.0 / P0)], X[s : k + 1] - X[s]])[:, None]
        b = np.concatenate([[0.0], F[s : k + 1]])
        (K_ls,), *_ = np.linalg.lstsq(A, b, rcond=None)
        assert trace.estimate[k] == pytest.approx(K_ls, rel=1e-9)


def test_forgetting_is_exponential_weighting_with_the_prior():
    signals = _contact_log(noise_std=0.04, seed=8)
    F, X = signals["force"], signals["position"]
    p = RlsParams(threshold=0.5, forgetting=0.99, onset="thesis", initial_covariance=1e5)
    trace = Rls(p).run(signals)
    s, stop = max(_episodes(trace.extra["contact"] > 0), key=lambda e: e[1] - e[0])
    for k in [s + 1, s + 5, s + 300, stop - 1]:
        want = _weighted_fit(X[s : k + 1] - X[s], F[s : k + 1], 0.99, 1e5)
        assert trace.estimate[k] == pytest.approx(want, rel=1e-9)


def test_sign_convention_is_free():
    """Pushing the other way (F and X - X0 both positive) gives the same positive stiffness."""
    signals = _contact_log(noise_std=0.04, seed=4)
    mirrored = {"force": -signals["force"], "position": -signals["position"], "t": signals["t"]}
    a = Rls().run(signals).estimate
    b = Rls().run(mirrored).estimate
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=0.0)
    assert np.median(a[a != 0]) > 0


def test_free_space_is_exactly_zero(clean_contact):
    trace = Rls(RlsParams(onset="thesis")).run(clean_contact)
    free = np.abs(clean_contact["force"]) <= 0.5
    assert free.sum() > 100 and (~free).sum() > 100
    np.testing.assert_array_equal(trace.estimate[free], 0.0)
    np.testing.assert_array_equal(trace.extra["contact"], (~free).astype(float))
    assert np.all(np.isnan(trace.extra["x0"][free])) and np.all(np.isfinite(trace.extra["x0"][~free]))


def test_a_contact_without_motion_gives_no_estimate():
    """A one-sample contact, and a contact at a standstill, have x = X - X0_hat = 0 throughout."""
    F = np.array([0.0, -3.0, 0.0, -2.0, -2.5, -3.0, 0.0])
    X = np.array([1e-3, 0.0, 1e-3, -1e-3, -1e-3, -1e-3, 0.0])
    trace = Rls().run(_timed(F, X))
    np.testing.assert_array_equal(trace.estimate, np.zeros(7))
    np.testing.assert_array_equal(trace.extra["contact"], [0, 1, 0, 1, 1, 1, 0])


def test_each_episode_is_fitted_alone_on_its_own_onset(two_pushes):
    """Resets at transitions: the estimate at the end of each episode is the least-squares fit
    over that episode only, with x measured from that episode's X0_hat."""
    F, X = two_pushes["force"], two_pushes["position"]
    measured = F.copy()
    measured[_episodes(F != 0.0)[0][1] :] += 0.4  # a sensor bias b_2 = 0.4 N after the first contact
    p = RlsParams(forgetting=1.0, onset="thesis", initial_covariance=NO_PRIOR)
    trace = Rls(p).run({"force": measured, "position": X})
    episodes = _episodes(trace.extra["contact"] > 0)
    assert len(episodes) == 2
    for s, stop in episodes:
        x = X[s:stop] - X[s]
        assert trace.estimate[stop - 1] == pytest.approx(np.sum(x * measured[s:stop]) / np.sum(x * x), rel=1e-9)
    # the bias moves the second onset deeper: to where the true force first exceeds epsilon + b_2
    unbiased, biased = _episodes(np.abs(F) > 0.5)[1][0], _episodes(np.abs(F) > 0.9)[1][0]
    assert episodes[1][0] == biased > unbiased
    assert trace.extra["x0"][biased] == X[biased] < X[unbiased]


def test_thesis_sec_7_3_4_episodes_of_the_same_object_disagree_when_the_bias_changes():
    """epsilon = 0 and a sensor bias that appears after the first contact (F measured = F + b_i,
    b_1 = 0, b_2 = 0.2 N): free space now reads as contact, the second push is fitted together with
    the free-space motion and its estimate is far off; without the bias both episodes agree."""
    signals = _contact_log(duration=2.0, steps=((0.1, -3.0), (0.7, 3.0), (1.0, -3.0)))
    F, X = signals["force"], signals["position"]
    (a1, b1), (a2, b2) = _episodes(F != 0.0)
    medians = {}
    for bias in (0.0, 0.2):
        measured = F.copy()
        measured[b1:] += bias
        est = Rls(RlsParams(threshold=0.0, onset="thesis")).run(_timed(measured, X)).estimate
        medians[bias] = [np.median(est[b - (b - a) // 5 : b]) for a, b in ((a1, b1), (a2, b2))]
    np.testing.assert_allclose(medians[0.0], K_TRUE, rtol=0.01)
    assert medians[0.2][0] == medians[0.0][0]
    assert medians[0.2][1] < 0.5 * medians[0.2][0]  # about 220 N/m against 804 N/m


# --- rls-joint ------------------------------------------------------------------------------------


def test_joint_fit_recovers_stiffness_and_rest_position_without_noise(clean_contact):
    trace = RlsJoint(RlsParams(initial_covariance=NO_PRIOR)).run(clean_contact)
    fitted = np.flatnonzero(np.abs(clean_contact["force"]) > 0.5)
    first = fitted[0]
    np.testing.assert_array_equal(trace.estimate[:first], 0.0)  # nothing fitted yet
    assert trace.estimate[first] == 0.0 and np.isnan(trace.extra["x0"][first])  # one point: no slope
    np.testing.assert_allclose(trace.estimate[first + 1 :], K_TRUE, rtol=1e-9)
    np.testing.assert_allclose(trace.extra["x0"][first + 1 :], 0.0, atol=1e-12)


@pytest.mark.parametrize("bias", [0.3, -0.3])
def test_joint_fit_puts_a_constant_bias_into_the_offset(clean_contact, bias):
    """F + b = K (X - X0) + b = a X + b': K exact, apparent rest position X0 - b/K."""
    signals = {**clean_contact, "force": clean_contact["force"] + bias}
    trace = RlsJoint(RlsParams(initial_covariance=NO_PRIOR)).run(signals)
    first = int(np.flatnonzero(np.abs(signals["force"]) > 0.5)[0])
    np.testing.assert_allclose(trace.estimate[first + 1 :], K_TRUE, rtol=1e-9)
    np.testing.assert_allclose(trace.extra["x0"][first + 1 :], -bias / K_TRUE, rtol=1e-7)
    # rls, with its contact detection and onset X0_hat, is biased by the same sensor bias
    rls = Rls(RlsParams(onset="thesis", initial_covariance=NO_PRIOR)).run(signals).estimate
    assert abs(rls[-1] / K_TRUE - 1.0) > 0.02


def test_joint_fit_holds_over_skipped_samples():
    F = np.array([0.1, -1.0, -2.0, 0.2, -3.0, 0.0])
    X = np.array([1.0, 0.0, -1e-3, 5.0, -2e-3, 9.0])
    trace = RlsJoint(RlsParams(initial_covariance=NO_PRIOR, forgetting=1.0)).run({"force": F, "position": X})
    # F = 1000 X - 1 on the fitted samples: K = 1000 N/m, X0 = 1 mm
    np.testing.assert_allclose(trace.estimate, [0.0, 0.0, 1000.0, 1000.0, 1000.0, 1000.0], rtol=1e-9)
    np.testing.assert_allclose(trace.extra["x0"][2:], 1e-3, rtol=1e-9)
    assert np.all(np.isnan(trace.extra["x0"][:2]))


# --- run() equals a loop over step() --------------------------------------------------------------


def _random_contacts(n: int, seed: int) -> dict[str, np.ndarray]:
    """A long log crossing a surface at X0 = 0 many times: smooth random motion, K = 800 N/m,
    0.04 N noise; with a small threshold the noise makes many short and one-sample contacts."""
    rng = np.random.default_rng(seed)
    v = np.cumsum(rng.standard_normal(n)) * 2e-6
    v -= np.convolve(v, np.ones(2001) / 2001, mode="same")  # keep the motion bounded
    X = np.cumsum(v) * 0.05 + 1e-4
    return _timed(K_TRUE * np.minimum(X, 0.0) + rng.standard_normal(n) * 0.04, X)


@pytest.fixture(scope="module")
def varied_logs() -> dict[str, dict[str, np.ndarray]]:
    return {
        "clean_contact": _contact_log(),
        "noisy_contact": _contact_log(noise_std=0.04, seed=1),
        "noisy_two_pushes": _contact_log(duration=2.0, steps=TWO_PUSHES, noise_std=0.04, seed=2),
        "biased_two_pushes": _contact_log(
            duration=2.0, steps=TWO_PUSHES, noise_std=0.04, seed=6, bias=0.2, bias_after_contact=-0.3
        ),
        "random_200k": _random_contacts(200_000, seed=5),
    }


CASES = [
    ("clean_contact", RlsParams()),
    ("noisy_contact", RlsParams()),
    ("noisy_contact", RlsParams(threshold=0.0)),
    ("noisy_two_pushes", RlsParams(threshold=0.05, forgetting=0.98)),
    ("biased_two_pushes", RlsParams(threshold=0.2, forgetting=1.0, initial_covariance=1e8)),
    ("random_200k", RlsParams(threshold=0.05)),
]


@pytest.mark.parametrize(("case", "params"), CASES)
def test_rls_run_equals_loop_over_step(varied_logs, case, params):
    signals = varied_logs[case]
    rls = Rls(params)
    est_step, extra = _step_trace(rls, signals, ("contact", "x0"))
    trace = rls.run(signals)
    assert trace.name == "rls" and trace.estimate.shape == signals["force"].shape
    np.testing.assert_allclose(trace.estimate, est_step, rtol=1e-9, atol=0.0)
    assert rel_diff(trace.estimate, est_step) < 1e-9
    np.testing.assert_array_equal(trace.extra["contact"], extra["contact"])
    np.testing.assert_array_equal(trace.extra["x0"], extra["x0"])
    assert np.ptp(est_step) > 0.0
    if case == "random_200k":  # the long log does exercise many and tiny episodes
        lengths = [b - a for a, b in _episodes(extra["contact"] > 0)]
        assert len(lengths) > 1000 and min(lengths) == 1 and max(lengths) > 1000


@pytest.mark.parametrize(("case", "params"), CASES)
def test_rls_joint_run_equals_loop_over_step(varied_logs, case, params):
    signals = varied_logs[case]
    joint = RlsJoint(params)
    est_step, extra = _step_trace(joint, signals, ("x0",))
    trace = joint.run(signals)
    assert trace.name == "rls-joint" and trace.estimate.shape == signals["force"].shape
    np.testing.assert_allclose(trace.estimate, est_step, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(trace.extra["x0"], extra["x0"], rtol=1e-9, atol=0.0)
    assert np.ptp(est_step) > 0.0


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_reset_restarts_the_estimator(cls, varied_logs):
    signals = varied_logs["noisy_contact"]
    est = cls()
    first, _ = _step_trace(est, signals, ())
    for k in range(50):  # leave some state behind
        est.step({"force": -5.0, "position": -1e-3 * k, "t": 1e3 + 1e-3 * k})
    again, _ = _step_trace(est, signals, ())  # _step_trace calls reset()
    np.testing.assert_array_equal(first, again)


# --- parameters and signals -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("threshold", -0.1),
        ("threshold", math.nan),
        ("threshold", math.inf),
        ("forgetting", 0.0),
        ("forgetting", 1.01),
        ("forgetting", -0.5),
        ("forgetting", math.nan),
        ("memory_s", 0.0),
        ("memory_s", -1.0),
        ("memory_s", math.inf),
        ("memory_s", math.nan),
        ("onset", "late"),
        ("initial_covariance", 0.0),
        ("initial_covariance", -1.0),
        ("initial_covariance", math.inf),
    ],
)
def test_params_validation_names_the_key(key, value):
    with pytest.raises(ConfigError, match=rf"^\[rls\] {key} "):
        RlsParams(**{key: value})


def test_default_params():
    p = RlsParams()
    assert (p.threshold, p.memory_s, p.forgetting, p.onset, p.initial_covariance) == (0.5, 0.24, None, "anchored", 1e12)
    assert RlsParams(forgetting=1, threshold=0).forgetting == 1.0 and isinstance(
        RlsParams(threshold=1).threshold, float
    )
    # the default memory is the former default 0.995 per sample at the thesis's 1.2 ms, to 0.3 %
    assert -1.2e-3 / math.log(0.995) == pytest.approx(p.memory_s, rel=3e-3)
    assert RlsParams(forgetting=0.99).memory_s is None and RlsParams(memory_s=2).memory_s == 2.0
    assert Rls().required_signals == ("force", "position", "t")
    assert RlsJoint(RlsParams(forgetting=0.99)).required_signals == ("force", "position")


def test_memory_and_forgetting_together_are_refused():
    with pytest.raises(ConfigError, match=r"^\[rls\] memory_s .* and forgetting .* give one"):
        RlsParams(memory_s=0.5, forgetting=0.99)


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_missing_position_is_reported(cls):
    with pytest.raises(MissingSignalError, match="'position'"):
        cls().run({"force": np.zeros(10), "command": np.zeros(10)})


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_mismatched_shapes_are_rejected(cls):
    with pytest.raises(ValueError, match="position"):
        cls().run({"force": np.zeros(10), "position": np.zeros(9), "t": np.arange(10.0)})


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_run_does_not_modify_its_inputs(cls, varied_logs):
    signals = {name: values.copy() for name, values in varied_logs["noisy_two_pushes"].items()}
    for values in signals.values():
        values.flags.writeable = False  # an in-place write would raise
    before = {name: values.copy() for name, values in signals.items()}
    cls().run(signals)
    for name, values in signals.items():
        np.testing.assert_array_equal(values, before[name])


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_empty_and_free_space_logs(cls):
    assert cls().run(_timed(np.zeros(0), np.zeros(0))).estimate.shape == (0,)
    trace = cls().run(_timed(np.full(20, 0.1), np.linspace(0, 1, 20)))
    np.testing.assert_array_equal(trace.estimate, np.zeros(20))
    assert np.all(np.isnan(trace.extra["x0"]))


@pytest.mark.parametrize(
    ("force", "position"),
    [
        ((1.0, -1.0), (0.0, 5e-324)),  # a subnormal displacement: the slope a is subnormal
        ((5.0, 1.0), (0.0, 5e-324)),
        ((1.0, 1e50), (0.0, -5e-324)),
        ((1.0, 1.0, 1.0), (0.0, 5e-324, 5e-324)),
    ],
)
def test_joint_fit_x0_is_never_infinite_where_the_slope_is_within_rounding_of_zero(force, position):
    """X_0 = X_r - c/a overflows for a subnormal a: it is NaN (undefined), as for a = 0, in both paths."""
    signals = _timed(force, position)
    est = RlsJoint()
    trace = est.run(signals)
    assert np.isfinite(trace.estimate).all()
    assert not np.isinf(trace.extra["x0"]).any(), trace.extra["x0"]
    stepped, cols = _step_trace(est, signals, ("x0",))
    assert not np.isinf(cols["x0"]).any(), cols["x0"]
    np.testing.assert_array_equal(trace.extra["x0"], cols["x0"])
    np.testing.assert_array_equal(trace.estimate, stepped)
