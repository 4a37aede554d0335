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
