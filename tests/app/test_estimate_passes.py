"""What one estimate costs after reading: the full-length passes over a log that its numbers
need, each taken once (the numbers themselves are those of the golden outputs, to the bit)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stiffcli.app.estimate import estimate_log

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


@pytest.mark.parametrize(
    ("log", "estimators"),
    [("matched_ks1000.csv", ["coba"]), ("sponge_contact_ks500.mcap", ["coba", "rls"]), ("matched_ks1000.csv", ["rls"])],
)
def test_the_stamps_are_differenced_once(monkeypatch, log, estimators):
    """The time base's statistics (summary.json's stamps), its check at [model] ts and the log's
    own stamps (rls) share one np.diff of the stamps, not one each."""
    diff = np.diff
    seen: list[np.ndarray] = []

    def counting(a, *args, **kwargs):
        seen.append(np.array(a, copy=True))
        return diff(a, *args, **kwargs)

    monkeypatch.setattr(np, "diff", counting)
    result = estimate_log(SAMPLES / log, estimators=estimators)
    t = result.t
    of_stamps = [a for a in seen if a.shape == t.shape and np.array_equal(a, t)]
    assert len(of_stamps) == 1


def test_no_median_over_a_long_array_goes_through_np_median(monkeypatch):
    """np.median partitions at three places (and row by row on an axis); the time base, the contact
    rule and the summaries take theirs with io.medians, the same value from one partition."""
    median = np.median
    sizes: list[int] = []

    def counting(a, *args, **kwargs):
        sizes.append(int(np.size(a)))
        return median(a, *args, **kwargs)

    monkeypatch.setattr(np, "median", counting)
    result = estimate_log(SAMPLES / "matched_ks1000.csv", estimators=["coba", "coba-window"])
    assert result.t.shape[0] > 1600  # the stamps, the stretches and the contacts: all above 500 values
    assert [n for n in sizes if n >= 500] == []  # the last 0.5 s of contact (417 values) may


def _old_summary(t, estimate, episodes, truth):
    """summarize_estimate's numbers as np.median gave them: the reference bits."""
    from stiffcli.analysis.summary import time_to_band_from_contact

    inside = np.concatenate([estimate[e.start : e.stop] for e in episodes])
    judged = np.zeros(truth.shape[0], dtype=bool)
    for e in episodes:
        judged[e.start : e.stop] = True
    judged &= truth > 0
    rel = np.abs(estimate[judged] - truth[judged]) / truth[judged]
    return (
        float(np.median(inside)),
        [float(np.median(estimate[e.start : e.stop])) for e in episodes],
        time_to_band_from_contact(t, estimate, truth, episodes),
        float(np.median(rel)) * 100.0 if judged.any() else None,
    )


@pytest.mark.parametrize("seed", range(6))
def test_summaries_are_the_np_median_ones_to_the_bit(seed):
    from stiffcli.analysis.summary import Episode, summarize_estimate

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2000, 20000))
    t = np.arange(n) * 1.2e-3
    estimate = 1000.0 + 50.0 * rng.standard_normal(n)
    estimate[rng.integers(0, n, size=n // 9)] = np.round(estimate[: n // 9])  # ties
    if seed % 2:
        estimate[rng.integers(0, n, size=3)] = np.nan  # an episode without a finite median
    truth = np.where(rng.random(n) < 0.1, 0.0, 1000.0)
    cuts = np.sort(rng.choice(np.arange(1, n), size=2 * int(rng.integers(1, 40)), replace=False))
    episodes = [Episode(int(a), int(b)) for a, b in cuts.reshape(-1, 2)]
    inside, per_episode, within, error = _old_summary(t, estimate, episodes, truth)
    got = summarize_estimate(t, estimate, episodes, truth)

    def same(x, y):
        if x is None:
            return not np.isfinite(y)
        return np.float64(x).tobytes() == np.float64(y).tobytes()

    assert same(got.median_in_contact, inside)
    assert all(same(e.median, m) for e, m in zip(got.episodes, per_episode, strict=True))
    assert got.truth is not None and got.truth.time_to_band_from_contact_s == within
    from stiffcli.analysis.percent import pct

    assert got.truth.median_relative_error_in_contact_pct == (None if error is None else pct(error / 100.0))


@pytest.mark.parametrize("seed", range(4))
def test_the_free_space_level_is_the_np_median_one_to_the_bit(seed):
    from stiffcli.analysis.contact import STRETCH, free_space_force

    rng = np.random.default_rng(seed)
    n = int(rng.integers(5000, 300_000))  # up to 7000 stretches: several blocks of them
    t = np.arange(n) * 1.2e-3
    force = 0.05 * rng.standard_normal(n) + np.where(rng.random(n) < 0.5, 0.0, -4.0)
    force[rng.integers(0, n, size=n // 20)] = np.round(force[: n // 20], 1)  # ties and signed zeros
    tolerance = 0.125
    # the level as np.median took it (free_space_force's rule, row by row)
    width = max(8, int(round(STRETCH / 1.2e-3)))
    stretches = force[: n - n % width].reshape(-1, width)
    spread, level = stretches.std(axis=1), np.median(stretches, axis=1)
    floor = float(np.percentile(spread, 10))
    candidates = np.append(level[spread <= 2.0 * floor + 1e-12], np.median(force[t <= t[0] + STRETCH]))
    low = np.abs(candidates)
    expected = float(np.median(candidates[low <= low.min() + tolerance]))
    got = free_space_force(t, force, tolerance=tolerance, period=1.2e-3)
    assert np.float64(got).tobytes() == np.float64(expected).tobytes()


def test_estimating_a_log_does_not_load_numpy_ma():
    """np.median and np.percentile load numpy.ma on their first call of a process (15-40 ms, more
    than the medians themselves on a long log); estimate's numbers take theirs without them (COBA
    itself loads no library that does)."""
    import subprocess
    import sys

    code = (
        "import sys; from pathlib import Path; from stiffcli.app.estimate import estimate_log; "
        f"estimate_log(Path({str(SAMPLES / 'matched_ks1000.csv')!r}), estimators=['coba']); "
        "print('numpy.ma' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("log", ["matched_ks1000.csv", "sponge_contact_ks500.mcap"])
def test_inspect_and_the_message_clock_take_no_np_median_over_long_arrays(monkeypatch, log):
    """inspect's rate took the median of the periods twice (and the stamps' statistics a third
    time, from a second np.diff); a message log's timing took its with np.median (the lag of its
    signals, integer nanoseconds, keeps np.median's integer path)."""
    from stiffcli.app.inspect import inspect_log

    median = np.median
    diff = np.diff
    sizes: list[int] = []
    diffs: list[np.ndarray] = []

    def counting(a, *args, **kwargs):
        if np.asarray(a).dtype == np.float64:
            sizes.append(int(np.size(a)))
        return median(a, *args, **kwargs)

    def differencing(a, *args, **kwargs):
        diffs.append(np.array(a, copy=True))
        return diff(a, *args, **kwargs)

    monkeypatch.setattr(np, "median", counting)
    monkeypatch.setattr(np, "diff", differencing)
    inspect_log(SAMPLES / log)
    t = estimate_log(SAMPLES / log, estimators=["coba"]).t
    assert [n for n in sizes if n >= 500] == []
    if log.endswith(".csv"):  # once for inspect, once for estimate
        assert len([a for a in diffs if a.shape == t.shape and np.array_equal(a, t)]) == 2
