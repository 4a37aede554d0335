"""ROS 1 bag (format 2.0) records read directly: whole chunks decompressed at once (bz2, lz4), message
data records sliced out with numpy.

``rosbags`` reads a message at a time through a Python header parser. Here one pass over the chunk
finds the records (header length, data length), and the headers of each length are checked against
the first one's field names at once, so the ``conn`` and ``time`` of every message come out of
strided numpy views. Headers that do not share a layout are parsed one by one.

Record layouts: http://wiki.ros.org/Bags/Format/2.0 (header length u32, fields ``u32 len, name=value``,
data length u32, data; little-endian).
"""

from __future__ import annotations

import struct
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from stiffcli.io.messages.compression import Buffer, decompress
from stiffcli.io.messages.errors import CorruptContainerError
from stiffcli.io.messages.payloads import Payloads, ragged_take

__all__ = ["MAGIC", "BagIndex", "BagScan", "read_index", "scan_bag"]

MAGIC = b"#ROSBAG V2.0\n"
_MSG_DATA, _BAG_HEADER, _INDEX_DATA, _CHUNK, _CHUNK_INFO, _CONNECTION = 0x02, 0x03, 0x04, 0x05, 0x06, 0x07
_U32 = struct.Struct("<I")
_CODECS = {"none": None, "bz2": "bz2", "lz4": "lz4"}


@dataclass
class BagScan:
    """Connections (id -> topic) and, for the connections asked for, every message's time [ns],
    index in the file and payload, in file order."""

    topics: dict[int, str] = field(default_factory=dict)
    time_ns: dict[int, np.ndarray] = field(default_factory=dict)
    order: dict[int, np.ndarray] = field(default_factory=dict)
    payloads: dict[int, Payloads] = field(default_factory=dict)


def _fields(buf: Buffer, start: int, end: int) -> dict[str, bytes]:
    out = {}
    pos = start
    while pos < end:
        if pos + 4 > end:
            raise CorruptContainerError("a record header field runs past the header")
        (n,) = _U32.unpack_from(buf, pos)
        pos += 4
        if pos + n > end:
            raise CorruptContainerError("a record header field runs past the header")
        item = bytes(buf[pos : pos + n])
        name, eq, value = item.partition(b"=")
        if not eq:
            raise CorruptContainerError("a record header field has no '='")
        out[name.decode("ascii", "replace")] = value
        pos += n
    return out


def _u(value: bytes, name: str, width: int) -> int:
    if len(value) != width:
        raise CorruptContainerError(f"the {name!r} field of a record header is {len(value)} bytes, not {width}")
    return int.from_bytes(value, "little")


def _record_at(buf: Buffer, pos: int, end: int, *, top: bool) -> tuple[int, int]:
    """Header and data length of the record at ``pos``, which must end by ``end``."""
    what = "it ends inside a record" if top else "a record runs past its chunk"
    if pos + 4 > end:
        raise CorruptContainerError(what, truncated=top)
    (hl,) = _U32.unpack_from(buf, pos)
    if pos + 8 + hl > end:
        raise CorruptContainerError(what, truncated=top)
    (dl,) = _U32.unpack_from(buf, pos + 4 + hl)
    if pos + 8 + hl + dl > end:
        raise CorruptContainerError(what, truncated=top)
    return hl, dl


def _zeros(buf: Buffer, start: int, end: int) -> bool:
    """Whether buf[start:end] holds only zero bytes (a record starts with a non-zero header length)."""
    if buf[start] != 0:
        return False
    return not np.frombuffer(buf, dtype=np.uint8, count=end - start, offset=start).any()


def _walk(buf: Buffer, start: int, end: int, *, top: bool) -> list[tuple[int, int, int]]:
    """(position, header length, data length) of each record in buf[start:end]."""
    out = []
    pos = start
    unpack = _U32.unpack_from
    while pos < end:
        if top and _zeros(buf, pos, end):
            break  # padding before the index (rosbag's writer leaves it), as rosbags skips it
        if pos + 8 > end:
            what = "it ends inside a record" if top else "a record runs past its chunk"
            raise CorruptContainerError(what, truncated=top)
        (hl,) = unpack(buf, pos)
        if pos + 8 + hl > end:
            _record_at(buf, pos, end, top=top)  # raises
        (dl,) = unpack(buf, pos + 4 + hl)
        out.append((pos, hl, dl))
        pos += 8 + hl + dl
    if pos > end:
        _record_at(buf, out[-1][0], end, top=top)  # raises
    return out


class _Scanner:
    def __init__(self, buf: Buffer, wanted: set[str]) -> None:
        self.buf, self.wanted = buf, wanted
        self.scan = BagScan()
        self.pieces: dict[int, list[Payloads]] = defaultdict(list)
        self.times: dict[int, list[np.ndarray]] = defaultdict(list)
        self.order: dict[int, list[np.ndarray]] = defaultdict(list)
        self.seen = 0

    def connection(self, fields: dict[str, bytes]) -> None:
        conn = _u(fields.get("conn", b""), "conn", 4)
        self.scan.topics[conn] = fields.get("topic", b"").decode("utf-8", "replace")

    def chunk(self, pos: int, hl: int, dl: int, fields: dict[str, bytes], index: list[np.ndarray]) -> None:
        """The records of one chunk; ``index`` holds the message offsets its index data records give."""
        size = _u(fields.get("size", b""), "size", 4)
        at = pos + 8 + hl
        compression = fields.get("compression", b"").decode("ascii", "replace")
        data = decompress(compression, memoryview(self.buf)[at : at + dl], size, codecs=_CODECS)
        arr = np.frombuffer(data, dtype=np.uint8)
        rec = _indexed_records(data, arr, index) if index else None
        if rec is None:  # no usable index: walk the records one by one
            rec = np.asarray(_walk(data, 0, len(data), top=False), dtype=np.int64).reshape(-1, 3)
        if not rec.shape[0]:
            return
        conn = np.full(rec.shape[0], -1, dtype=np.int64)  # -1: not a message data record
        time = np.zeros(rec.shape[0], dtype=np.int64)
        for hl_value in np.unique(rec[:, 1]).tolist():
            rows = np.flatnonzero(rec[:, 1] == hl_value)
            self.headers(data, arr, rec, rows, int(hl_value), conn, time)
        messages = np.flatnonzero(conn >= 0)
        in_file = self.seen + np.arange(messages.shape[0], dtype=np.int64)
        self.seen += messages.shape[0]
        starts, lengths = rec[messages, 0] + 8 + rec[messages, 1], rec[messages, 2]
        for c in np.unique(conn[messages]).tolist():
            if self.scan.topics.get(c) not in self.wanted:
                continue
            sel = np.flatnonzero(conn[messages] == c)
            payload, offsets = ragged_take(arr, starts[sel], lengths[sel])
            self.pieces[c].append(Payloads(payload, offsets))
            self.times[c].append(time[messages[sel]])
            self.order[c].append(in_file[sel])

    def headers(
        self,
        data: Buffer,
        arr: np.ndarray,
        rec: np.ndarray,
        rows: np.ndarray,
        hl: int,
        conn: np.ndarray,
        time: np.ndarray,
    ) -> None:
        """Fill ``conn`` and ``time`` for the message data records among ``rows`` (headers of length hl)."""
        first = int(rec[rows[0], 0])
        layout = _field_layout(data, first + 4, first + 4 + hl)
        if layout is not None and {"op", "conn", "time"} <= set(layout) and len(rows) > 1:
            H, _ = ragged_take(arr, rec[rows, 0] + 4, np.full(rows.shape[0], hl))
            H = H.reshape(rows.shape[0], hl)
            skeleton = np.ones(hl, dtype=bool)
            for at, width in layout.values():
                skeleton[at : at + width] = False
            op_at, op_width = layout["op"]
            same = (H[:, skeleton] == H[0, skeleton]).all() and (H[:, op_at] == _MSG_DATA).all() and op_width == 1
            if same and layout["conn"][1] == 4 and layout["time"][1] == 8:
                c_at, t_at = layout["conn"][0], layout["time"][0]
                conn[rows] = H[:, c_at : c_at + 4].copy().view("<u4").reshape(-1)
                sec = H[:, t_at : t_at + 4].copy().view("<u4").reshape(-1).astype(np.int64)
                nsec = H[:, t_at + 4 : t_at + 8].copy().view("<u4").reshape(-1).astype(np.int64)
                time[rows] = sec * 1_000_000_000 + nsec
                return
        for r in rows.tolist():  # headers of other layouts (connection records among them): one by one
            pos = int(rec[r, 0])
            fields = _fields(data, pos + 4, pos + 4 + hl)
            op = _u(fields.get("op", b""), "op", 1)
            if op == _CONNECTION:
                self.connection(fields)
            elif op == _MSG_DATA:
                conn[r] = _u(fields.get("conn", b""), "conn", 4)
                t = fields.get("time", b"")
                time[r] = _u(t[:4], "time", 4) * 1_000_000_000 + _u(t[4:], "time", 4)


def _index_offsets(buf: Buffer, pos: int, hl: int, dl: int) -> np.ndarray | None:
    """Message offsets in the chunk from one index data record (ver 1: sec, nsec, offset per message)."""
    fields = _fields(buf, pos + 4, pos + 4 + hl)
    if fields.get("ver") != b"\x01\x00\x00\x00" or dl % 12:
        return None
    at = pos + 8 + hl
    return np.frombuffer(buf, dtype="<u4", count=dl // 4, offset=at).reshape(-1, 3)[:, 2].astype(np.int64)


def _u32_at(arr: np.ndarray, at: np.ndarray) -> np.ndarray:
    return arr[at[:, None] + np.arange(4)].copy().view("<u4").reshape(-1).astype(np.int64)


def _indexed_records(data: Buffer, arr: np.ndarray, index: list[np.ndarray]) -> np.ndarray | None:
    """(position, header length, data length) of the chunk's records, found from the index's message
    offsets and checked to tile the chunk exactly (the gaps, connection records, are walked); None
    when the index does not fit the chunk."""
    size = arr.shape[0]
    P = np.unique(np.concatenate(index))
    if not P.size or P[0] < 0 or P[-1] + 8 > size:
        return None
    hl = _u32_at(arr, P)
    if (P + 8 + hl > size).any():
        return None
    dl = _u32_at(arr, P + 4 + hl)
    E = P + 8 + hl + dl
    if (E > size).any() or (E[:-1] > P[1:]).any():
        return None
    gaps = [(0, int(P[0]))] + [(int(E[i]), int(P[i + 1])) for i in np.flatnonzero(E[:-1] != P[1:])]
    gaps.append((int(E[-1]), size))
    extra = []
    try:
        for a, b in gaps:
            if b > a:
                extra.extend(_walk(data, a, b, top=False))
    except CorruptContainerError:
        return None
    rec = np.stack([P, hl, dl], axis=1)
    if extra:
        rec = np.concatenate([rec, np.asarray(extra, dtype=np.int64).reshape(-1, 3)])
        rec = rec[np.argsort(rec[:, 0], kind="stable")]
    return rec


def _field_layout(buf: Buffer, start: int, end: int) -> dict[str, tuple[int, int]] | None:
    """Field name -> (offset of its value in the header, value length), or None if unparseable."""
    out = {}
    pos = start
    while pos < end:
        if pos + 4 > end:
            return None
        (n,) = _U32.unpack_from(buf, pos)
        item = bytes(buf[pos + 4 : pos + 4 + n])
        eq = item.find(b"=")
        if pos + 4 + n > end or eq < 0:
            return None
        out[item[:eq].decode("ascii", "replace")] = (pos + 4 + eq + 1 - start, n - eq - 1)
        pos += 4 + n
    return out


def _bag_header(buf: Buffer) -> tuple[int, int]:
    """Where the records after the bag header start, and the index position."""
    if bytes(buf[: len(MAGIC)]) != MAGIC:
        raise CorruptContainerError("it does not start with '#ROSBAG V2.0'")
    end = len(buf)
    pos = len(MAGIC)
    hl, dl = _record_at(buf, pos, end, top=True)
    head = _fields(buf, pos + 4, pos + 4 + hl)
    if _u(head.get("op", b""), "op", 1) != _BAG_HEADER:
        raise CorruptContainerError("its first record is not the bag header")
    index_pos = _u(head.get("index_pos", b""), "index_pos", 8)
    data_start = pos + 8 + hl + dl
    if index_pos == 0:
        raise CorruptContainerError("it is not indexed (the recording did not finish); run 'rosbag reindex' on a copy")
    if not data_start <= index_pos <= end:
        raise CorruptContainerError("its index position lies outside the file; reindex it with 'rosbag reindex'")
    return data_start, index_pos


@dataclass
class BagIndex:
    """The index section of a bag: connection id -> (topic, message type), its message definition,
    and messages per connection."""

    connections: dict[int, tuple[str, str]] = field(default_factory=dict)
    definitions: dict[int, str] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)


def read_index(buf: Buffer) -> BagIndex:
    """The connections and message counts of the ROS 1 bag ``buf``, from its index section.

    Raises:
        CorruptContainerError: the file is truncated or corrupt.
    """
    _, index_pos = _bag_header(buf)
    out = BagIndex()
    for pos, hl, dl in _walk(buf, index_pos, len(buf), top=True):
        fields = _fields(buf, pos + 4, pos + 4 + hl)
        op = fields.get("op")
        if op == bytes([_CONNECTION]):
            conn = _u(fields.get("conn", b""), "conn", 4)
            info = _fields(buf, pos + 8 + hl, pos + 8 + hl + dl)
            topic = fields.get("topic", b"").decode("utf-8", "replace")
            out.connections[conn] = (topic, info.get("type", b"").decode("utf-8", "replace"))
            out.definitions[conn] = info.get("message_definition", b"").decode("utf-8", "replace")
            out.counts.setdefault(conn, 0)
        elif op == bytes([_CHUNK_INFO]):
            if dl % 8:
                raise CorruptContainerError("a chunk info record's data is not whole (connection, count) pairs")
            pairs = np.frombuffer(buf, dtype="<u4", count=dl // 4, offset=pos + 8 + hl).reshape(-1, 2)
            for conn, count in pairs.tolist():
                out.counts[conn] = out.counts.get(conn, 0) + count
    return out


def scan_bag(buf: Buffer, topics: set[str]) -> BagScan:
    """One pass over the chunks of the ROS 1 bag ``buf``; payloads of the connections on ``topics``.

    Raises:
        CorruptContainerError: the file is truncated or corrupt.
    """
    data_start, index_pos = _bag_header(buf)
    end = len(buf)
    s = _Scanner(buf, topics)
    for pos, hl, _ in _walk(buf, index_pos, end, top=True):  # the index: connection records, chunk infos
        fields = _fields(buf, pos + 4, pos + 4 + hl)
        if fields.get("op") == bytes([_CONNECTION]):
            s.connection(fields)
    pending: tuple[int, int, int, dict[str, bytes]] | None = None
    index: list[np.ndarray] = []
    for pos, hl, dl in _walk(buf, data_start, index_pos, top=True):
        fields = _fields(buf, pos + 4, pos + 4 + hl)
        op = fields.get("op")
        if op == bytes([_CHUNK]):
            if pending is not None:
                s.chunk(*pending, index)
            pending, index = (pos, hl, dl, fields), []
        elif op == bytes([_INDEX_DATA]) and pending is not None:
            offsets = _index_offsets(buf, pos, hl, dl)
            if offsets is not None:
                index.append(offsets)
    if pending is not None:
        s.chunk(*pending, index)
    scan = s.scan
    empty = [np.zeros(0, dtype=np.int64)]
    for conn, topic in scan.topics.items():
        if topic in topics:
            scan.payloads[conn] = Payloads.concat(s.pieces.get(conn, []))
            scan.time_ns[conn] = np.concatenate(s.times.get(conn) or empty)
            scan.order[conn] = np.concatenate(s.order.get(conn) or empty)
    return scan
