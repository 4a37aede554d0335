"""Reading and writing logs: the facade of the package. ``read_log`` picks the reader by content.

One package per message container (``mcap``, ``rosbag1``, ``rosbag2``) over the shared
``messages`` pieces; ``csv`` for CSV logs. A Log carries only its container's own metadata (an
MCAP file's metadata record); the sidecar config is the caller's to add.

A run pays only for the formats it reads: the package of a container, the shared ``messages``
pieces and the machinery of URLs (``remote``) are imported when a log of theirs is read, not with
this facade.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Concatenate, ParamSpec, TypeVar

from stiffcli.errors import LogFormatError
from stiffcli.io.csv import csv_text, read_csv_axes, write_csv_log
from stiffcli.io.detect import readable_copy, sniff, source
from stiffcli.io.discover import find_logs, log_arguments
from stiffcli.io.log import Log
from stiffcli.io.options import AXES, CANONICAL_SIGNALS, LogOptions
from stiffcli.io.streams import named
from stiffcli.io.timebase import TimeInfo, check_timebase
from stiffcli.io.urls import RemotePath

if TYPE_CHECKING:
    from stiffcli.io.messages import MessageLog, TopicData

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

_R = TypeVar("_R")
_P = ParamSpec("_P")


if not TYPE_CHECKING:  # type checkers see the imports above, and no name unknown to them

    def __getattr__(name: str) -> Any:
        """``MessageLog`` and ``TopicData``, from the ``messages`` package when first asked for."""
        if name in ("MessageLog", "TopicData"):
            from stiffcli.io import messages

            return getattr(messages, name)
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def on_local_copy(read: Callable[Concatenate[Path, _P], _R]) -> Callable[Concatenate[Path, _P], _R]:
    """``read(path, ...)`` that also takes a log at a URL: ``stiffcli.io.remote.on_local_copy``,
    whose machinery is imported for the first log at a URL only."""

    @functools.wraps(read)
    def reading(path: Path, *args: _P.args, **kwargs: _P.kwargs) -> _R:
        if not isinstance(path, RemotePath):
            return read(path, *args, **kwargs)
        from stiffcli.io.remote import on_local_copy as on_copy

        return on_copy(read)(path, *args, **kwargs)

    return reading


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
    # each container's package is imported when a log of its kind is opened, not with the facade
    if kind == "mcap":
        from stiffcli.io.mcap import read_mcap

        return read_mcap(path)
    if kind == "rosbag1":
        if path.suffix != ".bag":
            raise LogFormatError(f"{path} is a ROS 1 bag; name it *.bag so that it opens as one")
        from stiffcli.io.rosbag1 import read_rosbag1

        return read_rosbag1(path)
    if kind in ("sqlite", "rosbag2-folder"):
        from stiffcli.io.rosbag2 import read_rosbag2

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
    from stiffcli.io.messages import assemble_axes  # for message logs only

    logs = assemble_axes(open_message_log(path, kind), signal_map or {}, options)
    first = next(iter(logs.values()))
    if not first.meta:
        return logs
    sources = (f"{path} (metadata record)",)
    return {a: replace(log, meta_sources=sources) for a, log in logs.items()}
