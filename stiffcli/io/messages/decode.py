"""The one generic decoder of the message logs: rosbags' type store, for every container.

Topics without a fixed layout (``fixed``) are decoded message by message. The type store is built
from the message definitions the log carries (MCAP schemas, a ROS 1 bag's connection records, a
ROS 2 bag's message_definitions table or mcap schemas), as rosbags' AnyReader builds it, or is ROS 1
Noetic's or ROS 2 Humble's when the log carries none. It is built only when a topic needs it.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from stiffcli.errors import LogFormatError

__all__ = ["Decoders", "Definition", "json_decoder", "no_decoder", "one_line", "typestore"]

# (message type, "msg" or "idl", definition text)
Definition = tuple[str, str, str]

_IDL_SEPARATOR = "=" * 80 + "\n"


def one_line(err: BaseException, limit: int = 160) -> str:
    """A library's message on one line (YAML and sqlite errors span several), cut to ``limit``."""
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def typestore(definitions: Sequence[Definition], *, ros1: bool) -> Any:
    """rosbags' type store of ``definitions``, or the distribution's when there are none."""
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    if not definitions:
        return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for msgtype, fmt, text in definitions:
        if fmt == "msg":
            types.update(get_types_from_msg(text, msgtype))
        elif text.startswith(f"{_IDL_SEPARATOR}IDL: "):  # several IDL files, each after a header line
            for part in text.split(_IDL_SEPARATOR)[1:]:
                types.update(get_types_from_idl(part.split("\n", 1)[1]))
        else:
            types.update(get_types_from_idl(text))
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


class Decoders:
    """Message-by-message decoders of one log's topics (CDR or ROS 1 serialisation), through one type
    store made from ``definitions`` on first use; a failure to make it is raised for every message."""

    def __init__(self, path: Path, definitions: Sequence[Definition], *, ros1: bool) -> None:
        self.path, self.definitions, self.ros1 = path, list(definitions), ros1
        self._store: Any = None
        self._failed: LogFormatError | None = None

    def store(self) -> Any:
        if self._failed is not None:
            raise self._failed  # once is enough: damaged definitions stay damaged
        if self._store is None:
            try:
                self._store = typestore(self.definitions, ros1=self.ros1)
            except Exception as err:  # rosbags' parsers raise their own errors on damaged text
                self._failed = LogFormatError(f"cannot read the message definitions of {self.path}: {one_line(err)}")
                raise self._failed from err
        return self._store

    def decoder(self, msgtype: str) -> Callable[[bytes], Any]:
        """The decoder of messages of ``msgtype`` (as the type store names it: ``pkg/msg/Type``)."""
        if self.ros1:
            return lambda data: self.store().deserialize_ros1(data, msgtype)
        return lambda data: self.store().deserialize_cdr(data, msgtype)


def json_decoder(data: bytes) -> Any:
    """MCAP's JSON-encoded messages."""
    return json.loads(bytes(data))


def no_decoder(name: str, encoding: str, msgtype: str) -> Callable[[bytes], Any]:
    """A decoder that says the log's encoding of topic ``name`` is not one stiffcli decodes."""

    def decode(_data: bytes) -> Any:
        raise LogFormatError(f"{name}: no decoder for {encoding!r} messages of {msgtype or 'unknown type'}")

    return decode
