"""The sign of force against position, and the warnings that say when a number cannot be
trusted (stderr, and the ``warnings`` of summary.json)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from stiffcli.analysis.contact import detect_contact
from stiffcli.analysis.summary import EpisodeMedian, EstimateSummary
from stiffcli.analysis.trust import estimate_warnings, force_position_sign, online_warning
from tests.cli_helpers import invoke, ok
from tests.press_logs import press_log, press_signals

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _warnings(result) -> list[str]:
    return [line for line in result.stderr.splitlines() if line.startswith("Warning: ")]


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_sign_of_force_against_position_is_found_from_the_log(sign):
    s = press_signals(sign=sign, start_pressed=False)
    contact = detect_contact(s["t"], s["force"])
    assert force_position_sign(s["force"], s["position"], contact) == int(sign)
    # a position that does not move tells nothing
    assert force_position_sign(s["force"], np.zeros_like(s["position"]), contact) == 0


def test_the_reaction_sign_gives_a_positive_stiffness_with_a_note(tmp_path):
    log = press_log(tmp_path / "reaction.csv", sign=-1.0, start_pressed=False)
    result = ok(invoke("estimate", log, "-e", "rls", "-e", "rls-joint", "-o", tmp_path / "out"))
    summary = _summary(tmp_path / "out")
    for name in ("rls", "rls-joint"):
        median = summary["estimators"][name]["median_in_contact"]
        assert 450 < median < 650, (name, median)  # -601 and -499 N/m with the log's sign taken as it is
    assert any("reaction on the tool" in n and "mirrored position" in n for n in summary["notes"])
    assert "reaction on the tool" in result.stdout
    assert summary["warnings"] == [] and _warnings(result) == []


def test_force_sign_one_keeps_the_log_sign_and_the_negative_stiffness_is_warned(tmp_path):
    log = press_log(tmp_path / "reaction.csv", sign=-1.0, start_pressed=False)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[contact]\nforce_sign = 1\n")
    result = ok(invoke("estimate", log, "-e", "rls-joint", "-c", cfg, "-o", tmp_path / "out"))
    summary = _summary(tmp_path / "out")
    assert summary["estimators"]["rls-joint"]["median_in_contact"] < -400
    warned = _warnings(result)
    assert len(warned) == 1 and "rls-joint: negative stiffness" in warned[0] and "force_sign" in warned[0]
    assert summary["warnings"] == [warned[0].removeprefix("Warning: reaction.csv: ")]


def test_force_sign_minus_one_mirrors_a_log_of_the_simulators_sign(tmp_path):
    log = press_log(tmp_path / "press.csv", sign=1.0, start_pressed=False)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[contact]\nforce_sign = -1\n")
    ok(invoke("estimate", log, "-e", "rls-joint", "-c", cfg, "-o", tmp_path / "out"))
    summary = _summary(tmp_path / "out")
    assert summary["estimators"]["rls-joint"]["median_in_contact"] < -400
    assert any(n.startswith("[contact] force_sign = -1") for n in summary["notes"])
    assert any("negative stiffness" in w for w in summary["warnings"])


def test_a_csv_without_its_model_warns_and_q_silences_only_stderr(tmp_path):
    log = tmp_path / "run.csv"
    shutil.copy(SAMPLES / "matched_ks1000.csv", log)  # without its sidecar
    result = ok(invoke("estimate", log, "-e", "coba", "-o", tmp_path / "out"))
    warned = _warnings(result)
    assert len(warned) == 1 and "model parameters are all built-in defaults" in warned[0]
    assert "built-in defaults" in _summary(tmp_path / "out")["warnings"][0]
    quiet = ok(invoke("estimate", log, "-e", "coba", "-o", tmp_path / "q", "-q"))
    assert quiet.stderr == "" and quiet.stdout == ""
    assert _summary(tmp_path / "q")["warnings"] == _summary(tmp_path / "out")["warnings"]
    # with its sidecar: silent
    shutil.copy(SAMPLES / "matched_ks1000.toml", tmp_path / "run.toml")
    again = ok(invoke("estimate", log, "-e", "coba", "-o", tmp_path / "with"))
    assert _warnings(again) == [] and _summary(tmp_path / "with")["warnings"] == []


def test_an_axis_without_force_warns(tmp_path):
    log = tmp_path / "x.mcap"
    ok(invoke("simulate", "--format", "mcap", "--axis", "x", "--ks", "800", "--duration", "2", log))
    result = ok(invoke("estimate", log, "-e", "coba", "-o", tmp_path / "out"))  # --axis z by default
    assert "0 contact episode(s)" in result.stdout
    warned = _warnings(result)
    assert any("no contact on axis z" in w and "--axis" in w for w in warned), warned
    assert any("no contact on axis z" in w for w in _summary(tmp_path / "out")["warnings"])
    right = ok(invoke("estimate", log, "-e", "coba", "--axis", "x", "-o", tmp_path / "x"))
    assert _warnings(right) == [] and _summary(tmp_path / "x")["warnings"] == []


def _s(final, median):
    return EstimateSummary(final=final, median_in_contact=median, episodes=())


@pytest.mark.parametrize(
    ("summary", "candidates", "expected"),
    [
        (_s(500.0, 480.0), None, []),
        (_s(-639.0, -600.0), None, ["negative stiffness"]),
        (
            EstimateSummary(600.0, 600.0, (EpisodeMedian(0.0, 1.0, -1882.0), EpisodeMedian(2.0, 3.0, 600.0))),
            None,
            ["negative stiffness (1 of 2 episode medians, down to -1882.0 N/m)"],
        ),
        (_s(2e9, 500.0), None, ["beyond any plausible stiffness"]),
        (_s(500.0, 480.0), (100.0, 6000.0), []),
        (_s(70000.0, 480.0), (100.0, 6000.0), ["far outside its candidates [100, 6000]"]),
        (_s(5.0, None), (100.0, 6000.0), ["far outside its candidates"]),
        (_s(None, None), (100.0, 6000.0), []),
    ],
)
def test_estimates_out_of_any_plausible_range_are_warned(summary, candidates, expected):
    got = estimate_warnings("coba", summary, candidates=candidates)
    assert len(got) == len(expected)
    for warning, part in zip(got, expected, strict=True):
        assert warning.startswith("coba: ") and part in warning


def test_an_online_replay_slower_than_the_period_is_warned():
    assert online_warning("coba", 0.0011, 0.0012) is None
    late = online_warning("coba", 0.0025, 0.0012)
    assert late is not None and "2.5e+03 µs" in late and "1200 µs" in late and "online:" not in late


def test_an_estimator_without_an_estimate_says_so_on_the_terminal(tmp_path):
    """asba after free space holds no estimate (NaN); the line said "final n/a"."""
    sponge = SAMPLES / "sponge_contact_ks500.csv"
    result = ok(invoke("estimate", sponge, "-e", "asba", "--no-plots", "-o", tmp_path / "out"))
    (line,) = [s for s in result.stdout.splitlines() if s.strip().startswith("asba")]
    assert "final no estimate, not converged" in line and "n/a" not in line
