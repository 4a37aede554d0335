"""Reading and writing logs: the facade of the package. ``read_log`` picks the reader by content.

One package per message container (``mcap``, ``rosbag1``, ``rosbag2``) over the shared
``messages`` pieces; ``csv`` for CSV logs. A Log carries only its container's own metadata (an
MCAP file's metadata record); the sidecar config is the caller's to add.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

from stiffcli.errors import LogFormatError
from stiffcli.io.csv import csv_text, read_csv_axes, write_csv_log
from stiffcli.io.detect import readable_copy, sniff, source
from stiffcli.io.discover import find_logs, log_arguments
from stiffcli.io.log import Log
from stiffcli.io.mcap import read_mcap
from stiffcli.io.messages import MessageLog, TopicData, assemble_axes
from stiffcli.io.options import AXES, CANONICAL_SIGNALS, LogOptions
from stiffcli.io.remote import on_local_copy
from stiffcli.io.rosbag1 import read_rosbag1
from stiffcli.io.rosbag2 import read_rosbag2
from stiffcli.io.streams import named
from stiffcli.io.timebase import TimeInfo, check_timebase

__all__ = [
    "AXES",
    "CANONICAL_SIGNALS",
    "Log",
    "LogOptions",
    "MessageLog",
    "TimeInfo",
    "check_timebase",
    "csv_text",
    "find_logs",
    "log_arguments",
    "on_local_copy",
    "readable_copy",
    "open_message_log",
    "read_log",
    "read_log_axes",
    "sidecar_path",
    "sniff",
    "write_csv_log",
]


def sidecar_path(path: Path) -> Path:
    """The sidecar config of a log: ``run.csv``, ``run.mcap``, ``run.bag``, ``run.db3`` -> ``run.toml``;
    any other name, such as a ROS 2 bag folder ``run/``, -> ``run.toml`` beside it; the storage file
    of a ROS 2 bag folder -> the folder's sidecar."""
    if path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return sidecar_path(path.parent)  # the storage file of a ROS 2 bag: the bag's sidecar
    if path.suffix.lower() in (".csv", ".mcap", ".bag", ".db3", ".txt", ".tsv"):
        return path.with_suffix(".toml")
    return path.with_name(path.name + ".toml")


def open_message_log(path: Path, kind: str | None = None) -> MessageLog:
    """Open an MCAP file or a ROS bag (``kind`` as ``sniff`` returns it); a stream (FIFO, pipe,
    ``-``) is read from its copy, under its own name.

    Raises:
        LogFormatError: for CSV logs and damaged files.
    """
    kind = kind or sniff(path)
    real = source(path)
    with named(real, path):
        mlog = _open_message_log(real, kind)
    if real == path:
        return mlog
    load = mlog.loader

    def loader(names: set[str]) -> dict[str, TopicData]:
        with named(real, path):
            return load(names)

    return replace(mlog, path=path, loader=loader)


def _open_message_log(path: Path, kind: str) -> MessageLog:
    if kind == "mcap":
        return read_mcap(path)
    if kind == "rosbag1":
        if path.suffix != ".bag":
            raise LogFormatError(f"{path} is a ROS 1 bag; name it *.bag so that it opens as one")
        return read_rosbag1(path)
    if kind in ("sqlite", "rosbag2-folder"):
        return read_rosbag2(path)
    raise LogFormatError(f"{path} is a CSV log, not a message log")


def read_log(path: Path, signal_map: Mapping[str, str] | None = None, options: LogOptions | None = None) -> Log:
    """Read the log at ``path`` (CSV, MCAP, ROS 1 or ROS 2 bag) for the first axis of ``options``.

    Raises:
        LogNotFoundError, LogFormatError, MissingSignalError, TimeStampError: see the readers.
    """
    options = options or LogOptions()
    axis = options.axes[0]
    return read_log_axes(path, signal_map, replace(options, axis=axis))[axis]


def read_log_axes(
    path: Path, signal_map: Mapping[str, str] | None = None, options: LogOptions | None = None
) -> dict[str, Log]:
    """Read the log at ``path`` once and return one Log per axis of ``options.axes`` (in that order),
    each with the log's own metadata (an MCAP metadata record) in ``meta`` and ``meta_sources``.

    Raises:
        LogNotFoundError, LogFormatError, MissingSignalError, TimeStampError, ConfigError: see the
            readers; an axis the log does not have is a MissingSignalError naming the ones it has.
    """
    options = options or LogOptions()
    kind = sniff(path)
    if kind == "csv":
        real = source(path)
        with named(real, path):
            return {a: replace(log, path=path) for a, log in read_csv_axes(real, signal_map, options.axes).items()}
    logs = assemble_axes(open_message_log(path, kind), signal_map or {}, options)
    first = next(iter(logs.values()))
    if not first.meta:
        return logs
    sources = (f"{path} (metadata record)",)
    return {a: replace(log, meta_sources=sources) for a, log in logs.items()}
