"""Reading and writing logs. ``read_log`` picks the reader by content."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

from stiffcli.config import load_toml
from stiffcli.errors import LogFormatError
from stiffcli.io.csv import csv_text, read_csv_log, write_csv_log
from stiffcli.io.detect import sniff
from stiffcli.io.log import Log
from stiffcli.io.timebase import TimeInfo, check_timebase

__all__ = [
    "Log",
    "TimeInfo",
    "check_timebase",
    "csv_text",
    "read_log",
    "sidecar_path",
    "sniff",
    "write_csv_log",
]

_NOT_YET = {
    "mcap": "an MCAP file",
    "rosbag1": "a ROS 1 bag",
    "sqlite": "an SQLite database (a ROS 2 .db3 bag?)",
    "rosbag2-folder": "a ROS 2 bag folder",
}


def sidecar_path(path: Path) -> Path:
    """The sidecar config of a log: ``<folder>/<log stem>.toml`` (``run.csv`` -> ``run.toml``)."""
    return path.with_suffix(".toml") if path.suffix else path.with_name(path.name + ".toml")


def read_log(path: Path, signal_map: Mapping[str, str] | None = None) -> Log:
    """Read the log at ``path`` with its sidecar config, if there is one.

    Raises:
        LogNotFoundError, LogFormatError, MissingSignalError: see the readers.
    """
    kind = sniff(path)
    if kind != "csv":
        raise LogFormatError(
            f"{path} is {_NOT_YET[kind]}; this version of stiffcli reads CSV logs only "
            "(export the topics to CSV, one row per controller sample)"
        )
    log = read_csv_log(path, signal_map)
    side = sidecar_path(path)
    if side.is_file() and side != path:
        log = replace(log, meta=load_toml(side), notes=log.notes + (f"model parameters from {side.name}",))
    return log
