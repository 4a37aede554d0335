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
