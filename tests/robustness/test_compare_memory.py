"""``compare`` holds one log at a time: its memory does not grow with the number of logs.

Each log is estimated, turned into its rows (and the small data the report's cross-log pictures
need), appended to the results store and dropped, so that what stays held per log is a few
kilobytes of rows, not its traces. tracemalloc sees numpy's arrays, which are what a held log
would keep; the peak of 40 logs must stay within 1.5 times the peak of 4 plus a small allowance
per log, which holding every log's traces (about 1 MB each here) breaks many times over.
"""

from __future__ import annotations

import tracemalloc
from pathlib import Path

from tests.cli_helpers import invoke, ok
from tests.press_logs import press_log

PER_LOG_ALLOWANCE = 64_000  # bytes: a log's rows, metrics and labels, far below its traces


def _logs(folder: Path, n: int) -> Path:
    folder.mkdir()
    for i in range(n):
        press_log(folder / f"press{i:03d}.csv", seed=i, duration=30.0)  # 25 000 samples each
    return folder


def _peak_of_compare(logs: Path, out: Path) -> int:
    tracemalloc.start()
    try:
        ok(invoke("compare", logs, "-e", "rls", "--no-plots", "-q", "-o", out))
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_compare_memory_does_not_grow_with_the_logs(tmp_path: Path) -> None:
    # the first run imports the libraries, whose allocations would count in the first peak
    ok(invoke("compare", _logs(tmp_path / "warm-up", 1), "-e", "rls", "--no-plots", "-q", "-o", tmp_path / "out-0"))
    few = _peak_of_compare(_logs(tmp_path / "few", 4), tmp_path / "out-few")
    many = _peak_of_compare(_logs(tmp_path / "many", 40), tmp_path / "out-many")
    assert many < 1.5 * few + 40 * PER_LOG_ALLOWANCE, (few, many)

