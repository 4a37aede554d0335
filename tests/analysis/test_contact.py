"""Contact episodes on logs that do not start in free space, with a bias, or with their own
thresholds; the rule is reported as used."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stiffcli.analysis.contact import detect_contact, free_space_force
from stiffcli.analysis.summary import contact_episodes
from tests.cli_helpers import invoke, ok, one_line_error
from tests.press_logs import press_log, press_signals


def _pressed_share(episodes, force, level=0.0):
    """Share of the episodes' samples where |force - level| is above 0.25 N."""
    inside = np.concatenate([force[e.start : e.stop] for e in episodes])
    return float(np.mean(np.abs(inside - level) > 0.25))


def test_a_log_that_starts_pressed_labels_its_presses_not_its_releases():
    s = press_signals(start_pressed=True)
    episodes = contact_episodes(s["t"], s["force"])
    assert len(episodes) == 4  # pressed at the start, then at 2, 4 and from 5.5 s to the end
    assert episodes[0].start == 0 and episodes[-1].stop == s["force"].size
    assert _pressed_share(episodes, s["force"]) > 0.97
    pressed = np.abs(s["force"]) > 0.5
    covered = np.zeros(s["force"].size, dtype=bool)
    for e in episodes:
        covered[e.start : e.stop] = True
    assert covered[pressed].mean() > 0.99  # every press is in an episode


@pytest.mark.parametrize("bias", [0.0, 1.0, -3.0])
@pytest.mark.parametrize("start_pressed", [True, False])
def test_the_free_space_level_is_the_quiet_low_force_not_the_first_samples(bias, start_pressed):
    s = press_signals(start_pressed=start_pressed, bias=bias)
    assert free_space_force(s["t"], s["force"], tolerance=0.125) == pytest.approx(bias, abs=0.02)
    contact = detect_contact(s["t"], s["force"])
    assert contact.free_space_force == pytest.approx(bias, abs=0.02)
    assert len(contact.episodes) == (4 if start_pressed else 3)
    assert _pressed_share(contact.episodes, s["force"], bias) > 0.97


def test_a_constant_press_and_a_quiet_free_space_take_the_lower_as_free_space():
    # 1 s free at 0.1 N of bias, then held at 5 N (both quiet): the lower is free space
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 4.0, 0.001)
    force = np.where(t < 1.0, 0.1, 5.1) + rng.normal(0.0, 0.04, t.size)
    contact = detect_contact(t, force)
    assert contact.free_space_force == pytest.approx(0.1, abs=0.02)
    assert [(e.start, e.stop) for e in contact.episodes] == [(1000, 4000)]


def test_the_thresholds_are_the_ones_reported():
    s = press_signals()
    contact = detect_contact(s["t"], s["force"], enter=2.0, exit=1.0, min_duration=0.1)
    assert (contact.enter, contact.exit, contact.min_duration) == (2.0, 1.0, 0.1)
    inside = np.concatenate([s["force"][e.start : e.stop] for e in contact.episodes])
    assert np.abs(inside).min() > 0.9  # episodes end below the exit threshold of 1 N
    assert "2 N" in contact.rule and "1 N" in contact.rule


def test_estimate_on_a_log_that_starts_pressed(tmp_path):
    log = press_log(tmp_path / "pressed.csv", start_pressed=True)
    result = ok(invoke("estimate", log, "-e", "rls", "-e", "rls-joint", "-o", tmp_path / "out"))
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    for name in ("rls", "rls-joint"):
        median = summary["estimators"][name]["median_in_contact"]
        assert 400 < median < 700, (name, median)  # 0.0 N/m when releases were taken for contact
    assert all(e["median"] > 300 for e in summary["estimators"]["rls-joint"]["episodes"])
    # rls takes X0 at an onset it never saw in the first episode; the later ones are right
    first, *later = summary["estimators"]["rls"]["episodes"]
    assert all(e["median"] > 300 for e in later)
    if first["median"] < 0:
        assert any(w.startswith("rls: negative stiffness (1 of 4 episode medians") for w in summary["warnings"])
    contact = summary["contact"]
    assert contact["free_space_force_N"] == pytest.approx(0.0, abs=0.02)
    assert (contact["enter_N"], contact["exit_N"], contact["min_duration_s"]) == (0.5, 0.25, 0.05)
    assert "0.5 N" in contact["rule"] and "median in contact 0.0" not in result.stdout


def test_contact_thresholds_come_from_the_config(tmp_path):
    log = press_log(tmp_path / "pressed.csv")
    cfg = tmp_path / "c.toml"
    cfg.write_text("[contact]\nenter = 3.0\nexit = 1.5\nmin_duration = 0.2\n")
    ok(invoke("estimate", log, "-e", "rls-joint", "-c", cfg, "-o", tmp_path / "out"))
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert (summary["contact"]["enter_N"], summary["contact"]["exit_N"]) == (3.0, 1.5)
    assert summary["config"]["contact"]["enter"] == 3.0
    assert "3 N" in summary["contact"]["rule"]


@pytest.mark.parametrize(
    ("text", "parts"),
    [
        ("enter = -1.0", ("[contact] enter", "(0, 1e+06] N")),
        ("enter = 1e308", ("[contact] enter",)),
        ("exit = 2.0", ("[contact] exit", "enter")),
        ("min_duration = 1e9", ("[contact] min_duration",)),
        ("force_sign = 2", ("[contact] force_sign", "-1, 0 or 1")),
        ("entre = 1.0", ("unknown key 'entre' in [contact]", "did you mean 'enter'")),
    ],
)
def test_bad_contact_keys_are_one_line_errors(tmp_path, text, parts):
    log = press_log(tmp_path / "pressed.csv")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[contact]\n{text}\n")
    one_line_error(invoke("estimate", log, "-e", "rls", "-c", cfg, "-o", tmp_path / "out"), *parts)


def _hysteresis_by_marks(t, f, enter, exit, min_duration):
    """The episodes as the rule's first implementation found them (an index of every sample past a
    threshold): the reference."""
    from stiffcli.analysis.contact import Episode

    n = f.shape[0]
    above = f > enter
    marks = np.flatnonzero(above | (f < exit))
    if marks.size == 0:
        return []
    entering = above[marks]
    runs = np.concatenate([[0], np.flatnonzero(entering[1:] != entering[:-1]) + 1])
    inside = entering[runs]
    starts = marks[runs][inside]
    stops = np.append(marks[runs[1:]], n)[inside]
    episodes = [Episode(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]
    return [e for e in episodes if t[e.stop - 1] - t[e.start] >= min_duration]


@pytest.mark.parametrize("seed", range(12))
def test_the_hysteresis_finds_the_episodes_of_the_rule(seed):
    """Runs above enter, below exit and between (or NaN) in every order, from the first sample
    or not, the thresholds crossed often: the episodes of the sample-by-sample rule."""
    from stiffcli.analysis.contact import _hysteresis

    rng = np.random.default_rng(seed)
    lengths = rng.integers(1, 40, size=200)
    levels = rng.choice(np.array([0.0, 0.1, 0.4, 0.5, 0.7, 3.0, np.nan]), size=200)
    f = np.repeat(levels, lengths) + (0.2 * rng.standard_normal(lengths.sum()) if seed % 3 else 0.0)
    t = np.arange(f.shape[0]) * 1e-3
    enter, exit = (0.5, 0.25) if seed % 4 else (0.25, 0.5)  # exit above enter: a sample can be both
    for min_duration in (0.0, 0.01):
        assert _hysteresis(t, f, enter, exit, min_duration) == _hysteresis_by_marks(t, f, enter, exit, min_duration)
    assert _hysteresis(t, np.full(10, 0.4), 0.5, 0.25, 0.0) == []
    assert _hysteresis(t[:0], f[:0], 0.5, 0.25, 0.0) == []


@pytest.mark.parametrize("seed", range(3))
def test_detect_contact_on_a_long_log_is_the_rule_on_the_whole_distance(seed):
    """|force - f0| is taken a slice at a time: the episodes are those of the whole of it."""
    rng = np.random.default_rng([seed, 7])
    lengths = rng.integers(50, 3000, size=300)
    force = np.repeat(rng.choice(np.array([0.0, 0.3, 0.6, -4.0, np.nan]), size=300), lengths)
    force = force + 0.1 * rng.standard_normal(force.shape[0])
    t = np.arange(force.shape[0]) * 1.2e-3
    assert force.shape[0] > 3 * (1 << 16)
    contact = detect_contact(t, force, period=1.2e-3)
    f = np.abs(force - contact.free_space_force)
    assert contact.episodes == _hysteresis_by_marks(t, f, contact.enter, contact.exit, contact.min_duration)
    assert len(contact.episodes) > 10
