"""Logs that come through a stream: a FIFO, a pipe (``<(zcat run.mcap.gz)`` is ``/dev/fd/63``),
``/dev/stdin`` (or ``-``), a character device.

The readers open a log several times and map it into memory, which a stream cannot do, so a stream
is read once, to its end, into a temporary file (at most ``MAX_STREAM_BYTES``, removed when the
process ends), and that copy is sniffed and read as usual under the stream's own name. Reading
never blocks for good: a FIFO that no program writes, or a stream that sends nothing for
``STREAM_TIMEOUT_S`` seconds, is an error. The first bytes are sniffed as they come, so a stream
that is not a log (``/dev/zero``) is refused before it is copied.
"""

from __future__ import annotations

import atexit
import os
import select
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from stiffcli.errors import LogFormatError, StiffcliError

__all__ = ["MAX_STREAM_BYTES", "STREAM_TIMEOUT_S", "STDIN", "describe", "is_stream", "local_copy", "named"]

MAX_STREAM_BYTES = 4 << 30  # 4 GiB: a long recording; the copy is on disk, not in memory
STREAM_TIMEOUT_S = 10.0  # how long a stream may stay silent (a FIFO: until its writer opens it)
STDIN = Path("-")

_HEAD = 65536  # the bytes the sniffer looks at
_SUFFIX = {"mcap": ".mcap", "rosbag1": ".bag", "sqlite": ".db3", "csv": ".csv"}
_copies: dict[Path, Path] = {}
_folder: list[Path] = []


def describe(path: Path) -> str:
    """The log's name in messages: ``standard input`` for ``-``."""
    return "standard input" if path == STDIN and not path.exists() else str(path)


def is_stream(path: Path) -> bool:
    """True for ``-`` (standard input) when no file has that name, FIFOs and character devices.

    Raises:
        LogFormatError: for a socket.
    """
    if path == STDIN and not path.exists():
        return True
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False  # nothing there: the readers say so
    if stat.S_ISSOCK(mode):
        raise LogFormatError(f"{path} is a socket, not a log; give a log file, a FIFO or '-' for standard input")
    return stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)


@contextmanager
def named(copy: Path, path: Path) -> Iterator[None]:
    """Errors raised inside name the stream ``path``, not its ``copy``."""
    try:
        yield
    except StiffcliError as err:
        if copy == path or str(copy) not in str(err):
            raise
        raise type(err)(str(err).replace(str(copy), describe(path))) from err


def local_copy(path: Path, sniff_head: Callable[[Path, bytes], str]) -> Path:
    """The file to read the stream ``path`` from: everything it gives, copied once per process.

    ``sniff_head(path, first_bytes)`` names the format (and raises for content that is no log).

    Raises:
        LogFormatError: a FIFO without a writer, a silent stream, one above ``MAX_STREAM_BYTES``,
            content that is not a log, or an error while reading.
    """
    key = Path(os.path.abspath(path)) if path != STDIN else STDIN
    if key in _copies:
        return _copies[key]
    if not _folder:
        _folder.append(Path(tempfile.mkdtemp(prefix="stiffcli-stream-")))
        atexit.register(shutil.rmtree, _folder[0], True)
    name = describe(path)
    target = _folder[0] / f"log{len(_copies)}"
    try:
        fd = os.dup(0) if key == STDIN else os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as err:
        raise LogFormatError(f"cannot read {name}: {err.strerror or err}") from err
    try:
        with open(target, "wb") as out:
            kind = _copy(fd, out, Path(name), sniff_head)
    finally:
        os.close(fd)
    final = target.with_suffix(_SUFFIX.get(kind, ""))
    target.rename(final)
    _copies[key] = final
    return final


def _copy(fd: int, out: BinaryIO, name: Path, sniff_head: Callable[[Path, bytes], str]) -> str:
    poller = select.poll()
    poller.register(fd, select.POLLIN)
    head, total, kind = b"", 0, ""
    while True:
        if not poller.poll(int(STREAM_TIMEOUT_S * 1000)):
            what = "no program opened it for writing" if total == 0 else "it stopped sending data"
            raise LogFormatError(
                f"{name} is a stream and nothing arrived for {STREAM_TIMEOUT_S:g} s ({what}); "
                "start the program that writes it, or give a file"
            )
        try:
            piece = os.read(fd, 1 << 20)
        except BlockingIOError:
            continue
        except OSError as err:
            raise LogFormatError(f"cannot read {name}: {err.strerror or err}") from err
        if not piece:
            break
        total += len(piece)
        if total > MAX_STREAM_BYTES:
            raise LogFormatError(
                f"{name} gives more than {MAX_STREAM_BYTES >> 30} GiB, the most stiffcli reads from a stream; "
                "save it to a file first"
            )
        out.write(piece)
        if not kind and len(head) < _HEAD:
            head += piece[: _HEAD - len(head)]
            if len(head) >= _HEAD:
                kind = sniff_head(name, head)
    return kind or (sniff_head(name, head) if head else "")
