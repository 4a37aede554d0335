"""rls and rls-joint on a log's own, irregular stamps from the command line; the model-based
estimators' refusals, which name what can run instead."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.cli_helpers import invoke, ok, one_line_error
from tests.palpation_like import least_squares_slope, palpation_log

SAMPLE_MCAP = Path(__file__).resolve().parents[2] / "sample_logs" / "sponge_contact_ks500.mcap"


def _csv(path, columns: dict[str, np.ndarray]):
    np.savetxt(
        path, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns), comments="", fmt="%.10g"
    )
    return path


@pytest.fixture(scope="module")
def palpation(tmp_path_factory):
    """A 66 Hz palpation-like CSV (periods 14-20 ms, gaps up to 80 ms) with no sidecar: force and
    position only, as a recording brings them; it starts off the surface."""
    log = palpation_log(4, mean_depth=1.5e-3, amplitude=2.5e-3, press_hz=2.0)
    assert abs(log.force[0]) < 0.5
    path = _csv(
        tmp_path_factory.mktemp("logs") / "palpation.csv", {"t": log.t, "force": log.force, "position": log.position}
    )
    return path, log


def test_rls_and_rls_joint_run_on_the_logs_own_stamps(palpation, tmp_path):
    """Issue: both were refused ("sampled every 0.0151 s ... the model's ts is 0.0012 s") unless
    --resample or [model] ts was given; now they run on the stamps as they are."""
    path, log = palpation
    result = ok(invoke("estimate", path, "-e", "rls", "-e", "rls-joint", "--no-plots", "-o", tmp_path / "out"))
    assert "ran on the log's own time stamps" in result.stdout
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert 60 < summary["time"]["rate_hz"] < 70
    assert summary["time"]["max_jitter_s"] > 0.04  # the gaps are recorded, not hidden
    assert summary["samples"] == log.t.size  # nothing resampled
    slope = least_squares_slope(log)
    for name in ("rls", "rls-joint"):
        assert summary["estimators"][name]["median_in_contact"] == pytest.approx(slope, rel=0.3), name
    assert summary["config"]["rls"]["memory_s"] == 0.24 and "forgetting" not in summary["config"]["rls"]


def test_the_jitter_note_counts_against_the_median_period_on_the_logs_own_stamps(palpation, tmp_path):
    """The note said "period(s) off the nominal ts" although no ts was used: on the log's own
    stamps the periods are counted against their median, and the note says so."""
    path, log = palpation
    result = ok(invoke("estimate", path, "-e", "rls-joint", "--no-plots", "-o", tmp_path / "out"))
    dt = np.diff(log.t)
    expected = int(np.count_nonzero(np.abs(dt - np.median(dt)) > 0.01 * np.median(dt)))
    assert expected > 10
    assert f"note: {expected} period(s) off the median period by more than 1 %" in result.stdout
    assert "nominal ts" not in result.stdout


def test_online_replay_compares_with_the_logs_own_period(palpation, tmp_path):
    """On the log's own stamps the period a step must beat is the log's (15.1 ms here), not the
    model's default 1.2 ms."""
    path, log = palpation
    result = ok(invoke("estimate", path, "-e", "rls-joint", "--online", "--no-plots", "-o", tmp_path / "out"))
    median = float(np.median(np.diff(log.t)))
    assert f"(the period is {median * 1e6:.4g} µs)" in result.stdout and "1200 µs" not in result.stdout


def test_with_resample_rls_runs_on_the_model_grid_as_before(palpation, tmp_path):
    path, log = palpation
    result = ok(invoke("estimate", path, "-e", "rls", "--resample", "--no-plots", "-o", tmp_path / "out"))
    assert "resampled" in result.stdout and "own time stamps" not in result.stdout
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["time"]["rate_hz"] == pytest.approx(1 / 0.0012)


@pytest.mark.parametrize("estimators", [("coba",), ("coba", "rls")])
def test_model_based_estimators_still_need_a_uniform_period_and_say_what_can_run(palpation, tmp_path, estimators):
    path, log = palpation
    with_command = _csv(
        tmp_path / "cmd.csv", {"t": log.t, "force": log.force, "position": log.position, "command": log.force}
    )
    args = [a for name in estimators for a in ("-e", name)]
    one_line_error(
        invoke("estimate", with_command, *args, "--no-plots", "-o", tmp_path / "out"),
        "the model's ts is 0.0012 s",
        "coba runs the controller's model and needs a sample every [model] ts",
        "rls, rls-joint run on the log's own stamps",
    )
    assert not (tmp_path / "out").exists()


def test_stamps_that_go_backwards_are_refused_on_the_logs_own_stamps(palpation, tmp_path):
    path, log = palpation
    t = log.t.copy()
    t[100] = t[98]
    bad = _csv(tmp_path / "back.csv", {"t": t, "force": log.force, "position": log.position})
    one_line_error(
        invoke("estimate", bad, "-e", "rls-joint", "--no-plots", "-o", tmp_path / "out"),
        "row 102",
        "goes backwards",
        "sort the log by time, or pass --resample",
    )


def test_memory_and_forgetting_in_one_file_are_refused_and_a_higher_layer_replaces_the_other(palpation, tmp_path):
    path, log = palpation
    both = tmp_path / "both.toml"
    both.write_text("[rls]\nmemory_s = 0.5\nforgetting = 0.99\n")
    one_line_error(invoke("estimate", path, "-e", "rls", "-c", both, "-o", tmp_path / "o1"), "memory_s", "give one")
    # the log's sidecar asks for a per-sample forgetting; -c gives a memory in seconds: -c wins
    side = tmp_path / "side"
    side.mkdir()
    log_path = side / "run.csv"
    log_path.write_bytes(path.read_bytes())
    (side / "run.toml").write_text("[rls]\nforgetting = 0.99\n")
    user = tmp_path / "user.toml"
    user.write_text("[rls]\nmemory_s = 0.5\n")
    ok(invoke("estimate", log_path, "-e", "rls", "-c", user, "--no-plots", "-o", tmp_path / "o2"))
    config = json.loads((tmp_path / "o2" / "summary.json").read_text())["config"]["rls"]
    assert config["memory_s"] == 0.5 and "forgetting" not in config
    ok(invoke("estimate", log_path, "-e", "rls", "--no-plots", "-o", tmp_path / "o3"))
    config = json.loads((tmp_path / "o3" / "summary.json").read_text())["config"]["rls"]
    assert config["forgetting"] == 0.99 and "memory_s" not in config


# --- refusals that point to what can run ----------------------------------------------------------


@pytest.fixture(scope="module")
def force_position(tmp_path_factory):
    """A uniform 833 Hz log of force and position only (no command, no reference)."""
    rng = np.random.default_rng(41)
    t = np.arange(3000) * 0.0012
    X = 1e-3 - 4e-3 * np.sin(np.pi * t / t[-1])
    F = np.minimum(800.0 * X, 0.0) + rng.standard_normal(t.size) * 0.04
    return _csv(tmp_path_factory.mktemp("fp") / "fp.csv", {"t": t, "force": F, "position": X})


def test_coba_on_a_force_position_log_names_rls_and_rls_joint(force_position, tmp_path):
    one_line_error(
        invoke("estimate", force_position, "-e", "coba", "-o", tmp_path / "out"),
        "coba needs the signal 'command'",
        "(it has: force, position)",
        "; rls, rls-joint can run on this log",
    )


def test_asba_names_every_signal_it_lacks_at_once_and_its_alternatives(force_position, tmp_path):
    line = one_line_error(
        invoke("estimate", force_position, "-e", "asba", "-o", tmp_path / "out"),
        "asba needs the signals 'reference' and 'active_state'",
        "'active_state' is recomputed from force and command when the log has both",
        "; rls, rls-joint can run on this log",
    )
    assert "coba" not in line and "anne" not in line


def test_the_alternatives_follow_the_signals_the_log_has(tmp_path):
    """force and command, no reference: asba is refused and every estimator on force and command
    is named (anne only with its model file); rls needs the position it lacks."""
    t = np.arange(2000) * 0.0012
    log = _csv(tmp_path / "fc.csv", {"t": t, "force": np.sin(t), "command": np.cos(t)})
    line = one_line_error(
        invoke("estimate", log, "-e", "asba", "-o", tmp_path / "out"),
        "asba needs the signal 'reference'",
        "; coba, coba-window can run on this log",
    )
    assert "rls" not in line and "anne" not in line


def test_a_message_log_names_why_a_signal_is_unmapped_and_what_can_run(tmp_path):
    """The sample MCAP has a position on every axis but a command on z only: on axis x coba-window
    gets the mapping's reason and the estimators that can run there."""
    one_line_error(
        invoke("estimate", SAMPLE_MCAP, "--axis", "x,z", "-e", "coba-window", "-o", tmp_path / "o"),
        "axis x: coba-window needs 'command': no topic of",
        "; rls, rls-joint can run on this log",
    )
