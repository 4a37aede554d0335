"""Tell a log's format by its content (magic bytes), not only by its suffix."""

from __future__ import annotations

from pathlib import Path

from stiffcli.errors import LogFormatError, LogNotFoundError
from stiffcli.io.streams import is_stream, local_copy, named

__all__ = ["readable_copy", "refuse_lfs_pointer", "sniff", "sniff_head", "source"]

_MAGIC = (
    (b"\x89MCAP0\r\n", "mcap"),
    (b"#ROSBAG V2.0", "rosbag1"),
    (b"SQLite format 3\x00", "sqlite"),
    (b"\x89PNG", "a PNG image"),
    (b"%PDF", "a PDF document"),
    (b"PK\x03\x04", "a ZIP archive"),
    (b"\x1f\x8b", "a gzip archive"),
    (b"\x28\xb5\x2f\xfd", "a zstd archive"),  # a ROS 2 bag's file-compressed storage: *.db3.zstd
)


_LFS_POINTER = b"version https://git-lfs.github.com/spec/v1\n"


def _lfs_pointer(path: Path, head: bytes) -> None:
    """Raise if ``head`` is a Git LFS pointer file: a clone without ``git lfs pull`` has these small
    text files (version, oid, size) where the logs should be."""
    if not head.startswith(_LFS_POINTER):
        return
    size = next(
        (line[5:].strip() for line in head.decode("utf-8", "replace").splitlines() if line.startswith("size ")), ""
    )
    held = f" (the log, {size} bytes, is in Git LFS)" if size.isdigit() else ""
    raise LogFormatError(f"{path} is a Git LFS pointer, not the log{held}: run 'git lfs pull' in its repository")


def refuse_lfs_pointer(path: Path) -> None:
    """Raise LogFormatError if the file at ``path`` is a Git LFS pointer (a ROS 2 bag's storage file)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(_LFS_POINTER))
            if head == _LFS_POINTER:
                _lfs_pointer(path, head + fh.read(1024))
    except OSError:
        return  # the reader that opens it says why


_BOMS = (  # UTF-32 first: its little-endian mark starts like UTF-16's
    (b"\xff\xfe\x00\x00", "UTF-32", "little"),
    (b"\x00\x00\xfe\xff", "UTF-32", "big"),
    (b"\xff\xfe", "UTF-16", "little"),
    (b"\xfe\xff", "UTF-16", "big"),
)


def _wide_text(head: bytes) -> str:
    """``UTF-16 text (little-endian, with a byte-order mark)`` and the like if ``head`` starts a
    UTF-16 or UTF-32 text (what spreadsheets export as "Unicode text"), else an empty string.
    Without a mark, UTF-16 is told by its zero bytes: ASCII text has one in every other byte."""
    for bom, name, order in _BOMS:
        if head.startswith(bom):
            return f"{name} text ({order}-endian, with a byte-order mark)"
    sample = head[: min(len(head), 4096) // 2 * 2]
    if len(sample) < 8:
        return ""
    for order, zeros, chars in (("little", sample[1::2], sample[0::2]), ("big", sample[0::2], sample[1::2])):
        text = sum(32 <= c < 127 or c in b"\t\r\n" for c in chars)
        if zeros.count(0) >= 0.95 * len(zeros) and text >= 0.95 * len(chars):
            return f"UTF-16 text ({order}-endian, without a byte-order mark)"
    return ""


def readable_copy(path: Path) -> Path:
    """The file that holds the log ``path``'s bytes: ``path`` itself, or for a stream (FIFO, pipe,
    ``-``) its copy, made once per process (the one the readers read).

    Raises:
        LogFormatError: the stream cannot be copied (``stiffcli.io.streams.local_copy``).
    """
    return local_copy(path, sniff_head) if is_stream(path) else path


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
    _lfs_pointer(path, head)
    wide = _wide_text(head)
    if wide:
        raise LogFormatError(f"{path} is {wide}, not UTF-8; save it as UTF-8 CSV")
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
