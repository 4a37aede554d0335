"""The true stiffness a log's tables record ([simulate] stiffness_schedule) scores its estimates
when the log has no stiffness signal, and never overrides one it has."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.app.estimate import estimate_log
from stiffcli.config import dump_toml
from stiffcli.io import write_csv_log


def _log(tmp_path, *, with_column: bool, schedule):
    t = np.arange(0, 2.0, 0.0012)
    x = -0.004 * (1 - np.cos(2 * np.pi * 0.5 * t))
    signals = {"force": 800.0 * x, "position": x}
    if with_column:
        signals["stiffness"] = np.full_like(t, 800.0)
    path = tmp_path / "run.csv"
    write_csv_log(path, t, signals)
    path.with_suffix(".toml").write_text(dump_toml({"simulate": {"stiffness_schedule": schedule}}))
    return path


def test_the_schedule_gives_the_truth_per_sample(tmp_path):
    path = _log(tmp_path, with_column=False, schedule=[[0.0, 800.0], [1.0, 400.0]])
    (on_axis,) = estimate_log(path, estimators=("rls-joint",)).axes
    truth = on_axis.truth
    assert truth is not None
    assert np.all(truth[on_axis.log.t < 1.0] == 800.0) and np.all(truth[on_axis.log.t >= 1.0] == 400.0)
    assert on_axis.log.sources["stiffness"] == "[simulate] stiffness_schedule"


def test_a_stiffness_column_wins_over_the_schedule(tmp_path):
    path = _log(tmp_path, with_column=True, schedule=[[0.0, 5.0]])
    (on_axis,) = estimate_log(path, estimators=("rls-joint",)).axes
    assert np.all(on_axis.truth == 800.0)


@pytest.mark.parametrize("schedule", ["800", [[0.0]], [[1.0, 5.0], [0.0, 6.0]], [[0.0, -1.0]], [[0.0, True]]])
def test_a_malformed_schedule_is_no_truth(tmp_path, schedule):
    path = _log(tmp_path, with_column=False, schedule=schedule)
    (on_axis,) = estimate_log(path, estimators=("rls-joint",)).axes
    assert on_axis.truth is None


@pytest.mark.parametrize("entries", [1, 3, 16, 17, 40])
def test_the_truth_is_the_last_entry_not_after_each_stamp(entries):
    """Per sample, K of the last schedule entry whose time is not after the stamp (NaN before the
    first); on stamps in any order, on an entry's own time, on NaN stamps (which sort last), for
    short schedules (filled entry by entry) and long ones (a binary search per sample) alike."""
    from stiffcli.app.truth import _piecewise

    rng = np.random.default_rng(entries)
    times = np.sort(rng.uniform(0.0, 10.0, entries))
    times[-1] = times[0] if entries > 1 else times[-1]  # a repeated time: the later entry wins
    times = np.sort(times)
    schedule = [(float(a), float(k)) for a, k in zip(times, rng.uniform(100, 5000, entries), strict=True)]
    t = np.concatenate([rng.uniform(-1.0, 11.0, 5000), times, [np.nan, -np.inf, np.inf]])
    got = _piecewise(t, schedule)
    idx = np.searchsorted(times, t, side="right") - 1  # the definition, a sample at a time
    want = np.where(idx >= 0, np.array([k for _, k in schedule])[np.clip(idx, 0, None)], np.nan)
    assert np.array_equal(got, want, equal_nan=True)
