"""The real commands, through click's runner and once as an installed program."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from stiffcli.config import CANONICAL_SIGNALS
from stiffcli.io import csv_text, write_csv_log
from stiffcli.sim import SimConfig, StepInput, simulate
from tests.cli_helpers import invoke, ok, one_line_error

TS = 0.0012


def tree(root: Path):
    if not root.exists():
        return None
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


def read_estimates(path: Path) -> pd.DataFrame:
    return pd.read_csv(path / "estimates.csv")


def copy_log(src: Path, dst_dir: Path, name: str | None = None) -> Path:
    """Copy a log and its sidecar into dst_dir (optionally under a new stem)."""
    dst_dir.mkdir(parents=True, exist_ok=True)
    stem = name or src.stem
    dst = dst_dir / f"{stem}.csv"
    dst.write_bytes(src.read_bytes())
    side = src.with_suffix(".toml")
    if side.exists():
        dst.with_suffix(".toml").write_bytes(side.read_bytes())
    return dst


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """Logs made by the real `simulate` command, shared read-only by the tests of this module."""
    root = tmp_path_factory.mktemp("cli-logs")
    made = {
        # the thesis's matched case: K_s = K_sn, step of -5 N at 1 s
        "matched": ["--ks", "1000", "--ksn", "1000"],
        # K_s = 2000 under K_sn = 1000: the estimate must move from 1000 to 2000
        "under": ["--ks", "2000", "--ksn", "1000", "--duration", "0.8", "--steps", "0.2:-5"],
    }
    out = {}
    for name, args in made.items():
        path = root / f"{name}.csv"
        ok(invoke("simulate", path, *args))
        out[name] = path
    return out


@pytest.fixture(scope="module")
def sim():
    return simulate(SimConfig(duration=0.3, input_force=StepInput(steps=((0.05, -5.0),)), noise_std=0.04, seed=9))


# --- simulate -------------------------------------------------------------------------------


def test_simulate_writes_log_and_sidecar(tmp_path):
    out = tmp_path / "run.csv"
    result = ok(invoke("simulate", out, "--ks", "1500", "--ksn", "800", "--duration", "0.5"))
    assert "wrote" in result.stdout and "run.toml" in result.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.toml"]
    frame = pd.read_csv(out)
    assert list(frame.columns) == list(CANONICAL_SIGNALS)
    assert len(frame) == int(0.5 / TS) + 1  # samples at k ts for k ts <= 0.5 s
    assert np.all(frame["stiffness"] == 1500.0) and np.all(frame["nominal_stiffness"] == 800.0)
    side = tomllib.loads((tmp_path / "run.toml").read_text())
    assert side["model"]["nominal_stiffness"] == 800.0
    assert side["simulate"]["scenario"] == "step"


def test_simulate_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / "run.csv"
    ok(invoke("simulate", out, "--duration", "0.2"))
    before = tree(tmp_path)
    one_line_error(invoke("simulate", out, "--duration", "0.2", "--ks", "3000"), "exists", "--force")
    assert tree(tmp_path) == before
    ok(invoke("simulate", out, "--duration", "0.2", "--ks", "3000", "--force"))
    assert np.all(pd.read_csv(out)["stiffness"] == 3000.0)
    assert tomllib.loads((tmp_path / "run.toml").read_text())["simulate"]["stiffness_schedule"] == [[0.0, 3000.0]]


def test_simulate_wants_a_csv_name(tmp_path):
    one_line_error(invoke("simulate", tmp_path / "run.log", "--duration", "0.1"), "*.csv")
    assert list(tmp_path.iterdir()) == []


def _check_step(frame):
    t, ref = frame["t"].to_numpy(), frame["reference"].to_numpy()
    assert np.all(ref[t < 0.1 - 1e-9] == 0.0) and np.all(ref[t >= 0.1] == -5.0)


def _check_sine(frame):
    t, ref = frame["t"].to_numpy(), frame["reference"].to_numpy()
    on = t >= 0.1
    np.testing.assert_allclose(ref[on], -2.5 + 2.5 * np.sin(2 * np.pi * 0.5 * (t[on] - 0.1)), atol=1e-12)
    assert np.all(ref[~on] == 0.0)


def _check_teleop(frame):
    ref = frame["reference"].to_numpy()
    assert ref[0] == 0.0  # ramped in from zero
    assert np.std(np.diff(ref)) > 0  # a random force, not a step


def _check_contact(frame):
    k, f = frame["stiffness"].to_numpy(), frame["force"].to_numpy()
    assert k[0] == 0.0 and f[0] == 0.0  # starts in free space above the surface
    assert k[-1] == 6000.0 and f[-1] < -1.0  # and ends pushing on it
    assert frame["position"].iloc[0] == pytest.approx(0.004)


def _check_hetero(frame):
    t, k = frame["t"].to_numpy(), frame["stiffness"].to_numpy()
    assert np.all(k[t < 1.8 - 1e-9] == 3000.0) and np.all(k[t >= 1.8] == 300.0)


@pytest.mark.parametrize(
    ("scenario", "args", "check"),
    [
        ("step", ["--duration", "0.3", "--steps", "0.1:-5"], _check_step),
        ("sine", ["--duration", "0.5"], _check_sine),
        ("teleop", ["--duration", "0.5"], _check_teleop),
        ("contact", [], _check_contact),
        ("hetero", ["--duration", "2.0"], _check_hetero),
    ],
)
def test_simulate_scenarios(tmp_path, scenario, args, check):
    out = tmp_path / f"{scenario}.csv"
    ok(invoke("simulate", out, "--scenario", scenario, *args))
    frame = pd.read_csv(out)
    assert list(frame.columns) == list(CANONICAL_SIGNALS)
    np.testing.assert_allclose(np.diff(frame["t"]), TS, rtol=1e-9)
    assert np.isfinite(frame.to_numpy()).all()
    assert tomllib.loads(out.with_suffix(".toml").read_text())["simulate"]["scenario"] == scenario
    check(frame)


def test_simulate_is_deterministic_per_seed(tmp_path):
    args = ["--scenario", "teleop", "--duration", "0.5", "--noise-std", "0.04"]
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        ok(invoke("simulate", tmp_path / f"{name}.csv", *args, "--seed", seed))
    a, b, c = ((tmp_path / f"{n}.csv").read_bytes() for n in "abc")
    assert a == b
    assert (tmp_path / "a.toml").read_bytes() == (tmp_path / "b.toml").read_bytes()
    assert a != c
    fa, fc = pd.read_csv(tmp_path / "a.csv"), pd.read_csv(tmp_path / "c.csv")
    assert np.array_equal(fa["t"], fc["t"]) and not np.array_equal(fa["force"], fc["force"])


def test_noise_seed_changes_only_the_noise(tmp_path):
    for seed in (1, 2):
        ok(invoke("simulate", tmp_path / f"s{seed}.csv", "--duration", "0.3", "--noise-std", "0.04", "--seed", seed))
    f1, f2 = (pd.read_csv(tmp_path / f"s{s}.csv")["force"].to_numpy() for s in (1, 2))
    assert not np.array_equal(f1, f2)
    assert abs(np.std(f1 - f2) - 0.04 * np.sqrt(2)) < 0.01  # two independent N(0, 0.04^2) draws


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--steps", "1-5"),
        ("--steps", "0.2:-5:3"),
        ("--steps", "a:b"),
        ("--schedule", "0:3000;1:300"),
        ("--sine", "1,2"),
        ("--teleop", "x,1,2"),
        ("--disturbance", "wind:2"),
    ],
)
def test_simulate_bad_option_syntax_is_a_usage_error(tmp_path, option, value):
    result = invoke("simulate", tmp_path / "run.csv", option, value)
    assert result.exit_code == 2, result.output
    assert f"Invalid value for {option}" in result.stderr
    assert "Traceback" not in result.output
    assert list(tmp_path.iterdir()) == []


# --- estimate: outputs ----------------------------------------------------------------------


def test_estimate_outputs(logs, tmp_path):
    out = tmp_path / "out"
    result = ok(invoke("estimate", "-e", "coba", logs["matched"], "-o", out))
    assert "1667 samples" in result.stdout and "1 contact episode(s)" in result.stdout
    assert sorted(p.name for p in out.iterdir()) == ["estimates.csv", "stiffness.png", "summary.json"]
    est = read_estimates(out)
    log = pd.read_csv(logs["matched"])
    assert list(est.columns) == ["t", "coba", "coba.quality"]
    assert len(est) == len(log)
    assert np.array_equal(est["t"], log["t"])
    assert np.all(est["coba.quality"] >= 0)
    summary = json.loads((out / "summary.json").read_text())
    coba = summary["estimators"]["coba"]
    assert {"final", "median_in_contact", "episodes", "time_to_band_from_contact_s"} <= set(coba)
    assert coba["final"] == est["coba"].iloc[-1]
    assert len(coba["episodes"]) == 1 and coba["episodes"][0]["start_s"] >= 1.0
    assert summary["samples"] == len(log)
    assert (out / "stiffness.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def test_matched_step_is_exact_after_the_step(logs, tmp_path):
    ok(invoke("estimate", "-e", "coba", logs["matched"], "-o", tmp_path / "out", "--no-plots"))
    est = read_estimates(tmp_path / "out")
    after = est["t"] >= 1.0
    assert after.sum() > 500
    np.testing.assert_allclose(est["coba"][after], 1000.0, rtol=0, atol=1e-6)


def test_under_estimated_stiffness_is_found(logs, tmp_path):
    ok(invoke("estimate", "-e", "coba", logs["under"], "-o", tmp_path / "out", "--no-plots"))
    est = read_estimates(tmp_path / "out")
    assert est["coba"].iloc[0] == 1000.0
    assert est["coba"].iloc[-1] == pytest.approx(2000.0, rel=1e-3)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert 0.0 < summary["estimators"]["coba"]["time_to_band_from_contact_s"] < 0.3


def test_no_plots(logs, tmp_path):
    ok(invoke("estimate", "-e", "coba", logs["under"], "-o", tmp_path / "out", "--no-plots"))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["estimates.csv", "summary.json"]


def test_quiet_prints_nothing(logs, tmp_path):
    result = ok(invoke("estimate", "-e", "coba", logs["under"], "-o", tmp_path / "out", "--no-plots", "-q"))
    assert result.stdout == "" and result.stderr == ""
    assert (tmp_path / "out" / "estimates.csv").is_file()


def test_log_without_truth_has_no_settling_time(sim, tmp_path):
    path = tmp_path / "notruth.csv"
    write_csv_log(path, sim.t, {k: v for k, v in sim.signals.items() if k != "stiffness"})
    ok(invoke("estimate", "-e", "coba", path, "-o", tmp_path / "out", "--no-plots"))
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["truth_known"] is False
    assert "time_to_band_from_contact_s" not in summary["estimators"]["coba"]
    assert "final" in summary["estimators"]["coba"]


def test_default_output_folder(logs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    log = copy_log(logs["under"], tmp_path / "logs", "run1")
    ok(invoke("estimate", "-e", "coba", log, "--no-plots"))
    assert sorted(p.name for p in (tmp_path / "stiffcli-out" / "run1").iterdir()) == ["estimates.csv", "summary.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs", "stiffcli-out"]


def test_several_logs_with_output_folder(logs, tmp_path):
    a = copy_log(logs["matched"], tmp_path / "in", "a")
    b = copy_log(logs["under"], tmp_path / "in", "b")
    ok(invoke("estimate", "-e", "coba", a, b, "-o", tmp_path / "OUT", "--no-plots"))
    assert sorted(p.name for p in (tmp_path / "OUT").iterdir()) == ["a", "b"]
    finals = {
        n: json.loads((tmp_path / "OUT" / n / "summary.json").read_text())["estimators"]["coba"]["final"] for n in "ab"
    }
    assert finals["a"] == pytest.approx(1000.0, rel=1e-6) and finals["b"] == pytest.approx(2000.0, rel=1e-3)


def test_several_logs_default_folders(logs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    a = copy_log(logs["under"], tmp_path / "in", "a")
    b = copy_log(logs["under"], tmp_path / "in", "b")
    ok(invoke("estimate", "-e", "coba", a, b, "--no-plots"))
    assert sorted(p.name for p in (tmp_path / "stiffcli-out").iterdir()) == ["a", "b"]


def test_several_logs_with_one_name(logs, tmp_path):
    a = copy_log(logs["under"], tmp_path / "x", "run")
    b = copy_log(logs["under"], tmp_path / "y", "run")
    one_line_error(invoke("estimate", "-e", "coba", a, b, "-o", tmp_path / "OUT"), "share a name")
    assert not (tmp_path / "OUT").exists()


def test_refuses_non_empty_output_folder(logs, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "estimates.csv").write_text("old\n")
    (out / "notes.txt").write_text("mine\n")
    before = tree(tmp_path)
    one_line_error(invoke("estimate", "-e", "coba", logs["under"], "-o", out), "not empty", "--force")
    assert tree(tmp_path) == before
    ok(invoke("estimate", "-e", "coba", logs["under"], "-o", out, "--force", "--no-plots"))
    assert list(read_estimates(out).columns) == ["t", "coba", "coba.quality"]
    assert (out / "summary.json").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no staging folder left


def test_several_logs_are_checked_before_any_is_written(logs, tmp_path):
    a = copy_log(logs["under"], tmp_path / "in", "a")
    b = copy_log(logs["under"], tmp_path / "in", "b")
    (tmp_path / "OUT" / "b").mkdir(parents=True)
    (tmp_path / "OUT" / "b" / "old.txt").write_text("x")
    before = tree(tmp_path / "OUT")
    one_line_error(invoke("estimate", "-e", "coba", a, b, "-o", tmp_path / "OUT"), "not empty")
    assert tree(tmp_path / "OUT") == before  # a/ was not written either
    bad = tmp_path / "in" / "c.csv"
    bad.write_text("t,force\n")
    one_line_error(invoke("estimate", "-e", "coba", bad, a, "-o", tmp_path / "OUT2"), "no samples")
    assert not (tmp_path / "OUT2").exists()
    # a bad log after a good one: the good one's folder, written before the bad log was read, stays
    one_line_error(invoke("estimate", "-e", "coba", a, bad, "-o", tmp_path / "OUT3"), "no samples", "kept")
    assert sorted(p.name for p in (tmp_path / "OUT3").iterdir()) == ["a"]


def test_output_path_is_a_file(logs, tmp_path):
    (tmp_path / "out").write_text("a file")
    one_line_error(invoke("estimate", "-e", "coba", logs["under"], "-o", tmp_path / "out"), "is a file")
    assert (tmp_path / "out").read_text() == "a file"


def test_config_overrides_the_sidecar(logs, tmp_path):
    cfg = tmp_path / "gate.toml"
    cfg.write_text("[coba]\ng_min = 1.0\n")  # no |G_k| ever reaches 1 m: nothing is accepted
    ok(invoke("estimate", "-e", "coba", logs["under"], "-c", cfg, "-o", tmp_path / "gated", "--no-plots"))
    est = read_estimates(tmp_path / "gated")
    assert np.all(est["coba"] == 1000.0)  # the initial value, K_sn from the log
    summary = json.loads((tmp_path / "gated" / "summary.json").read_text())
    assert summary["config"]["coba"]["g_min"] == 1.0
    assert summary["config_sources"] == [str(logs["under"].with_suffix(".toml")), str(cfg)]


def test_config_wins_over_a_sidecar_key(logs, tmp_path):
    log = copy_log(logs["under"], tmp_path / "in")
    side = log.with_suffix(".toml")
    side.write_text(side.read_text() + "\n[coba]\ng_min = 1.0\n")
    ok(invoke("estimate", "-e", "coba", log, "-o", tmp_path / "side", "--no-plots"))
    assert np.all(read_estimates(tmp_path / "side")["coba"] == 1000.0)  # the sidecar's gate holds
    cfg = tmp_path / "open.toml"
    cfg.write_text("[coba]\ng_min = 0.002\n")
    ok(invoke("estimate", "-e", "coba", log, "-c", cfg, "-o", tmp_path / "user", "--no-plots"))
    assert read_estimates(tmp_path / "user")["coba"].iloc[-1] == pytest.approx(2000.0, rel=1e-3)


def test_config_model_wins_over_the_sidecar_model(logs, tmp_path):
    cfg = tmp_path / "slow.toml"
    cfg.write_text("[model]\nts = 0.002\n")
    one_line_error(
        invoke("estimate", "-e", "coba", logs["under"], "-c", cfg, "-o", tmp_path / "out"), "model's ts is 0.002 s"
    )


@pytest.fixture
def fz_log(logs, tmp_path):
    """The `under` log with its force column renamed to Fz (and the sidecar kept)."""
    frame = pd.read_csv(logs["under"])
    path = tmp_path / "in" / "under.csv"
    path.parent.mkdir()
    signals = {("Fz" if c == "force" else c): frame[c].to_numpy() for c in frame.columns if c != "t"}
    path.write_text(csv_text(frame["t"].to_numpy(), signals))
    path.with_suffix(".toml").write_bytes(logs["under"].with_suffix(".toml").read_bytes())
    return path


def test_signal_option_maps_a_column(logs, fz_log, tmp_path):
    one_line_error(
        invoke("estimate", "-e", "coba", fz_log, "-o", tmp_path / "plain"), "'force'", "--signal force=COLUMN"
    )
    ok(invoke("estimate", "-e", "coba", fz_log, "--signal", "force=Fz", "-o", tmp_path / "mapped", "--no-plots"))
    ok(invoke("estimate", "-e", "coba", logs["under"], "-o", tmp_path / "orig", "--no-plots"))
    assert (tmp_path / "mapped" / "estimates.csv").read_bytes() == (tmp_path / "orig" / "estimates.csv").read_bytes()
    assert json.loads((tmp_path / "mapped" / "summary.json").read_text())["signals"]["force"] == "Fz"


def test_signals_table_maps_a_column_and_option_wins(fz_log, tmp_path):
    cfg = tmp_path / "map.toml"
    cfg.write_text('[signals]\nforce = "Fz"\n')
    ok(invoke("estimate", "-e", "coba", fz_log, "-c", cfg, "-o", tmp_path / "a", "--no-plots"))
    assert read_estimates(tmp_path / "a")["coba"].iloc[-1] == pytest.approx(2000.0, rel=1e-3)
    cfg.write_text('[signals]\nforce = "nope"\n')
    ok(invoke("estimate", "-e", "coba", fz_log, "-c", cfg, "--signal", "force=Fz", "-o", tmp_path / "b", "--no-plots"))


@pytest.mark.parametrize("bad", ["force", "=Fz", "force="])
def test_signal_option_syntax(logs, tmp_path, bad):
    result = invoke("estimate", "-e", "coba", logs["under"], "--signal", bad, "-o", tmp_path / "out")
    assert result.exit_code == 2 and "NAME=COLUMN" in result.stderr
    assert not (tmp_path / "out").exists()


def test_estimate_twice_is_byte_identical(logs, tmp_path):
    for name in ("one", "two"):
        ok(invoke("estimate", "-e", "coba", logs["under"], "-o", tmp_path / name, "--no-plots"))
    for file in ("estimates.csv", "summary.json"):
        assert (tmp_path / "one" / file).read_bytes() == (tmp_path / "two" / file).read_bytes()


@pytest.mark.parametrize(
    ("gains", "stable"), [("[1.5, 0.0]", True), ("[1.9, 0.0]", True), ("[2.1, 0.0]", False), ("[-0.1, 0.0]", False)]
)
def test_observer_gain_stability_boundary(logs, tmp_path, gains, stable):
    # with 2K_c = 0 the FOB error eigenvalues are 1 - 1K_c and e^(-K_D T_s): stable for 0 < 1K_c < 2
    cfg = tmp_path / "g.toml"
    cfg.write_text(f"[coba]\ngains = {gains}\n")
    result = invoke("estimate", "-e", "coba", logs["under"], "-c", cfg, "-o", tmp_path / "out", "--no-plots")
    if stable:
        ok(result)
    else:
        one_line_error(result, "unstable")
        assert not (tmp_path / "out").exists()


# --- estimate: error paths ------------------------------------------------------------------


def _csv(tmp_path, name, t, signals):
    path = tmp_path / name
    path.write_text(csv_text(t, signals))
    return path


def _case(name, tmp_path, sim):
    t, s = sim.t, sim.signals
    if name == "missing file":
        return [tmp_path / "missing.csv"], ["log not found", "missing.csv"]
    if name == "garbage bytes":
        path = tmp_path / "garbage.csv"
        path.write_bytes(np.random.default_rng(3).integers(0, 256, 2048, dtype=np.uint8).tobytes())
        return [path], ["garbage.csv", "expected CSV"]
    if name == "png":
        path = tmp_path / "plot.csv"
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(32))
        return [path], ["PNG"]
    if name == "no command column":
        return [_csv(tmp_path, "nocmd.csv", t, {"force": s["force"]})], ["'command'"]
    if name == "nan in force":
        force = s["force"].copy()
        force[40] = np.nan
        return [_csv(tmp_path, "nan.csv", t, {**s, "force": force})], ["'force'", "row 42"]
    if name == "time backwards":
        tb = t.copy()
        tb[[100, 101]] = tb[[101, 100]]
        return [_csv(tmp_path, "back.csv", tb, s)], ["backwards", "row 103"]
    if name == "irregular stamps":
        ti = t.copy()
        ti[100:] -= 0.4 * TS
        return [_csv(tmp_path, "irr.csv", ti, s)], ["irregular"]
    if name == "500 Hz with default ts":
        return [_csv(tmp_path, "slow.csv", np.arange(t.shape[0]) * 0.002, s)], ["500 Hz", "ts"]
    if name == "header only":
        path = tmp_path / "head.csv"
        path.write_text(",".join(CANONICAL_SIGNALS) + "\n")
        return [path], ["no samples"]
    log = _csv(tmp_path, "good.csv", t, s)
    cfg = tmp_path / "c.toml"
    if name == "config ts = -1":
        cfg.write_text("[model]\nts = -1\n")
        return [log, "-c", cfg], ["ts", "positive"]
    if name == "unstable gains":
        cfg.write_text("[coba]\ngains = [2.5, 0.0]\n")
        return [log, "-c", cfg], ["unstable"]
    if name == "missing config":
        return [log, "-c", tmp_path / "nope.toml"], ["config file not found"]
    if name == "bad toml":
        cfg.write_text("[model\n")
        return [log, "-c", cfg], ["not valid TOML"]
    if name == "config typo":
        cfg.write_text("[modle]\nts = 0.0012\n")
        return [log, "-c", cfg], ["did you mean 'model'"]
    raise AssertionError(name)


ERROR_CASES = [
    "missing file",
    "garbage bytes",
    "png",
    "no command column",
    "nan in force",
    "time backwards",
    "irregular stamps",
    "500 Hz with default ts",
    "header only",
    "config ts = -1",
    "unstable gains",
    "missing config",
    "bad toml",
    "config typo",
]


@pytest.mark.parametrize("case", ERROR_CASES)
def test_estimate_errors(tmp_path, sim, case):
    args, parts = _case(case, tmp_path, sim)
    out = tmp_path / "out"
    before = tree(tmp_path)
    one_line_error(invoke("estimate", "-e", "coba", *args, "-o", out), *parts)
    assert tree(tmp_path) == before  # no output folder, no staging folder, inputs untouched


@pytest.mark.parametrize("command", ["estimate", "compare"])
def test_a_misspelt_estimator_is_refused_before_any_log_is_read(tmp_path, command):
    """-e is a choice of the registry's names: a usage error (exit 2) naming the closest one, even
    for a log that does not exist (it is never opened)."""
    result = invoke(command, tmp_path / "no-such-log.csv", "-e", "cobaa", "-o", tmp_path / "out")
    assert result.exit_code == 2, result.output
    assert "unknown estimator 'cobaa' (did you mean 'coba'?)" in result.stderr
    assert "coba-window" in result.stderr and "rls-joint" in result.stderr
    assert "not found" not in result.stderr and "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def test_only_online_estimators_can_adapt_in_the_simulator(tmp_path):
    result = invoke("simulate", tmp_path / "run.csv", "--adapt", "rls")
    assert result.exit_code == 2 and "rls cannot be used here: it needs the object position" in result.stderr
    assert "choose from coba, coba-window, asba, anne" in result.stderr
    assert not (tmp_path / "run.csv").exists()


def test_estimate_error_leaves_no_default_folder(tmp_path, sim, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args, parts = _case("nan in force", tmp_path, sim)
    one_line_error(invoke("estimate", "-e", "coba", *args), *parts)
    assert not (tmp_path / "stiffcli-out").exists()


# --- the installed program ------------------------------------------------------------------


def _script():
    exe = "stiffcli.exe" if os.name == "nt" else "stiffcli"
    path = Path(sysconfig.get_path("scripts")) / exe
    assert path.is_file(), f"console script not installed at {path}"
    return path


def test_installed_program(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    log = tmp_path / "run.csv"
    sim_run = subprocess.run(
        [
            sys.executable,
            "-m",
            "stiffcli",
            "simulate",
            str(log),
            "--ks",
            "2000",
            "--ksn",
            "1000",
            "--duration",
            "0.6",
            "--steps",
            "0.1:-5",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    assert sim_run.returncode == 0, sim_run.stderr

    def estimate_coba() -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(_script()), "estimate", "run.csv", "-e", "coba"],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            env=env,
            timeout=120,
        )

    est_run = estimate_coba()
    assert est_run.returncode == 0, est_run.stderr
    out = tmp_path / "stiffcli-out" / "run"
    assert (out / "stiffness.png").read_bytes().startswith(b"\x89PNG")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["estimators"]["coba"]["final"] == pytest.approx(2000.0, rel=1e-3)
    again = estimate_coba()
    assert again.returncode == 1
    (line,) = again.stderr.splitlines()
    assert line.startswith("Error: output folder ") and "not empty" in line and "--force" in line
    assert "Traceback" not in again.stderr


def test_help_does_not_import_heavy_libraries():
    code = (
        "import sys; from click.testing import CliRunner; from stiffcli.cli import main; "
        "r = CliRunner().invoke(main, ['--help']); assert r.exit_code == 0 and 'estimate' in r.output; "
        "print(sorted(m for m in ('matplotlib', 'pandas', 'scipy', 'torch') if m in sys.modules))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


# --- compare --------------------------------------------------------------------------------


@pytest.fixture
def xdg_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))


@pytest.fixture(scope="module")
def compare_logs_dir(tmp_path_factory):
    """Two logs made by the real `simulate` command, and a file that is no log."""
    root = tmp_path_factory.mktemp("compare-logs")
    ok(invoke("simulate", root / "step.csv", "--ks", "2000", "--ksn", "1000", "--duration", "0.6", "--steps", "0.1:-5"))
    ok(
        invoke(
            "simulate", root / "contact.csv", "--scenario", "contact", "--ks", "500", "--ksn", "800", "--duration", "1"
        )
    )
    (root / "README.md").write_text("not a log\n")
    return root


def test_compare_writes_the_report(compare_logs_dir, tmp_path, xdg_cache):
    out = tmp_path / "cmp"
    result = ok(invoke("compare", compare_logs_dir, "-e", "coba", "--baseline", "rls", "-o", out))
    lines = result.stdout.splitlines()
    assert len(lines) == 5, result.stdout  # one line per log and estimator, then where the report is
    rows = pd.read_csv(out / "metrics.csv")
    assert sorted(zip(rows["log"], rows["estimator"], strict=True)) == [
        ("contact", "coba"),
        ("contact", "rls"),
        ("step", "coba"),
        ("step", "rls"),
    ]
    pairs = [("contact", "coba"), ("contact", "rls"), ("step", "coba"), ("step", "rls")]
    for line, (label, name) in zip(lines[:4], pairs, strict=True):
        row = rows[(rows["log"] == label) & (rows["estimator"] == name)].iloc[0]
        error = f"{row['median_relative_error_pct']:.1f}".replace("-", "\u2212")  # the one percent format
        assert line == f"{label}: {name} {float(row['episode_medians']):.0f} N/m, median error {error} %"
    assert lines[4].startswith(f"wrote {out}/ (") and "metrics.csv" in lines[4]
    assert {"metrics.csv", "summary.json", "report.html", "report.md", "contact.png", "step.png"} <= {
        p.name for p in out.iterdir()
    }


def test_compare_missing_path(tmp_path, xdg_cache):
    out = tmp_path / "cmp"
    one_line_error(invoke("compare", tmp_path / "nope", "-o", out), "not found", "nope")
    assert not out.exists()


def test_compare_refuses_a_non_empty_output_folder(compare_logs_dir, tmp_path, xdg_cache):
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    before = tree(tmp_path)
    one_line_error(invoke("compare", compare_logs_dir, "--baseline", "rls", "-o", out), "not empty", "--force")
    assert tree(tmp_path) == before
    ok(invoke("compare", compare_logs_dir, "--no-plots", "-o", out, "--force"))
    assert (out / "keep.txt").read_text() == "mine" and (out / "summary.json").is_file()


@pytest.mark.parametrize("jobs", ["0", "-2"])
def test_compare_jobs_must_be_positive(compare_logs_dir, tmp_path, xdg_cache, jobs):
    out = tmp_path / "cmp"
    one_line_error(invoke("compare", compare_logs_dir, "--jobs", jobs, "-o", out), "--jobs")
    assert not out.exists()


def test_estimate_online_replays_every_estimator_and_writes_the_same_files(tmp_path):
    from stiffcli.cli import main as cli_main

    log = Path(__file__).resolve().parents[1] / "sample_logs" / "under_ks2000_ksn1000.csv"
    plain = CliRunner().invoke(cli_main, ["estimate", str(log), "-e", "coba", "-e", "rls", "-o", str(tmp_path / "a")])
    online = CliRunner().invoke(
        cli_main, ["estimate", str(log), "-e", "coba", "-e", "rls", "--online", "-o", str(tmp_path / "b")]
    )
    assert plain.exit_code == 0 and online.exit_code == 0, online.output
    lines = [line for line in online.output.splitlines() if "online:" in line]
    assert len(lines) == 2 and all("equals the batch path" in line for line in lines)
    assert "the period is 1200 µs" in lines[0]
    for name in ("estimates.csv", "summary.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


# --- an output never replaces an input ---------------------------------------------------------------


def _copy_sample(folder: Path, name: str) -> Path:
    from tests.golden.commands import SAMPLES

    folder.mkdir(parents=True, exist_ok=True)
    log = folder / name
    log.write_bytes((SAMPLES / "matched_ks1000.csv").read_bytes())
    (folder / (Path(name).stem + ".toml")).write_bytes((SAMPLES / "matched_ks1000.toml").read_bytes())
    return log


@pytest.mark.parametrize(
    ("command", "name"), [("estimate", "estimates.csv"), ("compare", "metrics.csv"), ("compare", "tracking.csv")]
)
def test_an_output_never_replaces_an_input_log_even_with_force(tmp_path, command, name):
    log = _copy_sample(tmp_path / "dir", name)
    before = tree(tmp_path)
    line = one_line_error(invoke(command, log, "-o", tmp_path / "dir", "--force"), "is an input log", name)
    assert "choose another folder with -o" in line
    assert tree(tmp_path) == before


def test_train_anne_never_writes_its_model_over_a_run(tmp_path):
    log = _copy_sample(tmp_path / "runs", "run.csv")
    before = tree(tmp_path)
    one_line_error(invoke("train-anne", tmp_path / "runs", "-o", log, "--force"), "is one of the training runs")
    assert tree(tmp_path) == before
