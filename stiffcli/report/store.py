"""The results store: every log's rows of ``compare`` (and ``estimate --store``) as a Parquet dataset.

A store is a folder of part files ``part-<content hash>-<config hash>.parquet``, one per log and
configuration, each holding one row per estimator and axis (``SCHEMA``: the same columns, in the
same order and types, in every part). A part is written to a hidden temporary file in the folder
and renamed into place, so a reader (``pyarrow.dataset``, ``pandas.read_parquet``, DuckDB's
``read_parquet('STORE/*.parquet')``) sees whole parts only, and a run stopped after some logs
leaves a store that reads and resumes. A store at a URL (``s3://bucket/fleet``) has the same
names; each part (and picture) is written to a local temporary file and uploaded as one object,
which appears whole or not at all (object stores have no rename, and no partial objects).
Per-log pictures are kept beside the parts, under
``_pictures/`` (a name the Parquet readers skip), so that a report can be built from the store
alone: ``stored_logs`` turns its rows back into the comparison entries the report draws from.

The columns are documented in docs/store.md.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from stiffcli import __version__
from stiffcli.app.compare import LogComparison
from stiffcli.config import CommandLine, PlotOptions, UserConfig
from stiffcli.errors import LogNotFoundError, OutputError, StiffcliError
from stiffcli.estimators.anne import AnneParams
from stiffcli.io import readable_copy, sidecar_path
from stiffcli.io.remote import (
    RemotePath,
    as_path,
    check_remote_output,
    exists,
    fetched,
    is_remote,
    list_under,
    put_file,
    read_bytes,
)
from stiffcli.report.compare_figures import plot_log, stretch_points
from stiffcli.report.plot import envelope

__all__ = [
    "RESULTS_DIR",
    "SCHEMA",
    "TRACKING_COLUMNS",
    "ResultsStore",
    "RunInfo",
    "StoredLog",
    "config_hash",
    "content_hash",
    "LogPart",
    "log_keys",
    "log_part",
    "log_rows",
    "stored_logs",
]

RESULTS_DIR = "results"  # the store's folder inside compare's output folder, unless --store says
# the pixel columns of one panel of compare's tracking picture (9 in at 110 dpi): its lines are kept
# as their envelope over as many buckets, which draws the same as every sample
TRACKING_COLUMNS = 990

_FLOATS = (
    "time_to_band_s",
    "steady_state_error",
    "rmse",
    "median_relative_error",
    "consistency_ratio",
    "spurious_free_space",
)
_INTS = ("episodes", "samples")
_LISTS = ("episode_medians", "episode_spread")
_TRACK = ("track_t", "track_reference", "track_designed", "track_force")
_SCATTER = ("scatter_truth", "scatter_median", "scatter_q1", "scatter_q3")
_F64, _LIST = pa.float64(), pa.list_(pa.float64())

SCHEMA = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("run_time", pa.timestamp("us", tz="UTC"), nullable=False),
        pa.field("stiffcli_version", pa.string(), nullable=False),
        pa.field("path", pa.string(), nullable=False),
        pa.field("label", pa.string(), nullable=False),
        pa.field("axis", pa.string(), nullable=False),
        pa.field("estimator", pa.string(), nullable=False),
        pa.field("role", pa.string(), nullable=False),
        pa.field("available", pa.bool_(), nullable=False),
        pa.field("reason", pa.string()),
        pa.field("content_hash", pa.string(), nullable=False),
        pa.field("config_hash", pa.string(), nullable=False),
        pa.field("config_json", pa.string()),
        *(pa.field(name, _F64) for name in _FLOATS),
        *(pa.field(name, pa.int64()) for name in _INTS),
        *(pa.field(name, _LIST) for name in _LISTS),
        pa.field("final", _F64),
        pa.field("median_in_contact", _F64),
        pa.field("metrics_json", pa.string()),
        pa.field("notes", pa.list_(pa.string())),
        pa.field("tracking_json", pa.string()),
        pa.field("estimators", pa.list_(pa.string())),
        pa.field("baseline", pa.string()),
        pa.field("scatter_truth", _LIST),
        pa.field("scatter_median", _LIST),
        pa.field("scatter_q1", _LIST),
        pa.field("scatter_q3", _LIST),
        *(pa.field(name, _LIST) for name in _TRACK),
    ]
)


def content_hash(path: Path) -> str:
    """sha256 (hex) of a log's bytes; of a folder (a ROS 2 bag), of its files' relative names and
    bytes in sorted order. A log at a URL is hashed on its local copy (``fetched``).

    Raises:
        OutputError: the log cannot be read. LogNotFoundError, RemoteError: see ``fetched``.
    """
    if is_remote(path):
        with fetched(path) as local:
            return content_hash(local)
    path = readable_copy(path)  # a stream: the copy the readers read
    digest = hashlib.sha256()
    try:
        if path.is_dir():
            for file in sorted(p for p in path.rglob("*") if p.is_file()):
                digest.update(file.relative_to(path).as_posix().encode() + b"\0")
                _feed(digest, file)
        else:
            _feed(digest, path)
    except OSError as err:
        raise OutputError(f"cannot read {path} to find its content hash: {err.strerror or err}") from err
    return digest.hexdigest()


def _feed(digest: Any, path: Path) -> None:
    with path.open("rb") as fh:
        while chunk := fh.read(1 << 20):
            digest.update(chunk)


def config_hash(
    path: Path, *, estimators: Sequence[str] | None, baseline: str | None, user: UserConfig, cli: CommandLine
) -> str:
    """sha256 (hex) of what a log's resolved configuration is made of besides the log itself: the
    ``-c`` tables, the command line's options, the log's sidecar, the estimators and baseline, the
    ANNE model file's bytes, and the stiffcli version. With the content hash it names a result.
    The sidecar of a log at a URL is read there."""
    model = cli.anne_model or user.tables.get(AnneParams.TABLE, {}).get("model")
    what = {
        "stiffcli": __version__,
        "estimators": list(estimators) if estimators is not None else None,
        "baseline": baseline,
        "user": user.tables,
        "cli": cli.tables(),
        "sidecar": _sidecar_text(path),
        "model_file": content_hash(Path(model)) if model and Path(model).is_file() else None,
    }
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()


def _sidecar_text(path: Path) -> str | None:
    """The text of a log's sidecar (newlines as ``read_text`` gives them), None without one."""
    sidecar = sidecar_path(path)
    if not is_remote(sidecar):
        return sidecar.read_text(errors="replace") if sidecar.is_file() else None
    try:
        data = read_bytes(sidecar)
    except LogNotFoundError:
        return None
    return data.decode(errors="replace").replace("\r\n", "\n").replace("\r", "\n")


def log_keys(
    path: Path, *, estimators: Sequence[str] | None, baseline: str | None, user: UserConfig, cli: CommandLine
) -> tuple[str, str]:
    """A log's (content hash, config hash): a log at a URL is fetched once for both (its copy comes
    with its sidecar).

    Raises:
        OutputError, LogNotFoundError, RemoteError: see ``content_hash``.
    """
    with fetched(path) as local:
        config = config_hash(local, estimators=estimators, baseline=baseline, user=user, cli=cli)
        return content_hash(local), config


@dataclass(frozen=True)
class RunInfo:
    """What a run writes in every row: its id and start time, the estimators and the baseline."""

    estimators: tuple[str, ...]
    baseline: str | None
    run_id: str = field(default_factory=lambda: uuid.uuid4().hex)
    run_time: datetime = field(default_factory=lambda: datetime.now(UTC))


@dataclass(frozen=True)
class LogPart:
    """One log's part of the store: its keys, its rows (``log_rows``) and, where asked for, its
    per-log pictures (entry label -> format -> the file's bytes)."""

    content: str
    config: str
    rows: pa.Table
    pictures: dict[str, dict[str, bytes]] = field(default_factory=dict)


def log_part(
    entries: list[LogComparison],
    *,
    run: RunInfo,
    user: UserConfig,
    cli: CommandLine,
    pictures: PlotOptions | None = None,
) -> LogPart:
    """One log's part of the store from its entries with their traces, with its pictures drawn in
    ``pictures``' formats (``compare_logs(prepare=)``: made where the log was compared, so that the
    process that writes the store reads no log and gets no traces)."""
    content, config = log_keys(entries[0].path, estimators=run.estimators, baseline=run.baseline, user=user, cli=cli)
    drawn = {lc.label: _drawn(lc, pictures) for lc in entries} if pictures is not None else {}
    return LogPart(content, config, log_rows(entries, content=content, config=config, run=run), drawn)


def _drawn(lc: LogComparison, pictures: PlotOptions) -> dict[str, bytes]:
    """The bytes of ``lc``'s per-log picture in each of ``pictures.formats``."""
    with tempfile.TemporaryDirectory(prefix="stiffcli-picture-") as folder:
        plot_log(Path(folder) / "log.png", lc, formats=pictures.formats, dpi=pictures.dpi)
        return {fmt: (Path(folder) / f"log.{fmt}").read_bytes() for fmt in pictures.formats}


def _number(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _json_value(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _dumps(value: Any) -> str:
    return json.dumps(value, default=_json_value)


def log_rows(entries: Sequence[LogComparison], *, content: str, config: str, run: RunInfo) -> pa.Table:
    """One log's rows (one per entry, i.e. axis, and estimator of ``run``), as a table of ``SCHEMA``."""
    rows = []
    for lc in entries:
        points = scatter_points(lc)
        track = _tracking_lines(lc)
        for i, name in enumerate(run.estimators):
            row = _row(lc, name, run, content=content, config=config)
            pts = points.get(name, [])
            for column, values in zip(_SCATTER, zip(*pts, strict=True) if pts else ((),) * 4, strict=True):
                row[column] = list(values)
            if i == 0 and track is not None:  # once per log and axis: the lines are the log's
                row.update(zip(_TRACK, track, strict=True))
            rows.append(row)
    return pa.Table.from_pylist(rows, schema=SCHEMA)


def _row(lc: LogComparison, name: str, run: RunInfo, *, content: str, config: str) -> dict[str, Any]:
    metrics = lc.metrics.get(name)
    row: dict[str, Any] = {
        "run_id": run.run_id,
        "run_time": run.run_time,
        "stiffcli_version": __version__,
        "path": str(lc.path),
        "label": lc.label,
        "axis": lc.axis,
        "estimator": name,
        "role": "baseline" if name == run.baseline else "estimator",
        "available": name not in lc.unavailable,
        "reason": lc.unavailable.get(name),
        "content_hash": content,
        "config_hash": config,
        "config_json": _dumps(lc.config),
        "metrics_json": _dumps(metrics) if metrics is not None else None,
        "notes": list(lc.notes),
        "tracking_json": _dumps(lc.tracking) if lc.tracking is not None else None,
        "estimators": list(run.estimators),
        "baseline": run.baseline,
    }
    if metrics is not None:
        row.update({key: _number(metrics.get(key)) for key in _FLOATS})
        row.update({key: metrics.get(key) for key in _INTS})
        row.update({key: [_number(v) for v in metrics.get(key) or []] for key in _LISTS})
    summary = lc.summary.get(name, {})
    row.update({key: _number(summary.get(key)) for key in ("final", "median_in_contact")})
    return row


def scatter_points(lc: LogComparison) -> dict[str, list[tuple[float, float, float, float]]]:
    """Per estimator, (truth, median, 25th and 75th percentile of the estimate) of each stretch of
    constant true stiffness in each contact episode: what compare's picture of estimated against
    true stiffness draws of a log (``compare_figures.stretch_points``)."""
    out = {}
    for name in lc.estimates:
        points = stretch_points(lc, name)
        out[name] = [(float(a), float(b), float(c), float(d)) for a, b, c, d in points]
    return out


def _tracking_lines(lc: LogComparison) -> tuple[list[float], ...] | None:
    """The lines of the tracking picture (time, input force, designed response, measured force) as
    their envelopes over ``TRACKING_COLUMNS`` buckets; None for a log without tracking."""
    if lc.tracking is None or lc.force_t is None:
        return None
    t = np.asarray(lc.force_t, dtype=float)
    lines = [lc.reference, lc.designed, lc.force]
    enveloped = [envelope(t, np.asarray(y, dtype=float), TRACKING_COLUMNS) if y is not None else None for y in lines]
    tt = next((e[0] for e in enveloped if e is not None), envelope(t, t, TRACKING_COLUMNS)[0])
    return (tt.tolist(), *([] if e is None else e[1].tolist() for e in enveloped))


@dataclass
class StoredLog:
    """One entry (log and axis) read back from the store: ``entry`` has its metrics, reasons,
    notes, configuration and tracking summary but no traces; ``scatter`` and ``tracking`` carry
    what the cross-log pictures draw of it, as small stand-in traces."""

    entry: LogComparison
    scatter: LogComparison
    tracking: LogComparison | None
    content: str
    config: str


def stored_logs(table: pa.Table) -> list[StoredLog]:
    """The entries of ``table`` (rows of ``SCHEMA``), in the order of their first rows."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for row in table.to_pylist():
        groups.setdefault((row["content_hash"], row["config_hash"], row["label"]), []).append(row)
    return [_stored(rows) for rows in groups.values()]


def _stored(rows: list[dict[str, Any]]) -> StoredLog:
    first = rows[0]
    entry = LogComparison(path=as_path(first["path"]), label=first["label"], axis=first["axis"])
    entry.metrics = {r["estimator"]: json.loads(r["metrics_json"]) for r in rows if r["available"]}
    entry.unavailable = {r["estimator"]: r["reason"] or "" for r in rows if not r["available"]}
    entry.notes = list(first["notes"] or [])
    entry.config = json.loads(first["config_json"]) if first["config_json"] else {}
    entry.tracking = json.loads(first["tracking_json"]) if first["tracking_json"] else None
    entry.summary = {r["estimator"]: {"final": r["final"], "median_in_contact": r["median_in_contact"]} for r in rows}
    tracking = None
    if entry.tracking is not None and first["track_t"] is not None:
        t, ref, designed, force = (np.asarray(first[k] or [], dtype=float) for k in _TRACK)
        tracking = LogComparison(path=entry.path, label=entry.label, axis=entry.axis, tracking=entry.tracking)
        tracking.force_t, tracking.force = t, force if force.size else None
        tracking.reference, tracking.designed = (ref if ref.size else None), (designed if designed.size else None)
    points = {r["estimator"]: list(zip(*(r[c] or [] for c in _SCATTER), strict=True)) for r in rows if r["available"]}
    scatter = _scatter_stand_in(entry, points)
    return StoredLog(entry, scatter, tracking, first["content_hash"], first["config_hash"])


def _scatter_stand_in(entry: LogComparison, points: dict[str, list[tuple[float, ...]]]) -> LogComparison:
    """A trace-less entry whose traces are 10 samples of each point in an episode of its own, one
    block of episodes per estimator: ``stretch_points`` of it gives ``points`` again (the samples
    q1 ×4, median ×2, q3 ×4 have exactly those quartiles)."""
    out = LogComparison(path=entry.path, label=entry.label, axis=entry.axis)
    times, truths = [], []
    start = 0.0
    for name, pts in points.items():  # every estimator, with points or not: the picture's order is theirs
        t = start + np.arange(20 * len(pts), dtype=float)
        k, truth = np.zeros_like(t), np.zeros_like(t)
        for i, (x, median, q1, q3) in enumerate(pts):
            k[20 * i : 20 * i + 10] = (q1,) * 4 + (median,) * 2 + (q3,) * 4
            truth[20 * i : 20 * i + 10] = x
            out.episodes.append((float(t[20 * i]), float(t[20 * i + 9])))
        out.t[name], out.estimates[name] = t, k
        times.append(t)
        truths.append(truth)
        start += 20 * len(pts) + 20
    if out.episodes:
        out.force_t, out.truth = np.concatenate(times), np.concatenate(truths)
    return out


class ResultsStore:
    """A store folder, local or at a URL (made when the first part is written): its parts, their
    pictures, writing and reading them."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.remote = is_remote(path)

    def part(self, content: str, config: str) -> Path:
        return self.path / f"part-{content}-{config}.parquet"

    def pictures(self, content: str, config: str) -> Path:
        """The folder of a part's per-log pictures, ``<label>.png`` each."""
        return self.path / "_pictures" / f"{content}-{config}"

    def exists(self) -> bool:
        """Whether the store is there (a folder; at a URL, objects under it)."""
        return exists(self.path) if isinstance(self.path, RemotePath) else self.path.is_dir()

    def check(self, *, option: str) -> None:
        """Raise OutputError if the store cannot be written: at a URL, a bucket that does not exist,
        an object where the folder goes (``option`` names where the path came from); RemoteError
        for an endpoint that does not answer. A local store is made when its first part is."""
        if isinstance(self.path, RemotePath):
            check_remote_output(self.path, force=True, option=option, what="results store")

    def axes(self, content: str, config: str) -> list[str] | None:
        """The axes of a part's entries, in order; None if there is no such part or it cannot be read."""
        try:
            source = self._source(self.part(content, config))  # an endpoint that does not answer is said
        except LogNotFoundError:
            return None
        try:
            table = pq.read_table(source, columns=["axis"])
        except (OSError, pa.ArrowException):
            return None
        return list(dict.fromkeys(table.column("axis").to_pylist()))

    def _source(self, part: Path) -> Any:
        """What pyarrow reads a part from: its path, or for a store at a URL its bytes.

        Raises:
            LogNotFoundError: no such object; RemoteError: the endpoint does not answer.
        """
        return pa.BufferReader(read_bytes(part)) if self.remote else part

    def has(self, content: str, config: str, label: str, *, pictures: Sequence[str]) -> bool:
        """Whether the store has the part of a log (labelled ``label`` in this run) and the per-log
        picture of each of its entries under this run's labels in each format of ``pictures``."""
        axes = self.axes(content, config)
        if not axes:
            return False
        labels = [f"{label}-{ax}" for ax in axes] if len(axes) > 1 else [label]
        wanted = [self.picture(content, config, lab, fmt) for lab in labels for fmt in pictures]
        folder = self.pictures(content, config)
        if not isinstance(folder, RemotePath):
            return all(p.is_file() for p in wanted)
        there = {str(p) for p in list_under(folder)} if wanted else set()  # one listing for them all
        return all(str(p) in there for p in wanted)

    def write(self, table: pa.Table, content: str, config: str) -> Path:
        """Write a part whole: into a hidden temporary file, then renamed onto its name (at a URL,
        uploaded as one object).

        Raises:
            OutputError: the store cannot be written; RemoteError.
        """
        target = self.part(content, config)
        with self._atomic(target, suffix=".parquet.tmp") as tmp:
            pq.write_table(table, tmp)
        return target

    @contextlib.contextmanager
    def _atomic(self, target: Path, *, suffix: str) -> Iterator[Path]:
        """A hidden temporary path beside ``target`` (for a store at a URL, in a local temporary
        folder), renamed onto it (uploaded as it) if the block succeeds and removed otherwise (a
        stop signal too)."""
        folder = None
        try:
            if self.remote:  # the part's own name, in a local folder of its own
                folder = Path(tempfile.mkdtemp(prefix="stiffcli-store-"))
                name = str(folder / target.name)
            else:
                target.parent.mkdir(parents=True, exist_ok=True)
                fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
                os.close(fd)
        except OSError as err:
            raise OutputError(f"cannot write the results store {self.path}: {err.strerror or err}") from err
        try:
            yield Path(name)
            self._commit(Path(name), target)
        except OSError as err:
            raise OutputError(f"cannot write the results store {self.path}: {err.strerror or err}") from err
        finally:
            with contextlib.suppress(OSError):
                os.unlink(name)
            if folder is not None:
                shutil.rmtree(folder, ignore_errors=True)

    def _commit(self, written: Path, target: Path) -> None:
        """Put the whole file ``written`` at ``target``: renamed there, or uploaded in one PUT."""
        if isinstance(target, RemotePath):
            put_file(written, target)
            return
        os.chmod(written, 0o666 & ~_umask())
        os.replace(written, target)

    def picture(self, content: str, config: str, label: str, fmt: str = "png") -> Path:
        return self.pictures(content, config) / f"{label}.{fmt}"

    @contextlib.contextmanager
    def new_pictures(self, content: str, config: str, label: str, formats: Sequence[str]) -> Iterator[Path]:
        """A temporary ``<label>.png`` path in a hidden folder of its own, for a per-log picture in
        ``formats`` (the path with their suffixes); each file written there is renamed onto
        ``picture(..., fmt)`` (uploaded as it) when the block succeeds."""
        folder = self.pictures(content, config)
        # the folders made for it, removed again if it ends before a picture is in (a stop, an error)
        made = [] if self.remote else [p for p in (self.path, folder.parent, folder) if not p.is_dir()]
        try:
            if not self.remote:
                folder.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{label}.", dir=None if self.remote else folder))
        except OSError as err:
            raise OutputError(f"cannot write the results store {self.path}: {err.strerror or err}") from err
        try:
            yield tmp / f"{label}.png"
            for fmt in formats:
                self._commit(tmp / f"{label}.{fmt}", self.picture(content, config, label, fmt))
        except OSError as err:
            raise OutputError(f"cannot write the results store {self.path}: {err.strerror or err}") from err
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
            for made_here in reversed(made):
                with contextlib.suppress(OSError):  # not empty: a picture is in
                    made_here.rmdir()

    def copy_picture(self, content: str, config: str, label: str, fmt: str, target: Path) -> None:
        """Put a stored picture at the local path ``target``: a hard link where the file system
        allows, else a copy; from a store at a URL, downloaded.

        Raises:
            OutputError: it cannot be read.
        """
        source = self.picture(content, config, label, fmt)
        try:
            if self.remote:
                target.write_bytes(read_bytes(source))
                return
            try:
                os.link(source, target)
            except OSError:
                shutil.copyfile(source, target)
        except (OSError, StiffcliError) as err:
            text = err.strerror if isinstance(err, OSError) and err.strerror else err
            raise OutputError(f"cannot read {source} of the results store: {text}") from err

    def read(self, keys: Sequence[tuple[str, str]]) -> pa.Table:
        """The rows of the parts ``keys`` (content hash, config hash), in that order.

        Raises:
            OutputError: a part is missing or cannot be read.
        """
        tables = []
        for content, config in keys:
            part = self.part(content, config)
            try:
                tables.append(pq.read_table(self._source(part), schema=SCHEMA))
            except (OSError, pa.ArrowException, StiffcliError) as err:
                raise OutputError(f"cannot read {part} of the results store: {err}") from err
        return pa.concat_tables(tables) if tables else SCHEMA.empty_table()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
