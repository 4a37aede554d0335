"""The per-sample quality of each estimator (``<name>.quality`` in estimates.csv), tested against
the theory it comes from: the standard error of a least-squares slope."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.estimators import Rls, RlsJoint, RlsParams
from stiffcli.estimators.coba_window import CobaWindow, CobaWindowParams
from stiffcli.model.params import ModelParams
from stiffcli.sim import ScenarioOptions, build_scenario, simulate


def _press(seed: int, n: int = 400, k: float = 800.0, noise: float = 0.04, offset: float = 0.0):
    """A press on a spring F = k (X - X0) + offset + noise, always in contact (|F| > 0.5 N)."""
    rng = np.random.default_rng(seed)
    X = np.linspace(-0.002, -0.012, n)
    F = k * X + offset + noise * rng.standard_normal(n)
    return {"force": F, "position": X, "t": np.arange(n) * 1.2e-3}


def _slope_se(x: np.ndarray, y: np.ndarray, *, through_origin: bool) -> float:
    """The textbook standard error of the least-squares slope of y on x."""
    if through_origin:
        K = (x @ y) / (x @ x)
        r = y - K * x
        return float(np.sqrt(r @ r / (x.size - 1) / (x @ x)))
    xc = x - x.mean()
    K = (xc @ (y - y.mean())) / (xc @ xc)
    r = (y - y.mean()) - K * xc
    return float(np.sqrt(r @ r / (x.size - 2) / (xc @ xc)))


def test_rls_joint_quality_is_the_standard_error_of_the_slope() -> None:
    s = _press(1, offset=-3.0)
    trace = RlsJoint(RlsParams(forgetting=1.0, initial_covariance=1e30)).run(s)
    expected = _slope_se(s["position"], s["force"], through_origin=False)
    assert trace.quality is not None
    assert trace.quality[-1] == pytest.approx(expected, rel=1e-6)
    # about 0.04 N of noise over a 10 mm press: a fraction of a N/m, far below the estimate
    assert 0.0 < trace.quality[-1] < 2.0


def test_rls_quality_is_the_standard_error_of_the_anchored_slope() -> None:
    s = _press(2)
    trace = Rls(RlsParams(forgetting=1.0, initial_covariance=1e30)).run(s)
    x = s["position"] - s["position"][0]
    y = s["force"] - s["force"][0]
    assert trace.quality is not None
    assert trace.quality[-1] == pytest.approx(_slope_se(x, y, through_origin=True), rel=1e-6)


def test_rls_quality_grows_with_the_noise() -> None:
    quiet = Rls(RlsParams()).run(_press(3, noise=0.01)).quality
    loud = Rls(RlsParams()).run(_press(3, noise=0.1)).quality
    assert quiet is not None and loud is not None
    assert loud[-1] == pytest.approx(10 * quiet[-1], rel=0.05)


def test_rls_quality_is_nan_in_free_space() -> None:
    s = _press(4)
    s["force"][:50] = 0.0  # free space first
    q = Rls(RlsParams()).run(s).quality
    assert q is not None
    assert np.isnan(q[:50]).all() and np.isfinite(q[60:]).all()


@pytest.mark.parametrize("cls", [Rls, RlsJoint])
def test_rls_quality_step_equals_run(cls) -> None:
    s = _press(5, offset=1.0)
    s["force"][100:130] = 0.1  # a lift-off: rls resets, rls-joint skips
    est = cls(RlsParams())
    batch = est.run(s).quality
    est.reset()
    stepped = []
    for F, X, t in zip(s["force"], s["position"], s["t"], strict=True):
        est.step({"force": F, "position": X, "t": t})
        stepped.append(est.quality)
    np.testing.assert_allclose(np.array(stepped), batch, rtol=1e-12, equal_nan=True)


def test_coba_window_quality_is_the_standard_error_of_the_estimate_shown() -> None:
    model = ModelParams()
    run = simulate(build_scenario("step", ScenarioOptions(ks=1000.0, ksn=1000.0, noise_std=0.04, seed=7)))
    est = CobaWindow(CobaWindowParams(), model)
    trace = est.run(run.signals)
    q, se = trace.quality, trace.extra["std_error"]
    assert q is not None
    accepted = np.isfinite(se) & (se <= 0.01 * np.abs(trace.estimate))
    assert accepted.any() and not accepted.all()
    # where an estimate was accepted the quality is its standard error; where one is held, the held one's
    np.testing.assert_array_equal(q[accepted], se[accepted])
    last = int(np.flatnonzero(accepted)[-1])
    assert (q[last:] == se[last]).all()
    assert np.isinf(q[: int(np.argmax(accepted))]).all()  # nothing accepted yet: no standard error
    est.reset()
    stepped = []
    for k in range(run.t.shape[0]):
        est.step({"force": run.signals["force"][k], "command": run.signals["command"][k]})
        stepped.append(est.quality)
    np.testing.assert_allclose(np.array(stepped), q, rtol=1e-6)
