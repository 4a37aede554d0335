"""Tell a log's format by its content (magic bytes), not only by its suffix."""

from __future__ import annotations

from pathlib import Path

from stiffcli.errors import LogFormatError, LogNotFoundError
from stiffcli.io.streams import is_stream, local_copy, named

__all__ = ["sniff", "sniff_head", "source"]

_MAGIC = (
    (b"\x89MCAP0\r\n", "mcap"),
    (b"#ROSBAG V2.0", "rosbag1"),
    (b"SQLite format 3\x00", "sqlite"),
    (b"\x89PNG", "a PNG image"),
    (b"%PDF", "a PDF document"),
    (b"PK\x03\x04", "a ZIP archive"),
    (b"\x1f\x8b", "a gzip archive"),
)


def sniff(path: Path) -> str:
    """Return "csv", "mcap", "rosbag1", "sqlite" or "rosbag2-folder" for the log at ``path``; a
    stream (FIFO, pipe, ``-`` for standard input) is copied first (``stiffcli.io.streams``).

    Raises:
        LogNotFoundError: if nothing is at ``path``.
        LogFormatError: for empty files and content that is none of these.
    """
    if is_stream(path):  # a FIFO, a pipe, standard input: its copy, under the stream's name
        copy = local_copy(path, sniff_head)
        with named(copy, path):
            return sniff(copy)
    if not path.exists():
        raise LogNotFoundError(f"log not found: {path} (check the path)")
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return "rosbag2-folder"
        raise LogFormatError(f"{path} is a folder without metadata.yaml, not a ROS 2 bag")
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError as err:
        raise LogFormatError(f"cannot read {path}: {err.strerror or err}") from err
    return sniff_head(path, head)


def sniff_head(path: Path, head: bytes) -> str:
    """The format of a log that starts with ``head`` (its first 64 KiB, or all of it if shorter).

    Raises:
        LogFormatError: for empty content and content that is no log.
    """
    if not head:
        raise LogFormatError(f"{path} is empty")
    for magic, kind in _MAGIC:
        if head.startswith(magic):
            if kind in ("mcap", "rosbag1", "sqlite"):
                return kind
            raise LogFormatError(f"{path} is {kind}, not a log (expected CSV, MCAP or a ROS bag)")
    if b"\x00" in head:
        raise LogFormatError(
            f"{path} holds binary data that is not a known log format "
            f"(first bytes: {head[:8].hex(' ')}); expected CSV, MCAP or a ROS bag"
        )
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as err:
        cut_by_window = len(head) == 65536 and err.start >= len(head) - 4  # a character split at the end
        if not cut_by_window:
            raise LogFormatError(
                f"{path} is neither UTF-8 text nor a known binary log format "
                f"(undecodable byte at offset {err.start}); expected CSV, MCAP or a ROS bag"
            ) from err
    return "csv"


def source(path: Path) -> Path:
    """The file to read the log ``path`` from: itself, or a stream's copy (``stiffcli.io.streams``)."""
    return local_copy(path, sniff_head) if is_stream(path) else path
