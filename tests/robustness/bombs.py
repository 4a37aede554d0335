"""Decompression bombs: MCAP files and ROS 1 bags written record by record, whose chunks inflate to
far more than their compressed size (honestly declared), or to more than their header says."""

from __future__ import annotations

import bz2
import struct
from pathlib import Path

__all__ = ["MB", "compress", "mcap_bomb", "rosbag1_bomb", "rosbag2_message_bomb"]

MB = 1 << 20
_PIECE = b"\x00" * MB


def compress(codec: str, size: int) -> bytes:
    """``size`` bytes of MCAP records of an unknown opcode (0x80, 1 MiB each, zero-filled), compressed."""
    record = struct.pack("<BQ", 0x80, MB - 9) + b"\x00" * (MB - 9)
    whole, rest = divmod(size, MB)
    if codec == "zstd":
        import zstandard

        c = zstandard.ZstdCompressor().compressobj()
        return b"".join([c.compress(record) for _ in range(whole)] + [c.compress(b"\x00" * rest), c.flush()])
    if codec == "lz4":
        import lz4.frame

        c = lz4.frame.LZ4FrameCompressor()
        return c.begin() + b"".join(c.compress(record) for _ in range(whole)) + c.compress(b"\x00" * rest) + c.flush()
    c2 = bz2.BZ2Compressor()
    return b"".join([c2.compress(record) for _ in range(whole)] + [c2.compress(b"\x00" * rest), c2.flush()])


def _s(text: str) -> bytes:
    return struct.pack("<I", len(text)) + text.encode()


def _rec(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def mcap_bomb(path: Path, codec: str, inflated: int, declared: int, chunks: int = 1) -> Path:
    """An MCAP file (no summary) of ``chunks`` chunks, each ``inflated`` bytes that say ``declared``."""
    data = compress(codec, inflated)
    chunk = struct.pack("<QQQI", 0, 0, declared, 0) + _s(codec) + struct.pack("<Q", len(data)) + data
    out = b"\x89MCAP0\r\n" + _rec(0x01, _s("") + _s("bomb"))
    out += _rec(0x06, chunk) * chunks
    out += _rec(0x0F, struct.pack("<I", 0)) + _rec(0x02, struct.pack("<QQI", 0, 0, 0)) + b"\x89MCAP0\r\n"
    path.write_bytes(out)
    return path


def _header(**fields: bytes) -> bytes:
    body = b"".join(struct.pack("<I", len(k) + 1 + len(v)) + k.encode() + b"=" + v for k, v in fields.items())
    return struct.pack("<I", len(body)) + body


def _bag_record(data: bytes, **fields: bytes) -> bytes:
    return _header(**fields) + struct.pack("<I", len(data)) + data


def rosbag1_bomb(path: Path, codec: str, inflated: int, declared: int) -> Path:
    """A ROS 1 bag of one chunk of ``inflated`` bytes that says ``declared``, and one connection."""
    data = compress(codec, inflated)
    u32, u64 = (lambda v: struct.pack("<I", v)), (lambda v: struct.pack("<Q", v))
    chunk = _bag_record(data, op=b"\x05", compression=codec.encode(), size=u32(declared))
    conn_info = _header(topic=b"/ft", type=b"std_msgs/Float64", md5sum=b"fd" * 16, message_definition=b"float64 data")
    connection = _header(op=b"\x07", conn=u32(0), topic=b"/ft") + conn_info
    magic = b"#ROSBAG V2.0\n"
    head_size = len(_bag_record(b"", op=b"\x03", index_pos=u64(0), conn_count=u32(1), chunk_count=u32(1)))
    index_pos = len(magic) + head_size + 4096 + len(chunk)
    head = _bag_record(b" " * 4096, op=b"\x03", index_pos=u64(index_pos), conn_count=u32(1), chunk_count=u32(1))
    path.write_bytes(magic + head + chunk + connection)
    return path


def rosbag2_message_bomb(path: Path, inflated: int) -> Path:
    """A ROS 2 bag compressed per message (zstd, written by rosbags), one of whose messages is
    replaced by a zstd frame of ``inflated`` zero bytes."""
    import sqlite3

    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    Float64 = store.types["std_msgs/msg/Float64"]
    writer = Writer(path, version=9)
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection("/force", "std_msgs/msg/Float64", typestore=store)
        for k in range(10):
            writer.write(conn, 1_000_000 * (k + 1), bytes(store.serialize_cdr(Float64(data=float(k)), conn.msgtype)))
    (db3,) = path.glob("*.db3")
    with sqlite3.connect(db3) as db:
        db.execute("UPDATE messages SET data = ? WHERE id = 5", (compress("zstd", inflated),))
    return path
