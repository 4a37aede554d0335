"""Estimator metrics on synthetic arrays whose every number is known by construction."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from stiffcli.analysis.metrics import METRIC_ANCHORS, estimator_metrics
from stiffcli.analysis.summary import Episode, contact_episodes

TS = 0.01
KEYS = {
    "time_to_band_from_contact_s",
    "episode_errors_pct",
    "steady_state_error_pct",
    "rmse",
    "median_relative_error_pct",
    "episode_medians",
    "episode_spread",
    "consistency_ratio",
    "consistency_vs_truth_ratio",
    "free_space_false_pct",
    "free_space_held_pct",
    "episodes",
    "samples",
}


def _log():
    """100 free, 100 in contact with K = 1000, 100 free, 100 in contact with K = 2000 (400 samples)."""
    n = 400
    t = np.arange(n) * TS
    truth = np.zeros(n)
    truth[100:200] = 1000.0
    truth[300:400] = 2000.0
    force = np.where(truth > 0, -5.0, 0.0)
    return t, force, truth, [Episode(100, 200), Episode(300, 400)]


def _metrics(estimate, truth="default", episodes=None, **kwargs):
    t, force, K, eps = _log()
    return estimator_metrics(
        t,
        estimate,
        force=force,
        truth=K if isinstance(truth, str) else truth,
        episodes=eps if episodes is None else episodes,
        **kwargs,
    )


def _json_clean(m) -> None:
    text = json.dumps(m, allow_nan=False)  # raises on NaN or infinity
    assert json.loads(text) == m
    for value in m.values():
        assert value is None or type(value) in (float, int, list)


def test_perfect_estimate():
    _, _, truth, _ = _log()
    m = _metrics(truth.copy())
    assert set(m) == KEYS
    assert m["time_to_band_from_contact_s"] == 0.0
    assert m["steady_state_error_pct"] == 0.0 and m["rmse"] == 0.0 and m["median_relative_error_pct"] == 0.0
    assert m["episode_medians"] == [1000.0, 2000.0] and m["episode_spread"] == [0.0, 0.0]
    assert m["consistency_ratio"] == 2.0  # two objects: the truth differs between the episodes
    assert m["consistency_vs_truth_ratio"] == 1.0 and m["episode_errors_pct"] == [0.0, 0.0]  # ... and agree with it
    assert m["free_space_false_pct"] == 0.0 and m["free_space_held_pct"] == 0.0
    assert m["episodes"] == 2 and m["samples"] == 400
    _json_clean(m)


def test_every_metric_has_its_anchor_in_the_docs():
    """The report links each metric to its definition: one anchor per key, each in baselines.md
    exactly once, beside the key's own name."""
    from pathlib import Path

    assert set(METRIC_ANCHORS) == KEYS
    doc = (Path(__file__).resolve().parents[2] / "docs" / "baselines.md").read_text()
    for key, anchor in METRIC_ANCHORS.items():
        assert doc.count(f'<a id="{anchor}"></a>') == 1, anchor
        assert f'<a id="{anchor}"></a>`{key}`' in doc, key


def test_time_to_band_from_the_first_contact():
    """Outside the band until sample 130, inside after: 30 samples after the onset at 100."""
    _, _, truth, _ = _log()
    est = truth.copy()
    est[100:130] = 500.0
    est[:100] = 1e6  # before the first episode nothing is judged
    m = _metrics(est)
    assert m["time_to_band_from_contact_s"] == pytest.approx(30 * TS)
    # the band edge: 4.9 % off is inside, 5.1 % is not
    est2 = truth * 1.049
    est2[350] = 2000.0 * 1.051
    assert _metrics(est2)["time_to_band_from_contact_s"] == pytest.approx(251 * TS)
    assert _metrics(est2, band=0.06)["time_to_band_from_contact_s"] == 0.0


def test_time_to_band_from_contact_skips_free_space_between_episodes():
    """A wild estimate in free space (truth 0) does not count; entering the band happens in the
    second episode if the first one ends outside it."""
    _, _, truth, _ = _log()
    est = truth.copy()
    est[200:300] = -7.0
    assert _metrics(est)["time_to_band_from_contact_s"] == 0.0
    est[190:200] = 0.0  # the first episode ends outside the band
    assert _metrics(est)["time_to_band_from_contact_s"] == pytest.approx(200 * TS)  # first judged sample after: 300


def test_time_to_band_is_none_if_never_settled_and_nan_is_outside():
    _, _, truth, _ = _log()
    est = truth.copy()
    est[-1] = 0.0
    assert _metrics(est)["time_to_band_from_contact_s"] is None
    est = truth.copy()
    est[150] = np.nan
    assert _metrics(est)["time_to_band_from_contact_s"] == pytest.approx(51 * TS)
    est = truth.copy()
    est[399] = np.inf
    assert _metrics(est)["time_to_band_from_contact_s"] is None


def test_steady_state_error_over_the_last_fifth_of_each_episode():
    """Episode 1: last 20 samples at 1100 (10 % off); episode 2: last 20 at 1800 (10 % off) and
    everything before is wrong, so only the tails count; averaged: 0.1."""
    _, _, truth, _ = _log()
    est = np.full(400, 123.0)
    est[180:200] = 1100.0
    est[380:400] = 1800.0
    m = _metrics(est)
    assert m["steady_state_error_pct"] == pytest.approx(10)
    est[380:400] = 2600.0  # 30 % off: mean of 10 % and 30 %
    assert _metrics(est)["steady_state_error_pct"] == pytest.approx(20)
    est[179] = 5000.0  # just before the tail: no effect
    assert _metrics(est)["steady_state_error_pct"] == pytest.approx(20)


def test_steady_state_error_uses_the_median_truth_of_a_varying_episode():
    _, _, truth, _ = _log()
    truth = truth.copy()
    truth[180:200] = np.linspace(900.0, 1100.0, 20)  # median 1000
    est = truth.copy()
    est[180:200] = 1050.0
    m = _metrics(est, truth=truth, episodes=[Episode(100, 200)])
    assert m["steady_state_error_pct"] == pytest.approx(5)


def test_steady_state_tail_of_short_episodes():
    """ceil(0.2 n) samples, at least one: a 3-sample episode is judged on its last sample."""
    _, _, truth, _ = _log()
    est = truth.copy()
    est[100:102] = 0.0
    est[102] = 1010.0
    m = _metrics(est, episodes=[Episode(100, 103)])
    assert m["steady_state_error_pct"] == pytest.approx(1)
    assert m["episode_medians"] == [0.0] and m["consistency_ratio"] is None


def test_rmse_and_median_relative_error_over_contact_samples():
    """Episode 1 all +100 N/m (10 %), episode 2 all -100 N/m (5 %): RMSE 100, median of
    100 x 10 % and 100 x 5 % is their middle, 7.5 %."""
    _, _, truth, _ = _log()
    est = truth.copy()
    est[100:200] += 100.0
    est[300:400] -= 100.0
    est[:100] = 9999.0  # free space: not in these errors
    m = _metrics(est)
    assert m["rmse"] == pytest.approx(100.0)
    assert m["median_relative_error_pct"] == pytest.approx(7.5)
    est[300:400] = 2000.0 - 300.0  # -300 (15 %): RMSE sqrt((100^2 + 300^2)/2)
    m = _metrics(est)
    assert m["rmse"] == pytest.approx(math.sqrt((100.0**2 + 300.0**2) / 2))
    assert m["median_relative_error_pct"] == pytest.approx(12.5)


def test_contact_samples_without_truth_are_not_judged():
    _, _, truth, eps = _log()
    truth = truth.copy()
    truth[100:150] = 0.0  # truth unknown / zero in half of the first episode
    est = np.where(truth > 0, truth, 5.0)
    m = _metrics(est, truth=truth)
    assert m["rmse"] == 0.0 and m["median_relative_error_pct"] == 0.0
    assert m["time_to_band_from_contact_s"] == pytest.approx(50 * TS)  # from the episode start at 100 to 150


def test_episode_medians_spread_and_consistency():
    """Episode 1: values 0..99 (median 49.5, IQR 49.5); episode 2: 1000 + 2 k (median 1099, IQR 99)."""
    _, _, truth, _ = _log()
    est = np.zeros(400)
    est[100:200] = np.arange(100.0)
    est[300:400] = 1000.0 + 2.0 * np.arange(100.0)
    m = _metrics(est)
    assert m["episode_medians"] == [pytest.approx(49.5), pytest.approx(1099.0)]
    assert m["episode_spread"] == [pytest.approx(49.5), pytest.approx(99.0)]
    assert m["consistency_ratio"] == pytest.approx(1099.0 / 49.5)


def test_consistency_ratio_undefined_for_non_positive_medians():
    est = np.zeros(400)
    est[300:400] = 500.0
    m = _metrics(est)
    assert m["episode_medians"] == [0.0, 500.0] and m["consistency_ratio"] is None
    est[100:200] = -200.0
    assert _metrics(est)["consistency_ratio"] is None


def test_free_space_false_and_held_estimates():
    """200 free-space samples: the first stretch (0..99) holds the starting value 3000 N/m; the
    second (200..299) holds the first contact's 1000 N/m for 50 samples, then gives values of its
    own: 20 above 50 N/m in magnitude (both signs), 5 exactly at it, 5 NaN, the rest 0."""
    _, _, truth, _ = _log()
    est = truth.copy()
    est[0:100] = 3000.0
    est[200:250] = 1000.0  # carried over from the end of the first episode
    est[250:260] = 60.0
    est[260:270] = -51.0
    est[270:275] = 50.0  # not above the threshold
    est[275:280] = np.nan  # no estimate is not a false one
    m = _metrics(est)
    assert m["free_space_false_pct"] == pytest.approx(100 * 20 / 200)
    assert m["free_space_held_pct"] == pytest.approx(100 * 150 / 200)
    low = _metrics(est, free_space_threshold=49.0)
    assert low["free_space_false_pct"] == pytest.approx(100 * 25 / 200)
    assert low["free_space_held_pct"] == pytest.approx(100 * 150 / 200)


def test_a_repeated_value_of_its_own_is_false_not_held():
    """An estimator on a grid (asba's bank) repeats its free-space value: only the value carried
    into the stretch is held, not one the estimator moved to there."""
    _, _, truth, _ = _log()
    est = truth.copy()
    est[0:10] = 3000.0  # the starting value
    est[10:100] = 100.0  # its own free-space estimate, the same at every sample
    m = _metrics(est)
    assert m["free_space_false_pct"] == pytest.approx(100 * 90 / 200)
    assert m["free_space_held_pct"] == pytest.approx(100 * 10 / 200)
    est[0] = np.nan  # no starting value: nothing is held
    assert _metrics(est)["free_space_held_pct"] == 0.0
    assert _metrics(est)["free_space_false_pct"] == pytest.approx(100 * 99 / 200)


def test_consistency_against_the_truth_of_a_heterogeneous_run():
    """A correct estimate on two objects (1000 and 2000 N/m): the episode medians differ twofold,
    the estimate agrees with the truth in both."""
    _, _, truth, _ = _log()
    est = truth * 1.02  # 2 % high in both
    m = _metrics(est)
    assert m["consistency_ratio"] == pytest.approx(2.0)
    assert m["consistency_vs_truth_ratio"] == pytest.approx(1.0)
    assert m["episode_errors_pct"] == [pytest.approx(2.0), pytest.approx(2.0)]
    est[380:400] = 2000.0 * 0.9  # the second settles 10 % low
    m = _metrics(est)
    assert m["episode_errors_pct"] == [pytest.approx(2.0), pytest.approx(-10.0)]
    assert m["consistency_vs_truth_ratio"] == pytest.approx(1.02 / 0.9)
    assert m["steady_state_error_pct"] == pytest.approx(6.0)


def test_consistency_against_a_truth_that_changes_inside_an_episode():
    """One object of 2000 N/m that softens to 200 N/m inside the second contact (its last 40
    samples); the estimate stays at 2000: its episode medians agree, the truth does not."""
    _, _, truth, _ = _log()
    truth = truth.copy()
    truth[100:200] = 2000.0
    truth[360:400] = 200.0
    est = np.where(truth > 0, 2000.0, 0.0)
    m = _metrics(est, truth=truth)
    assert m["consistency_ratio"] == 1.0
    assert m["episode_errors_pct"] == [0.0, pytest.approx(900.0)]
    assert m["consistency_vs_truth_ratio"] == pytest.approx(10.0)


def test_consistency_against_the_truth_undefined():
    _, _, truth, _ = _log()
    assert _metrics(truth.copy(), episodes=[Episode(100, 200)])["consistency_vs_truth_ratio"] is None
    assert _metrics(truth.copy(), truth=None)["consistency_vs_truth_ratio"] is None
    est = truth.copy()
    est[100:200] = -1000.0  # a negative factor
    m = _metrics(est)
    assert m["episode_errors_pct"] == [pytest.approx(-200.0), 0.0] and m["consistency_vs_truth_ratio"] is None
    zero = truth.copy()
    zero[100:200] = 0.0  # no truth in the first episode
    m = _metrics(truth.copy(), truth=zero)
    assert m["episode_errors_pct"] == [None, 0.0] and m["consistency_vs_truth_ratio"] is None


def test_no_truth():
    _, _, truth, _ = _log()
    m = _metrics(truth * 1.1, truth=None)
    assert set(m) == KEYS
    for key in ("time_to_band_from_contact_s", "steady_state_error_pct", "rmse", "median_relative_error_pct"):
        assert m[key] is None
    assert m["episode_medians"] == [pytest.approx(1100.0), pytest.approx(2200.0)]
    assert m["consistency_ratio"] == pytest.approx(2.0)
    _json_clean(m)


def test_no_episodes():
    _, _, truth, _ = _log()
    m = _metrics(np.full(400, 100.0), episodes=[])
    assert m["episodes"] == 0 and m["episode_medians"] == [] and m["episode_spread"] == []
    assert m["time_to_band_from_contact_s"] is None and m["steady_state_error_pct"] is None
    assert m["rmse"] is None and m["median_relative_error_pct"] is None and m["consistency_ratio"] is None
    assert m["free_space_held_pct"] == 100.0  # every sample is free space and holds the starting 100 N/m
    assert m["free_space_false_pct"] == 0.0
    assert m["episode_errors_pct"] == [] and m["consistency_vs_truth_ratio"] is None
    _json_clean(m)


def test_one_episode_covering_the_whole_log():
    n = 50
    t = np.arange(n) * TS
    truth = np.full(n, 800.0)
    est = np.full(n, 841.0)  # 5.125 % off
    m = estimator_metrics(t, est, force=np.full(n, -2.0), truth=truth, episodes=[Episode(0, n)])
    assert m["free_space_false_pct"] is None and m["free_space_held_pct"] is None  # no free space
    assert m["consistency_ratio"] is None  # one episode
    assert m["episode_medians"] == [841.0]
    assert m["time_to_band_from_contact_s"] is None  # never within 5 %
    assert m["steady_state_error_pct"] == pytest.approx(5.125)
    assert m["rmse"] == pytest.approx(41.0) and m["median_relative_error_pct"] == pytest.approx(5.125)
    wide = estimator_metrics(t, est, force=np.full(n, -2.0), truth=truth, episodes=[Episode(0, n)], band=0.06)
    assert wide["time_to_band_from_contact_s"] == 0.0
    _json_clean(m)


def test_nan_estimates_are_left_out_of_statistics_and_never_returned():
    _, _, truth, _ = _log()
    est = truth.copy()
    est[100:200] = np.nan  # the first episode has no estimate at all
    est[300:310] = np.nan
    est[310:400] += 20.0
    m = _metrics(est)
    assert m["episode_medians"] == [None, pytest.approx(2020.0)]
    assert m["episode_spread"] == [None, 0.0]
    assert m["consistency_ratio"] is None
    assert m["steady_state_error_pct"] == pytest.approx(1)  # only the second episode is defined
    assert m["rmse"] == pytest.approx(20.0) and m["median_relative_error_pct"] == pytest.approx(1)
    assert m["time_to_band_from_contact_s"] == pytest.approx(210 * TS)  # in the band from sample 310
    _json_clean(m)
    assert _metrics(np.full(400, np.nan))["steady_state_error_pct"] is None
    _json_clean(_metrics(np.full(400, np.nan)))


def test_inputs_are_not_modified():
    t, force, truth, eps = _log()
    est = truth + 1.0
    arrays = [t, est, force, truth]
    for a in arrays:
        a.flags.writeable = False
    before = [a.copy() for a in arrays]
    estimator_metrics(t, est, force=force, truth=truth, episodes=eps)
    for a, b in zip(arrays, before, strict=True):
        np.testing.assert_array_equal(a, b)


def test_works_with_detected_episodes():
    t, force, truth, eps = _log()
    assert contact_episodes(t, force) == eps
    m = estimator_metrics(t, truth, force=force, truth=truth, episodes=contact_episodes(t, force))
    assert m["episodes"] == 2 and m["rmse"] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"estimate": np.zeros(399)}, "shape"),
        ({"truth": np.zeros(10)}, "truth"),
        ({"force": np.zeros((400, 1))}, "force"),
        ({"episodes": [Episode(100, 500)]}, "episode"),
        ({"episodes": [Episode(100, 100)]}, "episode"),
        ({"episodes": [Episode(300, 400), Episode(100, 200)]}, "episode"),
        ({"band": 0.0}, "band"),
        ({"band": math.nan}, "band"),
        ({"free_space_threshold": -1.0}, "free_space_threshold"),
    ],
)
def test_bad_arguments(kwargs, match):
    t, force, truth, eps = _log()
    args = {"estimate": truth, "force": force, "truth": truth, "episodes": eps} | kwargs
    with pytest.raises(ValueError, match=match):
        estimator_metrics(t, args.pop("estimate"), **args)
