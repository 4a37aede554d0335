"""ANNE: input windows, fusion, the model file, step() against run(), and thesis sec. 6.6.2."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.anne.train import TrainOptions, TrainReport, train_bank
from stiffcli.errors import ConfigError, StiffcliError
from stiffcli.estimators.anne import Anne, AnneModel, AnneParams, fuse, input_windows
from stiffcli.model import ModelParams
from stiffcli.sim import SimConfig, simulate
from stiffcli.sim.suites import ANNE_TELEOP
from tests.anne_models import tiny_anne_model

TS = 0.0012


def test_input_windows_follow_eq_5_4():
    y = np.arange(30.0) ** 2
    u = 100 + np.arange(30.0)
    X, first = input_windows(y, u, lags_y=9, lags_u=9, representation="thesis")
    assert first == 9 and X.shape == (21, 18)
    k = 15
    row = X[k - first]
    assert np.array_equal(row[:9], y[k - np.arange(9)])  # y_k ... y_{k-8}
    assert np.array_equal(row[9:], u[k - 1 - np.arange(9)])  # u_{k-1} ... u_{k-9}


def test_diff_windows_are_force_differences():
    rng = np.random.default_rng(0)
    y, u = rng.normal(size=40), rng.normal(size=40)
    X, first = input_windows(y, u, lags_y=9, lags_u=9, representation="diff")
    assert first == 9
    for k in (first, 20, 39):
        row = X[k - first]
        assert np.allclose(row[:9], [y[k - i] - y[k - i - 1] for i in range(9)], rtol=0, atol=1e-15)
        assert np.array_equal(row[9:], u[k - 1 - np.arange(9)])


def test_fusion_interpolates_linearly_between_the_two_nearest_networks():
    k_t = np.array([400.0, 800.0, 1200.0])
    est = np.array([[300.0, 500.0, 900.0]] * 4)
    k_sn = np.array([500.0, 700.0, 1000.0, 400.0])
    out = fuse(k_t, est, k_sn, order=1, neighbours=2)
    assert out == pytest.approx([350.0, 450.0, 700.0, 300.0], rel=1e-12)
    # outside the trained range: the line through the nearest two, extrapolated
    assert fuse(k_t, est[:1], np.array([1600.0]))[0] == pytest.approx(1300.0, rel=1e-12)


def test_fusion_of_order_two_through_three_networks_is_exact_for_a_parabola():
    k_t = np.array([400.0, 800.0, 1200.0])
    f = lambda k: 2e-4 * k**2 - 0.1 * k + 50  # noqa: E731
    out = fuse(k_t, f(k_t)[None, :], np.array([650.0]), order=2, neighbours=3)
    assert out[0] == pytest.approx(f(650.0), rel=1e-10)


def _tiny_model(seed=0, k_t=(400.0, 800.0), lags=8, stride=3):
    return tiny_anne_model(seed, k_t, lags=lags, hidden=4, stride=stride, k_s_range=(100.0, 1600.0))


def test_model_file_round_trip(tmp_path):
    model = _tiny_model()
    path = tmp_path / "anne.pt"
    model.save(path)
    back = AnneModel.load(path)
    assert back.representation == "diff" and back.k_s_range == (100.0, 1600.0)
    X = np.random.default_rng(1).normal(size=(50, 16))
    for a, b in zip(model.networks, back.networks, strict=True):
        assert a.k_t == b.k_t and np.array_equal(a.predict(X), b.predict(X))


@pytest.mark.parametrize("content", [b"", b"not a model", b"PK\x03\x04garbage"])
def test_a_damaged_model_file_is_a_clear_error(tmp_path, content):
    path = tmp_path / "bad.pt"
    path.write_bytes(content)
    with pytest.raises(StiffcliError, match="is not a readable stiffcli ANNE model"):
        AnneModel.load(path)


def test_a_missing_model_file_says_how_to_make_one(tmp_path):
    with pytest.raises(StiffcliError, match="train one with stiffcli train-anne"):
        AnneModel.load(tmp_path / "none.pt")


def test_a_torch_file_that_is_not_an_anne_model(tmp_path):
    import torch

    path = tmp_path / "other.pt"
    torch.save({"meta": '{"format": "something-else"}', "tensors": {}}, path)
    with pytest.raises(StiffcliError, match="not a stiffcli ANNE model"):
        AnneModel.load(path)


def test_params_validation():
    with pytest.raises(ConfigError, match=r"\[anne\] neighbours"):
        AnneParams(order=2, neighbours=2)


def _run(k_sn, k_s, seed, duration=1.0, noise=0.0):
    return simulate(
        SimConfig(
            model=ModelParams(nominal_stiffness=k_sn),
            duration=duration,
            stiffness=((0.0, k_s),),
            input_force=ANNE_TELEOP,  # the input of stiffcli simulate --suite anne-train
            noise_std=noise,
            seed=seed,
        )
    )


def test_step_equals_run():
    model = _tiny_model(k_t=(400.0, 800.0, 1200.0))
    r = _run(500.0, 900.0, seed=3, duration=0.3, noise=0.04)
    anne = Anne(AnneParams(), model, 500.0)
    batch = anne.run(r.signals).estimate
    anne.reset()
    loop = np.array(
        [anne.step({"force": f, "command": u}) for f, u in zip(r.signals["force"], r.signals["command"], strict=True)]
    )
    assert np.allclose(loop, batch, rtol=1e-12, atol=0)
    first = max(model.lags_y, model.lags_u) * model.stride
    assert np.all(batch[:first] == 500.0) and np.all(batch[first:] != 500.0)  # initial value until a full window
    assert model.stride > 1


@pytest.mark.parametrize("block", [1, 7, 64])
def test_run_in_blocks_equals_one_block(monkeypatch, block):
    """run() evaluates the windows block by block; the block size must not change a value, also
    with a K_sn that changes during the log (fusion per sample)."""
    import stiffcli.estimators.anne as anne_module

    model = _tiny_model(k_t=(400.0, 800.0, 1200.0))
    r = _run(500.0, 900.0, seed=5, duration=0.2, noise=0.04)
    signals = dict(r.signals)
    signals["nominal_stiffness"] = np.where(np.arange(r.t.size) < 90, 500.0, 1000.0)
    whole = Anne(AnneParams(), model, 500.0).run(signals).estimate
    monkeypatch.setattr(anne_module, "_BLOCK", block)
    np.testing.assert_allclose(Anne(AnneParams(), model, 500.0).run(signals).estimate, whole, rtol=1e-12, atol=0)


OPTIONS = TrainOptions(seed=0)


def _datasets(k_s_grid, samples=800, seed=0, noise=0.0, options=OPTIONS):
    rng = np.random.default_rng(seed)
    out = {}
    for k_t in (400.0, 800.0, 1200.0):
        xs, ys = [], []
        for i, k_s in enumerate(k_s_grid):
            r = _run(k_t, float(k_s), seed=int(k_t) * 100 + i, noise=noise)
            X, first = options.windows(r.signals["force"], r.signals["command"])
            rows = np.arange(max(0, int(0.2 / TS) - first), X.shape[0])
            pick = rng.choice(rows, min(samples, rows.size), replace=False)
            xs.append(X[pick])
            ys.append(r.signals["stiffness"][first + pick])
        out[k_t] = (np.concatenate(xs), np.concatenate(ys))
    return out


@pytest.fixture(scope="module")
def bank():
    data = _datasets(range(100, 1601, 50))  # the Table 6.4 grid
    report = TrainReport()
    return train_bank(data, OPTIONS, report), report, data


def test_training_is_deterministic_under_its_seed(bank):
    model, _, data = bank
    small = {k: (x[:600], y[:600]) for k, (x, y) in data.items()}
    a = train_bank(small, TrainOptions(seed=3, max_epochs=20))
    b = train_bank(small, TrainOptions(seed=3, max_epochs=20))
    c = train_bank(small, TrainOptions(seed=4, max_epochs=20))
    assert not np.array_equal(a.networks[0].W1, c.networks[0].W1)
    for na, nb in zip(a.networks, b.networks, strict=True):
        assert np.array_equal(na.W1, nb.W1) and na.b2 == nb.b2


def test_training_reports_errors_per_network(bank):
    model, report, _ = bank
    assert sorted(report.val_rmse) == [400.0, 800.0, 1200.0]
    for net in model.networks:
        assert 0 < net.train_rmse < 250 and 0 < net.val_rmse < 250  # labels span 100..1600 N/m


def _settled(model, noise, seeds=range(5000, 5004)):
    """Median, over test runs with inputs not used in training, of the estimate after 0.5 s."""
    runs = []
    for seed in seeds:
        r = _run(500.0, 1020.0, seed=seed, duration=1.5, noise=noise)
        runs.append(np.median(Anne(AnneParams(), model, 500.0).run(r.signals).estimate[int(0.5 / TS) :]))
    return float(np.median(runs))


def test_thesis_6_6_2_unseen_input_without_noise(bank):
    """K_sn = 500 (between ANN400 and ANN800), K_s = 1020, inputs not used in training: within 5 %
    (the thesis: about 2 %). Measured over the four test runs: -4.3 % for this bank (seed 0); banks
    trained with seeds 0-5 give -6.5 % to -0.8 %, median -3.4 % (L-BFGS ends in a different local
    minimum for each seed)."""
    model, _, _ = bank
    assert abs(_settled(model, 0.0) - 1020.0) / 1020.0 < 0.05


def test_thesis_6_6_2_with_the_thesis_force_noise():
    """Force noise of variance 1.6e-3 N^2 in training and test: 30-sample blocks (eight of them) keep the
    estimate within 5 % (measured -4.6 %), where consecutive samples fall about 20 % short."""
    options = TrainOptions(seed=0, stride=30, lags_y=8, lags_u=8)
    model = train_bank(_datasets(range(100, 1601, 50), noise=0.04, samples=2500, options=options), options)
    assert abs(_settled(model, 0.04) - 1020.0) / 1020.0 < 0.05
