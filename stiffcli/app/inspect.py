"""``stiffcli inspect``: what a log holds and the signal map stiffcli would use."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stiffcli.app.normal import read_three_axes
from stiffcli.config import CANONICAL_SIGNALS, CommandLine, Resolver, UserConfig
from stiffcli.errors import MissingSignalError, StiffcliError
from stiffcli.io import AXES, Log, LogOptions, on_local_copy, open_message_log, read_log, sidecar_path, sniff
from stiffcli.io.csv import csv_columns
from stiffcli.io.medians import median
from stiffcli.io.options import AXIS_PLACEHOLDER, NORMAL
from stiffcli.io.timebase import StampStats, periods_of, stamp_statistics

if TYPE_CHECKING:
    from stiffcli.io.messages import MessageLog, TopicData

__all__ = ["CsvInspection", "MessageLogInspection", "TopicInspection", "inspect_log"]


@dataclass(frozen=True)
class CsvInspection:
    """A CSV log: its rows, rate, columns and the signal map (``missing``: canonical signals the
    log does not have; ``periods``: of its time column)."""

    log: str
    format: str
    sidecar: str | None
    samples: int
    duration_s: float
    rate_hz: float | None
    time_source: str
    columns: list[str]
    comment_lines: int
    signal_map: dict[str, str]
    missing: list[str]
    periods: StampStats | None = None


@dataclass(frozen=True)
class TopicInspection:
    """One topic of a message log (``stamps``: "header" or "log", the stamps its rate is from;
    ``problem``: why its messages cannot be decoded, if so; ``periods``: of those stamps)."""

    topic: str
    type: str
    encoding: str
    count: int
    rate_hz: float | None
    stamps: str
    fast_decoding: bool
    numeric_fields: list[str]
    problem: str | None = None
    periods: StampStats | None = None


@dataclass(frozen=True)
class MessageLogInspection:
    """An MCAP file or ROS bag: its topics, and the signal map for the first axis asked for
    (``problem``: why a signal could not be mapped unambiguously, if so)."""

    log: str
    format: str
    sidecar: str | None
    topics: list[TopicInspection]
    messages: int
    duration_s: float
    start_ns: int
    metadata: bool
    signal_map: dict[str, str]
    problem: str | None


def _rate(dt: np.ndarray, period: float | None = None) -> float | None:
    """1 / the median period of ``dt`` [Hz] (``period``: that median, where the caller has it)."""
    if period is None:
        period = median(dt, vectorised=True) if dt.size else None
    return 1 / period if period is not None and period > 0 else None


@on_local_copy  # a log at a URL: read from its local copy
def inspect_log(
    path: Path, *, user: UserConfig | None = None, cli: CommandLine | None = None
) -> CsvInspection | MessageLogInspection:
    """What the log at ``path`` holds, read as ``estimate`` would read it.

    Raises:
        StiffcliError: for unreadable logs; an ambiguous or missing mapping is reported, not raised.
    """
    reading = Resolver(path, user or UserConfig(), cli or CommandLine()).reading
    kind = sniff(path)
    side = sidecar_path(path)
    sidecar = str(side) if side.is_file() else None
    if kind == "csv":
        log, signal_map = _csv_signal_map(path, reading.signals, reading.log)
        periods = periods_of(log.t)  # one difference of the stamps for the rate and their statistics
        return CsvInspection(
            log=str(path),
            format=kind,
            sidecar=sidecar,
            samples=len(log),
            duration_s=float(log.t[-1] - log.t[0]) if len(log) else 0.0,
            rate_hz=_rate(np.diff(log.t)) if periods is None else _rate(periods.dt, periods.median),
            time_source=f"column {log.sources['t']!r}",
            columns=csv_columns(path),
            comment_lines=log.first_row - 2,
            signal_map=signal_map,
            missing=[s for s in CANONICAL_SIGNALS[1:] if s not in signal_map],
            periods=stamp_statistics(log.t, periods=periods),
        )
    mlog = open_message_log(path, kind)
    data = mlog.load(set(mlog.topics))
    topics = [_topic(name, data[name]) for name in sorted(data)]
    all_ns = [data[n].log_ns for n in data if data[n].log_ns.size]
    start = min(int(a[0]) for a in all_ns) if all_ns else 0
    end = max(int(a[-1]) for a in all_ns) if all_ns else 0
    signal_map, problem = _signal_map(mlog, reading.signals, reading.log.axes[0])
    return MessageLogInspection(
        log=str(path),
        format=kind,
        sidecar=sidecar,
        topics=topics,
        messages=sum(t.count for t in topics),
        duration_s=(end - start) / 1e9,
        start_ns=start,
        metadata=bool(mlog.meta),
        signal_map=signal_map,
        problem=problem,
    )


def _topic(name: str, topic: TopicData) -> TopicInspection:
    header = None
    try:
        header = topic.header_ns()
    except StiffcliError:
        pass
    src = topic.log_ns if header is None or not (header > 0).all() else header
    fields, problem = [], None if topic.payloads else "no messages recorded"
    try:
        fields = [f"{name}.{f}" for f in _fields(topic)] if topic.payloads else []
    except StiffcliError as err:
        problem = str(err)
    return TopicInspection(
        topic=name,
        type=topic.info.msgtype,
        encoding=topic.info.encoding,
        count=len(topic.payloads),
        rate_hz=_rate(np.diff(src) / 1e9),
        stamps="header" if src is header else "log",
        fast_decoding=topic.fixed is not None,
        numeric_fields=fields,
        problem=problem,
        periods=stamp_statistics(src, unit=1e-9),
    )


_FIELD_SAMPLE = 256  # messages whose fields are listed: a topic's messages may differ (service requests, responses)


def _fields(topic: TopicData) -> list[str]:
    """The numeric fields of the first messages of ``topic``, each once, in the order first met."""
    from stiffcli.io.messages import numeric_fields  # for message logs only: a CSV log needs none of them

    seen: dict[str, None] = {}
    for msg in topic.messages()[:_FIELD_SAMPLE]:
        seen.update(dict.fromkeys(numeric_fields(msg)))
    return list(seen)


def _signal_map(mlog: MessageLog, signals: Mapping[str, str], axis: str) -> tuple[dict[str, str], str | None]:
    from stiffcli.io.messages import resolve_signal_map  # for message logs only: a CSV log needs none of them

    if axis == NORMAL:
        return _normal_signal_map(mlog, signals)
    try:
        mapping = resolve_signal_map(mlog, signals, axis)
    except MissingSignalError as err:
        return {}, str(err)
    ambiguous = [why for why in mapping.unresolved.values() if why.startswith("several topics")]
    return {k: str(v) for k, v in mapping.paths.items()}, "; ".join(ambiguous) or None


def _csv_signal_map(path: Path, signals: Mapping[str, str], options: LogOptions) -> tuple[Log, dict[str, str]]:
    """A CSV log as the first axis of ``options`` reads it, and its map: the columns of that axis;
    with ``--axis normal`` those of x, y and z, written with ``{axis}``."""
    if not options.normal:
        log = read_log(path, signals, options)
        return log, dict(log.sources)
    logs = read_three_axes(path, signals, options)
    return logs["x"], _with_axis({a: dict(log.sources) for a, log in logs.items()})


def _normal_signal_map(mlog: MessageLog, signals: Mapping[str, str]) -> tuple[dict[str, str], str | None]:
    """The map of ``--axis normal``, which reads x, y and z (see ``_with_axis``)."""
    from stiffcli.io.messages import resolve_signal_map  # for message logs only: a CSV log needs none of them

    maps = {}
    for a in AXES:
        try:
            mapping = resolve_signal_map(mlog, signals, a, several=True)
        except MissingSignalError as err:
            return {}, f"--axis normal needs the force on x, y and z: {err}"
        maps[a] = {k: str(v) for k, v in mapping.paths.items()}
    return _with_axis(maps), None


def _with_axis(maps: Mapping[str, Mapping[str, str]]) -> dict[str, str]:
    """One map from the maps of x, y and z: a path per signal, with ``{axis}`` where the three axes'
    paths differ only in the axis, as it is where they are the same; a signal the axes do not all
    map alike is left out."""
    out = {}
    for name, path in maps["x"].items():
        general = _with_placeholder(path, "x")
        if all(maps[a].get(name) in (path, general.replace(AXIS_PLACEHOLDER, a)) for a in AXES):
            out[name] = path if all(maps[a].get(name) == path for a in AXES) else general
    return out


def _with_placeholder(path: str, axis: str) -> str:
    """``path`` with its last ``axis`` component (``.force.x``, ``command_x``) written ``{axis}``."""
    for sep in (".", "_"):
        head, mark, tail = path.rpartition(f"{sep}{axis}")
        if mark and (not tail or not (tail[0].isalnum() or tail[0] == "_")):
            return f"{head}{sep}{AXIS_PLACEHOLDER}{tail}"
    return path
