"""``stiffcli compare``: every estimator and a baseline on every log, with their metrics.

Nothing is written here: ``stiffcli.report.compare_files`` writes the tables, pictures and report.
"""

from __future__ import annotations

import contextlib
import ctypes
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.analysis.metrics import estimator_metrics
from stiffcli.analysis.tracking import designed_response, tracking_metrics
from stiffcli.app.cluster import run_on_cluster
from stiffcli.app.estimate import AxisEstimate, EstimateResult, estimate_log, estimator_names
from stiffcli.config import ClusterOptions, CommandLine, Config, UserConfig, config_from_tables
from stiffcli.errors import ConfigError, StiffcliError, UnavailableSignalError
from stiffcli.estimators.anne import AnneParams
from stiffcli.io import find_logs

__all__ = ["Comparison", "LogComparison", "LogResult", "Prepare", "compare_logs", "log_entries"]


@dataclass
class LogComparison:
    """One log (one axis of it with ``--axis x,y,z``): every estimator's trace, or why it could
    not run, and its metrics."""

    path: Path
    label: str
    t: dict[str, np.ndarray] = field(default_factory=dict)
    estimates: dict[str, np.ndarray] = field(default_factory=dict)
    force: np.ndarray | None = None
    force_t: np.ndarray | None = None
    truth: np.ndarray | None = None
    reference: np.ndarray | None = None
    episodes: list[tuple[float, float]] = field(default_factory=list)
    metrics: dict[str, dict[str, Any]] = field(default_factory=dict)
    unavailable: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    config: dict[str, Any] = field(default_factory=dict)
    designed: np.ndarray | None = None
    tracking: dict[str, Any] | None = None
    nominal: np.ndarray | None = None  # the controller's K_sn per sample [N/m], on force_t
    axis: str = "z"
    summary: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __sizeof__(self) -> int:
        """Bytes held, the per-sample arrays included (each once): what ``sys.getsizeof`` and so
        Dask's memory accounting and the cluster client's batches of results count for it."""
        traces = (*self.t.values(), *self.estimates.values(), self.force, self.force_t, self.truth, self.reference)
        arrays = {id(a): a for a in (*traces, self.designed, self.nominal) if a is not None}
        return object.__sizeof__(self) + sum(a.nbytes for a in arrays.values())

    def without_traces(self) -> LogComparison:
        """This entry without its per-sample arrays: what stays held once a log is written."""
        return replace(
            self, t={}, estimates={}, force=None, force_t=None, truth=None, reference=None, designed=None, nominal=None
        )


@dataclass
class Comparison:
    """Every log compared, in the order given; the estimators (baseline last) and the logs left out.
    ``labels`` names every log found (path -> label, in the order given); ``resumed`` (the same)
    those not estimated again because the caller's ``done`` said their results are kept
    (``compare --resume``)."""

    logs: list[LogComparison]
    estimators: list[str]
    baseline: str | None
    skipped: dict[str, str] = field(default_factory=dict)
    resumed: dict[str, str] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)


_RESERVED = {"estimated_vs_true", "consistency", "report", "metrics", "summary", "tracking"}


def _labels(paths: Sequence[Path]) -> list[str]:
    """Short unique names for the logs: the stem; with the format where stems repeat; with the
    folder where that still repeats; never the name of a summary file."""

    def fmt(p: Path) -> str:
        return p.suffix.lstrip(".").lower() if p.suffix else "rosbag2"

    stems = [p.stem if p.suffix else p.name for p in paths]
    labels = [f"{s}-log" if s in _RESERVED else s for s in stems]
    labels = [f"{lab}-{fmt(p)}" if labels.count(lab) > 1 else lab for lab, p in zip(labels, paths, strict=True)]
    labels = [
        f"{p.resolve().parent.name}-{lab}" if labels.count(lab) > 1 else lab
        for lab, p in zip(labels, paths, strict=True)
    ]
    seen: dict[str, int] = {}
    out = []
    for lab in labels:
        seen[lab] = seen.get(lab, 0) + 1
        out.append(lab if labels.count(lab) == 1 else f"{lab}-{seen[lab]}")
    return out


Prepare = Callable[[list[LogComparison]], Any]
"""What is made of a log's entries where they were compared (a ``--jobs`` or a cluster's worker),
to be sent back with them: ``compare_logs(prepare=)``. It must pickle."""


@dataclass
class LogResult:
    """What the comparison of one log sends back: its entries (one per axis) and what ``prepare``
    made of them (None without one)."""

    entries: list[LogComparison]
    prepared: Any = None

    def __sizeof__(self) -> int:
        """Bytes held, the entries' traces included: what Dask and the cluster client count."""
        return object.__sizeof__(self) + sum(sys.getsizeof(e) for e in self.entries) + sys.getsizeof(self.prepared)


@dataclass(frozen=True)
class _Task:
    path: Path
    label: str
    names: tuple[str, ...]
    user: UserConfig
    cli: CommandLine
    prepare: Prepare | None = None
    traces: bool = True  # the entries come back with their traces


def _estimate_each(task: _Task) -> tuple[list[EstimateResult], dict[str, str]]:
    """One reading of the log for every estimator, unless one of them lacks a signal: then each on
    its own, and those that cannot run on this log are reported."""
    try:
        return [estimate_log(task.path, estimators=task.names, user=task.user, cli=task.cli)], {}
    except UnavailableSignalError:
        pass
    results, unavailable = [], {}
    for name in task.names:
        try:
            results.append(estimate_log(task.path, estimators=(name,), user=task.user, cli=task.cli))
        except UnavailableSignalError as err:  # the log is fine, this estimator cannot run on it
            unavailable[name] = str(err)
    return results, unavailable


def _compare_one(task: _Task) -> LogResult:
    """One log's comparison; with several axes one entry per axis, labelled ``<log>-<axis>``; and
    what ``task.prepare`` makes of it, here, before its traces are dropped (unless ``task.traces``)."""
    results, unavailable = _estimate_each(task)
    axes = None if results else [a.strip() for a in str(task.cli.axis or "z").split(",")]
    entries = log_entries(task.path, task.label, results, unavailable, axes=axes)
    prepared = task.prepare(entries) if task.prepare is not None else None
    return LogResult(entries if task.traces else [e.without_traces() for e in entries], prepared)


def log_entries(
    path: Path,
    label: str,
    results: Sequence[EstimateResult],
    unavailable: dict[str, str] | None = None,
    *,
    axes: Sequence[str] | None = None,
) -> list[LogComparison]:
    """The comparison entries of one log from its estimates (each estimator's metrics against
    the log's truth): one per axis, labelled ``<label>-<axis>`` with several; ``unavailable``
    names the estimators that could not run on it, ``axes`` the axes when none could."""
    axes = [a.axis for a in results[0].axes] if results else list(axes or ["z"])
    several = len(axes) > 1
    outs = {ax: LogComparison(path=path, label=f"{label}-{ax}" if several else label, axis=ax) for ax in axes}
    for out in outs.values():
        out.unavailable.update(unavailable or {})
    for result in results:
        for on_axis in result.axes:
            _take_axis(outs[on_axis.axis], on_axis)
    return list(outs.values())


def _take_axis(out: LogComparison, on_axis: AxisEstimate) -> None:
    """Add one estimate of an axis to its comparison entry (the log's signals from the first)."""
    log = on_axis.log
    truth = on_axis.truth
    if out.force is None:
        out.force_t, out.force = log.t, log.signals["force"]
        out.reference = log.signals.get("reference")
        out.nominal = log.signals.get("nominal_stiffness")
        out.truth = truth
        out.episodes = [(float(log.t[e.start]), float(log.t[e.stop - 1])) for e in on_axis.episodes]
        out.notes = list(log.notes)
        out.config = on_axis.config.tables()
        out.designed, out.tracking = _tracking(log.signals, log.meta, on_axis.config)
    for trace in on_axis.traces:
        out.t[trace.name] = log.t
        out.estimates[trace.name] = trace.estimate
        out.metrics[trace.name] = estimator_metrics(
            log.t, trace.estimate, force=log.signals["force"], truth=truth, episodes=on_axis.episodes
        )
        summary = on_axis.summaries[trace.name]
        out.summary[trace.name] = {"final": summary.final, "median_in_contact": summary.median_in_contact}


def _tracking(signals: dict[str, np.ndarray], meta: dict[str, Any], config: Config) -> tuple[Any, Any]:
    """Force tracking against the designed response, for logs with the input force."""
    if "reference" not in signals or not np.isfinite(signals["reference"]).all():
        return None, None
    designed = designed_response(signals["reference"], config.model)
    metrics = tracking_metrics(signals, config.model, designed=designed)
    ksn = signals.get("nominal_stiffness")
    adapt = meta.get("simulate", {}).get("adapt") if isinstance(meta.get("simulate"), dict) else None
    table = {
        "adapted_by": str(adapt) if metrics.adapted and adapt else ("yes" if metrics.adapted else "no"),
        "n_retunes": metrics.n_retunes,
        "K_sn_start": float(ksn[0]) if ksn is not None and ksn.shape[0] else config.model.nominal_stiffness,
        "K_sn_end": float(ksn[-1]) if ksn is not None and ksn.shape[0] else config.model.nominal_stiffness,
        "rms_error_N": metrics.rms_error,
        "max_error_N": metrics.max_error,
    }
    return designed, table


def compare_logs(
    paths: Sequence[Path],
    *,
    estimators: Sequence[str],
    baseline: str | None,
    user: UserConfig | None = None,
    cli: CommandLine | None = None,
    jobs: int = 1,
    skip_bad: bool = False,
    progress: Callable[[str], None] | None = None,
    on_log: Callable[[LogResult], None] | None = None,
    keep_traces: bool = True,
    done: Callable[[Path, str], bool] | None = None,
    cluster: ClusterOptions | None = None,
    prepare: Prepare | None = None,
    send_traces: bool = True,
) -> Comparison:
    """Run every estimator (and the baseline) on every log, in ``jobs`` processes or on the Dask cluster
    of ``cluster.scheduler`` (``stiffcli.app.cluster``) with the same results. An estimator lacking a
    signal on a log is unavailable there; a log that cannot be read stops the run, or with ``skip_bad``
    (implied on a cluster) is left out and reported.

    The logs stream: ``on_log`` gets each log's ``LogResult`` once complete, in order (not a log left
    out; ``progress`` gets every label), kept without traces unless ``keep_traces``; a log ``done``
    says is done is not estimated (``resumed``). ``prepare`` runs where a log is compared, on its
    entries with traces; they come back with what it returns, and with traces if ``send_traces``.

    Raises:
        StiffcliError: for a log that cannot be read (without ``skip_bad``), or unknown estimators.
        ClusterError: the cluster cannot be reached, or it went away.
    """
    skip_bad = _on_cluster(jobs, cluster) or skip_bad  # on a cluster one log of a fleet does not stop the others
    user, cli = user or UserConfig(), cli or CommandLine()
    names = _checked_names([*estimators, *([baseline] if baseline else [])], user, cli)
    every, resumed = _tasks(paths, names, user, cli, done, prepare=prepare, traces=send_traces)
    tasks = [t for t in every if str(t.path) not in resumed]
    results: list[LogComparison] = []
    skipped: dict[str, str] = {}

    def take(task: _Task, run: Callable[[], LogResult]) -> None:
        try:
            done = run()
        except StiffcliError as err:
            if not skip_bad:
                if len(every) == 1:
                    raise
                raise _not_skipped(err, task.path) from err
            skipped[str(task.path)] = str(err)
        else:
            if on_log and done.entries:
                on_log(done)
            results.extend(done.entries if keep_traces else [e.without_traces() for e in done.entries])
        if progress:
            progress(task.label)

    _run_tasks(tasks, jobs, cluster, take)
    if not results and not resumed:
        raise StiffcliError("no log could be compared: " + "; ".join(skipped.values()))
    labels = {str(t.path): t.label for t in every}
    return Comparison(results, list(names), baseline, skipped=skipped, resumed=resumed, labels=labels)


def _not_skipped(err: StiffcliError, path: Path) -> StiffcliError:
    """The error of a log that stops a comparison of several: it names the log, and --skip-bad."""
    named = str(err) if str(path) in str(err) else f"{path}: {err}"
    return type(err)(f"{named}; pass --skip-bad to compare the other logs without it")


def _tasks(
    paths: Sequence[Path],
    names: tuple[str, ...],
    user: UserConfig,
    cli: CommandLine,
    done: Callable[[Path, str], bool] | None,
    **options: Any,
) -> tuple[list[_Task], dict[str, str]]:
    """Every log's task (with ``options``: ``_Task``'s prepare and traces), in order, and the labels
    of those ``done`` says are done already."""
    logs = find_logs(paths)
    every = [_Task(p, label, names, user, cli, **options) for p, label in zip(logs, _labels(logs), strict=True)]
    return every, {str(t.path): t.label for t in every if done is not None and done(t.path, t.label)}


def _checked_names(names: Sequence[str], user: UserConfig, cli: CommandLine) -> tuple[str, ...]:
    """The estimators to run, each known and buildable from the config."""
    checked = estimator_names(names)
    _check_estimators(checked, user, cli)
    return checked


def _run_tasks(
    tasks: Sequence[_Task],
    jobs: int,
    cluster: ClusterOptions | None,
    take: Callable[[_Task, Callable[[], LogResult]], None],
) -> None:
    """Compare every log, in this process, in ``jobs`` workers or on the cluster, taking each result
    in order."""
    if cluster is not None and cluster.scheduler is not None:
        run_on_cluster(tasks, cluster, take, work=_compare_one)
    elif jobs == 1 or len(tasks) <= 1:
        for task in tasks:
            take(task, lambda task=task: _compare_one(task))  # type: ignore[misc]
    else:
        _in_workers(tasks, jobs, take)


_AHEAD = 2  # logs submitted per worker ahead of the one being taken


def _on_cluster(jobs: int, cluster: ClusterOptions | None) -> bool:
    """Whether the logs run on a Dask cluster; ``jobs`` must be positive, and 1 there."""
    if jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    on_cluster = cluster is not None and cluster.scheduler is not None
    if on_cluster and jobs > 1:
        raise ConfigError(
            f"--jobs {jobs} runs the logs in processes on this machine and --scheduler on a Dask cluster: give one"
        )
    return on_cluster


def _in_workers(tasks: Sequence[_Task], jobs: int, take: Callable[[_Task, Callable[[], LogResult]], None]) -> None:
    """Compare the logs in ``jobs`` worker processes, taking each result in the order of ``tasks``.
    At most ``_AHEAD`` logs per worker are submitted ahead of the one taken: the results of a
    log done early wait for it in memory, so a slow log must not make every later one wait.
    On an error or a stop signal (``Interrupted``) the workers are ended at once, not waited for."""
    # fresh worker processes, not forks: a fork of a process whose polars thread pool has started
    # hangs at its first use of polars (reading a CSV log)
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(tasks)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(os.getpid(),),
    )
    try:
        pending: deque[Future[LogResult]] = deque()
        ahead = iter(tasks)
        for task in itertools.islice(ahead, _AHEAD * jobs):
            pending.append(pool.submit(_compare_one, task))
        for task in tasks:
            future = pending.popleft()
            try:
                take(task, lambda future=future: _result(future, pool))  # type: ignore[misc]
                for later in itertools.islice(ahead, 1):
                    pending.append(pool.submit(_compare_one, later))
            except BrokenProcessPool as err:  # the pool is of no more use: every log left would fail
                raise StiffcliError(
                    "a --jobs worker process ended abruptly (killed, or out of memory) "
                    f"before {task.path} was compared: "
                    "compare again, with fewer --jobs if memory is short"
                ) from err
    except BaseException:
        _stop_workers(pool)
        raise
    pool.shutdown()


def _result(future: Future[LogResult], pool: ProcessPoolExecutor) -> LogResult:
    """The future's result; BrokenProcessPool as soon as a worker has died. The executor alone
    would wait for ever when a worker is killed while it writes a large result into the pipe: the
    reader then waits for the rest of a message that never comes."""
    while True:
        try:
            return future.result(timeout=0.5)
        except TimeoutError:
            workers = (getattr(pool, "_processes", None) or {}).values()  # the executor has no public list
            if any(w.exitcode is not None for w in workers):
                raise BrokenProcessPool("a worker process ended while the logs were compared") from None


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _start_worker(parent: int) -> None:
    """In each worker of ``compare --jobs``: die with the parent, even if it is killed outright
    (Linux: the kernel sends SIGKILL; elsewhere a thread watches the parent), leave SIGINT to the
    parent (a terminal sends it to the whole group), and let SIGTERM and SIGHUP end the worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    if sys.platform == "linux":
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    else:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # the parent died before the line above took effect
        os._exit(1)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started, end the workers (SIGTERM, then SIGKILL those that linger), reap
    them, and close this process's end of the pipe they send results through.

    The executor's thread that reads results may be in the middle of a message whose worker was
    just ended; it would wait for the rest for ever (this process holds the pipe's writing end
    too), and Python's exit waits for that thread: the stopped command would never end. With the
    writing end closed, the read ends at once."""
    processes = list(getattr(pool, "_processes", {}).values())  # the executor has no public list
    results = getattr(pool, "_result_queue", None)  # nor a public pipe; shutdown forgets it
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(OSError, ValueError):
            process.terminate()
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AssertionError):
            process.join(5)
            if process.is_alive():
                process.kill()
                process.join(5)
    with contextlib.suppress(AttributeError, OSError):
        results._writer.close()  # type: ignore[union-attr]


def _check_estimators(names: Sequence[str], user: UserConfig, cli: CommandLine) -> None:
    """Build every estimator once from the config alone, so a bad parameter or a missing ANNE model
    stops the comparison before any log is read (instead of failing on every log)."""
    config = config_from_tables(user.tables)
    if cli.anne_model is not None:
        table = AnneParams.TABLE
        config = config.with_params(table, replace(config.of(table), model=str(cli.anne_model)))
    for name in names:
        config.estimator(name)
