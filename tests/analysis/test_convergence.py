"""The truth-free rule that says whether an estimate has converged, tested both ways."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.analysis.contact import Episode
from stiffcli.analysis.convergence import (
    FIT_PRECISION,
    JUDGED_S,
    MAX_DISAGREEMENT,
    contact_fit,
    judge_convergence,
    model_displacement,
)
from stiffcli.model.params import ModelParams

TS = 1.2e-3
K = 500.0


def _press(seed: int = 0, n: int = 1500, noise: float = 0.04):
    """Free space for 300 samples, then a press on K = 500 N/m that keeps moving (excited)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * TS
    x = np.zeros(n)
    x[300:] = -0.01 * (1 - np.exp(-(t[300:] - t[300]) / 0.2)) + 0.0005 * np.sin(40 * t[300:])
    force = K * x + 0.05 + noise * rng.standard_normal(n)
    return t, force, x, [Episode(300, n)]


def test_an_estimate_that_fits_the_contact_has_converged() -> None:
    t, force, x, eps = _press()
    c = judge_convergence(t, np.full(t.shape, 503.0), eps, force=force, regressor=x)
    assert c.converged and c.reasons == ()
    assert c.contact_fit == pytest.approx(K, rel=FIT_PRECISION)
    assert c.judged_to_s - c.judged_from_s == pytest.approx(JUDGED_S, abs=TS)


def test_a_steady_estimate_the_contact_does_not_fit_has_not_converged() -> None:
    t, force, x, eps = _press()
    c = judge_convergence(t, np.full(t.shape, 359.0), eps, force=force, regressor=x)  # COBA's history bias
    assert not c.converged
    assert c.drift == 0.0
    assert c.disagreement == pytest.approx(359.0 / K - 1, abs=0.01)
    assert c.reasons[0].startswith("median 359.0 N/m over the last 0.5 s of contact, 27.7% below the 496.2 N/m")
    # just inside the band converges, just outside does not
    inside = judge_convergence(
        t, np.full(t.shape, c.contact_fit * (1 + 0.9 * MAX_DISAGREEMENT)), eps, force=force, regressor=x
    )
    outside = judge_convergence(
        t, np.full(t.shape, c.contact_fit * (1 + 1.1 * MAX_DISAGREEMENT)), eps, force=force, regressor=x
    )
    assert inside.converged and not outside.converged


def test_a_drifting_estimate_has_not_converged() -> None:
    t, force, x, eps = _press()
    est = np.full(t.shape, 500.0)
    est[-417:] = np.linspace(470.0, 530.0, 417)  # 12 % over the last 0.5 s: the halves' medians 6 % apart
    c = judge_convergence(t, est, eps)
    assert not c.converged and "drifts by 6.0%" in c.reasons[0]
    est[-417:] = np.linspace(480.0, 520.0, 417)  # 4 % apart
    assert judge_convergence(t, est, eps).converged
    est[-417:] = 500.0 + 100.0 * np.random.default_rng(4).standard_normal(417)  # noisy, but no trend
    assert judge_convergence(t, est, eps).converged


def test_a_poor_standard_error_means_not_converged() -> None:
    t, _, _, eps = _press()
    est = np.full(t.shape, 500.0)
    assert not judge_convergence(t, est, eps, standard_error=np.full(t.shape, 50.0)).converged
    assert judge_convergence(t, est, eps, standard_error=np.full(t.shape, 5.0)).converged


def test_no_contact_or_no_estimate_is_not_converged() -> None:
    t, _, _, eps = _press()
    assert not judge_convergence(t, np.full(t.shape, 500.0), []).converged
    est = np.full(t.shape, 500.0)
    est[-10:] = np.nan
    c = judge_convergence(t, est, eps)
    assert not c.converged and c.reasons[0].startswith("no estimate over 2%")


def test_a_contact_that_never_moves_is_not_used_to_judge() -> None:
    t, force, x, eps = _press()
    x[300:] = -0.01
    force = K * x + 0.04 * np.random.default_rng(1).standard_normal(t.shape)
    assert contact_fit(t, force, x, eps[0]) is None
    c = judge_convergence(t, np.full(t.shape, 359.0), eps, force=force, regressor=x)
    assert c.converged and c.contact_fit is None  # nothing in the data says otherwise


def test_the_fit_widens_to_the_whole_episode_when_its_tail_is_still() -> None:
    t, force, x, eps = _press()
    x[800:] = x[800]  # still from sample 800 on: the last 0.5 s do not determine K
    force = K * x + 0.04 * np.random.default_rng(2).standard_normal(t.shape)
    fit = contact_fit(t, force, x, eps[0])
    assert fit is not None and fit[0] == pytest.approx(K, rel=0.01)


def test_model_displacement_is_the_unit_stiffness_plant() -> None:
    """K times the displacement is the force of the model plant with stiffness K (eq. 3.25)."""
    from stiffcli.model.plant import discretize

    model = ModelParams()
    u = np.random.default_rng(3).standard_normal(200)
    X = model_displacement(u, model)
    plant = discretize(K, K_D=model.kd, T_s=model.ts, d=model.delay)
    x = np.zeros(plant.Phi.shape[0])
    y = []
    for k in range(200):
        y.append(x[0])
        x = plant.Phi @ x + plant.Gamma.ravel() * u[k]
    np.testing.assert_allclose(K * X, y, atol=1e-12)


def test_model_displacement_is_the_plant_stepped_sample_by_sample():
    """The doubling scan equals the recursion X_k = X_{k-1} + a V_{k-1} + g0 v_k, V_k = c V_{k-1} +
    g1 v_k (the command delayed by d + 1 samples) to round-off, on a long log."""
    from stiffcli.analysis.convergence import model_displacement
    from stiffcli.model import ModelParams
    from stiffcli.model.plant import discretize

    model = ModelParams()
    rng = np.random.default_rng(4)
    u = rng.standard_normal(20_000) * 1e-3
    Phi = discretize(1.0, K_D=model.kd, T_s=model.ts, d=model.delay).Phi
    a, c, g0, g1 = Phi[0, 1], Phi[1, 1], Phi[0, 2], Phi[1, 2]
    v = np.concatenate([np.zeros(model.delay + 1), u[: -model.delay - 1]])
    X = np.zeros(u.size)
    x = V = 0.0
    for k in range(u.size):
        x, V = x + a * V + g0 * v[k], c * V + g1 * v[k]
        X[k] = x
    got = model_displacement(u, model)
    assert np.max(np.abs(got - X)) <= 1e-9 * np.max(np.abs(X))


def _displacement_by_numpy_scan(command: np.ndarray, model: ModelParams) -> np.ndarray:
    """model_displacement as numpy computed it before the compiled scan: the reference bits."""
    from stiffcli.model.plant import discretize

    u = np.asarray(command, dtype=float)
    N, d = u.shape[0], model.delay
    v = np.zeros(N)
    if N > d + 1:
        v[d + 1 :] = u[: N - d - 1]
    Phi = discretize(1.0, K_D=model.kd, T_s=model.ts, d=d).Phi
    a, c = float(Phi[0, 1]), float(Phi[1, 1])
    g0, g1 = float(Phi[0, 2]), float(Phi[1, 2])
    V = g1 * v
    s, power = 1, c
    while s < N and abs(power) > 1e-18:
        V[s:] += V[:-s] * power
        s, power = 2 * s, power * power
    step = g0 * v
    step[1:] += a * V[:-1]
    return np.cumsum(step)


@pytest.mark.parametrize("kd", [10.0, 0.05, 400.0])  # 12 doublings, 22 (the whole log), 5
@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 4096, 40_961, 250_003])
@pytest.mark.parametrize("path", ["compiled", "numpy"])
def test_model_displacement_gives_the_numpy_scans_bits(monkeypatch, kd, n, path) -> None:
    """The compiled scan (blocks of the log in cache, the cumulative sum fused) and the numpy one
    it falls back to without a C compiler round every product and sum as the numpy scan did."""
    from stiffcli.estimators import recursions

    if path == "numpy":
        monkeypatch.setattr(recursions, "_compiled_displacement", lambda: None)
    elif recursions._compiled_displacement() is None:
        pytest.skip("the C kernel was not built")
    rng = np.random.default_rng([n, int(kd * 100)])
    u = rng.standard_normal(n) * 1e-2
    u[n // 3 : n // 2] = 0.0  # a held command: the scan's values decay towards zero
    u[rng.integers(0, max(n, 1), size=n // 50)] *= 1e6
    model = ModelParams(kd=kd)
    expected = _displacement_by_numpy_scan(u, model)
    got = model_displacement(u, model)
    assert got.dtype == np.float64 and got.shape == (n,)
    np.testing.assert_array_equal(got.view(np.int64), expected.view(np.int64))
