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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.config import CANONICAL_SIGNALS, LogOptions
from stiffcli.errors import ConfigError, LogFormatError, MissingSignalError, TimeStampError
from stiffcli.io.log import Log
from stiffcli.io.paths import SignalPath, parse_path
from stiffcli.io.topics import TopicData, TopicInfo, extract

__all__ = ["LogOptions", "MessageLog", "SignalMap", "assemble", "resolve_signal_map", "NUMERIC_TYPES"]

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


def auto_candidates(topics: Mapping[str, TopicInfo], name: str, axis: str) -> list[str]:
    """Paths that could give canonical signal ``name`` without a signal map."""
    out = []
    for t in sorted(topics.values(), key=lambda t: t.name):
        last = t.name.rstrip("/").rsplit("/", 1)[-1]
        if name == "force" and t.msgtype in _WRENCH:
            out.append(f"{t.name}.{_WRENCH[t.msgtype]}.{axis}")
        elif name == "position" and t.msgtype in _POSE:
            prefix = _POSE[t.msgtype]
            out.append(f"{t.name}.{prefix}.{axis}" if prefix else f"{t.name}.{axis}")
        elif t.msgtype in NUMERIC_TYPES and last == name:
            out.append(f"{t.name}.data")
    return out


@dataclass(frozen=True)
class SignalMap:
    """The signal paths found, and for each signal not found, why (for an error if it is needed)."""

    paths: dict[str, SignalPath]
    unresolved: dict[str, str]


def resolve_signal_map(mlog: MessageLog, signal_map: Mapping[str, str], axis: str) -> SignalMap:
    """The signal path of each canonical signal found in the log.

    A signal that several topics could give is left out (with the reason in ``unresolved``), so it
    stops only an estimator that needs it; ``force`` is always needed.

    Raises:
        MissingSignalError: a mapped topic that is not in the log (the message lists the topics),
            no force topic, or several.
        ConfigError: a path that does not parse.
    """
    paths: dict[str, SignalPath] = {}
    for name, text in signal_map.items():
        if name == "t":
            raise ConfigError("the time of a message log comes from its stamps; --signal t= applies to CSV logs only")
        path = parse_path(text)
        if path.topic not in mlog.topics:
            raise MissingSignalError(
                f"topic {path.topic} (for {name!r}) is not in {mlog.path}; topics: {_topic_list(mlog.topics)}"
            )
        paths[name] = path
    unresolved: dict[str, str] = {}
    for name in SIGNAL_NAMES:
        if name in paths:
            continue
        found = auto_candidates(mlog.topics, name, axis)
        if len(found) > 1:
            if name == "force":
                raise _ambiguous(name, found)
            unresolved[name] = str(_ambiguous(name, found))
        elif found:
            paths[name] = parse_path(found[0])
        else:
            unresolved[name] = (
                f"no topic of {mlog.path} gives {name!r} by itself (topics: {_topic_list(mlog.topics)}); "
                f"map one with --signal {name}=/TOPIC.FIELD (stiffcli inspect lists the fields)"
            )
    if "force" not in paths:
        raise MissingSignalError(
            f"no force topic in {mlog.path} (no WrenchStamped topic and no numeric topic named 'force'); "
            f"topics: {_topic_list(mlog.topics)}; map one with --signal force=/TOPIC.FIELD"
        )
    return SignalMap(paths=paths, unresolved=unresolved)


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
    """Read the mapped topics and align every signal onto the force clock.

    Raises:
        MissingSignalError, LogFormatError, TimeStampError: see the messages.
    """
    resolved = resolve_signal_map(mlog, signal_map, options.axis)
    paths = resolved.paths
    data = mlog.load({p.topic for p in paths.values()})
    for name in options.offsets:
        if name not in SIGNAL_NAMES:
            raise ConfigError(f"time offset for unknown signal {name!r}; signals are: {', '.join(SIGNAL_NAMES)}")
    raw: dict[str, tuple[np.ndarray, np.ndarray, str]] = {}
    for name, path in paths.items():
        topic = data[path.topic]
        if not topic.payloads:
            raise LogFormatError(f"topic {path.topic} (for {name!r}) has no messages in {mlog.path}")
        values = extract(topic, path)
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
        if (np.diff(stamps) < 0).any():
            order = np.argsort(stamps, kind="stable")
            stamps, values = stamps[order], values[order]
            notes.append(f"{name}: messages out of time order on {paths[name].topic}; sorted by stamp")
        idx = np.searchsorted(t_ns, stamps, side="right") - 1
        before = idx < 0
        idx = np.maximum(idx, 0)  # messages before the first force sample set the initial value
        placed = np.zeros(n, dtype=bool)
        last_value = np.empty(n)
        last_value[idx] = values  # later messages on the same sample win
        placed[idx] = True
        kept = int(placed.sum())
        dropped = int(values.shape[0]) - kept
        held = np.where(placed, np.arange(n), -1)
        np.maximum.accumulate(held, out=held)
        signals[name] = np.where(held >= 0, last_value[np.maximum(held, 0)], np.nan)
        first_valid[name] = int(np.argmax(held >= 0)) if (held >= 0).any() else n
        after = ~before
        lag = float(np.median(stamps[after] - t_ns[idx[after]])) / 1e9 if after.any() else None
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


def _force_clock(
    stamps: np.ndarray, values: np.ndarray, path: SignalPath, *, sort: bool
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    notes: list[str] = []
    if stamps.shape[0] < 2:
        raise TimeStampError(f"{path.topic} has {stamps.shape[0]} message(s); at least 2 are needed")
    dt = np.diff(stamps)
    back = np.flatnonzero(dt < 0)
    if back.size and sort:
        order = np.argsort(stamps, kind="stable")
        stamps, values = stamps[order], values[order]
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
    med = float(np.median(dt)) if dt.size else float("nan")
    return {
        "path": str(path),
        "stamps": source,
        "messages": int(stamps.shape[0]),
        "rate_hz": (1.0 / med) if med > 0 else None,
        "max_jitter_s": float(np.max(np.abs(dt - med))) if med > 0 else None,
        "median_lag_after_force_s": lag,
        "dropped": dropped,
    }
