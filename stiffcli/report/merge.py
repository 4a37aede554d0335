"""``stiffcli report``: compare's report built again from saved results stores, several runs merged
into one, without estimating anything (docs/store.md, "Reports from saved results").

An input is a ``compare`` output folder (its ``results/`` store, the logs its summary.json lists, in
that order), or a store folder itself (``compare --store``, ``estimate --store``: every part, the
newest of each log). Runs are merged as one comparison: the aggregates of logs from separate runs
are those of one ``compare`` over all of them. A log that two runs estimated under the same
configuration (the same part) counts once; a log that two runs estimated under different
configurations makes the runs settings to compare: every estimator is then named with its run's
label (``coba [run-a]``), and each run's entry of such a log is a log of its own
(``<log>-<run>``).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import Any

from stiffcli.app.compare import Comparison, LogComparison
from stiffcli.config import PlotOptions
from stiffcli.errors import OutputError
from stiffcli.io.atomic import check_output_dir
from stiffcli.report.compare_files import COMPARE_FILES, write_stored_report
from stiffcli.report.store import RESULTS_DIR, ResultsStore, StoredLog, stored_logs

__all__ = ["SavedEntry", "SavedRun", "merge_runs", "saved_run", "write_merged_report"]

_PARTS = "part-*.parquet"
_SUMMARY = "summary.json"


@dataclass
class SavedEntry:
    """One entry (log and axis) of a saved run: its stored rows, the estimators and baseline of the
    run that wrote it, and the label its per-log pictures have in the store."""

    stored: StoredLog
    estimators: tuple[str, ...]
    baseline: str | None
    picture_label: str
    run_time: datetime | None = None


@dataclass
class SavedRun:
    """One input of ``stiffcli report``: its label, its store and its entries in report order."""

    label: str
    path: Path
    store: ResultsStore
    entries: list[SavedEntry]
    skipped: dict[str, str]


def find_store(path: Path) -> tuple[ResultsStore, Path | None]:
    """The results store of an input folder, and the summary.json of its compare run (None for a
    store folder given itself, or a compare run stopped before its report).

    Raises:
        OutputError: the folder is missing, or holds no results store (a plain ``estimate`` output).
    """
    if not path.is_dir():
        what = "a file" if path.exists() else "not there"
        raise OutputError(f"{path} is {what}: give output folders of compare or results stores")
    if (path / RESULTS_DIR).is_dir():
        summary = path / _SUMMARY
        return ResultsStore(path / RESULTS_DIR), summary if summary.is_file() else None
    if any(path.glob(_PARTS)):
        return ResultsStore(path), None
    if (path / "estimates.csv").is_file() or any(path.glob("*/estimates.csv")):
        raise OutputError(
            f"{path} is an output of estimate, which keeps no results store; run estimate with --store PATH "
            "(or compare) and give PATH"
        )
    if (path / _SUMMARY).is_file():
        raise OutputError(
            f"{path} has no results store ({RESULTS_DIR}/): its compare wrote into the one given with --store; "
            "give that store folder"
        )
    raise OutputError(
        f"{path} is neither an output folder of compare nor a results store (no {RESULTS_DIR}/, no {_PARTS})"
    )


def _read_parts(store: ResultsStore) -> list[SavedEntry]:
    """Every entry of every part of ``store``, part by part (in the order of their names).

    Raises OutputError for a part that cannot be read."""
    out = []
    for part in sorted(store.path.glob(_PARTS)):
        content, _, config = part.name.removeprefix("part-").removesuffix(".parquet").partition("-")
        table = store.read([(content, config)])
        if not table.num_rows:
            continue
        first = table.slice(0, 1).to_pylist()[0]
        estimators, baseline = tuple(first["estimators"] or ()), first["baseline"]
        for s in stored_logs(table):
            out.append(SavedEntry(s, estimators, baseline, s.entry.label, first["run_time"]))
    return out


def _newest(entries: list[SavedEntry]) -> list[SavedEntry]:
    """Of a store's entries, those of the newest part of each log (by content), oldest run first."""
    newest: dict[str, SavedEntry] = {}
    for e in entries:
        kept = newest.get(e.stored.content)
        if kept is None or _when(e) > _when(kept):
            newest[e.stored.content] = e
    chosen = {(e.stored.content, e.stored.config) for e in newest.values()}
    keep = [e for e in entries if (e.stored.content, e.stored.config) in chosen]
    return sorted(keep, key=lambda e: (_when(e), e.stored.entry.label))


def _when(e: SavedEntry) -> float:
    return e.run_time.timestamp() if e.run_time is not None else 0.0


def _fingerprint(metrics: Any, unavailable: Any, config: Any) -> str:
    return json.dumps([metrics, unavailable, config], sort_keys=True)


def _listed(
    summary_file: Path, store: ResultsStore, entries: list[SavedEntry]
) -> tuple[list[SavedEntry], dict[str, str]]:
    """The entries of the logs that a compare run's summary.json lists, in its order and under its
    labels, and the logs it left out. A part of the store is the one of a listed log when its
    results are those the summary lists (stale parts of earlier runs into the folder are not).

    Raises:
        OutputError: summary.json cannot be read, or a log it lists has no results in the store.
    """
    try:
        summary = json.loads(summary_file.read_text())
        logs = [
            (str(g["log"]), str(g["path"]), _fingerprint(g["metrics"], g["unavailable"], g["config"]))
            for g in summary["logs"]
        ]
        estimators, baseline = tuple(str(n) for n in summary["estimators"]), summary["baseline"]
        skipped = {str(k): str(v) for k, v in (summary.get("skipped") or {}).items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise OutputError(f"cannot read {summary_file} as compare's summary: {err}") from err
    pool: dict[str, list[SavedEntry]] = {}
    for e in entries:
        lc = e.stored.entry
        pool.setdefault(_fingerprint(lc.metrics, lc.unavailable, lc.config), []).append(e)
    out = []
    for label, path, key in logs:
        found = pool.get(key)
        if not found:
            raise OutputError(
                f"the results store {store.path} has no results for log {label} of {summary_file}: it changed "
                "after that report was written; run that compare again with --resume"
            )
        e = next((e for e in found if (str(e.stored.entry.path), e.stored.entry.label) == (path, label)), found[0])
        stored = _copy(e.stored)
        _relabel(stored, label, Path(path))
        out.append(SavedEntry(stored, estimators, baseline, label, e.run_time))
    return out, skipped


def saved_run(path: Path, label: str) -> SavedRun:
    """The saved results of one input folder (see the module docstring).

    Raises:
        OutputError: as ``find_store`` and ``_listed`` do, or for a part that cannot be read.
    """
    store, summary = find_store(path)
    entries = _read_parts(store)
    if summary is None:
        return SavedRun(label, path, store, _newest(entries), {})
    listed, skipped = _listed(summary, store, entries)
    return SavedRun(label, path, store, listed, skipped)


def _copy(stored: StoredLog) -> StoredLog:
    """``stored`` with entries of its own (their dicts too), to be renamed without touching it."""

    def one(lc: LogComparison | None) -> Any:
        if lc is None:
            return None
        return replace(lc, metrics=dict(lc.metrics), unavailable=dict(lc.unavailable), summary=dict(lc.summary),
                       t=dict(lc.t), estimates=dict(lc.estimates))  # fmt: skip

    return replace(stored, entry=one(stored.entry), scatter=one(stored.scatter), tracking=one(stored.tracking))


def _relabel(stored: StoredLog, label: str, path: Path | None = None) -> None:
    for lc in (stored.entry, stored.scatter, stored.tracking):
        if lc is not None:
            lc.label, lc.path = label, path or lc.path


def _rename(stored: StoredLog, names: dict[str, str]) -> None:
    """Name the estimators of ``stored`` by ``names`` (old name -> new) in everything it holds."""
    for lc in (stored.entry, stored.scatter):
        for attr in ("metrics", "unavailable", "summary", "t", "estimates"):
            setattr(lc, attr, {names.get(k, k): v for k, v in getattr(lc, attr).items()})


def _unique_labels(kept: list[tuple[SavedRun, SavedEntry]]) -> list[str]:
    """The entries' labels, a label that repeats across the merged runs followed by its run's
    (``<log>-<run>``), and numbered if that still repeats."""
    counts = Counter(e.stored.entry.label for _, e in kept)
    labels = [f"{e.stored.entry.label}-{run.label}" if counts[e.stored.entry.label] > 1 else e.stored.entry.label
              for run, e in kept]  # fmt: skip
    seen: Counter[str] = Counter()
    out = []
    for label in labels:
        seen[label] += 1
        out.append(label if labels.count(label) == 1 else f"{label}-{seen[label]}")
    return out


def merge_runs(runs: Sequence[SavedRun]) -> tuple[Comparison, list[tuple[SavedRun, SavedEntry]]]:
    """The comparison of the runs' entries merged (see the module docstring), and each entry kept
    with its run, renamed and relabelled in place. An estimator of the merged runs that an entry's
    own run did not have is unavailable on it; the first baseline is the reference."""
    kept: list[tuple[SavedRun, SavedEntry]] = []
    seen: set[tuple[str, str, str]] = set()
    for run in runs:
        mine = [(run, e) for e in run.entries if (e.stored.content, e.stored.config, e.stored.entry.axis) not in seen]
        seen.update((e.stored.content, e.stored.config, e.stored.entry.axis) for _, e in mine)
        kept += mine
    runs_of: dict[tuple[str, str], set[str]] = {}
    for run, e in kept:
        runs_of.setdefault((e.stored.content, e.stored.entry.axis), set()).add(run.label)
    labelled = any(len(labels) > 1 for labels in runs_of.values())
    order: list[str] = []
    baselines: list[str] = []
    for (run, e), label in zip(kept, _unique_labels(kept), strict=True):
        names = {n: f"{n} [{run.label}]" if labelled else n for n in e.estimators}
        _rename(e.stored, names)
        _relabel(e.stored, label)
        e.estimators = tuple(names.values())
        order += [n for n in e.estimators if n not in order]
        if e.baseline is not None and names.get(e.baseline, e.baseline) not in baselines:
            baselines.append(names.get(e.baseline, e.baseline))
    estimators = [n for n in order if n not in baselines] + baselines
    for run, e in kept:
        lc = e.stored.entry
        for name in estimators:
            if name not in lc.metrics and name not in lc.unavailable:
                lc.unavailable[name] = f"not among the estimators of run {run.label}"
    skipped: dict[str, str] = {}
    for run in runs:
        skipped.update({p: why for p, why in run.skipped.items() if p not in skipped})
    comp = Comparison(logs=[e.stored.entry for _, e in kept], estimators=estimators,
                      baseline=baselines[0] if baselines else None, skipped=skipped)  # fmt: skip
    return comp, kept


def _check_apart(outdir: Path, inputs: Sequence[Path]) -> None:
    """Refuse a report folder that is an input, holds one, or lies in an input's results store."""
    target = outdir.resolve()
    for path in inputs:
        source = path.resolve()
        store = source / RESULTS_DIR if (source / RESULTS_DIR).is_dir() else source
        if target == source or source.is_relative_to(target) or target.is_relative_to(store):
            raise OutputError(
                f"report folder {outdir} is an input ({path}), holds one or lies in its results store; "
                "write the report into another folder with -o"
            )


def write_merged_report(
    inputs: Sequence[tuple[str, Path]],
    outdir: Path,
    *,
    force: bool = False,
    plots: bool = True,
    pictures: PlotOptions | None = None,
) -> tuple[Comparison, list[str]]:
    """Read the saved runs ``inputs`` (label, folder), merge them and write compare's report of
    them into ``outdir`` in one step, each per-log picture linked or copied from its store.

    Returns the merged comparison and the names of the files written.

    Raises:
        OutputError: two inputs share a label, ``outdir`` is an input (or holds one, or lies in
            an input's store) or is not empty without ``force``, an input holds no results store,
            or a part, summary.json or the report cannot be read or written.
    """
    repeated = [label for label, n in Counter(label for label, _ in inputs).items() if n > 1]
    if repeated:
        raise OutputError(f"two inputs are named {repeated[0]}; name them apart with --label NAME=OUT_DIR")
    _check_apart(outdir, [path for _, path in inputs])
    check_output_dir(outdir, force=force, owned=COMPARE_FILES)
    comp, kept = merge_runs([saved_run(path, label) for label, path in inputs])
    where = {id(e.stored): (run.store, e) for run, e in kept}

    def place_picture(stored: StoredLog, fmt: str, target: Path) -> None:
        store, e = where[id(stored)]
        if store.picture(stored.content, stored.config, e.picture_label, fmt).is_file():  # a local store
            store.copy_picture(stored.content, stored.config, e.picture_label, fmt, target)

    stored = [e.stored for _, e in kept]
    written = write_stored_report(outdir, comp, stored, place_picture, force=force, plots=plots, pictures=pictures)
    return comp, written
