"""The one decompression of the raw readers' chunks (MCAP: zstd, lz4; ROS 1 bags: bz2, lz4).

Decompression is bounded: a chunk is inflated incrementally to at most the size its header
declares (and one byte more, to catch a header that understates it), never to what the
compressed data would give, and a header that declares more than ``MAX_CHUNK_BYTES`` is refused
before anything is inflated. ``ChunkReader`` reads a chunk in pieces, so a reader that walks the
records as they come (the MCAP scanner) holds one piece at a time, not the whole chunk.
"""

from __future__ import annotations

import bz2
import mmap
from collections.abc import Mapping
from typing import Any

from stiffcli.io.messages.errors import CorruptContainerError

__all__ = ["MAX_CHUNK_BYTES", "MAX_MESSAGE_BYTES", "Buffer", "ChunkReader", "decompress", "inflate_message"]

Buffer = bytes | bytearray | memoryview | mmap.mmap

MAX_CHUNK_BYTES = 1 << 30  # 1 GiB: far above any recorder's chunks (1 MiB by default), a bound on memory
MAX_MESSAGE_BYTES = 64 << 20  # 64 MiB: one message of a compressed ROS 2 bag (a wrench is 64 bytes)
_PIECE = 16 << 20  # what a codec is asked for at a time


class _Zstd:
    def __init__(self, data: memoryview) -> None:
        import zstandard

        self._reader = zstandard.ZstdDecompressor().stream_reader(data)

    def read(self, n: int) -> bytes:
        return bytes(self._reader.read(n))


class _Incremental:
    """lz4.frame's and bz2's decompressor objects, asked for at most ``n`` bytes a time."""

    def __init__(self, data: memoryview, decompressor: Any) -> None:
        self._data: Any = data
        self._d = decompressor

    def read(self, n: int) -> bytes:
        out = b""
        while len(out) < n and not self._d.eof:
            piece = self._d.decompress(self._data, max_length=n - len(out))
            self._data = b""
            if not piece and self._d.needs_input:  # the stream ends early: the size check says so
                break
            out += piece
        return out


def _lz4(data: memoryview) -> _Incremental:
    import lz4.frame

    return _Incremental(data, lz4.frame.LZ4FrameDecompressor())


def _plain(data: memoryview) -> Any:
    class _Plain:
        at = 0

        def read(self, n: int) -> memoryview:
            piece = data[self.at : self.at + n]
            self.at += len(piece)
            return piece

    return _Plain()


_CODECS: dict[str | None, Any] = {
    "zstd": _Zstd,
    "lz4": _lz4,
    "bz2": lambda data: _Incremental(data, bz2.BZ2Decompressor()),
    None: _plain,
}


class ChunkReader:
    """The decompressed bytes of one chunk, read in pieces; never more than its declared ``size``.

    Raises (from the constructor and ``read``):
        CorruptContainerError: an unknown compression, a declared size above ``MAX_CHUNK_BYTES``,
            a damaged chunk, or one that inflates to another size than declared.
    """

    def __init__(
        self, name: str, data: memoryview, size: int, *, codecs: Mapping[str, str | None], only: str = ""
    ) -> None:
        if name not in codecs:
            raise CorruptContainerError(f"chunk compression {name!r} is not supported{only}")
        if size > MAX_CHUNK_BYTES:
            raise CorruptContainerError(
                f"a chunk declares {size} bytes uncompressed, more than the {MAX_CHUNK_BYTES} "
                f"({MAX_CHUNK_BYTES >> 30} GiB) stiffcli inflates per chunk"
            )
        self.name, self.size, self.done = name, size, 0
        self._source = _CODECS[codecs[name]](data)
        self._compressed = codecs[name] is not None

    def read(self, n: int) -> Buffer:
        """Up to ``n`` more bytes (fewer only at the end of the chunk, ``b""`` after it)."""
        want = min(n, self.size - self.done)
        try:
            piece = self._source.read(want + 1 if want < n or want == 0 else want)
        except Exception as err:  # zstd.ZstdError, OSError/EOFError from bz2, RuntimeError from lz4
            raise CorruptContainerError(f"a {self.name} chunk does not decompress ({err})") from err
        self.done += len(piece)
        if self.done > self.size:
            raise CorruptContainerError(f"a chunk decompresses to more than the {self.size} bytes its header says")
        if len(piece) < want:
            raise CorruptContainerError(f"a chunk decompresses to {self.done} bytes, its header says {self.size}")
        return piece


def decompress(name: str, data: memoryview, size: int, *, codecs: Mapping[str, str | None], only: str = "") -> Buffer:
    """A chunk's ``data`` decompressed to its ``size`` bytes, in one buffer (see ``ChunkReader``).

    ``codecs`` maps the container's names for its compressions to "zstd", "lz4", "bz2" or None (not
    compressed); ``only`` is added to the message for a name it lacks.

    Raises:
        CorruptContainerError: an unknown compression, a size above ``MAX_CHUNK_BYTES``, a damaged
            chunk, or one of another size.
    """
    reader = ChunkReader(name, data, size, codecs=codecs, only=only)
    if codecs[name] is None:
        if len(data) != size:
            raise CorruptContainerError(f"a chunk decompresses to {len(data)} bytes, its header says {size}")
        return data
    out = bytearray(size)  # filled piece by piece: the codecs' own buffers never hold the whole chunk
    view = memoryview(out)
    while reader.done < size:
        at = reader.done
        piece = reader.read(min(_PIECE, size - at))
        view[at : at + len(piece)] = piece
    reader.read(1)  # b"" at the end; raises when the data gives more than the header says
    return out


def inflate_message(codec: str, data: memoryview | bytes, *, limit: int = MAX_MESSAGE_BYTES) -> bytes:
    """One message compressed on its own (a ROS 2 bag's ``compression_mode: message``), inflated to at
    most ``limit`` bytes: its frame need not declare its size, so the bound is ``limit``.

    Raises:
        CorruptContainerError: the data does not decompress, or inflates to more than ``limit``.
    """
    source = _CODECS[codec](memoryview(data))
    parts: list[bytes] = []
    size = 0
    try:
        while True:
            piece = bytes(source.read(min(_PIECE, limit + 1 - size)))
            if not piece:
                break
            parts.append(piece)
            size += len(piece)
            if size > limit:
                raise CorruptContainerError(
                    f"a {codec} message inflates to more than the {limit} bytes ({limit >> 20} MiB) "
                    "stiffcli inflates per message"
                )
    except CorruptContainerError:
        raise
    except Exception as err:  # zstd.ZstdError and the like on damaged data
        raise CorruptContainerError(f"a {codec} message does not decompress ({err})") from err
    return b"".join(parts)
