"""Topics of a message log (MCAP, ROS 1 bag, ROS 2 bag) and the numbers inside their messages."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stiffcli.errors import LogFormatError, MissingSignalError
from stiffcli.io.messages.fixed import FixedTopic, fixed_topic
from stiffcli.io.messages.paths import Field, Index, SignalPath

__all__ = ["TopicInfo", "TopicData", "normalize_msgtype", "numeric_fields", "extract"]


def normalize_msgtype(name: str) -> str:
    """``geometry_msgs/WrenchStamped`` (ROS 1) -> ``geometry_msgs/msg/WrenchStamped``."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


@dataclass(frozen=True)
class TopicInfo:
    """What a log says about one topic before its messages are read."""

    name: str
    msgtype: str
    encoding: str  # "cdr", "ros1" or "json"
    count: int


@dataclass
class TopicData:
    """All messages of one topic: log times [ns], raw payloads and a generic decoder."""

    info: TopicInfo
    log_ns: np.ndarray
    payloads: Sequence[bytes]  # a list, or a Payloads from the raw readers
    decode: Callable[[bytes], Any]
    _fixed: FixedTopic | None | bool = field(default=False, repr=False)
    _decoded: list[Any] | None = field(default=None, repr=False)

    @property
    def fixed(self) -> FixedTopic | None:
        """The whole-topic numpy view, or None when the layout varies between messages."""
        if self._fixed is False:
            self._fixed = fixed_topic(self.payloads, self.info.msgtype, self.info.encoding)
        return self._fixed  # type: ignore[return-value]

    def messages(self) -> list[Any]:
        if self._decoded is None:
            try:
                self._decoded = [self.decode(p) for p in self.payloads]
            except Exception as err:  # the decoders raise many kinds on corrupt payloads
                text = " ".join(str(err).split())[:200] or type(err).__name__  # on one line
                raise LogFormatError(
                    f"cannot decode the messages of {self.info.name} ({self.info.msgtype}): {text}; "
                    "the log is damaged or its message definitions do not match"
                ) from err
        return self._decoded

    def header_ns(self) -> np.ndarray | None:
        """Header stamps [ns] when every message has a header, else None."""
        if self.fixed is not None:
            return self.fixed.stamps_ns()
        msgs = self.messages()
        if not msgs or not _has_header(msgs[0]):
            return None
        out = np.empty(len(msgs), dtype=np.int64)
        wrap = 2**32 if self.info.encoding == "ros1" else 0  # ROS 1 secs are uint32 on the wire
        for i, m in enumerate(msgs):
            stamp = _get(_get(m, "header"), "stamp")
            sec = int(_get(stamp, "sec"))
            out[i] = (sec + wrap if sec < 0 else sec) * 1_000_000_000 + int(_get(stamp, "nanosec"))
        return out


def _get(obj: Any, name: str) -> Any:
    if isinstance(obj, dict):
        return obj[name]
    if name in _constants(type(obj)):
        raise AttributeError(name)  # a message constant (NavSatStatus.STATUS_FIX), not a field
    return getattr(obj, name)


def _constants(cls: type) -> frozenset[str]:
    """Names of the class-level constants of a message class: rosbags declares them as dataclass
    fields annotated ``ClassVar[...]`` (as text, so dataclasses counts them as fields)."""
    found = _CONSTANTS.get(cls)
    if found is None:
        names = getattr(cls, "__dataclass_fields__", None) or {}
        found = frozenset(k for k, f in names.items() if str(f.type).startswith(("ClassVar", "typing.ClassVar")))
        _CONSTANTS[cls] = found
    return found


_CONSTANTS: dict[type, frozenset[str]] = {}


def _has_header(msg: Any) -> bool:
    try:
        stamp = _get(_get(msg, "header"), "stamp")
        _get(stamp, "sec"), _get(stamp, "nanosec")
    except (AttributeError, KeyError, TypeError):
        return False
    return True


def _fields_of(obj: Any) -> list[tuple[str, Any]]:
    if isinstance(obj, dict):
        return list(obj.items())
    slots = getattr(obj, "__slots__", None)
    names = getattr(obj, "__dataclass_fields__", None)
    if names is not None:
        consts = _constants(type(obj))
        keys = [k for k in names if not k.startswith("__") and k not in consts]
    elif slots:
        keys = [k for k in slots if not k.startswith("_")]
    else:
        keys = [k for k in vars(obj) if not k.startswith("_")] if hasattr(obj, "__dict__") else []
    return [(k, getattr(obj, k)) for k in keys]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def numeric_fields(msg: Any, prefix: str = "") -> Iterator[str]:
    """Paths of the numeric leaves of one message (``wrench.force.z``, ``data[0]``, ``position[joint1]``)."""
    names = None
    try:
        names = list(_get(msg, "name"))
        if not all(isinstance(n, str) for n in names):
            names = None
    except (AttributeError, KeyError, TypeError):
        names = None
    for key, value in _fields_of(msg):
        path = f"{prefix}.{key}" if prefix else key
        if _is_number(value):
            yield path
        elif isinstance(value, (list, tuple, np.ndarray)) and not isinstance(value, (str, bytes)):
            if len(value) and all(_is_number(v) for v in value[:64]):
                if names is not None and len(names) == len(value):
                    yield from (f"{path}[{n}]" for n in names)
                else:
                    yield from (f"{path}[{i}]" for i in range(min(len(value), 64)))
            elif len(value) and not _is_number(value[0]) and not isinstance(value[0], str):
                yield from numeric_fields(value[0], f"{path}[0]")
        elif value is not None and not isinstance(value, (str, bytes)) and _fields_of(value):
            yield from numeric_fields(value, path)


class _NoFieldError(Exception):
    """A step of a signal path names a field the message does not have."""


def _walk(msg: Any, path: SignalPath) -> float:
    obj, parent = msg, None
    for step in path.steps:
        if isinstance(step, Field):
            try:
                parent, obj = obj, _get(obj, step.name)
            except (AttributeError, KeyError, TypeError):
                raise _NoFieldError(step.name) from None
        elif isinstance(step, Index):
            obj = obj[step.index]
        else:  # NameIndex: the entry whose name the message's ``name`` array holds
            names = list(_get(parent, "name"))
            obj = obj[names.index(step.name)]
    if not _is_number(obj):
        raise TypeError(f"{type(obj).__name__} is not a number")
    return float(obj)


def _fast_key(path: SignalPath) -> str:
    out = ""
    for step in path.steps:
        if isinstance(step, Field):
            out += f".{step.name}"
        elif isinstance(step, Index):
            out += f"[{step.index}]"
        else:
            return ""
    return out.lstrip(".")


def extract(topic: TopicData, path: SignalPath) -> np.ndarray:
    """Values of ``path`` in every message of ``topic``, shape (count,).

    Raises:
        MissingSignalError: the field, index or joint name is not in the messages.
        LogFormatError: a value is not a number.
    """
    fixed = topic.fixed
    key = _fast_key(path)
    if fixed is not None and key:
        col = fixed.column(key)
        if col is not None:
            return col
    msgs = topic.messages()
    out = np.empty(len(msgs))
    for i, m in enumerate(msgs):
        try:
            out[i] = _walk(m, path)
        except _NoFieldError as err:
            have = ", ".join(list(numeric_fields(msgs[0]))[:12])
            raise MissingSignalError(
                f"{path}: {topic.info.name} ({topic.info.msgtype}) has no field {err.args[0]!r}; numeric fields: {have}"
            ) from None
        except IndexError:
            raise MissingSignalError(f"{path}: index out of range in message {i} of {topic.info.name}") from None
        except ValueError as err:  # names.index: unknown joint name
            raise MissingSignalError(f"{path}: {err} in message {i} of {topic.info.name}") from None
        except TypeError as err:
            raise LogFormatError(f"{path}: the value in message {i} of {topic.info.name} {err}") from None
    return out
