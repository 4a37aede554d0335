"""ANNE: input windows, fusion, the model file, step() against run(), and thesis sec. 6.6.2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stiffcli.anne.train import TrainingRun, TrainOptions, TrainReport, build_datasets, train_bank
from stiffcli.errors import ConfigError, StiffcliError
from stiffcli.estimators.anne import Anne, AnneModel, AnneNetwork, AnneParams, fuse, input_windows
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


@pytest.mark.parametrize(("lags_y", "lags_u", "stride"), [(4, 4, 5), (3, 6, 4), (6, 2, 1)])
def test_means_windows_are_changes_of_block_means(lags_y, lags_u, stride):
    rng = np.random.default_rng(2)
    y, u = rng.normal(size=120), rng.normal(size=120)
    X, first = input_windows(y, u, lags_y=lags_y, lags_u=lags_u, representation="means", stride=stride)
    S = stride
    assert first == max((lags_y + 1) * S - 1, lags_u * S) and X.shape == (120 - first, lags_y + lags_u)

    def block(x, end):  # the mean of the S samples ending at ``end``
        return x[end - S + 1 : end + 1].mean()

    for k in (first, first + 7, 119):
        row = X[k - first]
        expected = [block(y, k - i * S) - block(y, k - (i + 1) * S) for i in range(lags_y)]
        np.testing.assert_allclose(row[:lags_y], expected, rtol=0, atol=1e-13)
        np.testing.assert_allclose(row[lags_y:], [block(u, k - 1 - i * S) for i in range(lags_u)], rtol=0, atol=1e-13)


def test_scaled_windows_are_means_windows_over_their_command_rms():
    """Scaling a window by its command's size: the same window for a command twice as large and a
    force response twice as large (a linear plant), so only the stiffness moves the inputs."""
    rng = np.random.default_rng(3)
    y, u = rng.normal(size=200), rng.normal(size=200)
    kw = {"lags_y": 5, "lags_u": 5, "stride": 7}
    M, first = input_windows(y, u, representation="means", **kw)
    X, first_scaled = input_windows(y, u, representation="scaled", **kw)
    assert first_scaled == first
    r = np.sqrt(np.mean(M[:, 5:] ** 2, axis=1, keepdims=True))
    np.testing.assert_allclose(X, M / r, rtol=1e-9)
    np.testing.assert_allclose(input_windows(2 * y, 2 * u, representation="scaled", **kw)[0], X, rtol=1e-9)
    stiffer = input_windows(2 * y, u, representation="scaled", **kw)[0]  # the force response of twice K_s
    np.testing.assert_allclose(stiffer[:, :5], 2 * X[:, :5], rtol=1e-9)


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


@pytest.mark.parametrize("representation", ["diff", "means", "scaled"])
def test_step_equals_run(representation):
    model = _tiny_model(k_t=(400.0, 800.0, 1200.0))
    model = AnneModel(**{**model.__dict__, "representation": representation})
    r = _run(500.0, 900.0, seed=3, duration=0.3, noise=0.04)
    anne = Anne(AnneParams(), model, 500.0)
    batch = anne.run(r.signals).estimate
    anne.reset()
    loop = np.array(
        [anne.step({"force": f, "command": u}) for f, u in zip(r.signals["force"], r.signals["command"], strict=True)]
    )
    assert np.allclose(loop, batch, rtol=1e-12, atol=0)
    first = input_windows(np.zeros(0), np.zeros(0), lags_y=8, lags_u=8, representation=representation, stride=3)[1]
    assert first == (24 if representation == "diff" else 26)
    assert np.all(batch[:first] == 500.0) and np.all(batch[first:] != 500.0)  # initial value until a full window
    assert model.stride > 1


def _members(*banks):
    """One bank whose members are the networks of ``banks`` (same K_T, lags, stride)."""
    nets = tuple(AnneNetwork(**{**n.__dict__, "member": m}) for m, b in enumerate(banks) for n in b.networks)
    return AnneModel(**{**banks[0].__dict__, "networks": nets})


def test_members_give_their_mean_and_their_spread(tmp_path):
    """A bank of several networks per K_T estimates the mean of its members' fused estimates, and
    ``spread`` is their standard deviation; one network per K_T has no spread (NaN)."""
    k_t = (400.0, 800.0, 1200.0)
    a, b = (AnneModel(**{**_tiny_model(s, k_t).__dict__, "representation": "means"}) for s in (1, 2))
    bank = _members(a, b)
    assert bank.members == 2 and bank.k_t.tolist() == list(k_t)
    r = _run(500.0, 900.0, seed=3, duration=0.3, noise=0.04)
    trace = Anne(AnneParams(), bank, 500.0).run(r.signals)
    ea, eb = (Anne(AnneParams(), m, 500.0).run(r.signals) for m in (a, b))
    first = a.windows(np.zeros(0), np.zeros(0))[1]
    np.testing.assert_allclose(trace.estimate, (ea.estimate + eb.estimate) / 2, rtol=1e-12)
    spread = trace.extra["spread"]
    assert np.all(np.isnan(spread[:first])) and np.all(np.isnan(ea.extra["spread"]))
    np.testing.assert_allclose(spread[first:], np.abs(ea.estimate - eb.estimate)[first:] / np.sqrt(2), rtol=1e-9)
    assert np.all(spread[first:] > 0)
    bank.save(tmp_path / "bank.pt")
    back = AnneModel.load(tmp_path / "bank.pt")
    assert (back.members, back.representation, back.stride, back.lags_y) == (2, "means", 3, 8)
    np.testing.assert_array_equal(Anne(AnneParams(), back, 500.0).run(r.signals).estimate, trace.estimate)
    anne = Anne(AnneParams(), bank, 500.0)
    loop = [
        anne.step({"force": f, "command": u}) for f, u in zip(r.signals["force"], r.signals["command"], strict=True)
    ]
    np.testing.assert_allclose(loop, trace.estimate, rtol=1e-12, atol=0)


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


TABLE_6_4_K_S = range(100, 1601, 50)


def _training_runs(noise, k_t=(400.0, 800.0), k_s=TABLE_6_4_K_S):
    """The runs of ``simulate --suite anne-train`` for the networks that the sec. 6.6.2 case fuses
    (ANN400 and ANN800; ANN1200 is the cut): 1 s of the suite's input per K_T and K_s of Table 6.4,
    each with its own input realisation, at force noise ``noise`` [N]."""
    runs = []
    for K_T in k_t:
        for i, K_s in enumerate(k_s):
            r = _run(K_T, float(K_s), seed=int(K_T) * 100 + i, noise=noise)
            usable = np.ones(r.t.size, dtype=bool)
            s = r.signals
            runs.append(TrainingRun(Path(f"kt{K_T:g}_ks{K_s}"), K_T, s["force"], s["command"], s["stiffness"], usable))
    return runs


def _train(noise, options):
    """A bank trained as ``train-anne`` trains it (``build_datasets``, then ``train_bank``)."""
    datasets, report = build_datasets(_training_runs(noise), options)
    return train_bank(datasets, options, report), report, datasets


# The accuracy tests' cut: one network per K_T (not the default three) and 200 samples per run (not
# 400). Cut so, the old defaults (diff, stride 1, 9 lags) still fail (docs/anne.md).
CUT = {"members": 1, "samples_per_run": 200}


@pytest.fixture(scope="module")
def bank():
    return _train(0.0, TrainOptions(seed=0, **CUT))


def test_training_is_deterministic_under_its_seed(bank):
    model, _, data = bank
    small = {k: (x[:600], y[:600]) for k, (x, y) in data.items()}
    a = train_bank(small, TrainOptions(seed=3, max_epochs=20))
    b = train_bank(small, TrainOptions(seed=3, max_epochs=20))
    c = train_bank(small, TrainOptions(seed=4, max_epochs=20))
    assert not np.array_equal(a.networks[0].W1, c.networks[0].W1)
    assert not np.array_equal(a.networks[0].W1, a.networks[1].W1)  # members start from their own weights
    for na, nb in zip(a.networks, b.networks, strict=True):
        assert np.array_equal(na.W1, nb.W1) and na.b2 == nb.b2


def test_training_reports_errors_per_network(bank):
    model, report, data = bank
    assert sorted(report.val_rmse) == [400.0, 800.0]
    for net in model.networks:
        assert 0 < net.train_rmse < 60 and 0 < net.val_rmse < 60  # labels span 100..1600 N/m
    small = {k: (x[:600], y[:600]) for k, (x, y) in data.items()}
    report = TrainReport()
    model = train_bank(small, TrainOptions(seed=3, max_epochs=20), report)
    assert model.members == TrainOptions().members == 3
    for k_t in (400.0, 800.0):  # the members' mean errs less than they do on average (RMSE is a norm)
        members = [n.val_rmse for n in model.networks if n.k_t == k_t]
        assert len(members) == 3 and report.val_rmse[k_t] < np.mean(members)


def _settled(model, noise, seeds=range(5000, 5004)):
    """Median, over test runs with inputs not used in training, of the estimate after 0.5 s."""
    runs = []
    for seed in seeds:
        r = _run(500.0, 1020.0, seed=seed, duration=1.5, noise=noise)
        runs.append(np.median(Anne(AnneParams(), model, 500.0).run(r.signals).estimate[int(0.5 / TS) :]))
    return float(np.median(runs))


@pytest.mark.parametrize(("noise", "tolerance"), [(0.04, 0.05), (0.0, 0.03)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_thesis_6_6_2_with_the_defaults(bank, noise, tolerance, seed):
    """K_sn = 500 N/m (between ANN400 and ANN800), K_s = 1020 N/m, inputs not used in training,
    ``train-anne``'s defaults (cut: ``CUT``): within 5 % at the thesis's force noise (std 0.04 N, in
    training and test) and within 3 % without noise, for each of three training seeds."""
    model = bank[0] if (noise, seed) == (0.0, 0) else _train(noise, TrainOptions(seed=seed, **CUT))[0]
    assert abs(_settled(model, noise) - 1020.0) / 1020.0 < tolerance
