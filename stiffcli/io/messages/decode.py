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
from stiffcli.io.messages.definitions import check_types, parse_definition, store_name

__all__ = ["Decoders", "Definition", "json_decoder", "no_decoder", "one_line", "typestore"]

# (message type, "msg" or "idl", definition text)
Definition = tuple[str, str, str]


def one_line(err: BaseException, limit: int = 160) -> str:
    """A library's message on one line (YAML and sqlite errors span several), cut to ``limit``."""
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def typestore(definitions: Sequence[Definition], *, ros1: bool) -> Any:
    """rosbags' type store of ``definitions``, or the distribution's when there are none.

    Raises:
        LogFormatError: a definition that does not parse or cannot be decoded with.
    """
    store, broken = _store(definitions, ros1=ros1)
    if broken:
        msgtype, why = next(iter(broken.items()))
        raise LogFormatError(f"cannot read the message definition of {msgtype}: {why}")
    return store


def _store(definitions: Sequence[Definition], *, ros1: bool) -> tuple[Any, dict[str, str]]:
    """The type store of the definitions that parse and pass ``check_types``, one by one; and for
    each message type whose definition does not, why."""
    from rosbags.typesys import Stores, get_typestore

    if not definitions:
        return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE), {}
    store = get_typestore(Stores.EMPTY)
    broken: dict[str, str] = {}
    for msgtype, fmt, text in definitions:
        try:
            types = parse_definition(msgtype, fmt, text)
            check_types(types, store.fielddefs)
            store.register(types)
        except Exception as err:  # rosbags' parsers and code generator raise many kinds on damaged text
            if store_name(msgtype) not in store.fielddefs:  # another definition of the type may do
                broken.setdefault(msgtype, one_line(err))
            continue
        broken.pop(msgtype, None)
    return store, broken


class Decoders:
    """Message-by-message decoders of one log's topics (CDR or ROS 1 serialisation), through one type
    store made from ``definitions`` on first use. A definition that is damaged makes the messages
    of its own type undecodable (each attempt raises why), not those of the others."""

    def __init__(self, path: Path, definitions: Sequence[Definition], *, ros1: bool) -> None:
        self.path, self.definitions, self.ros1 = path, list(definitions), ros1
        self._store: Any = None
        self._broken: dict[str, str] = {}

    def store(self) -> Any:
        if self._store is None:
            self._store, self._broken = _store(self.definitions, ros1=self.ros1)
        return self._store

    def _check(self, msgtype: str) -> str:
        """The type store's name of ``msgtype``; raises LogFormatError when its messages cannot be decoded."""
        store, name = self.store(), store_name(msgtype)
        if msgtype in self._broken:
            raise LogFormatError(
                f"cannot read the message definitions of {self.path} for {msgtype}: {self._broken[msgtype]}"
            )
        if name not in store.fielddefs:
            raise LogFormatError(f"{self.path} holds no message definition of {msgtype}")
        return name

    def decoder(self, msgtype: str) -> Callable[[bytes], Any]:
        """The decoder of messages of ``msgtype`` (as the log names it: ``pkg/msg/Type``)."""
        if self.ros1:
            return lambda data: self.store().deserialize_ros1(data, self._check(msgtype))
        return lambda data: self.store().deserialize_cdr(data, self._check(msgtype))


def json_decoder(data: bytes) -> Any:
    """MCAP's JSON-encoded messages."""
    return json.loads(bytes(data))


def no_decoder(name: str, encoding: str, msgtype: str) -> Callable[[bytes], Any]:
    """A decoder that says the log's encoding of topic ``name`` is not one stiffcli decodes."""

    def decode(_data: bytes) -> Any:
        raise LogFormatError(f"{name}: no decoder for {encoding!r} messages of {msgtype or 'unknown type'}")

    return decode
