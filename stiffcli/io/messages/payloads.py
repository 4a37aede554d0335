"""The raw payloads of one topic as one byte array and message offsets (a ragged array).

The raw readers (``mcap.raw``, ``rosbag1.raw``, the ROS 2 sqlite3 query) slice every message of a topic out
of decompressed chunks with numpy, so a topic of a million messages is two arrays, not a million
``bytes`` objects; ``Payloads`` still behaves as a sequence of ``bytes`` for the generic decoders.
"""

from __future__ import annotations

import mmap
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import overload

import numpy as np

__all__ = ["Payloads", "mapped", "ragged_take"]


@contextmanager
def mapped(path: Path) -> Iterator[bytes | mmap.mmap]:
    """The file's bytes, memory-mapped (a long log is not copied into memory)."""
    with open(path, "rb") as fh:
        try:
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        except (ValueError, OSError):  # empty files, file systems without mmap
            yield fh.read()
            return
        try:
            yield mm
        finally:
            try:
                mm.close()
            except BufferError:  # a numpy view still refers to it; it closes when that goes
                pass


def ragged_take(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate ``buf[starts[i] : starts[i] + lengths[i]]`` for every i, with numpy.

    Returns the concatenated bytes (uint8) and the offsets of each piece in it, shape (n + 1,).
    Raises ValueError when a piece reaches past the end of ``buf``.
    """
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    offsets = np.zeros(starts.shape[0] + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    if starts.size and (lengths.min() < 0 or starts.min() < 0 or int((starts + lengths).max()) > buf.shape[0]):
        raise ValueError("a message reaches past the end of its record")
    total = int(offsets[-1])
    if starts.size and (lengths == lengths[0]).all():
        width = int(lengths[0])
        idx = starts[:, None] + np.arange(width, dtype=np.int64)  # equal lengths: one gather of rows
        return buf[idx].reshape(total), offsets
    idx = np.repeat(starts - offsets[:-1], lengths) + np.arange(total, dtype=np.int64)
    return buf[idx], offsets


class Payloads(Sequence[bytes]):
    """Message payloads stored as ``data[offsets[i]:offsets[i + 1]]``."""

    __slots__ = ("data", "offsets")

    def __init__(self, data: np.ndarray, offsets: np.ndarray) -> None:
        self.data = np.ascontiguousarray(data, dtype=np.uint8)
        self.offsets = np.asarray(offsets, dtype=np.int64)

    @classmethod
    def from_list(cls, items: Sequence[bytes]) -> Payloads:
        offsets = np.zeros(len(items) + 1, dtype=np.int64)
        np.cumsum(np.fromiter(map(len, items), dtype=np.int64, count=len(items)), out=offsets[1:])
        return cls(np.frombuffer(b"".join(items), dtype=np.uint8), offsets)

    @classmethod
    def concat(cls, parts: Sequence[Payloads]) -> Payloads:
        if len(parts) == 1:
            return parts[0]
        if not parts:
            return cls(np.zeros(0, dtype=np.uint8), np.zeros(1, dtype=np.int64))
        shift = np.cumsum([0] + [int(p.offsets[-1]) for p in parts[:-1]])
        tails = [p.offsets[1:] + s for p, s in zip(parts, shift, strict=True)]
        offsets = np.concatenate([parts[0].offsets[:1], *tails])
        return cls(np.concatenate([p.data for p in parts]), offsets)

    def __len__(self) -> int:
        return self.offsets.shape[0] - 1

    @overload
    def __getitem__(self, i: int) -> bytes: ...
    @overload
    def __getitem__(self, i: slice) -> list[bytes]: ...
    def __getitem__(self, i: int | slice) -> bytes | list[bytes]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError("payload index out of range")
        return self.data[self.offsets[i] : self.offsets[i + 1]].tobytes()

    def __iter__(self) -> Iterator[bytes]:
        raw, offs = self.data.tobytes(), self.offsets.tolist()
        return (raw[a:b] for a, b in zip(offs[:-1], offs[1:], strict=True))

    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    def take(self, order: np.ndarray) -> Payloads:
        """The payloads in the order of the indices ``order``."""
        data, offsets = ragged_take(self.data, self.offsets[:-1][order], self.lengths()[order])
        return Payloads(data, offsets)

    def matrix(self, rows: np.ndarray | None = None) -> np.ndarray | None:
        """The payloads (or those of ``rows``) as an (n, L) uint8 matrix, or None when their lengths differ."""
        if rows is None:
            lengths = self.lengths()
            if lengths.size == 0 or not (lengths == lengths[0]).all():
                return None
            return self.data[self.offsets[0] : self.offsets[-1]].reshape(len(self), int(lengths[0]))
        sub = self.take(rows)
        return sub.matrix()
