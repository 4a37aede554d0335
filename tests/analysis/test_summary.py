"""Contact episodes and settling times on synthetic arrays whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.analysis.summary import (
    Episode,
    EpisodeMedian,
    EstimateSummary,
    contact_episodes,
    settling_time,
    summarize_estimate,
)

TS = 0.001


def _two_pushes(n_free=200, n_push=300, n_gap=200, n_end=300):
    """Zeros, -5 N for 0.3 s, zeros, then -5 N to the end; returns t, force and the true episodes."""
    force = np.concatenate([np.zeros(n_free), np.full(n_push, -5.0), np.zeros(n_gap), np.full(n_end, -5.0)])
    t = np.arange(force.shape[0]) * TS
    a = n_free
    b = a + n_push
    c = b + n_gap
    return t, force, [Episode(a, b), Episode(c, force.shape[0])]


def test_two_episodes():
    t, force, expected = _two_pushes()
    assert contact_episodes(t, force) == expected


def test_episode_duration_matches_the_push():
    t, force, _ = _two_pushes()
    first = contact_episodes(t, force)[0]
    assert t[first.stop - 1] - t[first.start] == pytest.approx(0.3 - TS)


def test_constant_bias_is_not_contact():
    t, force, expected = _two_pushes()
    assert contact_episodes(t, force + 2.0) == expected  # 2 N bias: more than the 0.5 N threshold
    assert contact_episodes(t, np.full_like(t, -3.0)) == []


def test_noise_around_the_thresholds_does_not_split_an_episode():
    rng = np.random.default_rng(7)
    t, force, expected = _two_pushes()
    noisy = force.copy()
    # free space: excursions up to 0.45 N stay below the 0.5 N entry threshold
    free = force == 0
    noisy[free] = rng.uniform(-0.45, 0.45, free.sum())
    noisy[:60] = rng.uniform(-0.02, 0.02, 60)  # a quiet start, so the baseline is ~0
    b = expected[0].stop
    noisy[b : b + 3] = 0.1  # the push ends below the exit threshold; later 0.25-0.45 N must not re-enter
    # in contact: dips to 0.3-0.45 N stay above the 0.25 N exit threshold
    inside = np.flatnonzero(~free)
    dips = rng.choice(inside[5:-5], size=40, replace=False)
    noisy[dips] = -rng.uniform(0.3, 0.45, 40)
    # the first push enters through chatter around 0.5 N
    a = expected[0].start
    noisy[a : a + 10] = -np.array([0.55, 0.45, 0.6, 0.4, 0.52, 0.3, 0.7, 0.35, 0.9, 1.2])
    noisy[a + 10 : a + 20] = -5.0
    assert contact_episodes(t, noisy) == expected


def test_hysteresis_needs_the_exit_threshold():
    t = np.arange(400) * TS
    force = np.zeros(400)
    force[100:300] = -5.0
    force[180:220] = -0.3  # between exit (0.25) and entry (0.5): still in contact
    assert contact_episodes(t, force) == [Episode(100, 300)]
    force[180:220] = -0.1  # below exit: the episode splits
    assert contact_episodes(t, force) == [Episode(100, 180), Episode(220, 300)]


def test_short_touches_are_ignored():
    t = np.arange(500) * TS
    force = np.zeros(500)
    force[100:130] = -5.0  # 30 ms < 50 ms
    force[300:400] = -5.0
    assert contact_episodes(t, force) == [Episode(300, 400)]


def test_custom_thresholds():
    t = np.arange(300) * TS
    force = np.zeros(300)
    force[100:200] = -0.4
    assert contact_episodes(t, force) == []
    assert contact_episodes(t, force, enter=0.3, exit=0.1) == [Episode(100, 200)]


def test_empty_force():
    assert contact_episodes(np.array([]), np.array([])) == []


def test_force_input_not_changed():
    t, force, _ = _two_pushes()
    before = force.copy()
    contact_episodes(t, force)
    assert np.array_equal(force, before)


def _ramp_to(n=100, at=40, truth_value=1000.0):
    t = np.arange(n) * TS
    truth = np.full(n, truth_value)
    estimate = np.where(np.arange(n) < at, 0.5 * truth_value, truth_value)
    return t, estimate, truth


def test_settling_time_reaches_truth_at_known_index():
    t, estimate, truth = _ramp_to(at=40)
    assert settling_time(t, estimate, truth) == t[40]


def test_settling_time_band_edges():
    t = np.arange(10) * TS
    truth = np.full(10, 1000.0)
    estimate = np.full(10, 1000.0)
    estimate[:3] = 1051.0  # 5.1 % off: outside
    estimate[3] = 950.5  # 4.95 % off: inside
    assert settling_time(t, estimate, truth) == t[3]
    assert settling_time(t, estimate, truth, band=0.06) == t[0]


def test_settling_time_counts_the_last_departure():
    t, estimate, truth = _ramp_to(at=40)
    estimate[70] = 2000.0  # leaves the band later
    assert settling_time(t, estimate, truth) == t[71]


def test_settling_time_never():
    t, estimate, truth = _ramp_to(at=40)
    estimate[-1] = 0.0
    assert settling_time(t, estimate, truth) is None
    assert settling_time(t, np.full_like(truth, 500.0), truth) is None


def test_settling_time_already_there():
    t, _, truth = _ramp_to()
    assert settling_time(t, truth * 1.01, truth) == t[0]


def test_free_space_samples_are_not_judged():
    t, estimate, truth = _ramp_to(at=40)
    truth[:60] = 0.0  # free space until sample 60
    estimate[:60] = -123.0  # anything while not judged
    assert settling_time(t, estimate, truth) == t[60]
    estimate[80] = 0.0
    truth[80:90] = 0.0  # an excursion in free space: still not judged
    assert settling_time(t, estimate, truth) == t[60]
    estimate[95] = 0.0  # but in contact it is
    assert settling_time(t, estimate, truth) == t[96]


def test_bad_sample_followed_only_by_free_space():
    t, estimate, truth = _ramp_to(at=40)
    estimate[79] = 0.0
    truth[80:] = 0.0
    assert settling_time(t, estimate, truth) is None


def test_truth_never_positive():
    t = np.arange(10) * TS
    assert settling_time(t, np.ones(10), np.zeros(10)) is None


def test_nan_estimate_is_outside_the_band():
    t, estimate, truth = _ramp_to(at=40)
    estimate[50] = np.nan
    assert settling_time(t, estimate, truth) == t[51]


def test_summarize_estimate():
    t, force, episodes = _two_pushes()
    estimate = np.full(t.shape, 800.0)
    estimate[episodes[0].start + 50 :] = 1000.0
    estimate[episodes[1].start :] = 1200.0
    truth = np.where(force != 0, 1000.0, 0.0)
    s = summarize_estimate(t, estimate, episodes, truth)
    assert s.final == 1200.0
    in_contact = np.concatenate([estimate[e.start : e.stop] for e in episodes])
    assert s.median_in_contact == float(np.median(in_contact))
    assert s.episodes == (
        EpisodeMedian(t[episodes[0].start], t[episodes[0].stop - 1], 1000.0),
        EpisodeMedian(t[episodes[1].start], t[-1], 1200.0),
    )
    assert s.truth is not None and s.truth.judged
    assert s.truth.time_to_band_from_contact_s is None  # 1200 is 20 % off in the second push


def test_summarize_estimate_without_truth_or_episodes():
    t = np.arange(10) * TS
    s = summarize_estimate(t, np.full(10, np.inf), [], None)
    assert s == EstimateSummary(final=None, median_in_contact=None, episodes=(), truth=None)
