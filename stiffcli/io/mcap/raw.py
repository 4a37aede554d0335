"""MCAP records read directly: chunks decompressed whole (or, above 16 MiB, walked piece by piece as
they inflate), message records sliced out with numpy.

The ``mcap`` library builds a Python object per message; for a log of a million messages that loop is
most of the reading time. Here one pass over the record headers (opcode and length) finds the message
records, and numpy gathers their channel ids, log times and payloads. Chunk CRCs and the data
section CRC are checked where the file has them (zero means "not written"), as the library does with
``validate_crcs=True``.

Record layouts: https://mcap.dev/spec (opcode u8, length u64, then the fields, little-endian).
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from stiffcli.io.messages.compression import Buffer, ChunkReader
from stiffcli.io.messages.errors import CorruptContainerError
from stiffcli.io.messages.payloads import Payloads, ragged_take

__all__ = ["MAGIC", "McapScan", "RawChannel", "RawSchema", "scan_mcap"]

MAGIC = b"\x89MCAP0\r\n"
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_METADATA, _DATA_END = 0x0C, 0x0F
_RECORD = struct.Struct("<BQ")
_MESSAGE_FIXED = 22  # channel_id u16, sequence u32, log_time u64, publish_time u64
_PIECE = 16 << 20  # chunks larger than this are inflated and walked in pieces of this size


@dataclass(frozen=True)
class RawSchema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class RawChannel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str


@dataclass
class McapScan:
    """What one pass over the data section found: schemas, channels, metadata records and, for the
    channels asked for, every message's log time [ns] and payload in file order."""

    schemas: dict[int, RawSchema] = field(default_factory=dict)
    channels: dict[int, RawChannel] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    log_ns: dict[int, np.ndarray] = field(default_factory=dict)
    payloads: dict[int, Payloads] = field(default_factory=dict)
    order: dict[int, np.ndarray] = field(default_factory=dict)  # each message's index in the file


class _Fields:
    """Reads the fields of one record, never past its end."""

    def __init__(self, buf: Buffer, start: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, start, end

    def _take(self, n: int) -> int:
        at = self.pos
        self.pos += n
        if self.pos > self.end:
            raise CorruptContainerError("a record's fields run past its end")
        return at

    def u16(self) -> int:
        return int(struct.unpack_from("<H", self.buf, self._take(2))[0])

    def u32(self) -> int:
        return int(struct.unpack_from("<I", self.buf, self._take(4))[0])

    def u64(self) -> int:
        return int(struct.unpack_from("<Q", self.buf, self._take(8))[0])

    def raw(self, n: int) -> bytes:
        at = self._take(n)
        return bytes(self.buf[at : at + n])

    def string(self) -> str:
        try:
            return self.raw(self.u32()).decode("utf-8")
        except UnicodeDecodeError as err:
            raise CorruptContainerError(f"a string field is not UTF-8 ({err.reason})") from err

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        if end > self.end:
            raise CorruptContainerError("a map field runs past its record's end")
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        if self.pos != end:
            raise CorruptContainerError("a map field's length disagrees with its entries")
        return out


_CODECS = {"": None, "zstd": "zstd", "lz4": "lz4"}
_ONLY = " (only zstd and lz4 are)"


class _Scanner:
    def __init__(self, buf: Buffer, wanted: set[str] | None) -> None:
        self.buf = buf
        self.wanted = wanted
        self.scan = McapScan()
        self.want_ids: set[int] = set()
        self.pieces: dict[int, list[Payloads]] = defaultdict(list)
        self.times: dict[int, list[np.ndarray]] = defaultdict(list)
        self.order: dict[int, list[np.ndarray]] = defaultdict(list)
        self.counts: dict[int, int] = defaultdict(int)
        self.seen = 0

    def schema(self, f: _Fields) -> None:
        sid = f.u16()
        name, encoding = f.string(), f.string()
        self.scan.schemas[sid] = RawSchema(sid, name, encoding, f.raw(f.u32()))

    def channel(self, f: _Fields) -> None:
        cid, sid = f.u16(), f.u16()
        topic, encoding = f.string(), f.string()
        f.string_map()
        self.scan.channels[cid] = RawChannel(cid, sid, topic, encoding)
        if self.wanted is None or topic in self.wanted:
            self.want_ids.add(cid)

    def records(self, buf: Buffer, start: int, end: int, *, top: bool, partial: bool = False) -> int:
        """Walk the records in buf[start:end]; return where the walk stopped (a Data End or Footer
        record at top level, else ``end``; with ``partial``, the start of a record that ``end`` cuts)."""
        pos = start
        messages: list[int] = []
        unpack = _RECORD.unpack_from
        while pos < end:
            if pos + 9 > end:
                if partial:
                    break
                raise CorruptContainerError("it ends inside a record header", truncated=top)
            op, length = unpack(buf, pos)
            body, stop = pos + 9, pos + 9 + length
            if stop > end:
                if partial:
                    break
                if top:
                    raise CorruptContainerError("it ends inside a record", truncated=True)
                raise CorruptContainerError("a record runs past the end of its chunk")
            if op == _MESSAGE:
                messages.append(pos)
            elif op == _SCHEMA:
                self.schema(_Fields(buf, body, stop))
            elif op == _CHANNEL:
                self.channel(_Fields(buf, body, stop))
            elif top and op == _CHUNK:
                self.chunk(_Fields(buf, body, stop))
            elif top and op == _METADATA:
                f = _Fields(buf, body, stop)
                name = f.string()
                self.scan.metadata.append((name, f.string_map()))
            elif top and op == _DATA_END:
                crc = _Fields(buf, body, stop).u32()
                if crc and zlib.crc32(buf[:pos]) != crc:
                    raise CorruptContainerError("the data section's CRC does not match its content")
                self.messages(buf, messages)
                return pos
            elif top and op == _FOOTER:
                self.messages(buf, messages)
                return pos
            pos = stop
        self.messages(buf, messages)
        return min(pos, end)

    def chunk(self, f: _Fields) -> None:
        f.u64(), f.u64()  # message start and end time
        size, crc = f.u64(), f.u32()
        compression = f.string()
        n = f.u64()
        at = f._take(n)
        reader = ChunkReader(compression, memoryview(self.buf)[at : at + n], size, codecs=_CODECS, only=_ONLY)
        if reader.size <= _PIECE:  # the usual chunk: in one piece
            data = reader.read(size)
            reader.read(1)  # raises if the chunk inflates to more than its header says
            if crc and zlib.crc32(data) != crc:
                raise CorruptContainerError("a chunk's CRC does not match its content")
            self.records(data, 0, len(data), top=False)
            return
        self.streamed(reader, crc)

    def streamed(self, reader: ChunkReader, crc: int) -> None:
        """A large chunk's records, walked as they are inflated: one piece of ``_PIECE`` bytes (or
        one record, if larger) in memory at a time."""
        tail: Buffer = b""
        seen = 0
        while True:
            need = _PIECE
            if len(tail) >= 9:  # a record cut by the last piece: read the rest of it at once
                need = max(need, 9 + int(_RECORD.unpack_from(tail, 0)[1]) - len(tail))
            piece = reader.read(min(need, reader.size - reader.done)) if reader.done < reader.size else b""
            if not piece:
                reader.read(1)  # raises if the chunk inflates to more than its header says
                break
            seen = zlib.crc32(piece, seen)
            buf = b"".join((tail, piece)) if tail else piece
            stop = self.records(buf, 0, len(buf), top=False, partial=True)
            tail = memoryview(buf)[stop:] if stop < len(buf) else b""
        if tail:
            raise CorruptContainerError("a record runs past the end of its chunk")
        if crc and seen != crc:
            raise CorruptContainerError("a chunk's CRC does not match its content")

    def messages(self, buf: Buffer, positions: list[int]) -> None:
        if not positions:
            return
        arr = np.frombuffer(buf, dtype=np.uint8)
        pos = np.asarray(positions, dtype=np.int64)
        length = _gather(arr, pos + 1, "<u8").astype(np.int64)
        if (length < _MESSAGE_FIXED).any():
            raise CorruptContainerError("a message record is shorter than its fixed fields")
        cid = _gather(arr, pos + 9, "<u2").astype(np.int64)
        unknown = set(np.unique(cid).tolist()) - set(self.scan.channels)
        if unknown:
            raise CorruptContainerError(f"messages on channel {min(unknown)}, which no channel record defines")
        ids, counts = np.unique(cid, return_counts=True)
        for c, k in zip(ids.tolist(), counts.tolist(), strict=True):
            self.counts[c] += k
        log_ns = _gather(arr, pos + 15, "<u8")
        index = self.seen + np.arange(pos.shape[0], dtype=np.int64)
        self.seen += pos.shape[0]
        for c in self.want_ids & set(ids.tolist()):
            rows = np.flatnonzero(cid == c)
            data, offsets = ragged_take(arr, pos[rows] + 9 + _MESSAGE_FIXED, length[rows] - _MESSAGE_FIXED)
            self.pieces[c].append(Payloads(data, offsets))
            self.times[c].append(log_ns[rows].astype(np.int64))
            self.order[c].append(index[rows])


def _gather(arr: np.ndarray, at: np.ndarray, dtype: str) -> np.ndarray:
    width = np.dtype(dtype).itemsize
    return arr[at[:, None] + np.arange(width)].copy().view(dtype).reshape(-1)


def scan_mcap(buf: Buffer, topics: set[str] | None = None) -> McapScan:
    """One pass over the data section of the MCAP file ``buf``; payloads of the channels on ``topics``
    (all channels when None).

    Raises:
        CorruptContainerError: the file is truncated or corrupt, or a CRC does not match.
    """
    if bytes(buf[:8]) != MAGIC:
        raise CorruptContainerError("it does not start with the MCAP magic")
    s = _Scanner(buf, topics)
    stop = s.records(buf, 8, len(buf), top=True)
    if stop == len(buf):
        raise CorruptContainerError("it ends before its Data End and Footer records", truncated=True)
    scan = s.scan
    scan.counts = dict(s.counts)
    for cid in s.want_ids:
        scan.payloads[cid] = Payloads.concat(s.pieces.get(cid, []))
        empty = [np.zeros(0, dtype=np.int64)]
        scan.log_ns[cid] = np.concatenate(s.times.get(cid) or empty)
        scan.order[cid] = np.concatenate(s.order.get(cid) or empty)
    return scan
