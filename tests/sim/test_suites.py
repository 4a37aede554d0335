"""The ANNE training and test suite of thesis sec. 6.6 (Table 6.4), and `stiffcli simulate --suite`."""

from __future__ import annotations

import functools
import itertools
import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import stiffcli.sim
from stiffcli.cli import main
from stiffcli.errors import ConfigError, OutputError
from stiffcli.model.params import ModelParams
from stiffcli.sim import TeleopInput, write_anne_suite
from stiffcli.sim.suites import ANNE_TELEOP
from tests.cli_helpers import invoke

TABLE_6_4_K_T = (400.0, 800.0, 1200.0)
TABLE_6_4_K_S = tuple(float(k) for k in range(100, 1601, 50))
Q_TABLE_6_1 = (1e-6, 1e-12, 1e-12, 1e-5)
SMALL = dict(k_t=(400.0, 800.0), k_s=(300.0, 1600.0), duration=0.4, test_k_sn=(500.0,), test_k_s=(1020.0,))


def tree(root: Path) -> dict[str, bytes | None] | None:
    if not root.exists():
        return None
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


def manifest(root: Path) -> dict:
    return json.loads((root / "suite.json").read_text())


def sidecar(root: Path, run: dict) -> dict:
    return tomllib.loads((root / run["path"]).with_suffix(".toml").read_text())


@pytest.fixture(scope="module")
def full_suite(tmp_path_factory):
    """The default suite, noise-free, seed 0 (93 + 14 runs of 1 s), with every log read back."""
    root = tmp_path_factory.mktemp("suite") / "anne"
    result = write_anne_suite(root)
    logs = {run["path"]: pd.read_csv(root / run["path"]) for run in manifest(root)["runs"]}
    return root, result, logs


# --- The training set is Table 6.4's grid ------------------------------------------------------------


def test_training_set_is_the_table_6_4_grid(full_suite):
    root, result, _ = full_suite
    train = [r for r in manifest(root)["runs"] if r["split"] == "train"]
    assert len(train) == 3 * 31 == len(result.train)
    assert sorted((r["K_sn"], r["K_s"]) for r in train) == sorted(itertools.product(TABLE_6_4_K_T, TABLE_6_4_K_S))
    assert {r["path"] for r in train} == {
        f"train/kt{int(kt):04d}_ks{int(ks):04d}.csv" for kt, ks in itertools.product(TABLE_6_4_K_T, TABLE_6_4_K_S)
    }
    assert manifest(root)["train"] == {"K_T": list(TABLE_6_4_K_T), "K_s": list(TABLE_6_4_K_S)}


def test_suite_json_lists_exactly_the_files_written(full_suite):
    root, result, _ = full_suite
    runs = manifest(root)["runs"]
    logs = {p.relative_to(root).as_posix() for p in root.rglob("*.csv")}
    assert logs == {r["path"] for r in runs} == {r.path.as_posix() for r in result.runs}
    sidecars = {p.relative_to(root).with_suffix(".csv").as_posix() for p in root.rglob("*.toml")}
    assert sidecars == logs
    assert sorted(p.name for p in root.iterdir()) == ["suite.json", "test", "train"]
    assert [(r.split, r.K_sn, r.K_s, r.seed) for r in result.runs] == [
        (r["split"], r["K_sn"], r["K_s"], r["seed"]) for r in runs
    ]


def test_each_training_log_holds_K_sn_equal_to_K_T_and_the_true_K_s(full_suite):
    root, _, logs = full_suite
    for run in manifest(root)["runs"]:
        frame = logs[run["path"]]
        assert len(frame) == 834  # 1 s at T_s = 1.2 ms
        np.testing.assert_array_equal(frame["nominal_stiffness"], run["K_sn"])
        np.testing.assert_array_equal(frame["stiffness"], run["K_s"])
        side = sidecar(root, run)
        assert side["model"]["nominal_stiffness"] == run["K_sn"]
        assert side["model"]["q_noise"] == list(ModelParams().q_noise)  # Table 7.1's AOB noise
        assert side["model"]["ts"] == 0.0012
        sim = side["simulate"]
        assert sim["stiffness_schedule"] == [[0.0, run["K_s"]]]
        assert sim["environment"] == "spring" and sim["input"] == "teleop"
        assert sim["seed"] == run["seed"] and sim["duration"] == 1.0
        assert sim["bias"] == 0.0 and sim["noise_std"] == 0.0 and sim["disturbance"] == "none"


def test_every_run_pushes_and_is_excited(full_suite):
    root, _, logs = full_suite
    for run in manifest(root)["runs"]:
        frame = logs[run["path"]]
        t, force, reference = (frame[c].to_numpy() for c in ("t", "force", "reference"))
        assert np.all(force <= 0.0), run["path"]  # noise-free: the measured force is the contact force
        assert np.all(force[t >= ANNE_TELEOP.start] < 0.0), run["path"]
        assert np.std(reference[t >= ANNE_TELEOP.start]) > 0.1  # a varying force, not a step
        assert np.isfinite(frame.to_numpy()).all()


def test_the_unstable_corner_of_table_6_4_rings_but_stays_bounded(full_suite):
    # K_sn = 400 N/m against 1600 N/m is beyond the loop's stability limit (Fig. 6.3(b)): the force
    # oscillates with growing amplitude, yet over 1 s it stays within a few times the input.
    root, _, logs = full_suite
    force = logs["train/kt0400_ks1600.csv"]["force"].to_numpy()
    matched = logs["train/kt0400_ks0400.csv"]["force"].to_numpy()
    ripple = np.abs(np.diff(force, 2)).max()
    assert ripple > 5 * np.abs(np.diff(matched, 2)).max()
    assert np.abs(force).max() < 30.0


# --- The test set: other nominal stiffnesses, other inputs ---------------------------------------------


def test_test_set_uses_nominal_stiffnesses_and_inputs_not_in_training(full_suite):
    root, result, logs = full_suite
    runs = manifest(root)["runs"]
    train = [r for r in runs if r["split"] == "train"]
    test = [r for r in runs if r["split"] == "test"]
    assert len(test) == 2 * 7 == len(result.test)
    assert {r["K_sn"] for r in test} == {500.0, 900.0}
    assert not {r["K_sn"] for r in test} & set(TABLE_6_4_K_T)
    assert {r["K_s"] for r in test} == {300.0, 500.0, 700.0, 900.0, 1020.0, 1100.0, 1300.0}
    assert "test/ksn0500_ks1020.csv" in {r["path"] for r in test}  # the run of Fig. 6.13
    for run in test:
        np.testing.assert_array_equal(logs[run["path"]]["nominal_stiffness"], run["K_sn"])
    seeds = [r["seed"] for r in runs]
    assert len(set(seeds)) == len(seeds)  # every run its own seed, test seeds disjoint from training ones
    inputs = np.stack([logs[r["path"]]["reference"].to_numpy() for r in runs])
    train_inputs, test_inputs = inputs[: len(train)], inputs[len(train) :]
    assert len(np.unique(inputs, axis=0)) == len(runs)  # every run its own input realisation
    gaps = np.abs(test_inputs[:, None, :] - train_inputs[None, :, :]).max(axis=2)
    assert gaps.min() > 0.1  # [N]: each test input differs from every training input, not by rounding


def test_a_suite_run_is_the_teleop_scenario_its_sidecar_describes(full_suite, tmp_path):
    root, _, _ = full_suite
    run = next(r for r in manifest(root)["runs"] if r["path"] == "test/ksn0500_ks1020.csv")
    sim = sidecar(root, run)["simulate"]
    out = tmp_path / "again.csv"
    args = ["simulate", out, "--scenario", sim["scenario"], "--ks", run["K_s"], "--ksn", run["K_sn"]]
    teleop = f"{sim['input_mean']},{sim['input_std']},{sim['input_bandwidth']}"
    args += ["--duration", sim["duration"], "--teleop", teleop, "--seed", sim["seed"]]
    result = invoke(*args, "--noise-std", sim["noise_std"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == (root / run["path"]).read_bytes()
    assert out.with_suffix(".toml").read_bytes() == (root / run["path"]).with_suffix(".toml").read_bytes()


# --- Determinism -----------------------------------------------------------------------------------------


def test_same_seed_gives_a_byte_identical_suite_and_another_seed_another(tmp_path):
    write_anne_suite(tmp_path / "a", seed=5, noise_std=0.04, **SMALL)
    write_anne_suite(tmp_path / "b", seed=5, noise_std=0.04, **SMALL)
    write_anne_suite(tmp_path / "c", seed=6, noise_std=0.04, **SMALL)
    a, b, c = (tree(tmp_path / n) for n in "abc")
    assert a is not None and b is not None and c is not None
    assert len([name for name in a if name.endswith(".csv")]) == 5
    assert a == b
    assert a.keys() == c.keys()
    assert all(a[name] != c[name] for name in a if a[name] is not None)  # every log, sidecar and suite.json
    seeds_a = {r["seed"] for r in manifest(tmp_path / "a")["runs"]}
    assert not seeds_a & {r["seed"] for r in manifest(tmp_path / "c")["runs"]}


def test_noise_goes_into_every_log(tmp_path):
    write_anne_suite(tmp_path / "clean", seed=1, **SMALL)
    write_anne_suite(tmp_path / "noisy", seed=1, noise_std=0.04, **SMALL)
    for run in manifest(tmp_path / "noisy")["runs"]:
        clean, noisy = (pd.read_csv(tmp_path / s / run["path"]) for s in ("clean", "noisy"))
        np.testing.assert_array_equal(clean["reference"], noisy["reference"])  # the same input draw
        assert 0.02 < np.std(noisy["force"] - clean["force"]) < 0.2
        assert sidecar(tmp_path / "noisy", run)["simulate"]["noise_std"] == 0.04
    assert manifest(tmp_path / "noisy")["noise_std"] == 0.04


# --- Whole or not at all ------------------------------------------------------------------------------


def test_a_non_empty_folder_is_refused_without_force_and_nothing_is_written(tmp_path):
    out = tmp_path / "suite"
    out.mkdir()
    (out / "notes.txt").write_text("the user's")
    before = tree(tmp_path)
    with pytest.raises(OutputError, match="not empty; pass --force"):
        write_anne_suite(out, **SMALL)
    assert tree(tmp_path) == before  # no temporary folder beside it either


def test_force_replaces_the_suite_and_keeps_other_files(tmp_path):
    out = tmp_path / "suite"
    write_anne_suite(out, k_t=(400.0, 800.0, 1200.0), k_s=(300.0, 600.0), duration=0.2, test_k_sn=(500.0,))
    (out / "notes.txt").write_text("the user's")
    result = write_anne_suite(out, force=True, **SMALL)
    write_anne_suite(tmp_path / "fresh", **SMALL)
    got, fresh = tree(out), tree(tmp_path / "fresh")
    assert got is not None and fresh is not None
    assert got.pop("notes.txt") == b"the user's"
    assert got == fresh  # no stale run of the first suite is left
    assert len(result.runs) == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fresh", "suite"]


def test_a_file_is_no_suite_folder(tmp_path):
    target = tmp_path / "suite"
    target.write_text("a file")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        write_anne_suite(target, force=True, **SMALL)
    assert target.read_text() == "a file"


def test_an_empty_existing_folder_is_used(tmp_path):
    out = tmp_path / "suite"
    out.mkdir()
    write_anne_suite(out, **SMALL)
    assert sorted(p.name for p in out.iterdir()) == ["suite.json", "test", "train"]


def test_a_failing_run_leaves_nothing(tmp_path):
    # K_s/K_sn = 10: the force loop diverges and no input draw keeps the force pushing; the first
    # run has been written by then, but only into the temporary folder.
    out = tmp_path / "deep" / "suite"
    with pytest.raises(ConfigError, match=r"train/kt0400_ks4000\.csv: none of .* input draws keeps"):
        write_anne_suite(out, k_t=(400.0,), k_s=(300.0, 4000.0), duration=0.5, test_k_sn=())
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(k_s=(300.0, 300.0)), "k_s repeats"),
        (dict(k_t=()), "k_t is empty"),
        (dict(test_k_sn=(-500.0,)), "positive stiffnesses"),
        (dict(k_s=(float("nan"),)), "positive stiffnesses"),
        (dict(seed=-1), "non-negative whole number"),
        (dict(noise_std=-0.1), "noise std"),
        (dict(duration=0.0), "duration"),
        (dict(teleop=TeleopInput(mean=4.0)), "must push"),
        (dict(k_s=(150.5, 150.5000001)), "both be named kt0400_ks0150p5.csv"),
    ],
)
def test_bad_arguments_are_refused_before_anything_is_written(tmp_path, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        write_anne_suite(tmp_path / "suite", **{**SMALL, **kwargs})
    assert list(tmp_path.iterdir()) == []


def test_names_sort_like_the_stiffnesses_and_allow_fractions(tmp_path):
    result = write_anne_suite(tmp_path / "s", k_t=(800.0,), k_s=(150.5, 1600.0), duration=0.2, test_k_sn=())
    assert [r.path.as_posix() for r in result.runs] == ["train/kt0800_ks0150p5.csv", "train/kt0800_ks1600.csv"]
    assert result.test == ()
    assert sorted(p.name for p in (tmp_path / "s" / "test").iterdir()) == []


def test_a_model_replaces_table_7_1_but_not_the_nominal_stiffness(tmp_path):
    model = ModelParams(q_noise=Q_TABLE_6_1, nominal_stiffness=3000.0)
    write_anne_suite(tmp_path / "s", model=model, **SMALL)
    for run in manifest(tmp_path / "s")["runs"]:
        side = sidecar(tmp_path / "s", run)["model"]
        assert side["q_noise"] == list(Q_TABLE_6_1)
        assert side["nominal_stiffness"] == run["K_sn"]


# --- stiffcli simulate --suite ------------------------------------------------------------------------


def test_cli_writes_the_default_suite(full_suite, tmp_path):
    """The library's suite, byte for byte, given the library's noise (none: the command's default
    is the thesis's 0.04 N, tested on its own)."""
    root, _, _ = full_suite
    out = tmp_path / "anne"
    result = invoke("simulate", out, "--suite", "anne-train", "--noise-std", "0")
    assert result.exit_code == 0, (result.output, result.exception)
    lines = result.stdout.splitlines()
    assert len(lines) == 1
    assert "93 training and 14 test runs" in lines[0] and str(out) in lines[0]
    assert tree(out) == tree(root)  # the library's suite, byte for byte


@pytest.fixture
def small_cli_suite(monkeypatch):
    """The real command, writing a small grid so that it runs in a moment."""
    monkeypatch.setattr(stiffcli.sim, "write_anne_suite", functools.partial(write_anne_suite, **SMALL))


def test_cli_passes_noise_seed_force_and_the_config_model(small_cli_suite, tmp_path):
    config = tmp_path / "table61.toml"
    config.write_text("[model]\nq_noise = [1e-6, 1e-12, 1e-12, 1e-5]\nnominal_stiffness = 3000.0\n")
    out = tmp_path / "anne"
    args = ["simulate", out, "--suite", "anne-train", "--noise-std", "0.04", "--seed", "7", "-c", config]
    assert invoke(*args).exit_code == 0
    suite = manifest(out)
    assert suite["seed"] == 7 and suite["noise_std"] == 0.04
    run = suite["runs"][0]
    assert sidecar(out, run)["model"]["q_noise"] == list(Q_TABLE_6_1)
    assert sidecar(out, run)["model"]["nominal_stiffness"] == run["K_sn"] == 400.0
    before = tree(out)
    refused = invoke(*args)
    assert refused.exit_code == 1 and refused.stderr.startswith("Error: ") and len(refused.stderr.splitlines()) == 1
    assert "not empty; pass --force" in refused.stderr
    assert tree(out) == before
    assert invoke(*args[:-4], "--force").exit_code == 0  # seed 0 now
    assert manifest(out)["seed"] == 0


@pytest.mark.parametrize(
    "extra",
    [
        ["--scenario", "teleop"],
        ["--ks", "300"],
        ["--ksn", "500"],
        ["--duration", "1"],
        ["--steps", "0.1:-5"],
        ["--teleop", "-6,1.5,2"],
        ["--bias", "0"],
        ["--disturbance", "constant:0.5"],
        ["--format", "csv"],
        ["--axis", "z"],
    ],
)
def test_cli_refuses_single_run_options_with_a_suite(small_cli_suite, tmp_path, extra):
    result = invoke("simulate", tmp_path / "anne", "--suite", "anne-train", *extra)
    assert result.exit_code == 2, result.output  # a usage error
    assert f"{extra[0]} does not apply to --suite" in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_bad_model_or_seed_is_one_error_line(small_cli_suite, tmp_path):
    config = tmp_path / "bad.toml"
    config.write_text("[model]\nts = -1.0\n")
    for args, part in (
        (["-c", config], "[model] ts must be a positive number"),
        (["--seed", "-3"], "non-negative whole number"),
    ):
        result = invoke("simulate", tmp_path / "anne", "--suite", "anne-train", *args)
        assert result.exit_code == 1, result.output
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("Error: ") and part in lines[0]
        assert "Traceback" not in result.output
    assert not (tmp_path / "anne").exists()


def test_cli_suite_choice_is_checked(tmp_path):
    result = invoke("simulate", tmp_path / "anne", "--suite", "nope")
    assert result.exit_code == 2 and "anne-train" in result.stderr
    option = next(p for p in main.commands["simulate"].params if p.name == "suite")
    assert tuple(option.type.choices) == stiffcli.sim.SUITES  # the CLI offers every suite the library has
