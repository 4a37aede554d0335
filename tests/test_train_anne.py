"""stiffcli train-anne and estimate -e anne through the command line, on a small suite."""

from __future__ import annotations

import csv
import tomllib

import pytest

from stiffcli.config import dump_toml
from stiffcli.estimators.anne import AnneModel
from stiffcli.sim.suites import write_anne_suite
from tests.cli_helpers import invoke, one_line_error


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite") / "anne"
    write_anne_suite(out, k_s=(200.0, 600.0, 1000.0, 1400.0), test_k_sn=(500.0,), test_k_s=(900.0,))
    return out


def _last_value(path, column):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return float(rows[-1][column])


def test_train_then_estimate(suite, tmp_path):
    model = tmp_path / "anne.pt"
    result = invoke("train-anne", suite / "train", "-o", model, "--samples-per-run", "200", "--members", "2")
    assert result.exit_code == 0, result.output
    assert "ANN400 (2 networks): 4 runs" in result.output and f"wrote {model}" in result.output
    loaded = AnneModel.load(model)
    assert loaded.k_t.tolist() == [400.0, 800.0, 1200.0] and loaded.k_s_range == (200.0, 1400.0)
    assert loaded.members == 2 and (loaded.representation, loaded.stride, loaded.lags_y) == ("scaled", 20, 10)
    out = tmp_path / "out"
    result = invoke(
        "estimate", suite / "test" / "ksn0500_ks0900.csv", "-e", "anne", "--model", model, "-o", out, "--no-plots"
    )
    assert result.exit_code == 0, result.output
    assert 0.8 * 900 < _last_value(out / "estimates.csv", "anne") < 1.2 * 900


def test_training_refuses_to_overwrite_and_needs_labels(suite, tmp_path):
    model = tmp_path / "anne.pt"
    model.write_bytes(b"old")
    result = invoke("train-anne", suite / "train", "-o", model)
    assert result.exit_code == 1 and result.output.strip().startswith("Error:") and "--force" in result.output
    assert model.read_bytes() == b"old"
    nolab = tmp_path / "nolab"
    nolab.mkdir()
    src = suite / "train" / "kt0400_ks0600.csv"
    with open(src) as fh:
        rows = list(csv.DictReader(fh))
    with open(nolab / "run.csv", "w", newline="") as fh:
        keep = [c for c in rows[0] if c != "stiffness"]
        writer = csv.DictWriter(fh, keep, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    sidecar = tomllib.loads((suite / "train" / "kt0400_ks0600.toml").read_text())
    sidecar.pop("simulate")  # its stiffness_schedule would be the truth too
    (nolab / "run.toml").write_text(dump_toml(sidecar))
    result = invoke("train-anne", nolab, "-o", tmp_path / "m.pt")
    assert result.exit_code == 1 and "no stiffness signal to train on; use --labels coba" in result.output
    result = invoke("train-anne", nolab, "-o", tmp_path / "m.pt", "--labels", "coba", "--samples-per-run", "100")
    assert result.exit_code == 0, result.output
    assert AnneModel.load(tmp_path / "m.pt").info["labels"] == "coba"


def test_estimate_anne_without_a_model_is_one_error_line(suite, tmp_path):
    result = invoke("estimate", suite / "test" / "ksn0500_ks0900.csv", "-e", "anne", "-o", tmp_path / "o")
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == [
        "Error: anne needs a trained model: give --model FILE (stiffcli train-anne makes one)"
    ]
    assert not (tmp_path / "o").exists()


def test_estimate_with_a_damaged_model_is_one_error_line(suite, tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00\x01garbage")
    log = suite / "test" / "ksn0500_ks0900.csv"
    result = invoke("estimate", log, "-e", "anne", "--model", bad, "-o", tmp_path / "o")
    assert result.exit_code == 1 and "is not a readable stiffcli ANNE model" in result.output
    assert "Traceback" not in result.output and not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("given", "expected"), [((), 0.04), (("--noise-std", "0"), 0.0), (("--noise-std", "0.1"), 0.1)]
)
def test_the_default_suite_has_the_thesis_force_noise(monkeypatch, tmp_path, given, expected):
    """ANNE's defaults are chosen for the suite a user makes with no options: it must carry the
    thesis's sensor noise (std 0.04 N) unless --noise-std says otherwise."""
    from stiffcli.errors import StiffcliError

    def record(out, *, noise_std, **kwargs):
        raise StiffcliError(f"suite noise {noise_std!r}")

    monkeypatch.setattr("stiffcli.app.simulate.write_anne_suite", record)
    line = one_line_error(invoke("simulate", tmp_path / "s", "--suite", "anne-train", *given))
    assert line == f"Error: suite noise {expected!r}"


def test_the_command_line_defaults_are_the_tested_library_defaults():
    """The accuracy tests train with TrainOptions(); train-anne must default to the same options."""
    from stiffcli.anne.train import TrainOptions
    from stiffcli.cli.train import train_anne

    given = {p.name: p.default for p in train_anne.params}
    options = TrainOptions()
    assert given["lags"] == options.lags_y == options.lags_u
    for name in ("representation", "stride", "members", "samples_per_run", "hidden", "max_epochs", "seed", "labels"):
        assert given[name] == getattr(options, name), name
