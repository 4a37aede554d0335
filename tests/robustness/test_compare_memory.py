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


class _InlinePool:
    """A stand-in for the worker pool that runs each log when it is submitted and records how many
    logs were submitted but not yet taken: the results a real pool would hold meanwhile."""

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        self.submitted = 0
        self.taken = 0
        self.most_ahead = 0
        _InlinePool.last = self

    def submit(self, fn, task):  # type: ignore[no-untyped-def]
        from concurrent.futures import Future

        self.submitted += 1
        self.most_ahead = max(self.most_ahead, self.submitted - self.taken)
        future: Future = Future()
        future.set_result(fn(task))
        return future

    def shutdown(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        pass


def test_compare_jobs_holds_a_few_results_ahead_not_every_log(tmp_path: Path, monkeypatch) -> None:
    """With --jobs, a log that takes long must not make every later log's whole result wait in
    memory: only a few logs per worker are submitted ahead of the one being taken."""
    from stiffcli.app import compare as compare_app

    monkeypatch.setattr(compare_app, "ProcessPoolExecutor", _InlinePool)
    taken = []

    def on_log(result):  # type: ignore[no-untyped-def]
        _InlinePool.last.taken += 1
        taken.append(result.entries[0].label)

    logs = tmp_path / "logs"
    logs.mkdir()
    for i in range(12):
        press_log(logs / f"press{i:02d}.csv", seed=i, duration=2.0)
    compare_app.compare_logs([logs], estimators=["rls"], baseline=None, jobs=2, on_log=on_log, keep_traces=False)
    assert taken == [f"press{i:02d}" for i in range(12)]  # in the order given
    assert _InlinePool.last.most_ahead <= 2 * 2, _InlinePool.last.most_ahead


def test_without_pictures_a_log_comes_back_as_its_rows_and_the_writer_reads_no_log(tmp_path: Path, monkeypatch) -> None:
    """At fleet scale the one process that writes the store is the bottleneck: a worker makes a
    log's part of the store (its hashes read the log's bytes, its rows need the traces) and sends
    back the part and the entries without traces, so the writer neither hashes a log nor gets
    megabytes per log. The part is the one the writer would have made from the traces."""
    import functools
    import pickle

    from stiffcli.app import compare as compare_app
    from stiffcli.config import CommandLine, UserConfig
    from stiffcli.report import store

    logs = _logs(tmp_path / "logs", 3)
    user, cli = UserConfig(), CommandLine()
    run = store.RunInfo(("rls",), None)
    hashed: list[Path] = []
    real_hash = store.content_hash
    monkeypatch.setattr(store, "content_hash", lambda path: hashed.append(path) or real_hash(path))
    sent: list[int] = []
    parts: dict[str, store.LogPart] = {}

    def on_log(result: compare_app.LogResult) -> None:
        sent.append(len(pickle.dumps(result)))
        parts[result.entries[0].label] = result.prepared

    prepare = functools.partial(store.log_part, run=run, user=user, cli=cli)
    compare_app.compare_logs(
        [logs], estimators=["rls"], baseline=None, jobs=2, on_log=on_log, prepare=prepare, send_traces=False
    )
    assert hashed == []  # the spawned workers hashed the logs, this process did not
    whole = compare_app.compare_logs([logs], estimators=["rls"], baseline=None)  # with traces, here
    traces = min(len(pickle.dumps(lc)) for lc in whole.logs)
    assert traces > 500_000 and max(sent) < traces / 20, (sent, traces)
    for lc in whole.logs:
        content, config = store.log_keys(lc.path, estimators=run.estimators, baseline=None, user=user, cli=cli)
        part = parts[lc.label]
        assert (part.content, part.config) == (content, config)
        assert part.rows.equals(store.log_rows([lc], content=content, config=config, run=run))


def test_a_log_s_picture_drawn_on_its_worker_is_the_one_drawn_here(tmp_path: Path) -> None:
    """With pictures the traces stay on the worker too: it draws the per-log picture and sends its
    bytes, the same bytes as the picture drawn from the traces in this process."""
    import functools
    import pickle

    from stiffcli.app import compare as compare_app
    from stiffcli.config import CommandLine, PlotOptions, UserConfig
    from stiffcli.report import store
    from stiffcli.report.compare_figures import plot_log

    logs = _logs(tmp_path / "logs", 2)
    pictures = PlotOptions(formats=("png", "svg"), dpi=60)
    run = store.RunInfo(("rls",), None)
    prepare = functools.partial(store.log_part, run=run, user=UserConfig(), cli=CommandLine(), pictures=pictures)
    results: list[compare_app.LogResult] = []
    compare_app.compare_logs(
        [logs], estimators=["rls"], baseline=None, jobs=2, on_log=results.append, prepare=prepare, send_traces=False
    )
    assert all(lc.estimates == {} and lc.force is None for r in results for lc in r.entries)
    whole = compare_app.compare_logs([logs], estimators=["rls"], baseline=None)
    for result, lc in zip(results, whole.logs, strict=True):
        plot_log(tmp_path / f"{lc.label}.png", lc, formats=pictures.formats, dpi=pictures.dpi)
        drawn = result.prepared.pictures[lc.label]
        assert set(drawn) == {"png", "svg"} and drawn["png"].startswith(b"\x89PNG")
        for fmt in pictures.formats:
            assert drawn[fmt] == (tmp_path / f"{lc.label}.{fmt}").read_bytes(), fmt
        assert len(pickle.dumps(result)) < len(pickle.dumps(lc))  # the picture, not the traces
