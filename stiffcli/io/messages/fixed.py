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

from stiffcli.io.messages.payloads import Payloads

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


_MAX_GROUPS = 32  # more distinct layouts than this: decode message by message


@dataclass(frozen=True)
class _Group:
    """Messages of one byte layout: their rows in the topic and their (n, L) byte matrix."""

    rows: np.ndarray | None  # None: every message of the topic, in order
    matrix: np.ndarray
    layout: _Layout

    def view(self, offset: int, dtype: str) -> np.ndarray:
        n, length = self.matrix.shape
        return np.ndarray((n,), dtype=dtype, buffer=self.matrix, offset=offset, strides=(length,))


@dataclass(frozen=True)
class FixedTopic:
    """A topic whose messages fall into a few byte layouts (usually one: the same frame_id, the same
    array length); each field is a strided view of each layout's byte matrix."""

    count: int
    groups: tuple[_Group, ...]

    @property
    def layout(self) -> _Layout:
        return self.groups[0].layout

    def fields(self) -> list[str]:
        return list(self.layout.fields)

    def _gather(self, spec: Callable[[_Group], np.ndarray], dtype: type) -> np.ndarray:
        if len(self.groups) == 1 and self.groups[0].rows is None:
            return spec(self.groups[0]).astype(dtype)
        out: np.ndarray = np.empty(self.count, dtype=dtype)
        for g in self.groups:
            out[g.rows] = spec(g)
        return out

    def column(self, field_path: str) -> np.ndarray | None:
        """The field as float64, shape (count,); None if the layout has no such field."""
        if field_path not in self.layout.fields:
            return None
        return self._gather(lambda g: g.view(*g.layout.fields[field_path]), float)

    def stamps_ns(self) -> np.ndarray | None:
        """Header stamps [ns], int64, or None for types without a header."""
        if self.layout.stamp is None:
            return None

        def stamps(g: _Group) -> np.ndarray:
            sec_at, nsec_at, sec_dtype = g.layout.stamp  # type: ignore[misc]
            sec = g.view(sec_at, sec_dtype).astype(np.int64)
            return sec * 1_000_000_000 + g.view(nsec_at, "<u4").astype(np.int64)

        return self._gather(stamps, np.int64)


def _build(matrix: np.ndarray, builder: Callable[[bytes, bool], _Layout], cdr: bool) -> _Layout | None:
    try:
        return builder(matrix[0].tobytes(), cdr)
    except (ValueError, struct.error):
        return None


def _invariant_holds(matrix: np.ndarray, layout: _Layout) -> bool:
    a, b = layout.invariant
    return b <= a or bool((matrix[:, a:b] == matrix[0, a:b]).all())


def _groups_of_one_length(
    matrix: np.ndarray, rows: np.ndarray | None, builder: Callable[[bytes, bool], _Layout], cdr: bool
) -> list[_Group] | None:
    """The layouts among messages of one length, told apart by their invariant bytes (the frame_id
    length, the array header): "a" and "abc" pad to one CDR length but are two layouts."""
    layout = _build(matrix, builder, cdr)
    if layout is None:
        return None
    if _invariant_holds(matrix, layout):
        return [_Group(rows, matrix, layout)]
    a, b = layout.invariant
    _, first, inverse = np.unique(matrix[:, a:b], axis=0, return_index=True, return_inverse=True)
    if first.shape[0] > _MAX_GROUPS:
        return None
    out = []
    for k in range(first.shape[0]):
        sel = np.flatnonzero(inverse.reshape(-1) == k)
        sub = matrix[sel]
        sub_layout = _build(sub, builder, cdr)
        if sub_layout is None or not _invariant_holds(sub, sub_layout):
            return None
        out.append(_Group(sel if rows is None else rows[sel], sub, sub_layout))
    return out


def fixed_topic(payloads: Sequence[bytes], msgtype: str, encoding: str) -> FixedTopic | None:
    """Stack a topic's payloads by byte layout if there are few layouts with the same fields; else None.

    ``encoding`` is "cdr" (ROS 2) or "ros1". ``payloads`` is a list of bytes or a ``Payloads``.
    """
    builder = _BUILDERS.get(msgtype)
    if builder is None or not len(payloads) or encoding not in ("cdr", "ros1"):
        return None
    cdr = encoding == "cdr"
    ragged = payloads if isinstance(payloads, Payloads) else Payloads.from_list(payloads)
    lengths = ragged.lengths()
    whole = ragged.matrix()
    by_length: list[tuple[np.ndarray, np.ndarray | None]]
    if whole is not None:
        by_length = [(whole, None)]
    else:
        distinct = np.unique(lengths)
        if distinct.shape[0] > _MAX_GROUPS:
            return None
        by_length = []
        for length in distinct:
            of_length = np.flatnonzero(lengths == length)
            sub = ragged.matrix(of_length)
            if sub is None:
                return None
            by_length.append((sub, of_length))
    groups: list[_Group] = []
    for matrix, rows in by_length:
        if matrix.shape[1] < 4 or (cdr and not (matrix[:, :4] == np.frombuffer(_CDR_LE, np.uint8)).all()):
            return None
        found = _groups_of_one_length(matrix, rows, builder, cdr)
        if found is None:
            return None
        groups.extend(found)
    if len(groups) > _MAX_GROUPS or any(list(g.layout.fields) != list(groups[0].layout.fields) for g in groups):
        return None  # other fields in other messages (arrays of other lengths): message by message
    return FixedTopic(count=len(ragged), groups=tuple(groups))
