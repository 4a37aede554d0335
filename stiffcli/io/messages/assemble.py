"""From a message log (MCAP or ROS bag) to the canonical per-sample signals.

Which topic and field gives each signal comes from the signal map or, without one, from the topics:
one WrenchStamped topic gives ``force`` on the chosen axis, one PoseStamped topic gives ``position``,
and a numeric topic whose last name segment is a canonical signal name gives that signal.

Every signal is put on the clock of ``force``: a message goes to the last force sample stamped at or
before it (a controller computes u_k after it reads y_k, so a command published a fraction of a
period after force sample k belongs to sample k), and a sample without a new message holds the
previous value.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.errors import ConfigError, LogFormatError, MissingSignalError, TimeStampError
from stiffcli.io.log import Log
from stiffcli.io.medians import median
from stiffcli.io.messages.merge import time_order
from stiffcli.io.messages.paths import SignalPath, parse_path
from stiffcli.io.messages.topics import TopicData, TopicInfo, extract
from stiffcli.io.options import AXES, AXIS_PLACEHOLDER, CANONICAL_SIGNALS, SHARED_SIGNALS, LogOptions

__all__ = ["MessageLog", "SignalMap", "assemble", "assemble_axes", "resolve_signal_map", "NUMERIC_TYPES"]

SIGNAL_NAMES = CANONICAL_SIGNALS[1:]

NUMERIC_TYPES = frozenset(
    f"std_msgs/msg/{t}"
    for t in ("Float64", "Float32", "Int8", "Int16", "Int32", "Int64", "UInt8", "UInt16", "UInt32", "UInt64")
)
_WRENCH = {"geometry_msgs/msg/WrenchStamped": "wrench.force", "geometry_msgs/msg/Wrench": "force"}
_POSE = {
    "geometry_msgs/msg/PoseStamped": "pose.position",
    "geometry_msgs/msg/Pose": "position",
    "geometry_msgs/msg/PointStamped": "point",
    "geometry_msgs/msg/Point": "",
}


@dataclass
class MessageLog:
    """An opened message log: its topics, metadata tables, and a loader for topic messages."""

    path: Path
    kind: str
    topics: dict[str, TopicInfo]
    meta: dict[str, dict[str, Any]]
    loader: Callable[[set[str]], dict[str, TopicData]]

    def load(self, names: set[str]) -> dict[str, TopicData]:
        return self.loader(set(names))


def _topic_list(topics: Mapping[str, TopicInfo]) -> str:
    return ", ".join(f"{t.name} ({t.msgtype or 'unknown type'})" for t in sorted(topics.values(), key=lambda t: t.name))


def _ambiguous(name: str, candidates: list[str]) -> MissingSignalError:
    lines = " or ".join(f"--signal {name}={c}" for c in candidates[:4])
    return MissingSignalError(f"several topics could give {name!r}: {', '.join(candidates)}; choose one with {lines}")


def auto_candidates(topics: Mapping[str, TopicInfo], name: str, axis: str, *, several: bool = False) -> list[str]:
    """Paths that could give canonical signal ``name`` on ``axis`` without a signal map.

    A numeric topic named ``<name>_<axis>`` (``/force_controller/command_x``) is that axis's signal
    and wins over one named ``<name>``; the latter serves one axis, or every axis for the shared
    signals (``nominal_stiffness``, ``stiffness``) when ``several`` axes are estimated.
    """
    out, per_axis = [], []
    for t in sorted(topics.values(), key=lambda t: t.name):
        last = t.name.rstrip("/").rsplit("/", 1)[-1]
        if name == "force" and t.msgtype in _WRENCH:
            out.append(f"{t.name}.{_WRENCH[t.msgtype]}.{axis}")
        elif name == "position" and t.msgtype in _POSE:
            prefix = _POSE[t.msgtype]
            out.append(f"{t.name}.{prefix}.{axis}" if prefix else f"{t.name}.{axis}")
        elif t.msgtype in NUMERIC_TYPES and last == f"{name}_{axis}":
            per_axis.append(f"{t.name}.data")
        elif t.msgtype in NUMERIC_TYPES and last == name and (not several or name in SHARED_SIGNALS):
            out.append(f"{t.name}.data")
    return per_axis or out


@dataclass(frozen=True)
class SignalMap:
    """The signal paths found, and for each signal not found, why (for an error if it is needed)."""

    paths: dict[str, SignalPath]
    unresolved: dict[str, str]


def resolve_signal_map(
    mlog: MessageLog, signal_map: Mapping[str, str], axis: str, *, several: bool = False
) -> SignalMap:
    """The signal path of each canonical signal found in the log, for task ``axis``.

    A signal that several topics could give is left out (with the reason in ``unresolved``), so it
    stops only an estimator that needs it; ``force`` is always needed. ``{axis}`` in a mapped path
    is replaced by the axis. With ``several`` axes, a mapped path without ``{axis}`` is refused for
    the per-axis signals (everything but ``nominal_stiffness`` and ``stiffness``).

    Raises:
        MissingSignalError: a mapped topic that is not in the log (the message lists the topics),
            no force topic, or several.
        ConfigError: a path that does not parse, or one path for several axes.
    """
    paths = _mapped_paths(mlog, signal_map, axis, several)
    unresolved: dict[str, str] = {}
    for name in SIGNAL_NAMES:
        if name in paths:
            continue
        found = auto_candidates(mlog.topics, name, axis, several=several)
        if len(found) > 1:
            if name == "force":
                raise _ambiguous(name, found)
            unresolved[name] = str(_ambiguous(name, found))
        elif found:
            paths[name] = parse_path(found[0])
        elif several and name not in SHARED_SIGNALS:
            unresolved[name] = (
                f"no topic of {mlog.path} gives {name!r} on axis {axis} (a numeric topic named "
                f"{name}_{axis}, or a path with {{axis}} in --signal {name}=...; topics: {_topic_list(mlog.topics)})"
            )
        else:
            unresolved[name] = (
                f"no topic of {mlog.path} gives {name!r} by itself (topics: {_topic_list(mlog.topics)}); "
                f"map one with --signal {name}=/TOPIC.FIELD (stiffcli inspect lists the fields)"
            )
    if "force" not in paths:
        raise _no_force(mlog, axis)
    return SignalMap(paths=paths, unresolved=unresolved)


def _mapped_paths(mlog: MessageLog, signal_map: Mapping[str, str], axis: str, several: bool) -> dict[str, SignalPath]:
    """The paths of the signal map, ``{axis}`` replaced, each checked to name a topic of the log."""
    paths: dict[str, SignalPath] = {}
    for name, text in signal_map.items():
        if name == "t":
            raise ConfigError("the time of a message log comes from its stamps; --signal t= applies to CSV logs only")
        if AXIS_PLACEHOLDER in text:
            text = text.replace(AXIS_PLACEHOLDER, axis)
        elif several and name not in SHARED_SIGNALS:
            raise ConfigError(
                f"[signals] {name} = {text!r} is one path for every axis; with several axes put {{axis}} in it "
                f'(e.g. {name} = "/topic.wrench.force.{{axis}}" or "/topic/{name}_{{axis}}.data")'
            )
        parsed = parse_path(text)
        path = parsed.in_log(mlog.topics)
        if path is None:
            raise MissingSignalError(
                f"topic {parsed.topic} (for {name!r}) is not in {mlog.path}; topics: {_topic_list(mlog.topics)}"
            )
        paths[name] = path
    return paths


def _no_force(mlog: MessageLog, axis: str) -> MissingSignalError:
    """The error for a log in which no topic gives ``force`` on ``axis``."""
    last = {t.name.rstrip("/").rsplit("/", 1)[-1] for t in mlog.topics.values()}  # slash or none before it
    have = [a for a in AXES if f"force_{a}" in last]
    if have and axis not in have:
        return MissingSignalError(
            f"{mlog.path} has no axis {axis!r} (no WrenchStamped topic and no topic force_{axis}); "
            f"axes in the log: {', '.join(have)}"
        )
    return MissingSignalError(
        f"no force topic in {mlog.path} (no WrenchStamped topic and no numeric topic named 'force'); "
        f"topics: {_topic_list(mlog.topics)}; map one with --signal force=/TOPIC.FIELD"
    )


def _stamps(topic: TopicData, mode: str, *, clock: bool) -> tuple[np.ndarray, str]:
    """Stamps of a topic: "auto" takes non-zero header stamps, "header" any header stamps (the
    force topic, which sets the clock, must have them), "log" the log times."""
    if mode != "log":
        header = topic.header_ns()
        if header is not None and (mode == "header" or (header > 0).all()):
            return header, "header"
        if mode == "header" and clock:
            raise TimeStampError(
                f"{topic.info.name} ({topic.info.msgtype}) has no header stamps to set the force clock; use --time log"
            )
    return topic.log_ns, "log"


def assemble(mlog: MessageLog, signal_map: Mapping[str, str], options: LogOptions) -> Log:
    """Read the mapped topics and align every signal onto the force clock (the first of
    ``options.axes``).

    Raises:
        MissingSignalError, LogFormatError, TimeStampError: see the messages.
    """
    axis = options.axes[0]
    return assemble_axes(mlog, signal_map, replace(options, axis=axis))[axis]


def assemble_axes(mlog: MessageLog, signal_map: Mapping[str, str], options: LogOptions) -> dict[str, Log]:
    """One Log per axis of ``options.axes``: the topics are loaded once and each field extracted
    once, then every axis is aligned onto the force clock.

    Raises:
        MissingSignalError, LogFormatError, TimeStampError, ConfigError: see the messages.
    """
    for name in options.offsets:
        if name not in SIGNAL_NAMES:
            raise ConfigError(f"time offset for unknown signal {name!r}; signals are: {', '.join(SIGNAL_NAMES)}")
    several = len(options.axes) > 1
    resolved = {a: resolve_signal_map(mlog, signal_map, a, several=several) for a in options.axes}
    data = mlog.load({p.topic for r in resolved.values() for p in r.paths.values()})
    cache: dict[str, np.ndarray] = {}
    return {a: _assemble_axis(mlog, data, r, options, cache) for a, r in resolved.items()}


def _assemble_axis(
    mlog: MessageLog,
    data: Mapping[str, TopicData],
    resolved: SignalMap,
    options: LogOptions,
    cache: dict[str, np.ndarray],
) -> Log:
    paths = resolved.paths
    raw: dict[str, tuple[np.ndarray, np.ndarray, str]] = {}
    for name, path in paths.items():
        topic = data[path.topic]
        if not topic.payloads:
            raise LogFormatError(f"topic {path.topic} (for {name!r}) has no messages in {mlog.path}")
        if str(path) not in cache:
            cache[str(path)] = extract(topic, path)
        values = cache[str(path)]
        stamps, source = _stamps(topic, options.time, clock=name == "force")
        offset = float(options.offsets.get(name, 0.0))
        if offset:
            stamps = stamps + int(round(offset * 1e9))
        raw[name] = (stamps, values, source)
    t_ns, force, notes = _force_clock(raw["force"][0], raw["force"][1], paths["force"], sort=options.resample)
    n = t_ns.shape[0]
    signals = {"force": force}
    force_dropped = int(raw["force"][0].shape[0]) - n
    timing: dict[str, dict[str, Any]] = {"force": _timing(paths["force"], raw["force"][2], t_ns, 0.0, force_dropped)}
    timing["force"]["messages"] = int(raw["force"][0].shape[0])
    first_valid = {"force": 0}
    for name, (stamps, values, source) in raw.items():
        if name == "force":
            continue
        perm = time_order(stamps)
        if perm is not None:
            stamps, values = stamps[perm], values[perm]
            notes.append(f"{name}: messages out of time order on {paths[name].topic}; sorted by stamp")
        signals[name], first_valid[name], lag, dropped = _on_force_clock(t_ns, stamps, values)
        timing[name] = _timing(paths[name], source, stamps, lag, dropped)
        if dropped:
            notes.append(f"{name}: {dropped} message(s) fell on a force sample that already had one; kept the last")
    t = (t_ns - t_ns[0]).astype(np.float64) / 1e9
    sources = {name: str(path) for name, path in paths.items()}
    sources["t"] = f"{paths['force'].topic} ({timing['force']['stamps']} stamps)"
    return Log(
        path=mlog.path,
        t=t,
        signals=signals,
        meta=mlog.meta,
        sources=sources,
        notes=tuple(notes),
        first_valid=first_valid,
        timing=timing,
        kind=mlog.kind,
        unresolved=resolved.unresolved,
    )


def _on_force_clock(
    t_ns: np.ndarray, stamps: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, int, float | None, int]:
    """Messages (sorted ``stamps``, ``values``) put on the force samples ``t_ns``: each goes to the last
    sample stamped at or before it, later ones on a sample win, and a sample without one holds the
    previous value. Returns the samples, the first with a value, the median lag [s] of the messages
    after the first sample, and how many messages were dropped."""
    n = t_ns.shape[0]
    idx = np.searchsorted(t_ns, stamps, side="right") - 1
    before = idx < 0
    idx = np.maximum(idx, 0)  # messages before the first force sample set the initial value
    placed = np.zeros(n, dtype=bool)
    last_value = np.empty(n)
    last_value[idx] = values  # later messages on the same sample win
    placed[idx] = True
    dropped = int(values.shape[0]) - int(placed.sum())
    held = np.where(placed, np.arange(n), -1)
    np.maximum.accumulate(held, out=held)
    samples = np.where(held >= 0, last_value[np.maximum(held, 0)], np.nan)
    first_valid = int(np.argmax(held >= 0)) if (held >= 0).any() else n
    after = ~before
    lag = median(stamps[after] - t_ns[idx[after]]) / 1e9 if after.any() else None
    return samples, first_valid, lag, dropped


def _force_clock(
    stamps: np.ndarray, values: np.ndarray, path: SignalPath, *, sort: bool
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    notes: list[str] = []
    if stamps.shape[0] < 2:
        raise TimeStampError(f"{path.topic} has {stamps.shape[0]} message(s); at least 2 are needed")
    dt = np.diff(stamps)
    back = np.flatnonzero(dt < 0)
    if back.size and sort:
        perm = time_order(stamps)
        stamps, values = stamps[perm], values[perm]
        notes.append(f"force: {back.size} message(s) out of time order on {path.topic}; sorted by stamp")
        dt = np.diff(stamps)
    elif back.size:
        i = int(back[0]) + 1
        raise TimeStampError(
            f"time goes backwards on {path.topic} at message {i}: {stamps[i] / 1e9:.6f} s after "
            f"{stamps[i - 1] / 1e9:.6f} s; check the clock, or use --time log or --resample"
        )
    dup = np.flatnonzero(dt == 0)
    if dup.size > 0.1 * stamps.shape[0]:
        raise TimeStampError(
            f"the stamps of {path.topic} repeat ({dup.size} of {stamps.shape[0]} messages share a stamp with "
            "the one before); the clock is not the sample clock: check it, or use --time log"
        )
    if dup.size:
        keep = np.ones(stamps.shape[0], dtype=bool)
        keep[dup] = False  # of two messages with one stamp, keep the later
        stamps, values = stamps[keep], values[keep]
        notes.append(f"force: dropped {dup.size} message(s) with a duplicate stamp on {path.topic}")
    return stamps, values, notes


def _timing(path: SignalPath, source: str, stamps: np.ndarray, lag: float | None, dropped: int) -> dict[str, Any]:
    dt = np.diff(stamps) / 1e9
    med = median(dt, vectorised=True) if dt.size else float("nan")
    return {
        "path": str(path),
        "stamps": source,
        "messages": int(stamps.shape[0]),
        "rate_hz": (1.0 / med) if med > 0 else None,
        "max_jitter_s": float(np.max(np.abs(dt - med))) if med > 0 else None,
        "median_lag_after_force_s": lag,
        "dropped": dropped,
    }
