"""Whole-topic decoding of fixed-layout ROS messages with numpy.

For std_msgs/Float64, geometry_msgs/WrenchStamped, geometry_msgs/PoseStamped and
std_msgs/Float64MultiArray, every message of a topic usually has the same byte layout (the same
frame_id, the same array length). Then the payloads stack into an (N, L) byte matrix and each field is
a strided float64 view of it: no per-message Python. When the layout varies (or the CDR is big-endian)
``fixed_topic`` returns None and the caller decodes message by message.

Offsets follow the wire formats: ROS 2 CDR (4-byte encapsulation header, little-endian, primitives
aligned to their size relative to the end of that header) and ROS 1 (packed little-endian).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["FixedTopic", "fixed_topic", "FAST_TYPES"]

_CDR_LE = b"\x00\x01\x00\x00"


@dataclass(frozen=True)
class _Layout:
    fields: dict[str, tuple[int, str]]  # field path -> (byte offset, numpy dtype)
    invariant: tuple[int, int]  # bytes [a, b) must be equal in every message
    stamp: tuple[int, int, str] | None  # offsets of seconds and nanoseconds, dtype of seconds


class _Cursor:
    """Walks one payload, applying the alignment rule of its encoding."""

    def __init__(self, data: bytes, *, cdr: bool) -> None:
        self.data, self.cdr = data, cdr
        self.pos = 4 if cdr else 0

    def align(self, n: int) -> None:
        if self.cdr:
            rel = self.pos - 4
            self.pos = 4 + (rel + n - 1) // n * n

    def take(self, n: int) -> int:
        self.align(n)
        at = self.pos
        self.pos += n
        if self.pos > len(self.data):
            raise ValueError("payload too short")
        return at

    def u32(self) -> int:
        at = self.take(4)
        return int(struct.unpack_from("<I", self.data, at)[0])

    def string(self) -> None:
        n = self.u32()
        self.pos += n
        if self.pos > len(self.data):
            raise ValueError("payload too short")


def _header(c: _Cursor, fields: dict[str, tuple[int, str]]) -> tuple[int, int, str]:
    if not c.cdr:
        fields["header.seq"] = (c.take(4), "<u4")
    sec_dtype = "<i4" if c.cdr else "<u4"
    sec = c.take(4)
    nsec = c.take(4)
    fields["header.stamp.sec"] = (sec, sec_dtype)  # ROS 1 secs/nsecs, named as rosbags does
    fields["header.stamp.nanosec"] = (nsec, "<u4")
    c.string()  # frame_id
    return sec, nsec, sec_dtype


def _doubles(c: _Cursor, fields: dict[str, tuple[int, str]], prefix: str, names: str) -> None:
    for name in names:
        fields[f"{prefix}.{name}"] = (c.take(8), "<f8")


def _float64(first: bytes, cdr: bool) -> _Layout:
    c = _Cursor(first, cdr=cdr)
    return _Layout({"data": (c.take(8), "<f8")}, (0, 0), None)


def _stamped(first: bytes, cdr: bool, groups: tuple[tuple[str, str], ...]) -> _Layout:
    """A Header, then groups of float64 fields (``prefix``, component names). Messages share the
    layout when their frame_id length does (checked as the invariant)."""
    c = _Cursor(first, cdr=cdr)
    fields: dict[str, tuple[int, str]] = {}
    stamp = _header(c, fields)
    frame_len_at = stamp[1] + 4
    for prefix, names in groups:
        _doubles(c, fields, prefix, names)
    return _Layout(fields, (frame_len_at, frame_len_at + 4), stamp)


def _wrench_stamped(first: bytes, cdr: bool) -> _Layout:
    return _stamped(first, cdr, (("wrench.force", "xyz"), ("wrench.torque", "xyz")))


def _pose_stamped(first: bytes, cdr: bool) -> _Layout:
    return _stamped(first, cdr, (("pose.position", "xyz"), ("pose.orientation", "xyzw")))


def _float64_multiarray(first: bytes, cdr: bool) -> _Layout:
    c = _Cursor(first, cdr=cdr)
    for _ in range(c.u32()):  # layout.dim
        c.string()
        c.u32()
        c.u32()
    c.u32()  # layout.data_offset
    n = c.u32()
    data_start = c.pos
    fields = {f"data[{i}]": (c.take(8), "<f8") for i in range(n)}
    return _Layout(fields, (0, data_start), None)


_BUILDERS: dict[str, Callable[[bytes, bool], _Layout]] = {
    "std_msgs/msg/Float64": _float64,
    "geometry_msgs/msg/WrenchStamped": _wrench_stamped,
    "geometry_msgs/msg/PoseStamped": _pose_stamped,
    "std_msgs/msg/Float64MultiArray": _float64_multiarray,
}
FAST_TYPES = tuple(_BUILDERS)


@dataclass(frozen=True)
class FixedTopic:
    """A topic whose messages share one byte layout."""

    raw: bytes
    count: int
    length: int
    layout: _Layout

    def fields(self) -> list[str]:
        return list(self.layout.fields)

    def column(self, field_path: str) -> np.ndarray | None:
        """The field as float64, shape (count,); None if the layout has no such field."""
        spec = self.layout.fields.get(field_path)
        if spec is None:
            return None
        offset, dtype = spec
        view = np.ndarray((self.count,), dtype=dtype, buffer=self.raw, offset=offset, strides=(self.length,))
        return view.astype(float)

    def stamps_ns(self) -> np.ndarray | None:
        """Header stamps [ns], int64, or None for types without a header."""
        if self.layout.stamp is None:
            return None
        sec_at, nsec_at, sec_dtype = self.layout.stamp
        sec = np.ndarray((self.count,), dtype=sec_dtype, buffer=self.raw, offset=sec_at, strides=(self.length,))
        nsec = np.ndarray((self.count,), dtype="<u4", buffer=self.raw, offset=nsec_at, strides=(self.length,))
        return sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)


def fixed_topic(payloads: Sequence[bytes], msgtype: str, encoding: str) -> FixedTopic | None:
    """Stack a topic's payloads if they share one layout; else None.

    ``encoding`` is "cdr" (ROS 2) or "ros1".
    """
    builder = _BUILDERS.get(msgtype)
    if builder is None or not payloads or encoding not in ("cdr", "ros1"):
        return None
    cdr = encoding == "cdr"
    first = bytes(payloads[0])
    length = len(first)
    if any(len(p) != length for p in payloads):
        return None
    if cdr and first[:4] != _CDR_LE:
        return None
    try:
        layout = builder(first, cdr)
    except (ValueError, struct.error):
        return None
    raw = b"".join(payloads)
    matrix = np.frombuffer(raw, dtype=np.uint8).reshape(len(payloads), length)
    if cdr and not (matrix[:, :4] == matrix[0, :4]).all():
        return None
    a, b = layout.invariant
    if b > a and not (matrix[:, a:b] == matrix[0, a:b]).all():
        return None
    return FixedTopic(raw=raw, count=len(payloads), length=length, layout=layout)
