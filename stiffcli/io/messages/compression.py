"""The one decompression of the raw readers' chunks (MCAP: zstd, lz4; ROS 1 bags: bz2, lz4)."""

from __future__ import annotations

import bz2
import mmap
from collections.abc import Mapping

from stiffcli.io.messages.errors import CorruptContainerError

__all__ = ["Buffer", "decompress"]

Buffer = bytes | memoryview | mmap.mmap


def _zstd(data: memoryview, size: int) -> bytes:
    import zstandard

    return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)


def _lz4(data: memoryview, size: int) -> bytes:
    import lz4.frame

    return lz4.frame.decompress(bytes(data))


def _bz2(data: memoryview, size: int) -> bytes:
    return bz2.decompress(data)


_CODECS = {"zstd": _zstd, "lz4": _lz4, "bz2": _bz2}


def decompress(name: str, data: memoryview, size: int, *, codecs: Mapping[str, str | None], only: str = "") -> Buffer:
    """A chunk's ``data`` decompressed to its ``size`` bytes.

    ``codecs`` maps the container's names for its compressions to "zstd", "lz4", "bz2" or None (not
    compressed); ``only`` is added to the message for a name it lacks.

    Raises:
        CorruptContainerError: an unknown compression, a damaged chunk, or one of another size.
    """
    if name not in codecs:
        raise CorruptContainerError(f"chunk compression {name!r} is not supported{only}")
    codec = codecs[name]
    out: Buffer = data
    if codec is not None:
        try:
            out = _CODECS[codec](data, size)
        except Exception as err:  # zstd.ZstdError, OSError/ValueError from bz2, RuntimeError from lz4
            raise CorruptContainerError(f"a {name} chunk does not decompress ({err})") from err
    if len(out) != size:
        raise CorruptContainerError(f"a chunk decompresses to {len(out)} bytes, its header says {size}")
    return out
